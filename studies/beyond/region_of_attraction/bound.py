"""The region of attraction of the bounded law with a constant level A
(docs/region_of_attraction.md): the energy of the saturated error dynamics,
the largest level that keeps the scale lambda at 1 for a given velocity bound,
and the region of initial errors that follows.

With deltahat = delta and lambda = 1 each error coordinate follows
q'' = u = -sat_A(P(q)) - sat_A(D(v)) (a_d = 0), and V_i = Q_A(q_i) + v_i^2 / 2,
Q_A(q) = integral_0^q sat_A(P(s)) ds, is nonincreasing along it (V_i' = -v_i
sat_A(D(v_i)) <= 0). The applied torque is then the one the plant needs for
qdd = u: the observer's delta = qdd - M*^-1 (tau - C* v) of the plant M qdd +
C v = tau + d gives M* (a_d - delta) + C* v = (M - M*) u + C v - d, so the
command tau_0 + M* u is M(q) u + C(q, v) v - d, in the plant's (actual) terms.
lambda = 1 holds wherever |M u + C v - d|_i <= L_i for every |u_j| <= 2A and
|d_j| <= dbar_j (`DisturbanceBound`), i.e.

    2 A sum_j |M_ij(q)| <= L_i - dbar_i - |C(q, v) v|_i.

The brief split of docs/bounded_robust.md (the feedforward's slack s_i = L_i -
|M* (a_d - delta) + C* v|_i, then A <= s_i / (2 sum_j |M*_ij|)) bounds the same
sum by the triangle inequality, with sum_j (|M*_ij| + |M_ij - M*_ij|) in place
of sum_j |M_ij| (`LevelGrid` keeps both). The free-flying reduced model's M and
C depend on q1, q2 only (the base's attitude q0 does not enter), so the
minimum over every (q1, q2) covers any position; C(q, v) v is a quadratic form
in v, so its largest size over |v_i| <= vbar is vbar^2 times its largest size
on the boundary of the unit cube.
"""

import dataclasses

import numpy as np

from diagrams.scenario import Scenario
from models import PLANAR_ACTUAL_SDF, PLANAR_NOMINAL_SDF
from systems.bounded_robust_laws import PositionPart, VelocityPart
from systems.fixed_time_laws import FixedTimePDParameters
from systems.reduced_dynamics import ReducedDynamics

__all__ = [
    "LIMITS",
    "SaturationPoint",
    "PositionIntegral",
    "InversePositionIntegral",
    "Energy",
    "EntryLevel",
    "DisturbanceBound",
    "BiasForms",
    "CubeBoundary",
    "LevelGrid",
    "LevelBound",
    "LargestVelocityBound",
    "VelocityBoundForLevel",
    "CaseScaleInside",
    "RefineWorstPoint",
]

#: Case 1's torque limits at the low end of the Monte Carlo study's ranges
#: (studies/beyond/monte_carlo/monte_carlo.yaml), as in tests/test_bounded_robust.py.
LIMITS = (40.0, 30.0, 15.0)


def SaturationPoint(part, level: float) -> float:
    """The x >= 0 with part(x) = level (part odd and increasing; inf for an
    infinite level)."""
    if level == np.inf:
        return np.inf
    high = 1.0
    while part(high) < level:
        high *= 2.0
    return _IncreasingRoot(lambda x: float(part(x)) - level, high)


def _IncreasingRoot(f, high: float) -> float:
    """The root in [0, high] of an increasing f with f(0) <= 0 <= f(high), by
    bisection to the last representable interval (no scipy: the core
    installs without it)."""
    low = 0.0
    while True:
        middle = 0.5 * (low + high)
        if middle in (low, high):
            return high
        low, high = (middle, high) if f(middle) < 0.0 else (low, middle)


def _UnsaturatedIntegral(p: FixedTimePDParameters, x) -> np.ndarray:
    alpha1, _, beta1, _ = p.Exponents()
    x = np.abs(np.asarray(x, float))
    return p.k1 * x ** (alpha1 + 1) / (alpha1 + 1) + p.h1 * x ** (beta1 + 1) / (
        beta1 + 1
    )


def PositionIntegral(p: FixedTimePDParameters, q, level: float) -> np.ndarray:
    """Q_A(q) = integral_0^|q| min(P(s), A) ds in closed form: (23)'s position
    terms up to the point q_A where P reaches A, then linear with slope A."""
    q_a = SaturationPoint(lambda x: PositionPart(p, x), level)
    x = np.abs(np.asarray(q, float))
    if q_a == np.inf:
        return _UnsaturatedIntegral(p, x)
    inside = _UnsaturatedIntegral(p, np.minimum(x, q_a))
    return inside + level * np.maximum(x - q_a, 0.0)


def InversePositionIntegral(p: FixedTimePDParameters, value: float, level: float):
    """The |q| >= 0 with Q_A(q) = value (>= 0)."""
    q_a = SaturationPoint(lambda x: PositionPart(p, x), level)
    at_q_a = float(_UnsaturatedIntegral(p, q_a)) if q_a < np.inf else np.inf
    if value >= at_q_a:
        return q_a + (value - at_q_a) / level
    high = 1.0
    while float(_UnsaturatedIntegral(p, high)) < value:
        high *= 2.0
    return _IncreasingRoot(lambda x: float(_UnsaturatedIntegral(p, x)) - value, high)


def Energy(p: FixedTimePDParameters, q_e, v_e, level: float) -> np.ndarray:
    """V_i = Q_A(q_e,i) + v_e,i^2 / 2 per coordinate (the last axis)."""
    v_e = np.asarray(v_e, float)
    return PositionIntegral(p, q_e, level) + 0.5 * v_e * v_e


def EntryLevel(p: FixedTimePDParameters, level: float) -> float:
    """The largest c with {V_i <= c} inside |P(q_i)| <= A and |D(v_i)| <= A:
    min(Q_A(q_A), v_A^2 / 2), P(q_A) = D(v_A) = A. The set is invariant under
    (18) (there V_i is (23)'s Lyapunov function of one coordinate), so the law
    is (17) from the first time every coordinate is in it."""
    q_a = SaturationPoint(lambda x: PositionPart(p, x), level)
    v_a = SaturationPoint(lambda x: VelocityPart(p, x), level)
    return float(min(_UnsaturatedIntegral(p, q_a), 0.5 * v_a * v_a))


def DisturbanceBound(scenario: Scenario) -> np.ndarray:
    """dbar_i = |amplitude_i| + |offset_i|: the external disturbance d_i(t) =
    amplitude_i cos(frequency_i t) + offset_i never exceeds it."""
    d = scenario.disturbance
    if not d.enabled:
        return np.zeros(len(d.amplitude))
    return np.abs(d.amplitude) + np.abs(d.offset)


def BiasForms(model: ReducedDynamics, q) -> np.ndarray:
    """Gamma (n, n, n) with C(q, w) w = [w^T Gamma_i w]_i: the quadratic forms
    of the Coriolis and centrifugal terms, by polarization (exact: C(q, w) w
    is quadratic in w)."""
    n = len(q)
    eye = np.eye(n)

    def Bias(w):
        return model.CalcMassMatrixAndBiasTerm(q, w)[1]

    diagonal = [Bias(eye[j]) for j in range(n)]
    forms = np.zeros((n, n, n))
    for j in range(n):
        forms[:, j, j] = diagonal[j]
        for k in range(j + 1, n):
            mixed = 0.5 * (Bias(eye[j] + eye[k]) - diagonal[j] - diagonal[k])
            forms[:, j, k] = forms[:, k, j] = mixed
    return forms


def CubeBoundary(n: int, points: int) -> np.ndarray:
    """Points (m, n) on the faces w_k = +1 of the unit cube [-1, 1]^n, the
    other coordinates on a grid of `points` (the faces w_k = -1 are their
    mirror images, where a quadratic form takes the same values)."""
    axis = np.linspace(-1.0, 1.0, points)
    faces = []
    for k in range(n):
        grids = np.meshgrid(*([axis] * (n - 1)), indexing="ij")
        face = np.ones((grids[0].size, n))
        others = [j for j in range(n) if j != k]
        for grid, j in zip(grids, others, strict=True):
            face[:, j] = grid.ravel()
        faces.append(face)
    return np.concatenate(faces)


@dataclasses.dataclass
class LevelGrid:
    """The plant's row sums sum_j |M_ij| (and the split form's sum_j (|M*_ij|
    + |M_ij - M*_ij|)) and the largest |C(q, w) w|_i on the unit cube's
    boundary, at each (q1, q2) of a grid over [-pi, pi]^2 (q0 = 0)."""

    angles: np.ndarray
    row_sum: np.ndarray  # (a, a, n)
    split_row_sum: np.ndarray  # (a, a, n)
    bias_size: np.ndarray  # (a, a, n)
    cube_points: int
    limits: np.ndarray
    disturbance: np.ndarray

    @classmethod
    def Compute(cls, *, angles: int, cube_points: int, limits=LIMITS,
                scenario: Scenario | None = None) -> "LevelGrid":  # fmt: skip
        scenario = Scenario() if scenario is None else scenario
        nominal = ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)
        actual = ReducedDynamics.FromSdf(PLANAR_ACTUAL_SDF)
        grid = np.linspace(-np.pi, np.pi, angles)
        n = 3
        w = CubeBoundary(n, cube_points)
        row_sum = np.zeros((angles, angles, n))
        split = np.zeros_like(row_sum)
        bias = np.zeros_like(row_sum)
        for a, q1 in enumerate(grid):
            for b, q2 in enumerate(grid):
                q = np.array([0.0, q1, q2])
                M = actual.CalcMassMatrix(q)
                M_star = nominal.CalcMassMatrix(q)
                row_sum[a, b] = np.abs(M).sum(axis=1)
                split[a, b] = (np.abs(M_star) + np.abs(M - M_star)).sum(axis=1)
                forms = BiasForms(actual, q)
                values = np.einsum("mj,ijk,mk->mi", w, forms, w)
                bias[a, b] = np.abs(values).max(axis=0)
        return cls(grid, row_sum, split, bias, cube_points,
                   np.asarray(limits, float), DisturbanceBound(scenario))  # fmt: skip

    def Room(self) -> np.ndarray:
        """L_i - dbar_i (N m), the torque left for the feedback and C v."""
        return self.limits - self.disturbance


def LevelBound(grid: LevelGrid, vbar: float, *, split: bool = False) -> dict:
    """The largest level A = min over the grid and i of (L_i - dbar_i - vbar^2
    c_i(q)) / (2 sum_j |M_ij(q)|) (the split form's row sums with `split`),
    with where it is reached: {"level", "q1", "q2", "coordinate"}."""
    rows = grid.split_row_sum if split else grid.row_sum
    ratio = (grid.Room() - vbar * vbar * grid.bias_size) / (2.0 * rows)
    index = np.unravel_index(np.argmin(ratio), ratio.shape)
    return {
        "level": float(ratio[index]),
        "q1": float(grid.angles[index[0]]),
        "q2": float(grid.angles[index[1]]),
        "coordinate": int(index[2]),
    }


def LargestVelocityBound(grid: LevelGrid) -> float:
    """The largest vbar with a positive level: min sqrt((L_i - dbar_i) /
    c_i(q)) over the grid (at it the level is 0)."""
    return float(np.sqrt((grid.Room() / grid.bias_size).min()))


def VelocityBoundForLevel(grid: LevelGrid, level: float) -> float:
    """The largest vbar whose level bound is at least `level` (the level bound
    decreases with vbar), by bisection."""
    low, high = 0.0, LargestVelocityBound(grid)
    if LevelBound(grid, 0.0)["level"] < level:
        return 0.0
    for _ in range(100):
        middle = 0.5 * (low + high)
        if LevelBound(grid, middle)["level"] >= level:
            low = middle
        else:
            high = middle
    return low


def CaseScaleInside(p: FixedTimePDParameters, q_e, v_e, *, level: float,
                    vbar: float) -> float:  # fmt: skip
    """The largest s with s (q_e, v_e) in the region max_i V_i <= vbar^2 / 2
    (V with the level A), by bisection (max_i V_i grows with s)."""

    def Inside(s):
        return Energy(p, s * np.asarray(q_e), s * np.asarray(v_e), level).max() <= (
            0.5 * vbar * vbar
        )

    high = 1.0
    while Inside(high):
        high *= 2.0
    low = 0.0
    for _ in range(100):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if Inside(middle) else (low, middle)
    return low


def RefineWorstPoint(grid: LevelGrid, vbar: float) -> dict:
    """A local minimization (Nelder-Mead) of coordinate i's ratio (L_i - dbar_i
    - vbar^2 |C(q, w) w|_i) / (2 sum_j |M_ij(q)|) over (q1, q2) and w on the
    cube's faces, from the grid's worst point (and each face's worst w there),
    with the check that q0 does not enter M and C there. Returns the refined
    level, where, and the grid's. Needs scipy (the `region` extra)."""
    try:
        from scipy.optimize import minimize
    except ImportError:
        raise ImportError(
            "the region of attraction's refinement needs scipy: pip install "
            "'fixed-time-space-manipulator[region]'"
        ) from None
    worst = LevelBound(grid, vbar)
    i = worst["coordinate"]
    actual = ReducedDynamics.FromSdf(PLANAR_ACTUAL_SDF)
    room = grid.Room()[i]

    def Ratio(q1, q2, w):
        q = np.array([0.0, q1, q2])
        M, bias = actual.CalcMassMatrixAndBiasTerm(q, np.clip(w, -1.0, 1.0))
        return (room - vbar * vbar * abs(bias[i])) / (2.0 * np.abs(M[i]).sum())

    best = {"level": worst["level"], "q1": worst["q1"], "q2": worst["q2"]}
    q = np.array([0.0, worst["q1"], worst["q2"]])
    forms = BiasForms(actual, q)
    points = CubeBoundary(3, grid.cube_points)
    values = np.abs(np.einsum("mj,jk,mk->m", points, forms[i], points))
    for face in range(3):
        on_face = slice(face * len(points) // 3, (face + 1) * len(points) // 3)
        start_w = points[on_face][np.argmax(values[on_face])]
        others = [j for j in range(3) if j != face]

        def Objective(x, face=face, others=others):
            w = np.ones(3)
            w[others] = np.clip(x[2:], -1.0, 1.0)
            return Ratio(x[0], x[1], w)

        x0 = np.array([worst["q1"], worst["q2"], *start_w[others]])
        options = {"xatol": 1e-9, "fatol": 1e-12, "maxiter": 4000}
        result = minimize(Objective, x0, method="Nelder-Mead", options=options)
        if result.fun < best["level"]:
            w = np.ones(3)
            w[others] = np.clip(result.x[2:], -1.0, 1.0)
            best = {"level": float(result.fun), "q1": float(result.x[0]),
                    "q2": float(result.x[1]), "w": w.tolist()}  # fmt: skip
    # The base's attitude does not enter the reduced model (checked here).
    q_best = np.array([0.0, best["q1"], best["q2"]])
    w_check = np.array(best.get("w", [1.0, 1.0, 1.0]))
    M0, bias0 = actual.CalcMassMatrixAndBiasTerm(q_best, w_check)
    M1, bias1 = actual.CalcMassMatrixAndBiasTerm(q_best + [1.3, 0, 0], w_check)
    q0_change = float(max(np.abs(M1 - M0).max(), np.abs(bias1 - bias0).max()))
    return {
        "coordinate": i,
        "grid_level": worst["level"],
        "refined_level": best["level"],
        "q1": best["q1"],
        "q2": best["q2"],
        "w": best.get("w"),
        "q0_change": q0_change,
    }
