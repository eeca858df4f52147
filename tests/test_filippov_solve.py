"""The closed loop's Filippov solve (systems/event_driven/filippov_solve.py) on
plain arrays, against an independent computation: the sliding components
solved directly from the sliding equations delta_S(deltahat) = deltahat_S, the
lumped disturbance evaluated from its definition (13), and the rate of delta as
a finite difference of that independent solution along the flow."""

import numpy as np
import pytest
from reference_equations import (
    ComputedTorque,
    ObserverDisturbanceInjection,
    ObserverVelocityInjection,
    PdLikeErrorAcceleration,
    RobustTorque,
)

from systems.event_driven.filippov_solve import (
    CalcDeltaRate,
    CalcLoopObserverDerivatives,
    CalcObserverCondition,
    CalcSlidingRate,
    ClosedLoopLaw,
    FlowInputs,
    LoopInputs,
    LoopState,
    SolveAt,
)
from systems.event_driven.loop_events import EventDrivenLoopModes
from systems.event_driven.plant_acceleration_model import (
    AffineAcceleration,
    AffineAccelerationRate,
)
from systems.fixed_time_laws import FixedTimeObserverParameters, FixedTimePDParameters

N = 3
H = 1e-6


def _Mass(q, scale=1.0):
    """A smooth, symmetric positive definite mass matrix of q."""
    c = np.cos(q)
    return scale * (
        np.diag([3.0 + c[0], 2.5 + 0.5 * c[1], 2.0 + 0.3 * c[2]])
        + 0.4 * np.outer(np.sin(q), np.sin(q))
        + 0.2 * np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]]) * c[0]
    )


def _Bias(q, v, scale=1.0):
    return scale * (np.sin(q) * v * v[::-1] + 0.3 * np.cos(q).sum() * v)


class _Nominal:
    """The nominal model M*(q), C*(q, v) v (what the solve reads of it)."""

    def CalcMassMatrixAndBiasTermUnchecked(self, q, v):
        return _Mass(q), _Bias(q, v)


def _PlantMap(q, v):
    """The plant's vdot = offset + gain tau: another mass matrix (not a multiple
    of the nominal one, so that G = K M* couples the coordinates) and bias, and a
    disturbance, so that delta is far from zero."""
    M = _Mass(q[::-1] + 0.3, scale=1.3) + 0.5 * (np.ones((N, N)) - np.eye(N))
    gain = np.linalg.inv(M)
    d = np.array([0.3, -0.2, 0.1]) + 0.1 * q
    return AffineAcceleration(gain @ (d - _Bias(q, v, scale=0.7)), gain)


def _Law(**fields):
    return ClosedLoopLaw(
        _Nominal(),
        FixedTimePDParameters(),
        FixedTimeObserverParameters(),
        fields.get("arrival_damping_rate", 20.0),
    )


def _Point(seed):
    rng = np.random.default_rng(seed)
    q, v, q_d, v_d, a_d, j_d = (rng.uniform(-0.5, 0.5, N) for _ in range(6))
    inputs = LoopInputs(q, v, q_d, v_d, a_d, _PlantMap(q, v))
    state = LoopState(rng.uniform(-0.1, 0.1, N), rng.uniform(-1.0, 1.0, N))
    return inputs, state, j_d


def _Modes(sliding, arrived=(False,) * N, sign=(1.0, -1.0, 1.0)):
    modes = EventDrivenLoopModes.Initial(N)
    modes.observer.sliding[:] = sliding
    modes.observer.sign[:] = sign
    modes.arrival.arrived[:] = arrived
    return modes


def _Reference(law, q, v, q_d, v_d, a_d, deltahat_state, model, modes):
    """(deltahat, tau_c, delta, vdot) by a direct solve of the sliding equations:
    deltahat_F is the state, deltahat_S makes delta_S = deltahat_S, with delta
    evaluated from (13) at the torque tau_c = M* (u + a_d - deltahat) + C* v."""
    M, bias = _Mass(q), _Bias(q, v)
    q_e, v_e = q - q_d, v - v_d
    arrived = modes.arrival.arrived
    w = law.arrival_damping_rate
    u = np.where(
        arrived,
        -(w * w * q_e + 2.0 * w * v_e),
        PdLikeErrorAcceleration(law.pd, q_e, v_e),
    )

    def Evaluate(deltahat):
        tau_c = RobustTorque(M, ComputedTorque(M, bias, u, a_d), deltahat)
        vdot = model.offset + model.gain @ tau_c
        delta = vdot - np.linalg.solve(M, tau_c - bias)
        return tau_c, delta, vdot

    S = np.flatnonzero(modes.observer.sliding)

    def Residual(x):
        deltahat = deltahat_state.copy()
        deltahat[S] = x
        return Evaluate(deltahat)[1][S] - x

    deltahat = deltahat_state.copy()
    if S.size:
        b = Residual(np.zeros(S.size))
        A = np.column_stack([Residual(e) - b for e in np.eye(S.size)])
        deltahat[S] = np.linalg.solve(A, -b)
    return (deltahat, *Evaluate(deltahat))


SLIDING_SETS = [
    (True, True, True),
    (False, False, False),
    (True, False, True),
    (False, True, False),
]


@pytest.mark.parametrize("sliding", SLIDING_SETS)
@pytest.mark.parametrize("arrived", [(False,) * N, (True, False, False)])
@pytest.mark.parametrize("seed", range(5))
def test_sliding_components_solve_the_sliding_equations(sliding, arrived, seed):
    law = _Law()
    inputs, state, _ = _Point(seed)
    modes = _Modes(sliding, arrived)
    solution = SolveAt(law, inputs, state, modes)
    deltahat, tau_c, delta, vdot = _Reference(
        law, inputs.q, inputs.v, inputs.q_d, inputs.v_d, inputs.a_d,
        state.deltahat, inputs.model, modes,
    )  # fmt: skip
    np.testing.assert_allclose(solution.deltahat, deltahat, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(solution.tau_c, tau_c, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(solution.delta, delta, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(solution.vdot, vdot, rtol=1e-10, atol=1e-12)
    S = np.asarray(sliding)
    # Sliding: the estimate is the disturbance; free: the estimate is the state.
    np.testing.assert_allclose(solution.delta[S], solution.deltahat[S], rtol=1e-10)
    np.testing.assert_array_equal(solution.deltahat[~S], state.deltahat[~S])
    np.testing.assert_array_equal(solution.q_e, inputs.q - inputs.q_d)
    # The disturbance is far from zero and the coordinates are coupled, so these
    # checks mean something.
    assert np.abs(solution.delta).min() > 1e-3
    G = inputs.model.gain @ _Mass(inputs.q)
    assert np.abs(G[~np.eye(N, dtype=bool)]).max() > 0.05


def test_arrived_coordinates_follow_the_linear_holding_law():
    law = _Law(arrival_damping_rate=7.0)
    inputs, state, _ = _Point(11)
    solution = SolveAt(law, inputs, state, _Modes((True,) * N, (False, True, False)))
    q_e, v_e = inputs.q - inputs.q_d, inputs.v - inputs.v_d
    assert solution.u[1] == pytest.approx(-(49.0 * q_e[1] + 14.0 * v_e[1]))
    pd = PdLikeErrorAcceleration(law.pd, q_e, v_e)
    np.testing.assert_allclose(solution.u[[0, 2]], pd[[0, 2]], rtol=1e-12, atol=0)


def _Flow(inputs, j_d, vdot):
    """The plant's maps one step back and ahead along the flow."""
    minus, plus = (
        _PlantMap(inputs.q + s * H * inputs.v, inputs.v + s * H * vdot)
        for s in (-1.0, 1.0)
    )
    return FlowInputs(j_d, AffineAccelerationRate(minus, plus, H))


@pytest.mark.parametrize("sliding", SLIDING_SETS)
@pytest.mark.parametrize("seed", range(4))
def test_delta_rate_is_the_difference_of_the_solution_along_the_flow(sliding, seed):
    law = _Law()
    inputs, state, j_d = _Point(seed)
    modes = _Modes(sliding)
    solution = SolveAt(law, inputs, state, modes)
    flow = _Flow(inputs, j_d, solution.vdot)
    rate = CalcDeltaRate(law, inputs, flow, state, modes, solution)
    # The free coordinates' deltahat' from (27) evaluated from its definition:
    # drift M*^-1 (tau_c - C* v) + deltahat - a_d, with the held signs.
    M, bias = _Mass(inputs.q), _Bias(inputs.q, inputs.v)
    drift = np.linalg.solve(M, solution.tau_c - bias) + state.deltahat - inputs.a_d
    vtilde = state.vhat_e - (inputs.v - inputs.v_d)
    # The free coordinates' rates of (27) with their held signs.
    vhat_rate = drift - ObserverVelocityInjection(law.observer, vtilde)
    deltahat_rate = -ObserverDisturbanceInjection(
        law.observer, vtilde, modes.observer.sign
    )
    deltahat_rate = np.where(modes.observer.sliding, 0.0, deltahat_rate)
    deltas = []
    for s, model in ((-1.0, flow.model_rate.minus), (1.0, flow.model_rate.plus)):
        t = s * H
        deltas.append(
            _Reference(
                law, inputs.q + t * inputs.v, inputs.v + t * solution.vdot,
                inputs.q_d + t * inputs.v_d, inputs.v_d + t * inputs.a_d,
                inputs.a_d + t * j_d, state.deltahat + t * deltahat_rate, model,
                modes,
            )[2]
        )  # fmt: skip
    expected = (deltas[1] - deltas[0]) / (2.0 * H)
    np.testing.assert_allclose(rate, expected, rtol=1e-6, atol=1e-6)
    assert np.abs(expected).max() > 0.1
    # The derivatives hold the sliding coordinates and move the free ones.
    derivatives = CalcLoopObserverDerivatives(law, solution, state, modes.observer)
    np.testing.assert_allclose(
        derivatives,
        np.concatenate(
            [np.where(modes.observer.sliding, 0.0, vhat_rate), deltahat_rate]
        ),  # fmt: skip
        rtol=1e-10,
        atol=1e-12,
    )


def test_sliding_rate_and_observer_condition_are_the_rate_with_i_sliding():
    law = _Law()
    inputs, state, j_d = _Point(3)
    modes = _Modes((True, False, False))
    solution = SolveAt(law, inputs, state, modes)
    flow = _Flow(inputs, j_d, solution.vdot)
    rate = CalcDeltaRate(law, inputs, flow, state, modes, solution)
    condition = CalcObserverCondition(law, inputs, flow, state, modes, rate)
    assert condition[0] == abs(rate[0]) / (law.observer.mu2 / 2.0)
    for i in (1, 2):
        rate_i, solution_i = CalcSlidingRate(law, inputs, flow, state, modes, i)
        candidate = modes.Copy()
        candidate.observer.sliding[i] = True
        np.testing.assert_array_equal(
            solution_i.deltahat, SolveAt(law, inputs, state, candidate).deltahat
        )
        # On the motion with i sliding delta_i is deltahat_i: a different rate.
        assert rate_i != rate[i]
        assert condition[i] == abs(rate_i) / (law.observer.mu2 / 2.0)
    assert not modes.observer.sliding[1:].any()  # the modes are not changed
