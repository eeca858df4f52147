"""The bounded robust controller (systems.bounded_robust_controller and
systems.bounded_robust_laws): its laws against closed forms, its observer drift
and fault estimate against independent computations, and closed-loop runs of
case 1 behind the Monte Carlo study's lowest torque and rate limits, a lost
effectiveness and a stuck actuator."""

import re

import numpy as np
import pytest

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.controller_variants import (
    CONTROLLER_NAMES,
    BoundedRobust,
    ControllerFromName,
)
from diagrams.scenario import OverrideScenario, Scenario
from models import PLANAR_NOMINAL_SDF
from systems.actuator_model import ActuatorParameters
from systems.bounded_robust_controller import (
    BoundedRobustDesign,
    BoundedRobustFixedTimeController,
    DetectStuck,
)
from systems.bounded_robust_laws import (
    ActuatorFaultEstimate,
    ActuatorFaultSums,
    AppliedTorqueDrift,
    CalcBoundedAcceleration,
    CalcBoundedTorque,
    DeliverableLimit,
    FilteredEstimate,
    InvertActuator,
    LinearLayerSig,
    RateLimitedCommand,
    ReallocatedTorque,
    ScaleFactor,
    UpdateActuatorFaultSums,
)
from systems.fixed_time_laws import (
    CalcComputedTorque,
    CalcFixedTimePDAcceleration,
    CalcRobustTorque,
    FixedTimeObserverParameters,
    FixedTimePDParameters,
    sig,
)
from systems.reduced_dynamics import ReducedDynamics

# Case 1's torque limits at the low end of the Monte Carlo study's ranges
# (studies/beyond/monte_carlo/monte_carlo.yaml: [40, 150], [30, 110], [15, 60]).
LIMITS = [40.0, 30.0, 15.0]
# The lowest rate limit of the Monte Carlo study (log-uniform in [200, 5000]
# N m/s) on the base, as in its run 24, which drew [245, 2614, 2054].
RATE_LIMITS = [245.0, 2614.0, 2054.0]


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


def test_a_fixed_level_replaces_the_adaptive_one():
    """fixed_level A: the feedback is M sat_A-parts of (17) whatever the
    slack, scaled by 1 where it fits (the constant level of the argument)."""
    p = FixedTimePDParameters()
    rng = np.random.default_rng(7)
    L = np.array(LIMITS)
    M, bias = _RandomSpd(rng) * 0.2, rng.normal(scale=0.5, size=3)
    q_e, v_e = np.array([2.0, -1.5, 0.7]), np.array([0.3, 0.1, -0.4])
    a_d, deltahat = np.zeros(3), rng.normal(scale=0.1, size=3)
    for level in (1.0, 0.3, 0.05):
        tau, _ = CalcBoundedTorque(
            p, M, bias, q_e, v_e, a_d, deltahat, L, fixed_level=level
        )
        expected = (
            M @ (a_d - deltahat)
            + bias
            + M @ CalcBoundedAcceleration(p, q_e, v_e, level)
        )
        assert np.all(np.abs(expected) < L)
        np.testing.assert_allclose(tau, expected, rtol=1e-13)
    adaptive, _ = CalcBoundedTorque(p, M, bias, q_e, v_e, a_d, deltahat, L)
    assert not np.allclose(adaptive, tau)  # tau: the smallest level's
    with pytest.raises(ValueError, match="fixed_level=-1.0"):
        BoundedRobustDesign(fixed_level=-1.0)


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


def test_linear_layer_sig_closed_form():
    rng = np.random.default_rng(4)
    x = rng.normal(scale=0.05, size=2000)
    for a, width in ((1 / 3, 1e-3), (0.5, 1e-2), (0.5, 0.2)):
        layered = LinearLayerSig(x, a, width)
        inside = np.abs(x) < width
        np.testing.assert_array_equal(layered[~inside], sig(x[~inside], a))
        np.testing.assert_allclose(layered[inside], width ** (a - 1) * x[inside])
        # Continuous at +-width, and its slope is at most width^(a-1).
        for edge in (-width, width):
            np.testing.assert_allclose(
                LinearLayerSig(np.array([edge]), a, width), sig(np.array([edge]), a)
            )
        order = np.argsort(x)
        slopes = np.diff(layered[order]) / np.diff(x[order])
        assert slopes.max() <= width ** (a - 1) * (1 + 1e-9)
    assert np.array_equal(LinearLayerSig(x, 1 / 3, 0.0), sig(x, 1 / 3))
    # The layered law is (17) outside the layers.
    p = FixedTimePDParameters()
    q, v = np.array([0.2, -0.3, 0.4]), np.array([0.04, 0.02, -0.03])
    np.testing.assert_allclose(
        CalcBoundedAcceleration(p, q, v, np.inf, (1e-3, 1e-2)),
        CalcFixedTimePDAcceleration(p, q, v),
        rtol=1e-14,
    )


def test_filtered_estimate_is_the_exact_first_order_step():
    T, tc = 1e-3, 0.05
    filtered, target = np.zeros(2), np.array([1.0, -2.0])
    for _ in range(100):
        filtered = FilteredEstimate(filtered, target, T, tc)
    np.testing.assert_allclose(filtered, target * (1 - np.exp(-100 * T / tc)))
    assert np.array_equal(FilteredEstimate(np.ones(2), target, T, 0.0), target)


def test_the_actuator_fault_estimate_recovers_effectiveness_and_bias():
    rng = np.random.default_rng(5)
    e, b = np.array([0.4, 1.0, 0.7]), np.array([0.0, 1.5, -0.8])
    sums = ActuatorFaultSums.Zero(3)
    for k in range(300):
        tau_c = 20 * np.sin(0.05 * k + np.arange(3)) + rng.normal(size=3)
        sums = UpdateActuatorFaultSums(sums, tau_c, e * tau_c + b, 0.99)
    e_hat, b_hat = ActuatorFaultEstimate(sums, 1.0)
    np.testing.assert_allclose(e_hat, e, atol=2e-3)
    np.testing.assert_allclose(b_hat, b, atol=2e-2)
    # The same fit as an independent weighted least squares with the prior.
    weights = 0.99 ** np.arange(299, -1, -1)
    rng = np.random.default_rng(5)
    rows, targets = [], []
    for k in range(300):
        tau_c = 20 * np.sin(0.05 * k + np.arange(3)) + rng.normal(size=3)
        rows.append(tau_c)
        targets.append(e * tau_c + b)
    rows, targets = np.array(rows), np.array(targets)
    for i in range(3):
        A = np.vstack([np.c_[rows[:, i], np.ones(300)] * np.sqrt(weights)[:, None],
                       [[1.0, 0.0], [0.0, 1.0]]])  # fmt: skip
        y = np.r_[targets[:, i] * np.sqrt(weights), 1.0, 0.0]
        np.testing.assert_allclose(
            np.linalg.lstsq(A, y, rcond=None)[0], [e_hat[i], b_hat[i]], rtol=1e-9
        )
    # Its inverse turns the desired torque into the command the actuator
    # turns back into it; the deliverable limit is e L - |b|.
    tau = np.array([5.0, -3.0, 2.0])
    np.testing.assert_allclose(e * InvertActuator(tau, e, b) + b, tau)
    np.testing.assert_allclose(
        DeliverableLimit(np.array(LIMITS), e, b), [16.0, 28.5, 9.7]
    )


def test_the_design_and_the_limits_are_validated():
    for field, value in (
        ("rate_layer", [1e-3]), ("rate_layer", [-1.0, 0.0]),
        ("rate_filter_time", -0.1), ("fault_forgetting", 0.0),
        ("fault_min_effectiveness", 1.5), ("stuck_samples", 0),
        ("level_factor", 0.0), ("fault_prior_weight", float("nan")),
    ):  # fmt: skip
        with pytest.raises(ValueError, match=re.escape(f"{field}={value!r}")):
            BoundedRobustDesign(**{field: value})
    with pytest.raises(ValueError, match="torque_limit"):
        ActuatorParameters(torque_limit=[1.0, -1.0])
    nominal = ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)
    with pytest.raises(ValueError, match="limits.torque_limit=\\[1.0, 2.0\\]"):
        BoundedRobustFixedTimeController(
            nominal=nominal, pd_parameters=FixedTimePDParameters(),
            observer_parameters=FixedTimeObserverParameters(),
            limits=ActuatorParameters(torque_limit=[1.0, 2.0]),
        )  # fmt: skip
    with pytest.raises(TypeError, match="design"):
        BoundedRobustFixedTimeController(
            nominal=nominal, pd_parameters=FixedTimePDParameters(),
            observer_parameters=FixedTimeObserverParameters(),
            limits=ActuatorParameters(), design={"rate_filter_time": 0.1},
        )  # fmt: skip
    assert isinstance(ControllerFromName("bounded_robust"), BoundedRobust)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_every_controller_variant_survives_a_yaml_round_trip(name):
    """A Scenario's YAML names each variant by its own tag (BoundedRobust was
    once written as !SampledRobust, and ran as (30) after any override)."""
    scenario = OverrideScenario(Scenario(), {"controller": name})
    again = OverrideScenario(scenario, {"duration": 2.0})
    assert type(again.controller) is type(scenario.controller)
    assert again.controller == scenario.controller


def test_the_bounded_design_is_set_from_a_scenario():
    scenario = OverrideScenario(
        OverrideScenario(Scenario(), {"controller": "bounded_robust"}),
        {"controller": {"design": {"rate_filter_time": 0.1}}},
    )
    assert scenario.controller.design.rate_filter_time == 0.1
    assert MakeClosedLoop(scenario).controller.design().rate_filter_time == 0.1


def _Run(controller, duration, *, design=None, **overrides):
    scenario = OverrideScenario(
        Scenario(), {"controller": controller, "duration": duration, **overrides}
    )
    if design is not None:
        scenario = OverrideScenario(scenario, {"controller": {"design": design}})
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
    # From the report on, its command is the torque it holds.
    after = t >= first
    tau, applied = result.signals["tau"], result.signals["tau_applied"]
    np.testing.assert_array_equal(tau[after, 2], applied[after, 2])
    assert np.ptp(applied[after, 2]) == 0.0 and np.ptp(tau[t < 1.0, 2]) > 1.0


def test_a_lost_effectiveness_on_the_base_diverges_with_30_and_is_absorbed():
    """The base's actuator keeps 40 % of its torque from the start. (30) drives
    its observer with the command, so the deficit enters the lumped
    disturbance and the observer's own rate: measured, a 1,400 N m command and
    3.9 rad at 5 s. BoundedRobust drives its observer with the applied torque
    and inverts its fault estimate: settled (1e-3) at 6.6 s (measured)."""
    fault = {"start_time": 0.0, "effectiveness": [0.4, 1.0, 1.0]}
    paper = _Run("sampled_robust", 4.0, fault=fault)
    assert _MaxError(paper)[-1] > 1.0
    assert np.abs(paper.signals["tau"]).max() > 500.0
    bounded = _Run("bounded_robust", 8.0, fault=fault)
    assert bounded.metrics["settling_time_1e-3"] is not None
    assert _MaxError(bounded)[-1] < 1e-5
    # The estimate predicts the applied torque over the last second.
    t = np.asarray(bounded.t)
    late = t > 7.0
    e, b = bounded.signals["effectiveness"], bounded.signals["bias"]
    tau_c, tau_a = bounded.signals["tau"], bounded.signals["tau_applied"]
    np.testing.assert_allclose((e * tau_c + b)[late], tau_a[late], atol=0.1)
    assert np.all(e[late, 1:] == 1.0) and abs(e[-1, 0] - 0.4) < 0.1


def test_a_rate_limit_behind_a_delay_needs_the_rate_design():
    """The base's torque rate limited to 245 N m/s, the measurement one sample
    late. Without its layers and filter the bounded law's unbounded gain at
    zero error keeps a limit cycle of 1e-2 rad (measured: 0.016-0.038 rad from
    6 s on); with them it settles (7.3 s, measured)."""
    realism = {"actuator": {"rate_limit": RATE_LIMITS}, "sensor": {"delay": 1e-3}}
    without = _Run(
        "bounded_robust", 10.0, **realism,
        design={"rate_layer": [0.0, 0.0], "rate_filter_time": 0.0},
    )  # fmt: skip
    t = np.asarray(without.t)
    assert without.metrics["settling_time_1e-3"] is None
    assert _MaxError(without)[t > 6.0].max() > 1e-2
    with_design = _Run("bounded_robust", 10.0, **realism)
    assert with_design.metrics["settling_time_1e-3"] is not None
    assert _MaxError(with_design)[t > 8.5].max() < 1e-3
    step = np.abs(np.diff(with_design.signals["tau"], axis=0))
    assert np.all(step <= np.array(RATE_LIMITS) * 1e-3 * (1 + 1e-9))


def test_the_stuck_detector_needs_a_frozen_torque_and_a_moving_command():
    """DetectStuck on hand-made sequences (stuck_samples 3): coordinate 0's
    applied torque frozen while its command moves, then rests (reported);
    1's command and torque both constant (a bias beyond the limit: not
    reported); 2's torque follows its command (not reported)."""
    design = BoundedRobustDesign(stuck_samples=3)
    commands = [[0.0, 5.0, 1.0], [2.0, 5.0, 2.0], [4.0, 5.0, 3.0], [4.0, 5.0, 4.0],
                [4.0, 5.0, 5.0], [4.0, 5.0, 6.0]]  # fmt: skip
    applied = [[1.0, 9.0, 1.0]] + [[1.5, 9.0, c[2]] for c in commands[1:]]
    counter, low, high, stuck = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    reports = []
    for k in range(1, len(commands)):
        counter, low, high, stuck = DetectStuck(
            design, counter=counter, low=low, high=high, stuck=stuck,
            previous_applied=np.array(applied[k - 1]), applied=np.array(applied[k]),
            previous_command=np.array(commands[k - 1]),
            command=np.array(commands[k]),
        )  # fmt: skip
        reports.append(stuck.copy())
    # Coordinate 0 frozen from the second pair on, its commands spanning
    # [2, 4]; the third frozen sample reports it although its command rested.
    assert [r[0] for r in reports] == [0.0, 0.0, 0.0, 1.0, 1.0]
    assert not any(r[1:].any() for r in reports)
    np.testing.assert_array_equal(counter, [4.0, 5.0, 0.0])
    assert (low[0], high[0]) == (2.0, 4.0) and low[1] == high[1] == 5.0


def test_the_reallocated_torque_keeps_the_healthy_accelerations():
    rng = np.random.default_rng(6)
    for stuck in ([False, False, True], [True, False, False], [False, True, True]):
        stuck = np.array(stuck)
        M, bias = _RandomSpd(rng), rng.normal(size=3)
        tau, held = rng.normal(scale=10, size=3), rng.normal(scale=10, size=3)
        result = ReallocatedTorque(M, bias, tau, stuck, held)
        np.testing.assert_array_equal(result[stuck], held[stuck])
        np.testing.assert_allclose(
            np.linalg.solve(M, result - bias)[~stuck],
            np.linalg.solve(M, tau - bias)[~stuck],
            rtol=1e-10, atol=1e-12,
        )  # fmt: skip
    assert np.array_equal(ReallocatedTorque(M, bias, tau, np.zeros(3, bool), held), tau)


def test_the_spatial_free_floating_arm_stays_within_its_limits():
    """The 7-coordinate free-floating benchmark (studies.beyond.spatial) behind
    20 N m limits on every joint: the bounded command stays within them while
    the error falls (measured: 0.37 rad at 1 s, 0.10 rad at 10 s), where (30)
    commands up to 48,000 N m and reaches 6 rad."""
    from studies.beyond.spatial import SpatialScenario

    scenario = SpatialScenario(Scenario(), "free_floating", "bounded_robust")
    n = len(scenario.q0)
    scenario = OverrideScenario(
        scenario, {"duration": 2.0, "actuator": {"torque_limit": [20.0] * n}}
    )
    result = SimulateClosedLoop(MakeClosedLoop(scenario))
    assert np.all(np.abs(result.signals["tau"]) <= 20.0 * (1 + 1e-12))
    error, t = _MaxError(result), np.asarray(result.t)
    assert error[-1] < 0.95 * error[np.searchsorted(t, 1.0)]


def test_a_coordinate_out_of_authority_leaves_the_others_their_feedback():
    """A bias of 16 N m on the last joint, beyond its 15 N m limit, from 0.5
    s: that joint cannot be held, but the others keep their feedback
    (measured: the base's error 0.20 -> 0.10 rad by 3 s, joint 1's 0.28 ->
    0.32 rad; with the level of every coordinate set by the exceeded one, 0.19
    and 0.78 rad)."""
    result = _Run(
        "bounded_robust", 3.0, actuator={"torque_limit": LIMITS},
        fault={"start_time": 0.5, "bias": [0.0, 0.0, 16.0]},
    )  # fmt: skip
    t = np.asarray(result.t)
    error = np.abs(result.signals["q"] - result.signals["q_d"])
    assert result.signals["authority_exceeded"][:, 2].any()
    # Its command rests at the limit, its applied torque constant: no stuck
    # actuator (the data cannot tell one, and the detector does not guess).
    assert not np.asarray(result.signals["stuck"]).any()
    start = np.searchsorted(t, 0.5) - 1
    assert error[-1, 0] < 0.6 * error[start, 0]
    assert error[-1, 1] < 0.4
    assert np.all(np.abs(result.signals["tau"]) <= np.array(LIMITS) * (1 + 1e-12))


def test_no_healthy_actuator_is_reported_stuck_even_after_one_sample():
    """The detector pairs each applied torque with the command it came from:
    with stuck_samples 1, commands held at a limit that start to move are no
    stuck actuator (pairing the applied torque with the newest command
    reported all three)."""
    result = _Run(
        "bounded_robust", 3.0,
        actuator={"torque_limit": LIMITS, "rate_limit": RATE_LIMITS},
        design={"stuck_samples": 1},
    )  # fmt: skip
    assert not np.asarray(result.signals["stuck"]).any()


def test_a_stuck_base_with_a_dead_estimate_is_reported_monte_carlo_row_39(tmp_path):
    """Monte Carlo row 39 (seed 1): the base's actuator sticks at 17.2 N m at
    5.18 s. Its fault estimate's effectiveness falls to 0, whose inverse
    drives the command to its limit, where it stops moving: the detector
    looks at the span of the commands over the frozen samples, and reports
    the base (measured: at 5.201 s; requiring a change at every sample, not
    by 5.6 s)."""
    from studies.beyond.monte_carlo.configuration import LoadConfig
    from studies.beyond.monte_carlo.sampling import SampleInputs
    from studies.beyond.monte_carlo.scenario import RunScenario

    config = LoadConfig()
    inputs = SampleInputs(config, seed=1, index=39)
    fault = inputs["fault"]
    assert fault["kind"] == "stuck" and fault["coordinate"] == 0
    scenario = RunScenario(
        config, inputs, controller="bounded_robust", duration=5.6, models=tmp_path
    )
    result = SimulateClosedLoop(MakeClosedLoop(scenario))
    stuck, t = np.asarray(result.signals["stuck"]), np.asarray(result.t)
    assert not stuck[:, 1:].any()
    assert stuck[-1, 0] == 1.0
    first = t[np.argmax(stuck[:, 0] > 0)]
    assert fault["start_time"] < first <= fault["start_time"] + 25e-3


def test_the_reallocation_around_a_stuck_actuator_sees_a_fault_elsewhere():
    """The controller stepped by hand: joint 1's actuator keeps half its
    torque, joint 2's holds 3 N m. Once joint 2 is reported, the torque the
    actuators apply gives the healthy coordinates the accelerations of the
    law's torque (30) (reallocated before the fault estimate is inverted;
    reallocating the inverted command doubled joint 1's share)."""
    nominal = ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)
    pd = FixedTimePDParameters()
    dut = BoundedRobustFixedTimeController(
        nominal=nominal, pd_parameters=pd,
        observer_parameters=FixedTimeObserverParameters(),
        limits=ActuatorParameters(),
    )  # fmt: skip
    context = dut.CreateDefaultContext()
    q_d, v_d, a_d = np.array([0.1, 0.2, -0.1]), np.zeros(3), np.zeros(3)
    for name, value in (("q_d", q_d), ("v_d", v_d), ("a_d", a_d)):
        dut.GetInputPort(name).FixValue(context, value)
    period, held = dut.period(), 3.0

    def Measure(k):
        # A slow motion keeps every command moving.
        t = k * period
        q = q_d + 0.3 * np.array([np.cos(2 * t), np.sin(3 * t), np.cos(5 * t)])
        v = 0.3 * np.array([-2 * np.sin(2 * t), 3 * np.cos(3 * t), -5 * np.sin(5 * t)])
        dut.GetInputPort("q").FixValue(context, q)
        dut.GetInputPort("v").FixValue(context, v)
        return q, v

    def Applied(tau_c):
        return np.array([tau_c[0], 0.5 * tau_c[1], held])

    Measure(0)
    dut.get_tau_applied_input_port().FixValue(context, np.zeros(3))
    dut.ExecuteInitializationEvents(context)
    checked = 0
    for k in range(1, 120):
        applied = Applied(dut.get_tau_c_output_port().Eval(context))
        q, v = Measure(k)
        dut.get_tau_applied_input_port().FixValue(context, applied)
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
        stuck = dut.GetOutputPort("stuck").Eval(context)
        assert not stuck[:2].any(), k
        if stuck[2] == 0.0 or k < 60:
            continue
        tau_c = dut.get_tau_c_output_port().Eval(context)
        assert tau_c[2] == held
        M, bias = nominal.CalcMassMatrixAndBiasTermUnchecked(q, v)
        deltahat = dut.GetOutputPort("deltahat").Eval(context)
        tau_law, _ = CalcBoundedTorque(
            pd, M, bias, q - q_d, v - v_d, a_d, deltahat, None
        )
        wanted = np.linalg.solve(M, tau_law - bias)[:2]
        got = np.linalg.solve(M, Applied(tau_c) - bias)[:2]
        # Measured: 1e-6 relative (the fault estimate's prior).
        np.testing.assert_allclose(
            got, wanted, rtol=1e-4, atol=1e-4 * abs(wanted).max()
        )
        checked += 1
    assert checked >= 40
