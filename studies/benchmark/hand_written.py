"""The hand-written baseline of the section "short horizon": the NumPy/SciPy
script a researcher would write for the planar benchmark, integrated by
scipy.integrate.solve_ivp (RK45)."""

import time

import numpy as np

from diagrams.scenario import Scenario
from models.parameters import ACTUAL_PARAMETERS, NOMINAL_PARAMETERS
from models.planar_reference import PlanarReferenceModel

__all__ = ["HandWrittenRates", "HandWrittenSolveIvp"]


class _WallLimitError(Exception):
    pass


def _CheckPlanarBenchmark(scenario: Scenario) -> None:
    defaults = Scenario()
    if (scenario.plant_model, scenario.controller_model) != (
        defaults.plant_model,
        defaults.controller_model,
    ) or not scenario.desired.is_constant():
        raise ValueError(
            "the hand-written baseline models the planar benchmark "
            f"({defaults.plant_model}, {defaults.controller_model}) with a constant "
            "desired position only"
        )


def HandWrittenRates(scenario: Scenario):
    """rhs(t, x, deadline): the closed loop's rates as the script writes them,
    the closed-form planar model (actual parameters for the plant, nominal for
    the controller), the laws (17), (27), (30) with sgn evaluated directly, the
    gains and disturbance of `scenario`, IAE/ITAE as extra states; past the
    perf_counter() time `deadline` it raises _WallLimitError(t)."""
    _CheckPlanarBenchmark(scenario)
    actual = PlanarReferenceModel(ACTUAL_PARAMETERS)
    nominal = PlanarReferenceModel(NOMINAL_PARAMETERS)
    pd, observer, disturbance = (
        scenario.fixed_time_pd,
        scenario.observer,
        (scenario.disturbance),
    )
    k1, k2, h1, h2 = pd.k1, pd.k2, pd.h1, pd.h2
    a1, a2, b1, b2 = pd.Exponents()
    mu1, mu2, g = observer.mu1, observer.mu2, observer.gamma
    amplitude, frequency, offset = (
        np.array(x, float) * disturbance.enabled
        for x in (disturbance.amplitude, disturbance.frequency, disturbance.offset)
    )
    # An empty desired offset (the default) is zeros, one per coordinate.
    q_d = np.array(scenario.desired.Resized(3).offset, float)

    def sig(x, a):
        return np.abs(x) ** a * np.sign(x)

    def rhs(t, x, deadline):
        if time.perf_counter() > deadline:
            raise _WallLimitError(t)
        q, v, vhat, dhat = x[0:3], x[3:6], x[6:9], x[9:12]
        d = amplitude * np.cos(frequency * t) + offset
        q_e = q - q_d
        Mn, Cn = nominal.CalcMassMatrix(q), nominal.CalcBiasTerm(q, v)
        u = -(k1 * sig(q_e, a1) + k2 * sig(v, a2) + h1 * sig(q_e, b1) + h2 * sig(v, b2))
        tau_c = Mn @ u + Cn - Mn @ dhat
        vdot = np.linalg.solve(
            actual.CalcMassMatrix(q), tau_c + d - actual.CalcBiasTerm(q, v)
        )
        e = vhat - v
        vhat_dot = (
            np.linalg.solve(Mn, tau_c - Cn)
            + dhat
            - mu1 * (sig(e, 0.5) + g * sig(e, 1.5))
        )
        dhat_dot = -mu2 * (0.5 * np.sign(e) + 2 * g * e + 1.5 * g * g * sig(e, 2))
        errors = np.concatenate([np.abs(q_e), np.abs(v)])
        return np.concatenate([v, vdot, vhat_dot, dhat_dot, errors, t * errors])

    return rhs


def _Metrics(final: np.ndarray) -> dict:
    i = final[12:24].reshape(2, 2, 3)  # [iae, itae] x [q, v] x coordinates
    return {
        "iae_q": i[0, 0].tolist(),
        "iae_v": i[0, 1].tolist(),
        "itae_q": i[1, 0].tolist(),
        "itae_v": i[1, 1].tolist(),
    }


def HandWrittenSolveIvp(
    scenario: Scenario, *, horizon: float, rtol: float, wall_limit: float
) -> dict:
    """The script a researcher would write (`HandWrittenRates`) integrated by
    solve_ivp's RK45 from the initial state of `scenario` (the planar benchmark
    with a constant q_d). Stops (and reports how far it got) after
    `wall_limit` seconds."""
    from scipy.integrate import solve_ivp

    rhs = HandWrittenRates(scenario)
    q0, v0 = np.array(scenario.q0, float), np.array(scenario.v0, float)
    x0 = np.concatenate([q0, v0, v0, np.zeros(3), np.zeros(12)])
    start = time.perf_counter()
    deadline = start + wall_limit
    try:
        solution = solve_ivp(
            rhs, (0.0, horizon), x0, method="RK45", rtol=rtol, atol=rtol,
            args=(deadline,),
        )  # fmt: skip
        reached, finished = horizon, True
        final = solution.y[:, -1]
        evaluations, steps = solution.nfev, len(solution.t) - 1
    except _WallLimitError as stop:
        reached, finished, final = float(stop.args[0]), False, None
        evaluations = steps = None
    wall = time.perf_counter() - start
    return {
        "metrics": None if final is None else _Metrics(final),
        "wall_seconds": wall,
        "steps": steps,
        "derivative_evaluations": evaluations,
        "horizon": horizon,
        "reached": reached,
        "finished": finished,
    }
