"""The settling-time study's sweep (parts 1-2): how finely it samples, its
run-engine tasks and their summary.

For every radius the worst direction of x0 in the plane is searched (a grid of
angles, then golden-section refinement inside the bracket around the grid's
worst), for both notions: settling (|x1|, |x2| below 1e-4 for good) and exact
arrival (studies.beyond.settling.theory explains the criterion); the tasks run
the functions of studies.beyond.settling.scalar_tasks.
"""

import dataclasses
import math

import numpy as np

from studies.beyond.settling.theory import NOMINAL_LAWS, SCHEME, THRESHOLD
from studies.engine.run_engine import Task
from systems.fixed_time_laws import FixedTimeObserverParameters

__all__ = [
    "OBSERVER_CASES",
    "CONVERGENCE_POINTS",
    "SweepSize",
    "FULL",
    "QUICK",
    "EXTRAPOLATE_FROM",
    "CalibrationTask",
    "SweepTasks",
    "BoundTasks",
    "ConvergenceTasks",
    "SummarizeSweep",
    "Summarize",
    "SummarizeConvergence",
]

_MU2 = FixedTimeObserverParameters().mu2
#: The observer's cases: name -> (b(t) of ScalarLaw, period of the directions).
#: (16) is odd in (x, b): with b = 0 directions [0, pi) suffice, with b != 0
#: the whole circle is searched.
OBSERVER_CASES = {
    "b0": ({}, math.pi),
    "b_constant": ({"b_offset": 0.9 * _MU2 / 2}, 2 * math.pi),
    "b_sinusoid": ({"b_amplitude": _MU2 / 2, "b_frequency": 15.0}, 2 * math.pi),
}
#: Points simulated at the sweep's accuracy and tighter ones (law, radius).
CONVERGENCE_POINTS = (
    ("fixed_time", 1e-3),
    ("fixed_time", 1.0),
    ("fixed_time", 1e10),
    ("finite_time", 1e6),
    ("observer_b0", 1e6),
    ("observer_b_constant", 1e10),
)


@dataclasses.dataclass(frozen=True)
class SweepSize:
    """How finely the study samples: radii per decade from 10^lowest to
    10^highest, grid angles and golden-section refinements per notion, and the
    computed bound's zeta-radii (every `bound_step` decades to 1e40), angles and
    refinements."""

    radii_per_decade: int = 3
    lowest: int = -3
    highest: int = 10
    angles: int = 12
    observer_angles: int = 16
    refinements: int = 6
    bound_step: int = 1
    bound_angles: int = 180
    bound_refinements: int = 40
    accuracy: float = 1e-7
    #: Also check the convergence points at 1e-9 (rk3) and 1e-10 (rk5).
    tight_convergence: bool = True
    closed_loop_quick: bool = False

    def __post_init__(self):
        for name in (
            "radii_per_decade",
            "angles",
            "observer_angles",
            "bound_step",
            "bound_angles",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"SweepSize.{name}={value!r} must be an int >= 1")
        for name in ("refinements", "bound_refinements"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise ValueError(f"SweepSize.{name}={value!r} must be an int >= 0")
        if not self.lowest < self.highest:
            raise ValueError(
                f"SweepSize.lowest={self.lowest!r} must be below "
                f"highest={self.highest!r} (decades of the initial error)"
            )
        if not 0.0 < self.accuracy < 1.0:
            raise ValueError(f"SweepSize.accuracy={self.accuracy!r} must be in (0, 1)")

    def Radii(self) -> list[float]:
        count = (self.highest - self.lowest) * self.radii_per_decade
        return [
            float(10.0 ** (self.lowest + k / self.radii_per_decade))
            for k in range(count + 1)
        ]

    def BoundRadii(self) -> list[float]:
        return [10.0**k for k in range(-3, 41, self.bound_step)]


FULL = SweepSize()
QUICK = SweepSize(
    radii_per_decade=1,
    angles=4,
    observer_angles=6,
    refinements=3,
    bound_step=4,
    bound_angles=36,
    bound_refinements=12,
    tight_convergence=False,
    closed_loop_quick=True,
)
#: The module of the sweep's task functions.
_TASKS = "studies.beyond.settling.scalar_tasks"
#: Radii from which T(R) is extrapolated to R -> inf.
EXTRAPOLATE_FROM = 1e6


def _RadiusKey(radius: float) -> str:
    return f"{radius:.3e}".replace("+", "").replace(".", "p")


def CalibrationTask(size: SweepSize) -> Task:
    """The linear law's calibration (`CalibrateLinearRate`) at the sweep's
    accuracy."""
    return Task(
        key="calibration.linear",
        function=f"{_TASKS}:CalibrateLinearRate",
        arguments=dict(accuracy=size.accuracy),
    )


def SweepTasks(size: SweepSize, omega: float) -> list[Task]:
    """The nominal laws' and the observer's sweeps, one task per (law, radius)."""
    tasks = []
    for radius in size.Radii():
        for name in NOMINAL_LAWS:
            law = {"name": name, "omega": omega if name == "linear" else None}
            tasks.append(
                Task(
                    key=f"nominal.{name}.{_RadiusKey(radius)}",
                    function=f"{_TASKS}:SweepRadius",
                    arguments=dict(
                        law=law,
                        radius=radius,
                        angles=size.angles,
                        refinements=size.refinements,
                        accuracy=size.accuracy,
                    ),
                )
            )
        for case, (disturbance, period) in OBSERVER_CASES.items():
            angles = size.angles if period == math.pi else size.observer_angles
            tasks.append(
                Task(
                    key=f"observer.{case}.{_RadiusKey(radius)}",
                    function=f"{_TASKS}:SweepRadius",
                    arguments=dict(
                        law={"name": "observer", **disturbance},
                        radius=radius,
                        angles=angles,
                        refinements=size.refinements,
                        accuracy=size.accuracy,
                        period=period,
                        compare_bound=case == "b0",
                    ),
                )
            )
    return tasks


def BoundTasks(size: SweepSize) -> list[Task]:
    return [
        Task(
            key=f"bound.{_RadiusKey(radius)}",
            function=f"{_TASKS}:BoundAtRadius",
            arguments=dict(
                radius=radius,
                angles=size.bound_angles,
                refinements=size.bound_refinements,
            ),
        )
        for radius in size.BoundRadii()
    ]


def ConvergenceTasks(size: SweepSize, omega: float, worst: dict) -> list[Task]:
    """The CONVERGENCE_POINTS at their worst angle, at the sweep's accuracy
    and 1/100 of it, and (tight_convergence) at 1e-10 and with runge_kutta3 at
    1e-9."""
    accuracies = [size.accuracy, size.accuracy / 100]
    schemes = [SCHEME] * 2
    if size.tight_convergence:
        accuracies += [1e-10, 1e-9]
        schemes += [SCHEME, "runge_kutta3"]
    tasks = {}
    for family, radius in CONVERGENCE_POINTS:
        if family.startswith("observer_"):
            case = family.removeprefix("observer_")
            law = {"name": "observer", **OBSERVER_CASES[case][0]}
            group = f"observer.{case}"
        else:
            law = {"name": family, "omega": omega if family == "linear" else None}
            group = f"nominal.{family}"
        rows = worst.get(group, {})
        if not rows:
            continue
        nearest = min(rows, key=lambda r: abs(math.log10(r) - math.log10(radius)))
        key = f"convergence.{family}.{_RadiusKey(nearest)}"
        # A coarse sweep may map two points to one radius: one task each.
        tasks[key] = Task(
            key=key,
            function=f"{_TASKS}:ConvergencePoint",
            arguments=dict(
                law=law,
                radius=nearest,
                angle=rows[nearest]["angle"],
                accuracies=accuracies,
                schemes=schemes,
            ),
        )
    return list(tasks.values())


def _Inf(value) -> float:
    return math.inf if value is None else float(value)


def SummarizeSweep(records: dict[str, dict]) -> dict[str, dict]:
    """Per law or observer case: the worst case per radius of both notions
    (value and angle), its supremum over the radii and where it is attained."""
    groups = {}
    for key, record in records.items():
        if record["status"] != "ok" or not key.startswith(("nominal.", "observer.")):
            continue
        group = key.rsplit(".", 1)[0]
        result = record["result"]
        groups.setdefault(group, []).append(result)
    summary = {}
    for group, results in groups.items():
        results.sort(key=lambda r: r["radius"])
        entry = {"radii": [r["radius"] for r in results]}
        for notion in ("settling", "arrival"):
            values = [_Inf(r["worst"][notion]["value"]) for r in results]
            finite = [v for v in values if math.isfinite(v)]
            # Where the finite supremum lies (a law that never arrives has
            # only infinite values: then the first radius).
            k = int(np.argmax([v if math.isfinite(v) else -1.0 for v in values]))
            entry[notion] = {
                # Over the radii whose worst is finite (an infinite arrival of a
                # law that does arrive elsewhere is a failure of the criterion).
                "supremum_finite": max(finite, default=None),
                "radii_infinite": [
                    r["radius"]
                    for r, v in zip(results, values, strict=True)
                    if not math.isfinite(v)
                ],
                "worst": values,
                "worst_angle": [r["worst"][notion]["angle"] for r in results],
                "supremum": max(values),
                "at_radius": results[k]["radius"],
                "at_angle": results[k]["worst"][notion]["angle"],
            }
        entry["simulations"] = int(sum(r["simulations"] for r in results))
        entry["grid_angles"] = len(results[0]["grid_angles"])
        if "max_abs_simulated_minus_computed" in results[0]:
            entry["max_abs_simulated_minus_computed"] = max(
                r["max_abs_simulated_minus_computed"] for r in results
            )
            entry["computed_worst_on_grid"] = [max(r["grid_computed"]) for r in results]
        summary[group] = entry
    return summary


def _Extrapolate(radii, values, exponent: float) -> float | None:
    """The limit R -> inf of T(R) = T_inf - c R^exponent (exponent < 0) from the
    last two points (Richardson); None if either is infinite or the radii stop
    below EXTRAPOLATE_FROM (the law is not yet near its limit at infinity)."""
    if len(radii) < 2 or radii[-1] < EXTRAPOLATE_FROM:
        return None
    (r0, t0), (r1, t1) = zip(radii[-2:], values[-2:], strict=True)
    if not (math.isfinite(t0) and math.isfinite(t1)):
        return None
    w0, w1 = r0**exponent, r1**exponent
    return t1 + (t1 - t0) * w1 / (w0 - w1)


def _GrowthPerDecade(radii, values) -> float | None:
    """The slope d log10 T / d log10 R over the last decade of the sweep."""
    r, t = np.log10(radii), np.asarray(values, float)
    last = r >= r[-1] - 1.0 - 1e-9
    if not np.all(np.isfinite(t[last])) or np.any(t[last] <= 0) or last.sum() < 2:
        return None
    return float(np.polyfit(r[last], np.log10(t[last]), 1)[0])


def _ObserverBoundSummary(size: SweepSize, bound_records: dict) -> dict:
    """The computed observer bound per zeta-radius, its limit and supremum."""
    rows = sorted(
        (r["result"] for k, r in bound_records.items() if r["status"] == "ok"),
        key=lambda r: r["radius"],
    )
    bound_radii = [r["radius"] for r in rows]
    bound_values = [r["bound"] for r in rows]
    limit = _Extrapolate(bound_radii, bound_values, -1.0 / 3.0)
    observer_bound = {
        "radii": bound_radii,
        "bound": bound_values,
        "worst_angle": [r["worst_angle"] for r in rows],
        "extrapolated_limit": limit,
        "supremum": max([*bound_values, limit or -math.inf]),
        "method": (
            f"T(zeta0) integrated (adaptive Gauss-Kronrod, tolerance 1e-12 per unit "
            f"tau) at |zeta0| = 1e-3..1e40 every {size.bound_step} decade(s); "
            f"per radius {size.bound_angles} zeta-directions on [0, pi), then "
            f"{size.bound_refinements} golden-section steps around the worst; "
            "limit R -> inf by Richardson in R^(-1/3)"
        ),
    }
    return observer_bound


def Summarize(*, size, calibration, sweep, bound_records, convergence, closed_loop):
    """The study's summary.json document."""
    observer_bound = _ObserverBoundSummary(size, bound_records)
    fixed = sweep.get("nominal.fixed_time")
    if fixed:
        for notion in ("settling", "arrival"):
            fixed[notion]["extrapolated_limit"] = _Extrapolate(
                fixed["radii"], fixed[notion]["worst"], -1.0 / 3.0
            )
    for entry in sweep.values():
        for notion in ("settling", "arrival"):
            entry[notion]["growth_last_decade"] = _GrowthPerDecade(
                entry["radii"], entry[notion]["worst"]
            )
    t1 = None
    if fixed:
        t1 = max(
            fixed["arrival"]["supremum_finite"] or 0,
            fixed["arrival"]["extrapolated_limit"] or 0,
        )
    t2 = observer_bound["supremum"]
    return {
        "threshold": THRESHOLD,
        "sweep": {
            "radii": size.Radii(),
            "angles_nominal_and_observer_b0": size.angles,
            "angles_observer_b_nonzero": size.observer_angles,
            "golden_refinements_per_notion": size.refinements,
            "scheme": SCHEME,
            "accuracy": size.accuracy,
            "state_scaling": "restarted every decade of the homogeneous norm",
        },
        "linear_law": {
            **calibration,
            "definition": (
                "critically damped PD, omega such that its settling time to 1e-4 "
                "from x0 = (1e-3, 0) equals the fixed-time law's"
            ),
        },
        "laws": sweep,
        "observer_bound": observer_bound,
        "convergence": convergence,
        "theorem3": {
            "T1_nominal_supremum": t1,
            "T2_observer_bound": t2,
            "max_T1_T2": None if t1 is None else max(t1, t2),
            "sum_T1_T2": None if t1 is None else t1 + t2,
        },
        "closed_loop": closed_loop,
    }


def SummarizeConvergence(records: dict[str, dict]) -> dict:
    """Per point: each (scheme, accuracy)'s settling and arrival and the largest
    deviation of the sweep's accuracy from the tightest run of the sweep's
    scheme (and of that from runge_kutta3 at 1e-9, when it ran)."""
    points, worst, worst_schemes = {}, 0.0, 0.0
    for key, record in records.items():
        if record["status"] != "ok":
            continue
        result = record["result"]
        rows = result["rows"]
        same = [row for row in rows if row["scheme"] == SCHEME]

        def Deviation(a, b):
            return max(
                (
                    abs(_Inf(a[n]) - _Inf(b[n]))
                    for n in ("settling", "arrival")
                    if math.isfinite(_Inf(b[n]))
                ),
                default=0.0,
            )

        deviation = Deviation(rows[0], same[-1])
        worst = max(worst, deviation)
        entry = {**result, "deviation": deviation}
        if rows[-1]["scheme"] != SCHEME:
            entry["tightest_vs_other_scheme"] = Deviation(same[-1], rows[-1])
            worst_schemes = max(worst_schemes, entry["tightest_vs_other_scheme"])
        points[key.removeprefix("convergence.")] = entry
    return {
        "points": points,
        "max_deviation_of_sweep_accuracy": worst,
        "max_deviation_between_schemes": worst_schemes,
    }
