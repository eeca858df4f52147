"""The sampled-data robust controller: the implicit observer step against its
defining equations, exact finite-step convergence without chattering, and the
closed loop at 1 kHz against the continuous-time controller."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from reference_equations import (
    ObserverDisturbanceInjection,
    ObserverVelocityInjection,
)

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import SampledRobust, Scenario
from models import PLANAR_NOMINAL_SDF
from systems.fixed_time_laws import FixedTimeObserverParameters, FixedTimePDParameters
from systems.reduced_dynamics import ReducedDynamics
from systems.sampled_robust_controller import (
    ImplicitObserverStep,
    SampledRobustFixedTimeController,
)

P = FixedTimeObserverParameters(mu1=18.0, mu2=27.0, gamma=1.0)
T = 1e-3


def test_implicit_step_solves_the_backward_euler_inclusion():
    """The step's output satisfies backward Euler on (27) with s in Sgn(e):
    s = sgn(e) where e != 0, |s| <= 1 where e = 0."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        vhat, dhat, drift, v_e = (rng.uniform(-1, 1, 3) * 10.0 ** rng.uniform(-6, 0)
                                  for _ in range(4))  # fmt: skip
        vhat_next, dhat_next, s = ImplicitObserverStep(P, T, vhat, dhat, drift, v_e)
        e = vhat_next - v_e
        np.testing.assert_allclose(
            vhat_next,
            vhat + T * (drift + dhat_next - ObserverVelocityInjection(P, e)),
            rtol=0,
            atol=1e-13,
        )
        np.testing.assert_allclose(
            dhat_next,
            dhat - ObserverDisturbanceInjection(P, e, s, scale=T),
            rtol=0,
            atol=1e-15,
        )
        assert np.all(np.abs(s) <= 1.0)
        nonzero = e != 0.0
        np.testing.assert_array_equal(s[nonzero], np.sign(e[nonzero]))


def test_implicit_observer_reaches_a_constant_disturbance_exactly_and_stays():
    """(28) with delta constant, discretized implicitly: the error reaches exactly
    zero after finitely many samples (about |delta| / (mu2 / 2) seconds, as in
    continuous time) and never chatters."""
    delta = np.array([0.3, -0.05, 1.2])
    vhat, dhat = np.zeros(3), np.zeros(3)
    errors = []
    for _ in range(300):
        # A resting plant driven by tau = -M* delta: drift = -delta, v_e = 0.
        vhat, dhat, _ = ImplicitObserverStep(P, T, vhat, dhat, -delta, np.zeros(3))
        errors.append(np.abs(dhat - delta).max())
    errors = np.array(errors)
    first_exact = np.argmax(errors == 0.0)
    assert errors[first_exact:].max() == 0.0
    assert first_exact * T == pytest.approx(1.2 / 13.5, abs=5 * T)
    np.testing.assert_array_equal(vhat, 0.0)


def test_sampled_controller_ports_and_validation():
    nominal = ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)
    dut = SampledRobustFixedTimeController(
        nominal=nominal,
        pd_parameters=FixedTimePDParameters(),
        observer_parameters=P,
        period=2e-3,
    )
    assert dut.period() == 2e-3
    assert [dut.get_output_port(i).get_name() for i in range(3)] == [
        "tau_c",
        "deltahat",
        "vhat_e",
    ]
    for i in range(dut.num_input_ports()):
        for j in range(dut.num_output_ports()):
            assert not dut.HasDirectFeedthrough(i, j)
    with pytest.raises(ValueError, match=r"period=0.0 must be a finite number"):
        SampledRobustFixedTimeController(
            nominal=nominal,
            pd_parameters=FixedTimePDParameters(),
            observer_parameters=P,
            period=0.0,
        )
    with pytest.raises(ValueError, match="sampling_period=-1.0 must be a finite"):
        Scenario(controller=SampledRobust(sampling_period=-1.0))


def test_sampled_controller_refuses_non_finite_estimates_and_measurements():
    dut = SampledRobustFixedTimeController(
        nominal=ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF),
        pd_parameters=FixedTimePDParameters(),
        observer_parameters=P,
    )
    context = dut.CreateDefaultContext()
    with pytest.raises(ValueError, match=r"deltahat=\[nan, nan, nan\] must be fin"):
        dut.SetInitialEstimate(context, vhat_e=np.zeros(3), deltahat=np.full(3, np.nan))
    for i in range(dut.num_input_ports()):
        dut.get_input_port(i).FixValue(context, np.zeros(3))
    dut.get_q_input_port().FixValue(context, [0.0, np.nan, 0.0])
    simulator = Simulator(dut, context)
    with pytest.raises(
        ValueError,
        match=r"sampled_robust_fixed_time_controller: input q = \[0.0, nan, 0.0\]",
    ):
        simulator.Initialize()


@pytest.mark.slow
def test_sampled_closed_loop_at_1khz_tracks_the_continuous_time_one():
    continuous = SimulateClosedLoop(MakeClosedLoop(Scenario(duration=10.0)))
    sampled = SimulateClosedLoop(
        MakeClosedLoop(
            Scenario(duration=10.0, controller=SampledRobust(sampling_period=1e-3))
        )
    )
    # The torque is held between samples: the log shows the steps of 1 ms.
    assert np.diff(sampled.t).max() <= 1e-3 + 1e-12
    for key in ("iae_q", "itae_q"):
        np.testing.assert_allclose(
            sampled.metrics[key], continuous.metrics[key], rtol=2e-3
        )
    assert sampled.metrics["settling_time_1e-4"] == pytest.approx(
        continuous.metrics["settling_time_1e-4"], abs=0.02
    )
    # No chattering floor: the implicit observer holds the error near zero.
    assert np.abs(sampled["q"][sampled.t >= 9.0]).max() < 1e-8
