"""The bounded robust controller (systems.bounded_robust_controller): its law
against closed forms, its observer drift against an independent computation,
and closed-loop runs of case 1 with the Monte Carlo study's torque limits."""

import numpy as np
import pytest

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.controller_variants import BoundedRobust, ControllerFromName
from diagrams.scenario import OverrideScenario, Scenario
from systems.bounded_robust_controller import BoundedRobustParameters
from systems.bounded_robust_laws import (
    AppliedTorqueDrift,
    CalcBoundedAcceleration,
    CalcBoundedTorque,
    RateLimitedCommand,
    ScaleFactor,
)
from systems.fixed_time_laws import (
    CalcComputedTorque,
    CalcFixedTimePDAcceleration,
    CalcRobustTorque,
    FixedTimePDParameters,
)

# Case 1's torque limits at the low end of the Monte Carlo study's ranges
# (studies/beyond/monte_carlo/monte_carlo.yaml: [40, 150], [30, 110], [15, 60]).
LIMITS = [40.0, 30.0, 15.0]


def _RandomSpd(rng, n=3):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def test_bounded_acceleration_is_the_saturated_closed_form():
    p = FixedTimePDParameters()
    a1, a2, b1, b2 = 1 / 3, 0.5, 5 / 3, 1.25
    rng = np.random.default_rng(0)
    for _ in range(50):
        q, v = rng.normal(scale=3, size=3), rng.normal(scale=3, size=3)
        level = rng.uniform(0, 2)
        P = p.k1 * np.sign(q) * abs(q) ** a1 + p.h1 * np.sign(q) * abs(q) ** b1
        D = p.k2 * np.sign(v) * abs(v) ** a2 + p.h2 * np.sign(v) * abs(v) ** b2
        expected = -(np.clip(P, -level, level) + np.clip(D, -level, level))
        np.testing.assert_allclose(
            CalcBoundedAcceleration(p, q, v, level), expected, rtol=1e-12
        )
    # An infinite level is (17) itself, bit for bit.
    q, v = np.array([0.2, -0.3, 0.4]), np.array([0.04, 0.02, -0.03])
    assert np.array_equal(
        CalcBoundedAcceleration(p, q, v, np.inf), CalcFixedTimePDAcceleration(p, q, v)
    )


def test_bounded_torque_respects_the_limits_for_any_state():
    p = FixedTimePDParameters()
    rng = np.random.default_rng(1)
    L = np.array(LIMITS)
    inside = 0
    for _ in range(2000):
        M = _RandomSpd(rng) * rng.uniform(0.1, 10)
        bias = rng.normal(scale=2, size=3)
        q_e, v_e = rng.normal(scale=10, size=3), rng.normal(scale=10, size=3)
        a_d, deltahat = rng.normal(size=3), rng.normal(scale=0.2, size=3)
        tau, exceeded = CalcBoundedTorque(p, M, bias, q_e, v_e, a_d, deltahat, L)
        assert np.all(np.abs(tau) <= L * (1 + 1e-12))
        feedforward = M @ (a_d - deltahat) + bias
        np.testing.assert_array_equal(exceeded, np.abs(feedforward) >= L)
        if not exceeded.any():
            inside += 1
            # Within the limits: the feedforward plus a nonnegative multiple of
            # the saturated feedback (the direction of (17)'s acceleration).
            level = 2.0 * np.min((L - np.abs(feedforward)) / np.diag(M))
            feedback = M @ CalcBoundedAcceleration(p, q_e, v_e, level)
            lam = ScaleFactor(feedforward, feedback, L)
            assert 0 < lam <= 1
            np.testing.assert_allclose(tau, feedforward + lam * feedback, atol=1e-9)
    assert inside > 100


def test_bounded_torque_without_limits_is_30():
    p = FixedTimePDParameters()
    rng = np.random.default_rng(2)
    M, bias = _RandomSpd(rng), rng.normal(size=3)
    q_e, v_e, a_d, dh = (rng.normal(size=3) for _ in range(4))
    tau, exceeded = CalcBoundedTorque(p, M, bias, q_e, v_e, a_d, dh, None)
    u = CalcFixedTimePDAcceleration(p, q_e, v_e)
    assert np.array_equal(
        tau, CalcRobustTorque(M, CalcComputedTorque(M, bias, u, a_d), dh)
    )
    assert not exceeded.any()


def test_scale_factor_and_rate_limit_closed_forms():
    L = np.array([10.0, 10.0])
    # 4 + lam 12 <= 10 -> 0.5; -2 - lam 4 >= -10 -> 2 (capped by the first).
    assert ScaleFactor(np.array([4.0, -2.0]), np.array([12.0, -4.0]), L) == 0.5
    assert ScaleFactor(np.array([0.0, 0.0]), np.array([1.0, 1.0]), L) == 1.0
    assert ScaleFactor(np.array([0.0, 0.0]), np.zeros(2), L) == 1.0
    np.testing.assert_array_equal(
        RateLimitedCommand(np.array([5.0, -5.0, 0.1]), np.zeros(3), np.ones(3)),
        [1.0, -1.0, 0.1],
    )


def test_observer_drift_with_the_applied_torque_is_the_independent_one():
    rng = np.random.default_rng(3)
    M, bias, a_d = _RandomSpd(rng), rng.normal(size=3), rng.normal(size=3)
    tau_c, tau_a = rng.normal(scale=10, size=3), rng.normal(scale=10, size=3)
    drift_c = np.linalg.solve(M, tau_c - bias) - a_d
    drift = AppliedTorqueDrift(drift_c, M, tau_c, tau_a)
    np.testing.assert_allclose(
        drift, np.linalg.solve(M, tau_a - bias) - a_d, rtol=1e-10
    )
    # No deficit: exactly the commanded drift (so no limit: (30) bit for bit).
    assert np.array_equal(AppliedTorqueDrift(drift_c, M, tau_c, tau_c), drift_c)


def test_parameters_are_validated():
    with pytest.raises(ValueError, match="torque_limit"):
        BoundedRobustParameters(torque_limit=[1.0, -1.0])
    with pytest.raises(ValueError, match="stuck_samples"):
        BoundedRobustParameters(stuck_samples=0)
    with pytest.raises(ValueError, match="level_factor"):
        BoundedRobustParameters(level_factor=0.0)
    assert isinstance(ControllerFromName("bounded_robust"), BoundedRobust)


def _Run(controller, duration, **overrides):
    scenario = OverrideScenario(
        Scenario(), {"controller": controller, "duration": duration, **overrides}
    )
    return SimulateClosedLoop(MakeClosedLoop(scenario))


def _MaxError(result):
    e = np.asarray(result.signals["q"]) - np.asarray(result.signals["q_d"])
    return np.abs(e).max(axis=1)  # signals: one row per logged time


def test_without_limits_it_is_the_sampled_30_sample_for_sample():
    paper = _Run("sampled_robust", 1.0)
    bounded = _Run("bounded_robust", 1.0)
    for name in ("tau", "deltahat", "q", "v"):
        assert np.array_equal(paper.signals[name], bounded.signals[name]), name


def test_saturated_case_1_diverges_with_30():
    """(30) behind the saturating actuators winds up through its observer: the
    command grows far past the limits and the error grows (measured: 0.19 rad
    at 2 s, 1.5 rad at 4 s, 7.9 rad at 10 s)."""
    result = _Run("sampled_robust", 5.0, actuator={"torque_limit": LIMITS})
    error, t = _MaxError(result), np.asarray(result.t)
    assert error[-1] > 1.0 and error[-1] > 2 * error[np.searchsorted(t, 2.0)]
    assert np.abs(result.signals["tau"]).max() > 10 * max(LIMITS)
    assert result.metrics["settling_time_1e-3"] is None


def test_saturated_case_1_settles_with_the_bounded_controller():
    """The same run with BoundedRobust: within the limits at every sample,
    settled (1e-3) in about 6.4 s (measured), the error ~1e-9 rad at 8 s."""
    result = _Run("bounded_robust", 8.0, actuator={"torque_limit": LIMITS})
    assert np.all(np.abs(result.signals["tau"]) <= np.array(LIMITS) + 1e-9)
    assert result.metrics["settling_time_1e-3"] is not None
    assert result.metrics["settling_time_1e-3"] < 8.0
    assert _MaxError(result)[-1] < 1e-6
    assert not np.asarray(result.signals["authority_exceeded"]).any()


def test_a_stuck_actuator_is_detected_and_reported():
    """Coordinate 2's actuator sticks at t = 1 s: reported stuck within the
    detector's 20 samples, the others never reported."""
    result = _Run(
        "bounded_robust",
        1.5,
        actuator={"torque_limit": LIMITS},
        fault={"start_time": 1.0, "stuck": [False, False, True]},
    )
    stuck, t = np.asarray(result.signals["stuck"]), np.asarray(result.t)
    assert not stuck[:, :2].any()
    assert not stuck[t < 1.0, 2].any() and stuck[-1, 2] == 1.0
    first = t[np.argmax(stuck[:, 2] > 0)]
    assert 1.0 < first <= 1.0 + 25e-3
