"""The event-driven robust loop against a brute-force integration of the raw
printed equations, on scenarios the studies never run: a disturbance past the
observer's condition and a moving desired trajectory.

The reference is written here independently of the event logic and of Drake:
the plant (12) with the ACTUAL model, the law (17) + (30) and the observer (27)
with sgn(vtilde) evaluated as it stands, integrated by classical RK4 at a fixed
step of 1e-5 s. M*(q) of the planar chain is, entry by entry, a combination of
1, cos q1, sin q1, cos q2, sin q2, cos(q1 + q2), sin(q1 + q2) (it depends on q
only through cosines of differences of the absolute angles, some offset by
qt); the coefficients are fitted to the closed-form PlanarReferenceModel
(exactly: residual ~1e-13) and C* v follows from their derivatives. Plain
Python floats keep a step at ~80 us.
"""

import math
import warnings

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.framework import EventStatus
from reference_equations import (
    ComputedTorque,
    ObserverDisturbanceInjection,
    ObserverVelocityInjection,
    PdLikeErrorAcceleration,
    RobustTorque,
    TheoremOneExponents,
    sgn,
)

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import DesiredTrajectory, ExternalDisturbance, Scenario
from models.parameters import ACTUAL_PARAMETERS, NOMINAL_PARAMETERS
from models.planar_reference import PlanarReferenceModel

STEP = 1e-5
# Steps of the moving-reference run at accuracy 1e-8 to 7.2 s (measured).
BUDGET_MOVING_1E8 = 6_000
Q0, V0 = [0.2, -0.3, 0.4], [0.04, 0.02, -0.03]
STRONG = ExternalDisturbance(
    amplitude=[10.0, 10.0, 10.0], frequency=[15.0, 15.0, 15.0], offset=[0.1] * 3
)
MOVING = DesiredTrajectory(
    offset=[0.0, 0.0, 0.0],
    amplitude=[0.1, 0.15, 0.2],
    frequency=[0.5, 0.7, 0.9],
    phase=[0.0, 0.0, 0.0],
)


class _TrigonometricModel:
    """M*(q) and C*(q, v) v of the planar chain from the fitted trigonometric
    form (see the module docstring)."""

    def __init__(self, parameters):
        reference = PlanarReferenceModel(parameters)
        q = np.random.default_rng(0).uniform(-math.pi, math.pi, size=(40, 3))
        basis = np.array([self._Basis(x[1], x[2])[0] for x in q])
        entries = np.array([reference.CalcMassMatrix(x).ravel() for x in q])
        coefficients = np.linalg.lstsq(basis, entries, rcond=None)[0]
        self.fit_residual = np.abs(basis @ coefficients - entries).max()
        self._rows = coefficients.T.tolist()  # 9 entries x 7 basis functions

    @staticmethod
    def _Basis(q1, q2):
        c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
        c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
        return (1.0, c1, s1, c2, s2, c12, s12), (c1, s1, c2, s2, c12, s12)

    def Terms(self, q, v):
        (_, c1, s1, c2, s2, c12, s12), _ = self._Basis(q[1], q[2])
        M, D1, D2 = [], [], []  # M* and dM*/dq1, dM*/dq2 (M* is q0-invariant)
        for r in self._rows:
            M.append(r[0] + r[1] * c1 + r[2] * s1 + r[3] * c2 + r[4] * s2
                     + r[5] * c12 + r[6] * s12)  # fmt: skip
            D1.append(-r[1] * s1 + r[2] * c1 - r[5] * s12 + r[6] * c12)
            D2.append(-r[3] * s2 + r[4] * c2 - r[5] * s12 + r[6] * c12)
        Mdot = [D1[k] * v[1] + D2[k] * v[2] for k in range(9)]

        def Quadratic(D):
            return sum(v[a] * D[3 * a + b] * v[b] for a in range(3) for b in range(3))

        # (C* v)_k = sum_ij dM_kj/dq_i v_i v_j - 1/2 v' dM/dq_k v
        bias = [sum(Mdot[3 * k + j] * v[j] for j in range(3)) for k in range(3)]
        bias[1] -= 0.5 * Quadratic(D1)
        bias[2] -= 0.5 * Quadratic(D2)
        return [M[0:3], M[3:6], M[6:9]], bias


def _Solve3(M, b):
    (a, bb, c), (d, e, f), (g, h, i) = M
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + bb * B + c * C
    return (
        (b[0] * A + b[1] * (c * h - bb * i) + b[2] * (bb * f - c * e)) / det,
        (b[0] * B + b[1] * (a * i - c * g) + b[2] * (c * d - a * f)) / det,
        (b[0] * C + b[1] * (bb * g - a * h) + b[2] * (a * e - bb * d)) / det,
    )


def _BruteForce(scenario: Scenario, duration: float, step: float = STEP):
    """RK4 at `step` of x = [q, v, vhat_e, deltahat] under the raw equations
    (12), (17) + (30), (27). Returns t (N,), q (N, 3), vtilde (N, 3)."""
    actual = _TrigonometricModel(ACTUAL_PARAMETERS)
    nominal = _TrigonometricModel(NOMINAL_PARAMETERS)
    assert max(actual.fit_residual, nominal.fit_residual) < 1e-11
    pd, ob = scenario.fixed_time_pd, scenario.observer
    exponents = TheoremOneExponents(pd.alpha1)
    dist, des = scenario.disturbance, scenario.desired.Resized(3)

    def Desired(t, i):
        phase = des.frequency[i] * t + des.phase[i]
        amplitude, w = des.amplitude[i], des.frequency[i]
        return (
            des.offset[i] + amplitude * math.sin(phase),
            amplitude * w * math.cos(phase),
            -amplitude * w * w * math.sin(phase),
        )

    def Rhs(t, x):
        q, v, vhat_e, deltahat = x[0:3], x[3:6], x[6:9], x[9:12]
        q_e, v_e, a_d, u, d = [0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3
        for i in range(3):
            q_d, v_d, a_d[i] = Desired(t, i)
            q_e[i], v_e[i] = q[i] - q_d, v[i] - v_d
            d[i] = dist.amplitude[i] * math.cos(dist.frequency[i] * t) + dist.offset[i]
            u[i] = PdLikeErrorAcceleration(pd, q_e[i], v_e[i], exponents=exponents)
        Mn, Cn = nominal.Terms(q, v)
        Ma, Ca = actual.Terms(q, v)
        # tau_c = M* (u + a_d) + C* v - M* deltahat  (17), (30)
        tau_c = RobustTorque(Mn, ComputedTorque(Mn, Cn, u, a_d), deltahat)
        # (12) with the actual model: M vdot + C v = tau_c + d
        vdot = _Solve3(Ma, [tau_c[i] + d[i] - Ca[i] for i in range(3)])
        # (27), with M*^-1 (tau_c - C* v) solved from the nominal model
        drift = _Solve3(Mn, [tau_c[i] - Cn[i] for i in range(3)])
        f = [0.0] * 12
        for i in range(3):
            vt = vhat_e[i] - v_e[i]
            f[i], f[3 + i] = v[i], vdot[i]
            f[6 + i] = (drift[i] + deltahat[i] - a_d[i]
                        - ObserverVelocityInjection(ob, vt))  # fmt: skip
            f[9 + i] = -ObserverDisturbanceInjection(ob, vt, sgn(vt))
        return f

    steps = int(round(duration / step))
    v_d0 = [Desired(0.0, i)[1] for i in range(3)]
    x = list(Q0) + list(V0) + [V0[i] - v_d0[i] for i in range(3)] + [0.0] * 3
    q, vtilde = [x[0:3]], [[0.0] * 3]
    h = step
    for k in range(steps):
        t = k * h
        f1 = Rhs(t, x)
        f2 = Rhs(t + h / 2, [x[j] + h / 2 * f1[j] for j in range(12)])
        f3 = Rhs(t + h / 2, [x[j] + h / 2 * f2[j] for j in range(12)])
        f4 = Rhs(t + h, [x[j] + h * f3[j] for j in range(12)])
        x = [x[j] + h / 6 * (f1[j] + 2 * f2[j] + 2 * f3[j] + f4[j]) for j in range(12)]
        q.append(x[0:3])
        v_d = [Desired(t + h, i)[1] for i in range(3)]
        vtilde.append([x[6 + i] - (x[3 + i] - v_d[i]) for i in range(3)])
    return np.arange(steps + 1) * h, np.array(q), np.array(vtilde)


def _BruteForceEntries(t, vtilde, i, *, level=1e-8, hold=5e-3):
    """Sliding entries of the brute force: where |vtilde_i| falls below `level`
    (RK4 chatters at ~mu2 h^2 ~ 1e-9 on the sliding set; off it vtilde_i grows
    through 1e-8 within ~1 ms) and stays there for `hold` seconds (a refused
    arrival, where the exact solution touches the set and leaves, stays below
    `level` for ~1 ms)."""
    small = np.abs(vtilde[:, i]) < level
    window = int(round(hold / (t[1] - t[0])))
    held = np.lib.stride_tricks.sliding_window_view(small, window).all(axis=1)
    return t[np.flatnonzero(np.diff(held.astype(int)) == 1) + 1]


def _EventEntries(result, i):
    """Sliding entries of the event-driven run: the step end where the event
    fired (the last logged sample before the flag is set)."""
    flag = result["observer_sliding"][:, i]
    return result.t[np.flatnonzero(np.diff(flag) > 0)]


@pytest.mark.slow
def test_past_the_observers_condition_the_run_is_the_filippov_solution():
    """d = 10 cos(15 t) + 0.1 N m on every coordinate: q2's equivalent sgn leaves
    [-1, 1] periodically (|d delta_2/dt| up to ~1.8 mu2 / 2), so q2 must slide only
    in between. Before the fix q2 entered sliding at 0.072 s (the exact solution:
    0.201 s) and q_e2 was 4.2e-3 rad off at t = 1 s.

    Tolerance on q(1): the brute force converges at first order (the chattering
    sgn): its q(1) moved by 4e-6 / 2e-6 rad (q0), 7e-6 / 5e-6 rad (q2) from h =
    1e-5 to 5e-6 to 2.5e-6, so at h = 1e-5 it is within ~2e-5 rad of its limit;
    the event-driven run (accuracy 1e-5 and 1e-6 alike) lay within 5e-6 rad of
    the h = 2.5e-6 brute force. 5e-5 rad is that bound with a margin of 2.5."""
    scenario = Scenario(disturbance=STRONG)
    with pytest.warns(UserWarning, match="violates the observer's condition"):
        result = SimulateClosedLoop(MakeClosedLoop(scenario), duration=1.0)
    t, q, vtilde = _BruteForce(scenario, 1.0)
    np.testing.assert_allclose(result["q"][-1], q[-1], rtol=0, atol=5e-5)

    # q2's entries: the brute force's detection lags its true entry by < 0.5 ms
    # (measured: 0.2-0.6 ms apart at 0.20, 0.37, 0.60, 0.81 s).
    expected = _BruteForceEntries(t, vtilde, 2)
    entries = _EventEntries(result, 2)
    assert len(expected) == len(entries) == 4, (expected, entries)
    np.testing.assert_allclose(entries, expected, rtol=0, atol=2e-3)
    assert entries[0] > 0.2

    # Sliding only where the equivalent sgn is admissible (the samples at the
    # exit events, located by Drake to a time tolerance, excepted: there the
    # ratio crosses 1, steeply at the law's v_e crossings).
    ratio = result["observer_condition"]
    sliding = result["observer_sliding"] > 0.5
    interior = sliding[:-1] & sliding[1:]
    assert ratio[:-1][interior].max() <= 1.0
    # ... and the violation is reported: q2 is off the sliding set where the
    # condition fails, 0.4 s of the first second, up to ~1.8 mu2 / 2 on its
    # steady oscillation (higher at the law's v_e crossings).
    violations = result.metrics["observer_condition_violations"]
    assert violations["2"]["total_time"] > 0.3
    assert violations["2"]["peak_ratio"] > 1.5
    for start, end in violations["2"]["intervals"]:
        assert 0.0 <= start < end <= 1.0
        inside = (result.t[:-1] > start) & (result.t[:-1] < end)
        assert not interior[inside, 2].any()


@pytest.mark.slow
def test_past_the_condition_on_several_coordinates_the_run_is_the_filippov_solution():
    """Per-coordinate disturbances past the condition on every coordinate (rate
    peaks A_i w_i of 3x, 44x and 100x mu2 / 2): where deltatilde_1 passed
    the entry tolerance with vtilde_1 still 1.6e-5 on the held side (0.018 s),
    the loop left the sliding set at once, flipping deltahat_1' ~0.4 ms early
    (deltahat_1 8e-3 off); repeated at the later pass-bys, q was 2.1e-3 rad off
    the brute force at 1 s (`studies.verify`: NOT consistent). The free motion
    goes on to the crossing now (`ShortOfSlidingSet`). Over 0.2 s the run was
    9.6e-5 rad off before, 1e-6 rad now (the brute force at h = 1e-5 within
    ~1e-6 rad of its limit here)."""
    scenario = Scenario(
        disturbance=ExternalDisturbance(
            amplitude=[4.0, 20.0, 30.0], frequency=[10.0, 30.0, 45.0],
            offset=[0.1] * 3,
        )
    )  # fmt: skip
    with pytest.warns(UserWarning, match="violates the observer's condition"):
        result = SimulateClosedLoop(MakeClosedLoop(scenario), duration=0.2)
    t, q, _ = _BruteForce(scenario, 0.2)
    brute = np.column_stack([np.interp(result.t, t, q[:, i]) for i in range(3)])
    np.testing.assert_allclose(result["q"], brute, rtol=0, atol=1e-5)


@pytest.mark.slow
def test_a_moving_reference_is_tracked_exactly_after_arrival():
    """Sinusoids of 0.1-0.2 rad at 0.5-0.9 rad/s from case 1: once the law has
    arrived the exact error is zero whatever q_d does. Before, |q_e| stayed at
    ~1e-8 rad at accuracy 1e-5 (the integrator's truncation error of the
    trajectory against the analytic sinusoid); now the reference is integrated
    with the plant and the error is round-off: |q_e| <= 1.4e-17 rad over the
    last 3 s (measured), against the bound 1e-15 (~10 ulp of |q| <= 0.4)."""
    scenario = Scenario(desired=MOVING, duration=12.0)
    result = SimulateClosedLoop(MakeClosedLoop(scenario))
    assert result.integrator["accuracy"] == 1e-5
    assert (result["arrived"][result.t >= 7.5] > 0.5).all()
    q_e = result["q"] - result["q_d"]
    assert np.abs(q_e[result.t >= 9.0]).max() < 1e-15
    # The integrated reference is the sinusoid to the integrator's accuracy.
    t = result.t[:, None]
    analytic = np.array(MOVING.amplitude) * np.sin(np.array(MOVING.frequency) * t)
    assert np.abs(result["q_d"] - analytic).max() < 1e-5

    # The first half second (the observer's transient and the law's first
    # crossings) against the brute force. Its first-order error is larger here:
    # over 1 s, q(1) moved by 5.2e-5 and 2.7e-5 rad from h = 2e-5 to 1e-5 to
    # 5e-6; the Richardson extrapolation 2 q(1e-5) - q(2e-5) lay within 2.7e-6
    # rad of the event-driven run (which moved by 8e-7 from accuracy 1e-5 to
    # 1e-7) and within 2.2e-6 rad of the extrapolation from (1e-5, 5e-6): 1e-5
    # rad, kept over the shorter span.
    first = SimulateClosedLoop(MakeClosedLoop(scenario), duration=0.5)
    fine = _BruteForce(scenario, 0.5, STEP)[1][-1]
    coarse = _BruteForce(scenario, 0.5, 2 * STEP)[1][-1]
    np.testing.assert_allclose(first["q"][-1], 2 * fine - coarse, rtol=0, atol=1e-5)


@pytest.mark.slow
def test_arrivals_on_a_moving_reference_cost_no_round_off_steps():
    """At accuracy 1e-8 the arrivals on a moving reference are taken in ordinary
    steps. (A witness on the arrival band, which q_e = q - q_d resolves only to
    the round-off of q and q_d, thrashed there in steps of 1e-10 s: 9,646 of
    them around two arrivals.) The run stops early if it needs twice the steps
    it takes now."""
    config = SimulatorConfig(
        integration_scheme="runge_kutta3", accuracy=1e-8, max_step_size=0.1
    )
    scenario = Scenario(
        q0=Q0, v0=V0, desired=MOVING, duration=7.2, simulator_config=config
    )
    budget = 2 * BUDGET_MOVING_1E8
    steps_taken = 0

    def monitor(context):
        nonlocal steps_taken
        steps_taken += 1
        if steps_taken > budget:
            return EventStatus.ReachedTermination(None, f"{steps_taken} steps")
        return EventStatus.Succeeded()

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = SimulateClosedLoop(MakeClosedLoop(scenario), monitor=monitor)
    assert result.complete, result.stopped
    assert result["arrived"][-1].all()  # all three have arrived by 7.2 s
    assert (np.diff(result.t) < 1e-9).sum() < 100  # 9,646 before


@pytest.mark.slow
def test_no_coordinate_slides_past_the_condition_after_another_one_crosses():
    """Spatial case of seed 100 (studies.beyond.past_condition, every
    coordinate past the condition): at 0.1407 s observer coordinate 6 crosses,
    its deltahat' jumps by mu2, and through tau_c the rate of delta on sliding
    coordinate 1 goes past mu2 / 2. Its exit witness, negative from the start of
    the next step, never fell through zero: coordinate 1 slid on for 26 ms with
    its condition up to 1.44 x mu2 / 2 (v 1.7e-3 rad/s off the brute force at
    1 s). Every held-sign change now ends such sliding at once
    (`LoopSlidingMotion.AfterSignChange`)."""
    from studies.beyond.past_condition import DrawCase

    scenario = DrawCase(100, "spatial", False).scenario
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        result = SimulateClosedLoop(
            MakeClosedLoop(scenario), duration=0.15, refine=False
        )
    assert not result.metrics["past_condition_refinement"]["resolved"]
    sliding = result["observer_sliding"] > 0.5
    assert sliding[:, 1].any()
    condition = np.where(sliding, result["observer_condition"], 0.0)
    assert condition.max() <= 1.0 + 1e-3, condition.max(axis=0)
