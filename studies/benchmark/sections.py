"""The benchmark's sections as a table (BENCHMARK_SECTIONS): each one's name
(what `--only` takes), what it measures, the function that runs it and the
function that prints it, in the order the benchmark runs and prints them; and
the runs of the sections "yardstick", "section4" and "short_horizon"."""

import dataclasses
from collections.abc import Callable

from diagrams.scenario import RobustContinuous, Scenario
from studies.benchmark.cost_against_n import CostAgainstN, PrintCostAgainstN
from studies.benchmark.floor import FloorSection, PrintFloor
from studies.benchmark.hand_written import HandWrittenSolveIvp
from studies.benchmark.report import (
    PrintSection4,
    PrintShortHorizon,
    PrintYardstick,
)
from studies.benchmark.runs import (
    METRICS,
    ErrorControlledConfig,
    MetricError,
    SampledScenario,
    Section4Scenarios,
    TimedRun,
    WallPerSimulatedSecond,
)
from studies.benchmark.where_the_time_goes import PrintProfile, ProfileSection
from studies.engine.scenarios import CaseScenario
from studies.engine.simulation import DETAIL

__all__ = [
    "BenchmarkSettings",
    "Section",
    "YardstickSection",
    "Section4Section",
    "ShortHorizonSection",
    "BENCHMARK_SECTIONS",
    "SECTIONS",
    "Print",
]


@dataclasses.dataclass(frozen=True, kw_only=True)
class BenchmarkSettings:
    """What the sections run: the scenario `base` (its simulator settings are
    the default configuration's), the horizons (`profile_horizon` None:
    `full_horizon`), the naive configuration's accuracies and the hand-written
    script's tolerances and wall limit (short horizon), the model calls each
    model cost is averaged over (cost against n), the yardstick measured
    before the sections (`ruler`, None without one) and `say`, which reports
    progress."""

    base: Scenario
    short_horizon: float = 0.5
    full_horizon: float = 30.0
    raw_accuracies: tuple = (1e-3, 3e-4, 1e-4)
    solve_ivp_rtols: tuple = (1e-3, 1e-6)
    wall_limit: float = 60.0
    model_calls: int = 2000
    profile_horizon: float | None = None
    ruler: dict | None = None
    say: Callable[[str], None] = lambda message: None

    def __post_init__(self):
        for name in ("short_horizon", "full_horizon", "wall_limit"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)!r} is not positive")
        if self.profile_horizon is not None and not self.profile_horizon > 0:
            raise ValueError(
                f"profile_horizon={self.profile_horizon!r} is neither None nor positive"
            )
        if self.model_calls < 1:
            raise ValueError(f"model_calls={self.model_calls!r} is not at least 1")

    def Case1(self) -> Scenario:
        """Case 1 with the robust controller on `base`."""
        return CaseScenario(self.base, "case1", "robust")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Section:
    """One section of the benchmark: its `name`, what it `measures`, the
    function that runs it (`run`: BenchmarkSettings -> the section's entries of
    the summary) and the one that prints them (`prints`: summary -> None,
    printing nothing without the section's entries)."""

    name: str
    measures: str
    run: Callable[[BenchmarkSettings], dict]
    prints: Callable[[dict], None]


def YardstickSection(settings: BenchmarkSettings) -> dict:
    """The yardstick `settings.ruler` (from `yardstick.Measure`) against the
    exact run of the same closed loop: case 1 (robust, event-driven, with the
    studies' DETAIL) over the yardstick's horizon; relative metric deviations
    per metric (the largest over the coordinates)."""
    ruler = settings.ruler
    horizon = 30.0 if ruler is None else ruler["horizon"]
    settings.say(f"  exact run: case 1, robust, {horizon:g} s")
    case1 = dataclasses.replace(settings.Case1(), duration=horizon)
    section = {"exact_run": TimedRun(case1, detail=DETAIL)}
    if ruler is not None:
        exact = section["exact_run"]
        section["metric_deviation"] = {
            key: max(
                abs(value - expected) / abs(expected)
                for value, expected in zip(
                    ruler["metrics"][key], exact["metrics"][key], strict=True
                )
            )
            for key in METRICS
        }
    return {"yardstick_check": section}


def Section4Section(settings: BenchmarkSettings) -> dict:
    """The default configuration on the paper's Section 4 (six runs), case 1
    over four times the horizon, as a sweep runs it (no detail phase) and with
    the sampled-data controller at 1 kHz."""
    say, horizon, case1 = settings.say, settings.full_horizon, settings.Case1()
    say("default configuration on the paper's Section 4 (six runs)")
    section4 = {
        name: TimedRun(scenario, detail=DETAIL)
        for name, scenario in Section4Scenarios(settings.base, horizon).items()
    }
    long = TimedRun(dataclasses.replace(case1, duration=4 * horizon), detail=DETAIL)
    # As a sweep or a Monte Carlo study runs it: no figures, so no detail
    # phase (its steps of at most 1 ms are there for the transient's plots).
    say("case 1 robust without the figures' detail phase (as sweeps run it)")
    sweep = TimedRun(dataclasses.replace(case1, duration=horizon))
    sweep["metric_deviation_from_detailed"] = MetricError(
        sweep["metrics"], section4["case1_robust"]["metrics"]
    )
    say("case 1, sampled-data robust controller at 1 kHz")
    sampled = TimedRun(
        dataclasses.replace(SampledScenario(settings.base), duration=horizon),
        detail=DETAIL,
    )
    case1_wall = section4["case1_robust"]["wall_seconds"]
    return {
        "section4_wall_seconds": sum(r["wall_seconds"] for r in section4.values()),
        "section4_runs": section4,
        "case1_robust_30s_wall_seconds": case1_wall,
        "case1_robust_120s_wall_seconds": long["wall_seconds"],
        "horizon_cost_ratio_120_over_30": long["wall_seconds"] / case1_wall,
        "case1_sampled_1kHz": sampled,
        "case1_robust_no_detail": sweep,
    }


def _ShortHorizonRows(settings: BenchmarkSettings, short: Scenario) -> dict:
    """The default, the naive configurations and the hand-written script on
    the short horizon, in that order."""
    say, horizon = settings.say, settings.short_horizon
    scheme = settings.base.simulator_config.integration_scheme
    rows = {"default (event-driven)": TimedRun(short)}
    for raw_accuracy in settings.raw_accuracies:
        say(f"  naive: raw right-hand side, {scheme} at {raw_accuracy:g}")
        rows[f"naive raw, {scheme} {raw_accuracy:g}"] = TimedRun(
            dataclasses.replace(
                short,
                controller=RobustContinuous(),
                simulator_config=ErrorControlledConfig(scheme, raw_accuracy),
            )
        )
    for rtol in settings.solve_ivp_rtols:
        say(f"  hand-written solve_ivp RK45, rtol {rtol:g}")
        rows[f"hand-written solve_ivp RK45 {rtol:g}"] = HandWrittenSolveIvp(
            short, horizon=horizon, rtol=rtol, wall_limit=settings.wall_limit
        )
    return rows


def ShortHorizonSection(settings: BenchmarkSettings) -> dict:
    """Case 1 robust on the short horizon: each configuration's metric error
    against the reference (event-driven RK3 at 1e-9) and its cost per
    simulated second relative to the default's."""
    horizon = settings.short_horizon
    settings.say(f"short horizon: {horizon:g} s, case 1, robust controller")
    short = dataclasses.replace(settings.Case1(), duration=horizon)
    scheme = settings.base.simulator_config.integration_scheme
    reference = TimedRun(
        dataclasses.replace(short, simulator_config=ErrorControlledConfig(scheme, 1e-9))
    )
    rows = _ShortHorizonRows(settings, short)
    for row in rows.values():
        row["metric_error"] = MetricError(row["metrics"], reference["metrics"])
    default = WallPerSimulatedSecond(rows["default (event-driven)"])
    for row in rows.values():
        row["cost_ratio_per_simulated_second"] = WallPerSimulatedSecond(row) / default
    return {
        "short_horizon": horizon,
        "reference_short": reference,
        "short_horizon_rows": rows,
    }


def _CostAgainstNSection(settings: BenchmarkSettings) -> dict:
    horizon = settings.full_horizon
    settings.say(f"cost against n: one {horizon:g} s robust run per n")
    return {
        "cost_against_n": CostAgainstN(
            settings.base,
            horizon=horizon,
            calls=settings.model_calls,
            say=settings.say,
        )
    }


def _ProfileSection(settings: BenchmarkSettings) -> dict:
    horizon = settings.profile_horizon
    if horizon is None:
        horizon = settings.full_horizon
    return {"profile": ProfileSection(settings.base, horizon, say=settings.say)}


def _FloorSection(settings: BenchmarkSettings) -> dict:
    floor = FloorSection(settings.base, settings.full_horizon, say=settings.say)
    return {"floor": floor}


BENCHMARK_SECTIONS = (
    Section(
        name="yardstick",
        measures="the yardstick's metrics against the exact run of case 1 over "
        "its horizon (the yardstick itself is measured whatever the sections)",
        run=YardstickSection,
        prints=PrintYardstick,
    ),
    Section(
        name="section4",
        measures="the default configuration on Section 4's six runs, case 1 over "
        "4 x the horizon, as sweeps run it and sampled at 1 kHz",
        run=Section4Section,
        prints=PrintSection4,
    ),
    Section(
        name="short_horizon",
        measures="cost per simulated second and metric error of the default, the "
        "naive configuration and the hand-written solve_ivp script",
        run=ShortHorizonSection,
        prints=PrintShortHorizon,
    ),
    Section(
        name="cost_against_n",
        measures="cost per step and per evaluation at n = 3, 7, 10, next to the "
        "model evaluations",
        run=_CostAgainstNSection,
        prints=PrintCostAgainstN,
    ),
    Section(
        name="profile",
        measures="cProfile's own time per category, case 1 exact and sampled",
        run=_ProfileSection,
        prints=PrintProfile,
    ),
    Section(
        name="floor",
        measures="the runs' time outside the project's arithmetic, profiled",
        run=_FloorSection,
        prints=PrintFloor,
    ),
)
#: The sections' names, each of which `--only` may run alone.
SECTIONS = tuple(section.name for section in BENCHMARK_SECTIONS)


def Print(summary: dict) -> None:
    """The benchmark's report of `summary`: the default configuration, then
    each section's lines (of the sections it holds)."""
    default = summary["default"]
    print(f"default: event-driven, {default['scheme']} at {default['accuracy']:g}")
    for section in BENCHMARK_SECTIONS:
        section.prints(summary)
