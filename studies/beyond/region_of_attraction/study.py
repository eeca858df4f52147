"""The region of attraction of the bounded robust law with a constant level
(docs/region_of_attraction.md), computed for the torque limits L and checked on
the planar benchmark's closed loop.

1. Computed (studies.beyond.region_of_attraction.bound): the level bound A(vbar)
   over a grid of (q1, q2) and of velocity directions, refined at its worst
   point; the design level, the largest whose region max_i V_i(0) <= vbar^2 /
   2 contains `contains_scale` times case 1's initial error; the region and
   case 1's scale inside it.
2. Measured: initial errors inside the region (a small one, two near its
   boundary along case 1, one on the velocity edge, one on the position edge)
   with the bounded controller at the fixed level A.
3. Measured: case 1's initial error scaled by `scales`, with the fixed level,
   the adaptive level and (30) without limits: the settling time (1e-3 rad),
   the entry time into the region where the law is (17) with Theorem 1's
   arrival from there, and, for the fixed level, a lower bound on the time.

The runs go through the run engine (OUT/region_of_attraction/runs/, resumable,
each record under the hash of its inputs and the code); summary.md,
summary.json and figures/ are written atomically.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np

from diagrams.scenario import PAPER_CASES, DumpScenario, Scenario
from studies.beyond.region_of_attraction.bound import (
    LIMITS,
    CaseScaleInside,
    Energy,
    EntryLevel,
    InversePositionIntegral,
    LargestVelocityBound,
    LevelBound,
    LevelGrid,
    RefineWorstPoint,
    SaturationPoint,
)
from studies.beyond.region_of_attraction.runs import (
    OBSERVER_TOLERANCE,
    TASK_FUNCTION,
    THRESHOLD,
    RunScenario,
)
from studies.engine.run_engine import DescribeUnfinished, RunTasks, Task
from studies.engine.run_store import (
    CodeHash,
    Jsonable,
    ModelHashes,
    PrepareOutputFolder,
    WriteAtomically,
)
from systems.bounded_robust_laws import PositionPart, VelocityPart
from systems.fixed_time_laws import FixedTimePDParameters

__all__ = [
    "DEFAULT_OUT",
    "RegionOptions",
    "QUICK",
    "ComputeRegion",
    "RunList",
    "SummaryMarkdown",
    "run",
]

DEFAULT_OUT = Path("output")
_CASE1 = tuple(np.asarray(c, float) for c in PAPER_CASES["case1"])


@dataclasses.dataclass(frozen=True)
class RegionOptions:
    """How finely the study computes and how much it simulates."""

    #: Torque limits L (N m) per coordinate.
    limits: tuple[float, ...] = LIMITS
    #: Grid points per axis of (q1, q2) over [-pi, pi] ...
    angles: int = 37
    #: ... and per axis of each face of the unit cube of velocity directions.
    cube_points: int = 21
    #: The design level is the largest whose region contains this multiple of
    #: case 1's initial error.
    contains_scale: float = 1.0
    #: Case 1's initial error scaled by these (part 3).
    scales: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0)
    #: Simulated seconds per run.
    duration: float = 15.0
    #: Part 2's runs inside the region (False: part 3 only).
    inside_runs: bool = True
    #: Points of the level-bound curve (figure and table).
    curve_points: int = 41


#: A few seconds of computation and four short runs (the tests' setting).
QUICK = RegionOptions(angles=9, cube_points=5, scales=(1.0,), duration=1.0,
                      inside_runs=False, curve_points=9)  # fmt: skip


def _DesignVelocityBound(p, grid: LevelGrid, scale: float) -> float:
    """The vbar whose level's region contains exactly `scale` times case 1
    (the scale inside grows with vbar, the level falls), by bisection."""
    low, high = 0.0, LargestVelocityBound(grid)
    for _ in range(60):
        middle = 0.5 * (low + high)
        level = LevelBound(grid, middle)["level"]
        inside = CaseScaleInside(p, *_CASE1, level=level, vbar=middle)
        low, high = (middle, high) if inside < scale else (low, middle)
    return high


def ComputeRegion(options: RegionOptions) -> dict:
    """Part 1: the level bound, the design level, the region and case 1's
    scale inside it."""
    p = FixedTimePDParameters()
    grid = LevelGrid.Compute(angles=options.angles, cube_points=options.cube_points,
                             limits=options.limits)  # fmt: skip
    vbar_max = LargestVelocityBound(grid)
    vbar = _DesignVelocityBound(p, grid, options.contains_scale)
    refined = RefineWorstPoint(grid, vbar)
    level = min(refined["grid_level"], refined["refined_level"])
    curve = []
    for v in np.linspace(0.0, vbar_max, options.curve_points)[:-1]:
        a = LevelBound(grid, float(v))["level"]
        curve.append({
            "vbar": float(v), "level": a,
            "split_level": LevelBound(grid, float(v), split=True)["level"],
            "case1_scale": CaseScaleInside(p, *_CASE1, level=a, vbar=float(v)),
        })  # fmt: skip
    q_a = SaturationPoint(lambda x: PositionPart(p, x), level)
    v_a = SaturationPoint(lambda x: VelocityPart(p, x), level)
    return {
        "limits": list(options.limits),
        "disturbance_bound": grid.disturbance.tolist(),
        "grid": {
            "angles": options.angles,
            "cube_points": options.cube_points,
            "velocity_directions": 3 * options.cube_points**2,
        },
        "level_at_rest": LevelBound(grid, 0.0),
        "vbar_max": vbar_max,
        "vbar": vbar,
        "level": level,
        "split_level": LevelBound(grid, vbar, split=True)["level"],
        "refinement": refined,
        "region_energy": 0.5 * vbar * vbar,
        "largest_position_error": InversePositionIntegral(p, 0.5 * vbar * vbar, level),
        "case1_scale": CaseScaleInside(p, *_CASE1, level=level, vbar=vbar),
        "case1_scale_supremum": float(vbar_max / np.abs(_CASE1[1]).max()),
        "saturation_points": {"q_A": q_a, "v_A": v_a},
        "entry_level": EntryLevel(p, level),
        "curve": curve,
    }


def RunList(options: RegionOptions, region: dict) -> list[dict]:
    """The runs of parts 2 and 3: key, initial error, controller, limits and
    fixed level, and whether the error is in the region."""
    p = FixedTimePDParameters()
    level, vbar = region["level"], region["vbar"]
    limits = list(options.limits)
    runs = []

    def Add(key, q0, v0, controllers, part):
        inside = bool(Energy(p, q0, v0, level).max() <= 0.5 * vbar * vbar)
        for label in controllers:
            controller, run_limits, fixed = {
                "fixed": ("bounded_robust", limits, level),
                "adaptive": ("bounded_robust", limits, 0.0),
                "unlimited": ("sampled_robust", None, 0.0),
            }[label]
            runs.append({
                "key": f"{label}.{key}", "name": key, "controller": label,
                "q0": [float(x) for x in q0], "v0": [float(x) for x in v0],
                "inside": inside, "part": part,
                "arguments": {"q0": [float(x) for x in q0],
                              "v0": [float(x) for x in v0],
                              "controller": controller, "limits": run_limits,
                              "fixed_level": fixed, "duration": options.duration,
                              "energy_level": level},
            })  # fmt: skip

    if options.inside_runs:
        s = region["case1_scale"]
        for fraction in (0.01, 0.5, 0.95):
            Add(f"case1_x{fraction * s:.4g}", fraction * s * _CASE1[0],
                fraction * s * _CASE1[1], ["fixed"], 2)  # fmt: skip
        edge = region["refinement"]["coordinate"]
        v0 = np.zeros(3)
        v0[edge] = 0.95 * vbar
        Add(f"velocity_edge_v{edge}", np.zeros(3), v0, ["fixed"], 2)
        q0 = np.zeros(3)
        q0[0] = InversePositionIntegral(p, 0.95 * 0.5 * vbar * vbar, level)
        Add("position_edge_q0", q0, np.zeros(3), ["fixed"], 2)
    for scale in options.scales:
        Add(f"case1_x{scale:g}", scale * _CASE1[0], scale * _CASE1[1],
            ["fixed", "adaptive", "unlimited"], 3)  # fmt: skip
    return runs


def _Seconds(value) -> str:
    return "not within the horizon" if value is None else f"{value:.2f} s"


def _Describe(options: RegionOptions) -> list[str]:
    """The lines that say what made the summary: the scenario, the models'
    and the code's content hashes."""
    scenario = RunScenario(q0=_CASE1[0], v0=_CASE1[1], controller="bounded_robust",
                           limits=list(options.limits), fixed_level=0.0,
                           duration=options.duration)  # fmt: skip
    models = ModelHashes(scenario)
    return [
        "Scenario: the default (Section 4: planar benchmark, actual plant, "
        "nominal controller model, the external disturbance d(t), 1 kHz "
        "sampling), initial errors as in the table, torque limits "
        f"{list(options.limits)} N m, {options.duration:g} s per run (the runs' "
        "scenarios are in "
        "summary.json).",
        f"Models: plant `{Path(models['plant_model']['path']).name}` sha256 "
        f"{models['plant_model']['sha256'][:16]}, controller "
        f"`{Path(models['controller_model']['path']).name}` sha256 "
        f"{models['controller_model']['sha256'][:16]}; code sha256 "
        f"{CodeHash()[:16]}.",
    ]


def SummaryMarkdown(options: RegionOptions, region: dict, rows: list[dict]) -> str:
    """summary.md: the computed region, the runs' table and what made them."""
    lines = [
        *_RegionLines(options, region),
        "",
        *_RunLines(region, rows),
        "",
        *_Describe(options),
        "",
    ]
    return "\n".join(lines)


def _RegionLines(options: RegionOptions, region: dict) -> list[str]:
    """The computed part: the level bound, the design, the region."""
    r, refined = region, region["refinement"]
    coordinate = refined["coordinate"]
    lines = [
        "# Region of attraction of the bounded law with a constant level",
        "",
        f"Limits L = {r['limits']} N m; external disturbance bound dbar = "
        f"{[round(x, 6) for x in r['disturbance_bound']]} N m (|amplitude| + "
        "|offset| of Section 4's d); Section 4.1's gains.",
        "",
        f"Computed on a grid of {r['grid']['angles']} x {r['grid']['angles']} "
        f"(q1, q2) over [-pi, pi]^2 and {r['grid']['velocity_directions']} "
        "velocity directions on the unit cube's faces, then Nelder-Mead from the "
        "worst grid point (a computed estimate, not a proof):",
        "",
        "| quantity | value |",
        "|---|---:|",
        f"| level at rest, A(0) | {r['level_at_rest']['level']:.5f} rad/s^2 |",
        f"| largest velocity bound with a positive level, vbar_max | "
        f"{r['vbar_max']:.5f} rad/s |",
        f"| design velocity bound vbar (region contains {options.contains_scale:g}"
        f" x case 1) | {r['vbar']:.5f} rad/s |",
        f"| design level A (grid; refined) | {refined['grid_level']:.6f}; "
        f"{refined['refined_level']:.6f} rad/s^2 |",
        f"| the split form's level at vbar | {r['split_level']:.6f} rad/s^2 |",
        f"| worst point (coordinate; q1, q2) | {coordinate}; {refined['q1']:.4f}, "
        f"{refined['q2']:.4f} rad |",
        f"| change of M, C v with q0 there | {refined['q0_change']:.1e} |",
        f"| region | max_i [Q_A(q_e,i) + v_e,i^2 / 2] <= {r['region_energy']:.6f} |",
        f"| largest \\|q_e,i\\| in it (v = 0) | "
        f"{r['largest_position_error']:.4f} rad |",
        f"| largest \\|v_e,i\\| in it (q = 0) | {r['vbar']:.5f} rad/s |",
        f"| case 1's scale inside | {r['case1_scale']:.4f} |",
        f"| case 1's scale inside some region (A -> 0) | below "
        f"{r['case1_scale_supremum']:.3f} |",
        f"| where the law is (17): V_i <= c_A | c_A = {r['entry_level']:.3e} "
        f"(q_A = {r['saturation_points']['q_A']:.3e} rad, v_A = "
        f"{r['saturation_points']['v_A']:.3e} rad/s) |",
        "",
        "The level bound against the velocity bound (the region for each: max_i "
        "V_i(0) <= vbar^2 / 2):",
        "",
        "| vbar (rad/s) | A (rad/s^2) | split form's A | case 1's scale inside |",
        "|---:|---:|---:|---:|",
    ]
    step = max(1, len(r["curve"]) // 8)
    for point in r["curve"][::step]:
        lines.append(
            f"| {point['vbar']:.4f} | {point['level']:.5f} | "
            f"{point['split_level']:.5f} | {point['case1_scale']:.3f} |"
        )
    return lines


def _RunLines(region: dict, rows: list[dict]) -> list[str]:
    """The measured part: one line per run."""
    r = region
    lines = [
        f"Runs (bounded_robust at the fixed level A = {r['level']:.6f} or the "
        "adaptive level, behind L; (30) without limits), settled = |q_e| below "
        f"{THRESHOLD:g} rad for good; entry = from then on |P|, |D| < level and "
        "lambda = 1 (recomputed from the logged samples); Theorem 1 = entry plus "
        "(18)'s arrival from the entry state:",
        "",
        "| run | controller | in the region of A | settled | lower bound | entry | "
        "entry + Theorem 1 | max \\|tau_i\\| / L_i | lambda = 1 | largest V "
        "increase / V(0) | final max \\|q_e\\| |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        result = row["result"]
        entry = result.get("entry_time")
        after = result.get("arrival_after_entry")
        theorem = "n/a" if entry is None or after is None else f"{entry + after:.2f} s"
        lower = result.get("time_lower_bound")
        ratio = result.get("max_tau_over_limit")
        unscaled = result.get("unscaled_fraction")
        increase = (
            f"{result['energy_max_increase'] / result['energy_start']:.1e}"
            if row["controller"] == "fixed" else "n/a"
        )  # fmt: skip
        lines.append(
            f"| {row['name']} | {row['controller']} | "
            f"{'yes' if row['inside'] else 'no'} | "
            f"{_Seconds(result['settling_time'])} | "
            f"{'n/a' if lower is None else f'{lower:.1f} s'} | "
            f"{'n/a' if row['controller'] == 'unlimited' else _Seconds(entry)} | "
            f"{theorem} | {'n/a' if ratio is None else f'{ratio:.3f}'} | "
            f"{'n/a' if unscaled is None else f'{unscaled:.3f}'} | {increase} | "
            f"{result['final_abs_q_error']:.2e} rad |"
        )
    return lines


def _Figures(region: dict, rows: list[dict], folder: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from studies.paper.figures import SaveFigure

    curve = region["curve"]
    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
    vbar = [c["vbar"] for c in curve]
    left.plot(vbar, [c["level"] for c in curve], "k-", label="A(vbar)")
    left.plot([region["vbar"]], [region["level"]], "ro", label="design")
    left.set_xlabel("velocity bound vbar (rad/s)")
    left.set_ylabel("largest level A (rad/s$^2$)")
    left.legend()
    left.grid(alpha=0.3)
    right.plot([c["level"] for c in curve], [c["case1_scale"] for c in curve], "k-")
    right.plot([region["level"]], [region["case1_scale"]], "ro")
    right.set_xlabel("level A (rad/s$^2$)")
    right.set_ylabel("case 1's scale inside the region")
    right.grid(alpha=0.3)
    figure.tight_layout()
    paths = SaveFigure(figure, folder, "region")

    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
    styles = {"fixed": "-", "adaptive": "--", "unlimited": ":"}
    scales = sorted({row["name"] for row in rows if row["part"] == 3},
                    key=lambda name: float(name.removeprefix("case1_x")))  # fmt: skip
    colors = dict(zip(scales, plt.cm.viridis(np.linspace(0, 0.9, len(scales))),
                      strict=True))  # fmt: skip
    for row in rows:
        trace = row["result"]["trace"]
        if row["part"] == 3:
            errors = np.maximum(trace["max_abs_q_error"], 1e-10)
            left.semilogy(trace["t"], errors, styles[row["controller"]],
                          color=colors[row["name"]], lw=1)  # fmt: skip
        if row["controller"] == "fixed" and row["inside"]:
            energy = np.asarray(trace["energy"])
            right.semilogy(trace["t"], np.maximum(energy / energy[0], 1e-14),
                           label=row["name"], lw=1)  # fmt: skip
    for name in scales:
        left.plot([], [], color=colors[name], label=name.replace("case1_x", "case 1 x"))
    for label, style in styles.items():
        left.plot([], [], style, color="k", label=label)
    left.axhline(THRESHOLD, color="grey", lw=0.5)
    left.set_xlabel("t (s)")
    left.set_ylabel("max$_i$ |q$_{e,i}$| (rad)")
    left.legend(fontsize=7, ncol=2)
    right.set_xlabel("t (s)")
    right.set_ylabel("V(t) / V(0), fixed level, inside the region")
    if right.lines:
        right.legend(fontsize=7)
    figure.tight_layout()
    return paths + SaveFigure(figure, folder, "runs")


def _RunRecord(row: dict) -> dict:
    """A run's entry in summary.json: its inputs, its result without the
    trace, and its scenario (YAML)."""
    arguments = dict(row["arguments"])
    arguments.pop("energy_level")
    return {
        **{k: v for k, v in row.items() if k != "result"},
        "result": {k: v for k, v in row["result"].items() if k != "trace"},
        "scenario": DumpScenario(RunScenario(**arguments)),
    }


def run(*, out: Path = DEFAULT_OUT, options: RegionOptions = RegionOptions(),
        workers: int | None = 1, progress: bool = True) -> dict:  # fmt: skip
    """Runs the study into out/region_of_attraction/ and returns the summary."""
    folder = PrepareOutputFolder(Path(out) / "region_of_attraction")
    region = ComputeRegion(options)
    runs = RunList(options, region)
    tasks = [Task(key=r["key"], function=TASK_FUNCTION, arguments=r["arguments"])
             for r in runs]  # fmt: skip
    records = RunTasks(tasks, store=folder / "runs", workers=workers,
                       progress=progress, label="region of attraction")  # fmt: skip
    unfinished = {k: r for k, r in records.items() if r["status"] != "ok"}
    if unfinished:
        raise RuntimeError(DescribeUnfinished(unfinished, store=folder / "runs"))
    rows = [{**r, "result": records[r["key"]]["result"]} for r in runs]
    figures = _Figures(region, rows, folder / "figures")
    summary = {
        "options": dataclasses.asdict(options),
        "region": region,
        "observer_tolerance": OBSERVER_TOLERANCE,
        "runs": [_RunRecord(row) for row in rows],
        "models": ModelHashes(Scenario()),
        "code_sha256": CodeHash(),
        "outputs": [str(p) for p in figures],
    }
    markdown = SummaryMarkdown(options, region, rows)
    WriteAtomically(folder / "summary.md", markdown.encode())
    document = json.dumps(Jsonable(summary), indent=1) + "\n"
    WriteAtomically(folder / "summary.json", document.encode())
    return summary
