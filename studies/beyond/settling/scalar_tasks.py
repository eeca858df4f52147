"""The task functions of the settling-time study's parts 1-2, run by
studies.engine.run_engine in its workers (JSON in, JSON out; inf and nan travel as
None): the worst case over directions at one radius, the computed observer
bound at one radius, a convergence point and the linear law's calibration."""

import math

import numpy as np

from studies.beyond.settling.observer_bound import (
    CalcObserverSettlingTime,
    ObserverBoundAtRadius,
    ObserverZeta,
    WorstDirection,
)
from studies.beyond.settling.theory import SCHEME, ScalarLaw, SimulateSettling

__all__ = [
    "SweepRadius",
    "BoundAtRadius",
    "ConvergencePoint",
    "CalibrateLinearRate",
]


def _Json(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _Direction(radius: float, theta: float) -> np.ndarray:
    return radius * np.array([math.cos(theta), math.sin(theta)])


def _WorstOnGrid(f, *, angles: int, refinements: int, period: float):
    """(grid, worst angle, worst value) of f: `WorstDirection`, unless f is
    infinite on the whole grid or no refinement is asked for (then the grid's
    worst)."""
    grid = np.arange(angles) * (period / angles)
    values = [f(th) for th in grid]
    finite = np.isfinite(values)
    if not finite.any() or refinements == 0:
        k = int(np.argmax(values))
        return grid, float(grid[k]), float(values[k])
    _, _, theta, value = WorstDirection(
        f, angles=angles, refinements=refinements, period=period
    )
    return grid, theta, value


def SweepRadius(
    *,
    law: dict,
    radius: float,
    angles: int,
    refinements: int,
    accuracy: float,
    scheme: str = SCHEME,
    period: float = math.pi,
    compare_bound: bool = False,
) -> dict:
    """The worst case over directions x0 = radius (cos theta, sin theta) of both
    settling notions of `law` (ScalarLaw fields): `WorstDirection` on each
    notion (the grid shared, each notion refined on its own; a notion infinite
    on the whole grid is not refined). With `compare_bound` (the observer with
    b = 0) also the computed `CalcObserverSettlingTime` at every grid point."""
    law = ScalarLaw(**law)
    cache, cost = {}, {"simulations": 0, "steps": 0}

    def Result(theta):
        theta = float(theta)
        if theta not in cache:
            cache[theta] = SimulateSettling(
                law, _Direction(radius, theta), accuracy=accuracy, scheme=scheme
            )
            cost["simulations"] += 1
            cost["steps"] += cache[theta]["steps"]
        return cache[theta]

    def Value(theta, notion):
        # An unresolved run (nan) cannot be the worst: it is reported apart.
        value = Result(theta)[notion]
        return -math.inf if math.isnan(value) else value

    worst = {}
    for notion in ("settling", "arrival"):
        grid, theta, value = _WorstOnGrid(
            lambda th, notion=notion: Value(th, notion),
            angles=angles,
            refinements=refinements,
            period=period,
        )
        worst[notion] = {"angle": theta, "value": _Json(value)}
    result = {
        "radius": radius,
        "grid_angles": grid.tolist(),
        "grid_settling": [_Json(Result(float(th))["settling"]) for th in grid],
        "grid_arrival": [_Json(Result(float(th))["arrival"]) for th in grid],
        "grid_measured_ratio": [
            _Json(Result(float(th))["measured_ratio"]) for th in grid
        ],
        "worst": worst,
        "unresolved_angles": sorted(th for th, r in cache.items() if r["unresolved"]),
        **cost,
    }
    if compare_bound:
        arrivals = [Result(float(th))["arrival"] for th in grid]
        result.update(_ComparedWithBound(radius, grid, arrivals))
    return result


def _ComparedWithBound(radius: float, grid, arrivals: list) -> dict:
    """The computed `CalcObserverSettlingTime` at each of the grid's directions
    and its largest difference from the simulated `arrivals` there."""
    computed = [
        CalcObserverSettlingTime(ObserverZeta(_Direction(radius, float(th))))
        for th in grid
    ]
    return {
        "grid_computed": computed,
        "max_abs_simulated_minus_computed": float(
            max(abs(a - c) for a, c in zip(arrivals, computed, strict=True))
        ),
    }


def BoundAtRadius(*, radius: float, angles: int, refinements: int) -> dict:
    """Task form of `ObserverBoundAtRadius`."""
    return ObserverBoundAtRadius(radius, angles=angles, refinements=refinements)


def ConvergencePoint(
    *, law: dict, radius: float, angle: float, accuracies: list, schemes: list
) -> dict:
    """Both settling notions from one x0 at each (scheme, accuracy)."""
    law = ScalarLaw(**law)
    rows = []
    for scheme, accuracy in zip(schemes, accuracies, strict=True):
        result = SimulateSettling(
            law, _Direction(radius, angle), accuracy=accuracy, scheme=scheme
        )
        rows.append(
            {
                "scheme": scheme,
                "accuracy": accuracy,
                "settling": _Json(result["settling"]),
                "arrival": _Json(result["arrival"]),
                "steps": result["steps"],
            }
        )
    return {"radius": radius, "angle": angle, "rows": rows}


def CalibrateLinearRate(*, accuracy: float, x0=(1e-3, 0.0)) -> dict:
    """The linear law's omega whose settling time to THRESHOLD from x0 equals
    the fixed-time law's (bisection on log omega; T decreases with omega)."""
    target = SimulateSettling(ScalarLaw("fixed_time"), x0, accuracy=accuracy)
    low, high = 1e-2, 1e3
    for _ in range(50):
        middle = math.sqrt(low * high)
        t = SimulateSettling(ScalarLaw("linear", omega=middle), x0, accuracy=accuracy)
        if t["settling"] > target["settling"]:
            low = middle
        else:
            high = middle
    return {
        "omega": math.sqrt(low * high),
        "x0": list(x0),
        "fixed_time_settling": target["settling"],
    }
