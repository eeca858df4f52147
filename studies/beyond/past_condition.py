"""Disturbance patterns past the observer's condition, drawn from a seed, and
their check against brute force (studies.engine.verification).

The observer's condition (the paper's Assumption 1) bounds the rate of the
lumped disturbance delta, an acceleration: |d delta_i / dt| <= mu2 / 2 (13.5
with the paper's gains). The external disturbance d_i = A_i cos(w_i t) +
offset_i is a torque, so its part of delta is M(q)^-1 d: the rate of delta_i
peaks near sum_j |M^-1_ij| A_j w_j, and a torque on one coordinate moves the
others' rates too (the planar model's M^-1 couples them strongly). A case's
predicted ratio per coordinate is that bound over mu2 / 2, with M the plant's
(actual) mass matrix at q0.

`DrawCase(seed, kind)` draws a case: which coordinates are past the condition
(one, two or all), each one's amplitude (0.01-40 N m), frequency (5-50 rad/s)
and offset (-10 to 10 N m), the others' small enough to stay within it, and
whether the reference moves (a sinusoid per coordinate). The draws are
rejected until the predicted ratios are at least VIOLATED_RATIO on the chosen
coordinates and at most WITHIN_RATIO on the others; where the coupling makes
the chosen set impossible (e.g. coordinate 0 alone on the planar model), the
set is drawn again. `MeasureCase` checks the case's first second against brute
force (a task function for studies.engine.run_engine); the loop's own run is
integrated again finer where it has leaves of the sliding set it did not
resolve (diagrams/past_condition.py), and the table says at which accuracy.

python -m studies.past_condition [--out OUT] [--failing FOLDER] measures CASES
(30 cases, two workers; about 25 minutes on 2 cores) and writes the table and
its summary to OUT/past_condition/summary.md (resumable: a case measured is
kept under its identity).
"""

import dataclasses
import sys
import warnings
from pathlib import Path

import numpy as np

from diagrams.scenario import (
    DesiredTrajectory,
    DumpScenario,
    ExternalDisturbance,
    Scenario,
)
from models import ResolveModelPath
from studies.beyond.spatial import CAPTURE, SpatialScenario
from studies.engine import verification
from studies.engine.command_line import (
    AddQuietAndDebugArguments,
    CommandLineErrors,
    StudyParser,
    Workers,
)
from studies.engine.run_engine import RunTasks, Task
from studies.engine.run_store import PrepareOutputFolder, WriteAtomically
from systems.reduced_model_factory import LoadReducedModel

__all__ = [
    "KINDS",
    "CONDITION_LIMIT",
    "VIOLATED_RATIO",
    "WITHIN_RATIO",
    "CASES",
    "PastConditionCase",
    "DrawCase",
    "PredictedRatios",
    "MeasureCase",
    "TABLE_HEADER",
    "TableLine",
    "Summary",
    "main",
]

#: The benchmarks: the planar one (the default Scenario, n = 3) and the
#: spatial one, free-floating (n = 7), both with the event-driven robust loop.
KINDS = ("planar", "spatial")
#: mu2 / 2 with the paper's gains (the observer's condition's bound).
CONDITION_LIMIT = Scenario().observer.mu2 / 2.0
#: The least predicted ratio of a coordinate past the condition, and the
#: largest of one within it.
VIOLATED_RATIO = 1.5
WITHIN_RATIO = 0.5
#: The seeded cases measured (seed, kind, moving reference): 20 planar, 10
#: spatial, half of each with a moving reference (odd seeds).
CASES = tuple((seed, "planar", seed % 2 == 1) for seed in range(20)) + tuple(
    (seed, "spatial", seed % 2 == 1) for seed in range(100, 110)
)

_SECONDS = 1.0
_ATTEMPTS = 20000


@dataclasses.dataclass(frozen=True)
class PastConditionCase:
    """One drawn case: its seed and kind, the coordinates past the condition,
    the scenario (1 s long), and the predicted ratio per coordinate."""

    seed: int
    kind: str
    violated: tuple[int, ...]
    moving_reference: bool
    scenario: Scenario
    predicted_ratio: tuple[float, ...]


def _BaseScenario(kind: str) -> Scenario:
    if kind == "planar":
        return Scenario(duration=_SECONDS)
    return SpatialScenario(Scenario(duration=_SECONDS), "free_floating", "robust")


def _InverseMassMatrix(scenario: Scenario) -> np.ndarray:
    plant = LoadReducedModel(
        ResolveModelPath(scenario.plant_model),
        mode=scenario.mode,
        base_joint=scenario.base_joint,
    )
    q0 = np.asarray(scenario.q0, dtype=float)
    return np.linalg.inv(plant.CalcMassMatrixAndBiasTerm(q0, np.zeros(len(q0)))[0])


def PredictedRatios(
    inverse_mass: np.ndarray, amplitude: np.ndarray, frequency: np.ndarray
) -> np.ndarray:
    """The bound sum_j |M^-1_ij| |A_j w_j| of the rate of delta_i's external
    part over mu2 / 2, per coordinate i (the last axis of `amplitude`,
    `frequency`; leading axes are candidates)."""
    rates = np.abs(amplitude * frequency)
    return rates @ np.abs(inverse_mass).T / CONDITION_LIMIT


def _DrawDisturbance(rng, inverse_mass: np.ndarray, violated: np.ndarray):
    """Amplitudes (log-uniform, 0.01-40 N m) and frequencies (5-50 rad/s) whose
    predicted ratios are at least VIOLATED_RATIO on the `violated` coordinates
    and at most WITHIN_RATIO on the others (the first of _ATTEMPTS draws that
    fit), or None."""
    n = len(inverse_mass)
    frequency = rng.uniform(5.0, 50.0, size=(_ATTEMPTS, n))
    amplitude = np.exp(rng.uniform(np.log(0.01), np.log(40.0), size=(_ATTEMPTS, n)))
    ratio = PredictedRatios(inverse_mass, amplitude, frequency)
    fits = np.where(violated, ratio >= VIOLATED_RATIO, ratio <= WITHIN_RATIO)
    good = np.flatnonzero(fits.all(axis=1))
    if len(good) == 0:
        return None
    k = good[0]
    return amplitude[k], frequency[k], ratio[k]


def _DrawReference(rng, base: Scenario, n: int) -> DesiredTrajectory:
    """A sinusoid per coordinate (0.05-0.3 rad, 0.3-2 rad/s, any phase) about
    the base scenario's start (zero on the planar benchmark, the capture
    configuration on the spatial one)."""
    offset = [0.0] * n if n == 3 else list(CAPTURE)
    return DesiredTrajectory(
        offset=offset,
        amplitude=rng.uniform(0.05, 0.3, size=n).tolist(),
        frequency=rng.uniform(0.3, 2.0, size=n).tolist(),
        phase=rng.uniform(0.0, 2.0 * np.pi, size=n).tolist(),
    )


def DrawCase(seed: int, kind: str, moving_reference: bool) -> PastConditionCase:
    """The case of `seed` on benchmark `kind` (one of KINDS), with a moving
    reference or not; see the module's docstring for what is drawn."""
    if kind not in KINDS:
        raise ValueError(f"kind={kind!r} is not one of {KINDS}")
    rng = np.random.default_rng(seed)
    base = _BaseScenario(kind)
    inverse_mass = _InverseMassMatrix(base)
    n = len(inverse_mass)
    count = int(rng.choice([1, 2, n]))
    for _ in range(20):
        violated = np.zeros(n, dtype=bool)
        violated[rng.choice(n, size=count, replace=False)] = True
        drawn = _DrawDisturbance(rng, inverse_mass, violated)
        if drawn is not None:
            break
        # This set cannot be violated alone: one more coordinate.
        count = min(count + 1, n)
    else:
        raise RuntimeError(f"seed {seed}: no pattern fits after 20 sets")
    amplitude, frequency, ratio = drawn
    offset = rng.uniform(-10.0, 10.0, size=n)
    moving = bool(moving_reference)
    changes = dict(
        disturbance=ExternalDisturbance(
            amplitude=amplitude.tolist(),
            frequency=frequency.tolist(),
            offset=offset.tolist(),
        )
    )
    if moving:
        changes["desired"] = _DrawReference(rng, base, n)
    return PastConditionCase(
        seed=seed,
        kind=kind,
        violated=tuple(int(i) for i in np.flatnonzero(violated)),
        moving_reference=moving,
        scenario=dataclasses.replace(base, **changes),
        predicted_ratio=tuple(float(r) for r in ratio),
    )


def _CaseName(seed: int, kind: str, moving: bool) -> str:
    return f"past_condition_{kind}_{seed}{'_moving' if moving else ''}"


def MeasureCase(
    seed: int, kind: str, moving_reference: bool, failing: str = ""
) -> dict:
    """`VerifyScenario` of the case's first second, with the wall times of the
    loop (its own integration, refined past the condition where it needs it)
    and of the brute force, and the accuracy the loop ran at. A case that is not
    consistent is written as a Scenario YAML to the folder `failing` (if given)
    as soon as it is found."""
    case = DrawCase(seed, kind, moving_reference)
    with warnings.catch_warnings():
        # Past the condition by construction: the warning says what is known.
        warnings.simplefilter("ignore", UserWarning)
        result = verification.VerifyScenario(case.scenario, seconds=_SECONDS)
    refinement = result.get("past_condition_refinement")
    record = dict(
        seed=seed,
        kind=kind,
        violated=list(case.violated),
        moving_reference=case.moving_reference,
        predicted_ratio=list(case.predicted_ratio),
        deviation=result["max_deviation"],
        q_deviation=result["max_abs_q_deviation"],
        allowed=result["allowed_deviation"],
        error=result["max_error"],
        consistent=bool(result["consistent"]),
        configured_accuracy=case.scenario.simulator_config.accuracy,
        accuracy=refinement["accuracy"] if refinement else None,
        unresolved_leaves=refinement["rounds"][0]["unresolved_leaves"]
        if refinement
        else 0,
        refinement_resolved=refinement["resolved"] if refinement else True,
        loop_seconds=result["own_wall_seconds"],
        brute_force_seconds=result["wall_seconds"] - result["own_wall_seconds"],
    )
    if not record["consistent"] and failing:
        folder = Path(failing)
        folder.mkdir(parents=True, exist_ok=True)
        header = (
            f"# {_CaseName(seed, kind, moving_reference)}: DrawCase({seed}, {kind!r}, "
            f"{moving_reference}) of "
            "studies.beyond.past_condition; NOT consistent with brute force:\n"
            f"# deviation {record['deviation']:.3e} against {record['allowed']:.3e} "
            f"allowed (q per coordinate {record['q_deviation']}).\n"
            f"# python -m studies.verify --config FILE --seconds 1\n"
        )
        (folder / f"{_CaseName(seed, kind, moving_reference)}.yaml").write_text(
            header + DumpScenario(case.scenario)
        )
    return record


TABLE_HEADER = (
    "| seed | model | past the condition | predicted ratio | moving reference | "
    "unresolved leaves | accuracy run | deviation | allowed | consistent | loop s | "
    "brute force s |\n" + "|" + "---|" * 12
)


def TableLine(record: dict) -> str:
    ratios = "/".join(f"{r:.2g}" for r in record["predicted_ratio"])
    accuracy = record["accuracy"] or record["configured_accuracy"]
    resolved = "" if record["refinement_resolved"] else " (not resolved)"
    return (
        f"| {record['seed']} | {record['kind']} | {record['violated']} | {ratios} | "
        f"{'yes' if record['moving_reference'] else 'no'} | "
        f"{record['unresolved_leaves']} | {accuracy:g}{resolved} | "
        f"{record['deviation']:.2e} | {record['allowed']:.2e} | "
        f"{'yes' if record['consistent'] else 'NO'} | {record['loop_seconds']:.1f} | "
        f"{record['brute_force_seconds']:.0f} |"
    )


def Summary(records: list[dict], missing: list[str]) -> str:
    """The table of the measured cases and what they show: how many are
    consistent, the largest deviation and its ratio to the allowance, how many
    runs were integrated again, and the brute force's cost per checked second."""
    lines = [TABLE_HEADER, *(TableLine(r) for r in records)]
    if records:
        consistent = sum(r["consistent"] for r in records)
        worst = max(records, key=lambda r: r["deviation"] / r["allowed"])
        largest = max(records, key=lambda r: r["deviation"])
        refined = sum(r["unresolved_leaves"] > 0 for r in records)
        unresolved = sum(not r["refinement_resolved"] for r in records)
        lines += [
            "",
            f"{consistent} of {len(records)} cases consistent with the brute force. "
            f"Largest deviation {largest['deviation']:.2e} (seed {largest['seed']}, "
            f"{largest['kind']}; allowed {largest['allowed']:.2e}); largest ratio "
            f"to the allowance {worst['deviation'] / worst['allowed']:.2f} (seed "
            f"{worst['seed']}). {refined} runs had leaves of the sliding set the "
            f"integration did not resolve and were integrated again finer; "
            f"{unresolved} of them still warned (estimated error above the "
            "accuracy's allowance).",
        ]
        for kind in KINDS:
            costs = [r["brute_force_seconds"] for r in records if r["kind"] == kind]
            if costs:
                lines.append(
                    f"Brute force per checked second, {kind}: median "
                    f"{np.median(costs):.0f} s ({min(costs):.0f}-{max(costs):.0f} s)."
                )
    if missing:
        lines += ["", f"Not measured (failed): {', '.join(missing)}."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = StudyParser(__doc__)
    parser.add_argument(
        "--out", type=Path, default=Path("output"),
        help="output folder (default output/): the records and summary.md go to "
        "OUT/past_condition",
    )  # fmt: skip
    parser.add_argument(
        "--failing", default="",
        help="a folder to write each case that is not consistent to, as a Scenario "
        "YAML (for python -m studies.verify --config FILE; default: none)",
    )  # fmt: skip
    parser.add_argument(
        "--workers", type=Workers, default=2, help="processes (default: 2)"
    )
    parser.add_argument(
        "--kinds", nargs="+", choices=KINDS, default=list(KINDS),
        help="the benchmarks to measure (default: planar spatial)",
    )  # fmt: skip
    AddQuietAndDebugArguments(parser, progress="progress")
    args = parser.parse_args(argv)
    with CommandLineErrors(
        debug=args.debug,
        interrupted="interrupted; the cases that ended are kept (a rerun resumes)",
    ):
        _Measure(args)


def _Measure(args) -> None:
    """Measures the cases `args` ask for into OUT/past_condition."""
    out = PrepareOutputFolder(args.out / "past_condition")
    tasks = [
        Task(
            key=_CaseName(seed, kind, moving),
            function="studies.beyond.past_condition:MeasureCase",
            arguments=dict(
                seed=seed, kind=kind, moving_reference=moving, failing=args.failing
            ),
            cost=1.5 if kind == "spatial" else 1.0,
        )
        for seed, kind, moving in CASES
        if kind in args.kinds
    ]
    records = RunTasks(tasks, store=out, workers=args.workers, progress=not args.quiet)
    measured = [r["result"] for r in records.values() if r["status"] == "ok"]
    missing = [
        f"{r['key']} ({r['error']})" for r in records.values() if r["status"] != "ok"
    ]
    text = Summary(measured, missing)
    WriteAtomically(out / "summary.md", text.encode())
    print(text, end="")
    print(f"written: {out / 'summary.md'}", file=sys.stderr)
    if missing:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
