"""FixedTimeDisturbanceObserver: ports, (27) by hand, convergence (Lemma 2), and
the switching logic of its exact-sliding integration against an independent
high-accuracy integration of the error system (28)."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    Sine,
)
from reference_equations import (
    ObserverDisturbanceInjection,
    ObserverRates,
    ObserverVelocityInjection,
)
from scipy.integrate import solve_ivp

from models import PLANAR_NOMINAL_SDF
from models.parameters import NOMINAL_PARAMETERS
from models.planar_reference import PlanarReferenceModel
from systems.disturbance_observer import FixedTimeDisturbanceObserver
from systems.event_driven.exact_sliding_observer import (
    ExactSlidingDisturbanceObserver,
)
from systems.fixed_time_laws import FixedTimeObserverParameters
from systems.reduced_dynamics import ReducedDynamics

NOMINAL = ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)
REFERENCE = PlanarReferenceModel(NOMINAL_PARAMETERS)
PARAMETERS = FixedTimeObserverParameters(mu1=18.0, mu2=27.0, gamma=1.0)
Q = np.array([0.2, -0.3, 0.4])


def test_ports_and_no_direct_feedthrough():
    dut = FixedTimeDisturbanceObserver(nominal=NOMINAL, parameters=PARAMETERS)
    inputs = [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())]
    outputs = [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())]
    assert inputs == ["q", "v", "v_d", "a_d", "tau"]
    assert outputs == ["vhat_e", "deltahat"]
    assert dut.num_continuous_states() == 6
    for i in range(dut.num_input_ports()):
        for j in range(dut.num_output_ports()):
            assert not dut.HasDirectFeedthrough(i, j)
    exact = ExactSlidingDisturbanceObserver(nominal=NOMINAL, parameters=PARAMETERS)
    assert exact.GetInputPort("delta").size() == 3
    assert exact.GetInputPort("delta_rate").size() == 3
    assert exact.GetOutputPort("sliding").size() == 3


def test_derivatives_are_equation_27_and_outputs_are_the_state():
    dut = FixedTimeDisturbanceObserver(nominal=NOMINAL, parameters=PARAMETERS)
    context = dut.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(30):
        q, v, v_d, a_d, tau = (rng.uniform(-1, 1, 3) for _ in range(5))
        vhat_e, deltahat = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        for name, value in (
            ("q", q),
            ("v", v),
            ("v_d", v_d),
            ("a_d", a_d),
            ("tau", tau),
        ):
            dut.GetInputPort(name).FixValue(context, value)
        dut.SetInitialEstimate(context, vhat_e=vhat_e, deltahat=deltahat)
        M, bias = REFERENCE.CalcMassMatrix(q), REFERENCE.CalcBiasTerm(q, v)
        rates = ObserverRates(PARAMETERS, M, bias, tau, vhat_e, deltahat, v - v_d, a_d)
        vhat_e_dot, deltahat_dot = rates[:3], rates[3:]
        derivatives = dut.EvalTimeDerivatives(context).CopyToVector()
        np.testing.assert_allclose(derivatives[:3], vhat_e_dot, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(derivatives[3:], deltahat_dot, rtol=1e-12)
        np.testing.assert_array_equal(dut.GetOutputPort("vhat_e").Eval(context), vhat_e)
        np.testing.assert_array_equal(
            dut.GetOutputPort("deltahat").Eval(context), deltahat
        )


def test_bad_arguments_are_rejected():
    dut = FixedTimeDisturbanceObserver(nominal=NOMINAL, parameters=PARAMETERS)
    with pytest.raises(ValueError, match=r"deltahat has shape \(2,\), expected \(3,\)"):
        dut.SetInitialEstimate(
            dut.CreateDefaultContext(), vhat_e=np.zeros(3), deltahat=np.zeros(2)
        )
    # A NaN estimate would make a standalone simulation hang.
    with pytest.raises(ValueError, match=r"vhat_e=\[nan, 0.0, 0.0\] must be finite"):
        dut.SetInitialEstimate(
            dut.CreateDefaultContext(), vhat_e=[np.nan, 0, 0], deltahat=np.zeros(3)
        )
    with pytest.raises(ValueError, match=r"deltahat=\[0.0, inf, 0.0\] must be fin"):
        dut.SetInitialEstimate(
            dut.CreateDefaultContext(), vhat_e=np.zeros(3), deltahat=[0, np.inf, 0]
        )
    with pytest.raises(ValueError, match=r"mu2=-27.0 must be a finite number > 0"):
        FixedTimeObserverParameters(mu2=-27.0)
    with pytest.raises(TypeError, match="parameters must be of type FixedTimeObserver"):
        FixedTimeDisturbanceObserver(nominal=NOMINAL, parameters=None)


def _simulate_open_loop(delta_source, *, exact, duration, accuracy, max_step_size=0.1):
    """The observer alone on a resting model (q constant, v = 0) driven by
    tau = -M*(q) delta(t), so that its lumped disturbance is exactly delta(t).
    `delta_source(builder)` returns the (delta, delta_rate) output ports.
    Returns the per-step log of deltahat, delta and (exact only) sliding."""
    builder = DiagramBuilder()
    kind = ExactSlidingDisturbanceObserver if exact else FixedTimeDisturbanceObserver
    dut = builder.AddSystem(kind(nominal=NOMINAL, parameters=PARAMETERS))
    delta, delta_rate = delta_source(builder)
    tau = builder.AddSystem(MatrixGain(-NOMINAL.CalcMassMatrix(Q)))
    builder.Connect(delta, tau.get_input_port())
    builder.Connect(tau.get_output_port(), dut.GetInputPort("tau"))
    q = builder.AddSystem(ConstantVectorSource(Q))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(q.get_output_port(), dut.GetInputPort("q"))
    for name in ("v", "v_d", "a_d"):
        builder.Connect(zero.get_output_port(), dut.GetInputPort(name))
    if exact:
        builder.Connect(delta, dut.GetInputPort("delta"))
        builder.Connect(delta_rate, dut.GetInputPort("delta_rate"))
    names = ["deltahat"] + (["sliding"] if exact else [])
    loggers = {
        name: LogVectorOutput(dut.GetOutputPort(name), builder) for name in names
    }
    loggers["delta"] = LogVectorOutput(delta, builder)
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme="runge_kutta3",
            accuracy=accuracy,
            max_step_size=max_step_size,
        ),
        simulator,
    )
    simulator.get_mutable_context().SetAccuracy(accuracy)
    simulator.AdvanceTo(duration)
    logs = {k: v.FindLog(simulator.get_context()) for k, v in loggers.items()}
    t = logs["delta"].sample_times()
    return t, {k: log.data().T for k, log in logs.items()}


def _sine_source(amplitude, frequency, phase):
    def source(builder):
        sine = builder.AddSystem(Sine(amplitude, frequency, phase))
        return sine.GetOutputPort("y0"), sine.GetOutputPort("y1")

    return source


# A smooth delta(t) with |d delta / dt| <= 1.5 < mu2 / 2 (Lemma 2's condition).
SMOOTH = (
    np.array([0.3, -0.2, 0.5]),
    np.array([1.0, 2.0, 3.0]),
    np.array([0.3, 1.0, -0.5]),
)


def test_observer_alone_estimates_a_smooth_disturbance_within_two_seconds():
    t, log = _simulate_open_loop(
        _sine_source(*SMOOTH), exact=True, duration=3.0, accuracy=1e-6
    )
    error = np.abs(log["deltahat"] - log["delta"]).max(axis=1)
    assert error[t >= 2.0].max() < 1e-4
    # It is in fact exact once every coordinate slides, which is within 0.05 s.
    assert np.all(log["sliding"][t >= 0.05] == 1.0)
    assert error[t >= 0.05].max() < 1e-12
    assert error[0] > 0.1  # deltahat(0) = 0: there was something to estimate


def test_exact_observer_refuses_an_accuracy_looser_than_the_convergence_study():
    """The entry tolerance scales with the accuracy: at 0.1 it would change the
    observer, not only its integration error. 1e-3 is still supported."""
    refused = "accuracy 0.1 is looser than 0.001, the loosest accuracy the"
    with pytest.raises(ValueError, match=refused + " convergence study checks"):
        _simulate_open_loop(
            _sine_source(*SMOOTH), exact=True, duration=0.5, accuracy=0.1
        )
    t, log = _simulate_open_loop(
        _sine_source(*SMOOTH), exact=True, duration=0.5, accuracy=1e-3
    )
    assert t[-1] == 0.5 and np.isfinite(log["deltahat"]).all()


def test_raw_observer_agrees_with_the_exact_one_to_its_integration_error():
    """Without the mode logic the integrator chatters on the sliding set; the
    estimate is still right on average, to about the integration accuracy."""
    t, log = _simulate_open_loop(
        _sine_source(*SMOOTH), exact=False, duration=0.4, accuracy=1e-3
    )
    window = t >= 0.2
    mean_error = np.trapezoid(
        (log["deltahat"] - log["delta"])[window], t[window], axis=0
    ) / (t[window][-1] - t[window][0])
    assert np.abs(mean_error).max() < 1e-2
    assert np.abs(log["deltahat"][0] - log["delta"][0]).max() > 0.1


def _reference_arrival(t0, sign, *, deltatilde0=0.0, delta_rate=None, t_max=1.0):
    """Integrates (28) with sgn(vtilde) held at `sign` from (vtilde, deltatilde)
    = (0, deltatilde0) at t0 (SciPy DOP853, tolerances 1e-12) until the arrival
    sign * deltatilde -> 0; returns its time."""

    def rhs(t, x):
        e, d = x
        rate = 0.0 if delta_rate is None else delta_rate(t)
        return [
            -ObserverVelocityInjection(PARAMETERS, e) + d,
            -ObserverDisturbanceInjection(PARAMETERS, e, sign) - rate,
        ]

    def arrival(t, x):
        return sign * x[1] if t > t0 + 1e-9 else 1.0

    arrival.terminal, arrival.direction = True, -1
    solution = solve_ivp(
        rhs,
        (t0, t_max),
        [0.0, deltatilde0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-15,
        events=arrival,
        max_step=1e-3,
    )
    return solution.t_events[0][0]


def _switch_times(t, flags):
    """Times of the events that changed `flags` (the logger publishes at the end
    of the step the witness truncated, before the event's update)."""
    changes = np.flatnonzero(np.diff(flags) != 0)
    return t[changes], flags[changes + 1]


def test_switching_on_a_constant_disturbance_matches_the_exact_arrival():
    """(28) with delta constant: from vtilde = 0, deltatilde = -delta the observer
    arrives on the sliding set once, at the time an independent high-accuracy
    integration gives, and then slides for good."""
    delta = np.array([0.3, -0.05, 1.2])

    def constant(builder):
        value = builder.AddSystem(ConstantVectorSource(delta))
        rate = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
        return value.get_output_port(), rate.get_output_port()

    t, log = _simulate_open_loop(constant, exact=True, duration=0.5, accuracy=1e-8)
    for i in range(3):
        times, new_flags = _switch_times(t, log["sliding"][:, i])
        assert new_flags.tolist() == [1.0], f"coordinate {i}"
        expected = _reference_arrival(0.0, np.sign(-delta[i]), deltatilde0=-delta[i])
        assert times[0] == pytest.approx(expected, abs=1e-6)
        assert expected == pytest.approx(abs(delta[i]) / 13.5, rel=0.1)
    np.testing.assert_allclose(log["deltahat"][-1], delta, rtol=0, atol=1e-15)


@pytest.mark.slow
def test_sliding_ends_where_the_disturbance_rate_exceeds_mu2_over_2():
    """delta(t) = sin(15 t): |d delta / dt| = 15 |cos 15 t| exceeds mu2 / 2 = 13.5
    around t = k pi / 15. Sliding must end exactly where 15 |cos 15 t| rises
    through 13.5 (an exactly known time), and start again when (28), integrated
    independently from that point, arrives on the sliding set."""
    amplitude, frequency = 1.0, 15.0

    def source(builder):
        sine = builder.AddSystem(
            Sine(np.array([amplitude]), np.array([frequency]), np.zeros(1))
        )
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
        # Coordinates 1 and 2 see no disturbance at all.
        mux_value = builder.AddSystem(Multiplexer([1, 2]))
        mux_rate = builder.AddSystem(Multiplexer([1, 2]))
        builder.Connect(sine.GetOutputPort("y0"), mux_value.get_input_port(0))
        builder.Connect(zero.get_output_port(), mux_value.get_input_port(1))
        builder.Connect(sine.GetOutputPort("y1"), mux_rate.get_input_port(0))
        builder.Connect(zero.get_output_port(), mux_rate.get_input_port(1))
        return mux_value.get_output_port(), mux_rate.get_output_port()

    def rate(t):
        return amplitude * frequency * math.cos(frequency * t)

    # Witnesses are sampled at step ends: the steps must resolve the 60 ms during
    # which |d delta / dt| > 13.5 (the closed loop localizes its spikes instead).
    t, log = _simulate_open_loop(
        source, exact=True, duration=0.6, accuracy=1e-8, max_step_size=0.01
    )
    times, new_flags = _switch_times(t, log["sliding"][:, 0])
    # delta(0) = 0 = deltahat(0) but |delta'(0)| = 15 > 13.5: free at first.
    assert log["sliding"][0, 0] == 0.0
    expected, now, sign = [], 0.0, -1.0
    for k in range(1, 4):
        entry = _reference_arrival(now, sign, delta_rate=rate)
        exit_time = (k * math.pi - math.acos(13.5 / 15.0)) / frequency
        expected += [(entry, 1.0), (exit_time, 0.0)]
        now, sign = exit_time, -np.sign(rate(exit_time))
    expected = [(time, flag) for time, flag in expected if time < 0.6]
    assert new_flags.tolist() == [flag for _, flag in expected]
    np.testing.assert_allclose(times, [time for time, _ in expected], atol=1e-6)
    # The undisturbed coordinates slide from the start.
    assert np.all(log["sliding"][:, 1:] == 1.0)
