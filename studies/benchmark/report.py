"""The benchmark's report: how its numbers are written, and the report's
lines for the sections "yardstick", "section4" and "short_horizon" (each
section's printer is named in studies.benchmark.sections.BENCHMARK_SECTIONS)."""

from studies.benchmark.runs import METRICS, WallPerSimulatedSecond

__all__ = [
    "FormatOrNotAvailable",
    "InYardsticksText",
    "PrintYardstick",
    "PrintSection4",
    "PrintShortHorizon",
]


def FormatOrNotAvailable(value, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def InYardsticksText(value) -> str:
    return FormatOrNotAvailable(value, ".2f") + " yd"


def _PerSimulatedSecondInYardsticks(row: dict) -> str:
    if row.get("wall_yardsticks") is None:
        return "n/a"
    return format(row["wall_yardsticks"] / row.get("reached", row["horizon"]), ".3f")


def _PrintRuler(ruler: dict) -> None:
    print(
        f"yardstick (1 yd): {ruler['label']}, the raw closed loop of case 1: "
        f"{ruler['wall_seconds']:.3f} s wall (min of {ruler['repeats']}: "
        + ", ".join(f"{w:.3f}" for w in ruler["all_wall_seconds"])
        + ")"
    )
    if "after_sections_wall_seconds" in ruler:
        print(
            f"  measured again after the sections: "
            f"{ruler['after_sections_wall_seconds']:.3f} s "
            f"({ruler['drift_after_sections']:.2f} x: the machine's load during the "
            "run moved the unit by that much)"
        )


def PrintYardstick(summary: dict) -> None:
    """The yardstick (always measured) and, with the section "yardstick", its
    metrics against the exact run."""
    ruler, check = summary.get("yardstick"), summary.get("yardstick_check")
    if ruler is None:
        print("yardstick: none (see the message above); times in seconds only")
        return
    _PrintRuler(ruler)
    if check is None:
        return
    exact = check["exact_run"]
    print(
        f"  its metrics against the exact run (case 1, event-driven, "
        f"{exact['horizon']:g} s, {exact['wall_seconds']:.2f} s = "
        f"{InYardsticksText(exact['wall_yardsticks'])}), relative deviation, "
        "largest over the coordinates:"
    )
    for key in METRICS:
        values = ", ".join(f"{x:.4f}" for x in ruler["metrics"][key])
        expected = ", ".join(f"{x:.4f}" for x in exact["metrics"][key])
        print(
            f"  {key:7s} yardstick [{values}]  exact [{expected}]  "
            f"{100 * check['metric_deviation'][key]:.2f}%"
        )


def _PrintSection4Runs(summary: dict) -> None:
    print("Section 4, six 30 s runs (default; yd = yardsticks):")
    for name, row in summary["section4_runs"].items():
        print(
            f"  {name:22s} {row['wall_seconds']:6.2f} s wall "
            f"{InYardsticksText(row['wall_yardsticks']):>9s}, "
            f"{row['steps']:6d} steps, {row['derivative_evaluations']:7d} "
            "derivative evaluations, max |q_e| after settling "
            f"{FormatOrNotAvailable(row['max_abs_q_error_after_settling'], '.1e')}"
        )
    print(
        f"  total {summary['section4_wall_seconds']:.2f} s wall, "
        f"{InYardsticksText(summary['section4_wall_yardsticks'])}"
    )


def _Simulation(row: dict) -> str:
    return (
        f"simulation {row['simulation_seconds']:.2f} s, "
        f"{InYardsticksText(row['simulation_yardsticks'])}"
    )


def PrintSection4(summary: dict) -> None:
    """The section "section4": the six runs, case 1 over 120 s, as a sweep
    runs it and sampled at 1 kHz."""
    if "section4_runs" not in summary:
        return
    _PrintSection4Runs(summary)
    case1 = summary["section4_runs"]["case1_robust"]
    yardsticks = InYardsticksText(summary["case1_robust_30s_wall_yardsticks"])
    print(
        f"case 1 robust: 30 s in {summary['case1_robust_30s_wall_seconds']:.2f} s "
        f"({yardsticks}; {_Simulation(case1)}), "
        f"120 s in {summary['case1_robust_120s_wall_seconds']:.2f} s wall "
        f"({InYardsticksText(summary['case1_robust_120s_wall_yardsticks'])}) "
        f"(ratio {summary['horizon_cost_ratio_120_over_30']:.2f}, 4.00 = linear)"
    )
    sweep = summary["case1_robust_no_detail"]
    deviation = FormatOrNotAvailable(sweep["metric_deviation_from_detailed"], ".1e")
    print(
        f"case 1 robust without the detail phase (sweeps): 30 s in "
        f"{sweep['wall_seconds']:.2f} s "
        f"({InYardsticksText(sweep['wall_yardsticks'])}; {_Simulation(sweep)}), "
        f"{sweep['steps']} steps, metrics within {deviation} of the detailed run's"
    )
    sampled = summary["case1_sampled_1kHz"]
    print(
        f"case 1 sampled-data at 1 kHz: {sampled['horizon']:g} s in "
        f"{sampled['wall_seconds']:.2f} s "
        f"({InYardsticksText(sampled['wall_yardsticks'])}; {_Simulation(sampled)}), "
        f"{sampled['steps']} steps, {sampled['derivative_evaluations']} "
        "derivative evaluations"
    )


def PrintShortHorizon(summary: dict) -> None:
    """The section "short_horizon": each configuration's cost per simulated
    second and metric error against the reference."""
    if "short_horizon_rows" not in summary:
        return
    print(
        f"short horizon {summary['short_horizon']:g} s "
        "(reference: event-driven RK3 at 1e-9):"
    )
    print(
        f"  {'configuration':38s} {'wall s':>8s} {'reached s':>9s} {'steps':>8s} "
        f"{'evals':>9s} {'wall/sim s':>10s} {'yd/sim s':>9s} {'ratio':>8s} "
        f"{'metric error':>12s}"
    )
    for name, row in summary["short_horizon_rows"].items():
        print(
            f"  {name:38s} {row['wall_seconds']:8.2f} "
            f"{row.get('reached', row['horizon']):9.3f} "
            f"{FormatOrNotAvailable(row['steps'], '8d')} "
            f"{FormatOrNotAvailable(row['derivative_evaluations'], '9d')} "
            f"{WallPerSimulatedSecond(row):10.2f} "
            f"{_PerSimulatedSecondInYardsticks(row):>9s} "
            f"{row['cost_ratio_per_simulated_second']:8.1f} "
            f"{FormatOrNotAvailable(row['metric_error'], '12.2e')}"
        )
