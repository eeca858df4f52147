"""The metric definitions on signals with known values: IAE/ITAE integrated by
TrackingMetrics, settling times located on the Hermite interpolant."""

import math
import warnings

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Sine
from scipy.integrate import quad
from scipy.optimize import brentq

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import DesiredTrajectory, Scenario
from systems.tracking_metrics import CalcSettlingTime, TrackingMetrics

AMPLITUDE = np.array([0.3, -0.2, 0.5])
FREQUENCY = np.array([1.0, 2.5, 4.0])


def test_iae_and_itae_of_sinusoids_match_quadrature():
    """q = A sin(w t) (v its derivative) against q_d = 0: IAE and ITAE of |q| and
    |v| over [0, T] against scipy quadrature of the closed-form signals."""
    builder = DiagramBuilder()
    dut = builder.AddSystem(TrackingMetrics(size=3))
    sine = builder.AddSystem(Sine(AMPLITUDE, FREQUENCY, np.zeros(3)))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(sine.GetOutputPort("y0"), dut.GetInputPort("q"))
    builder.Connect(sine.GetOutputPort("y1"), dut.GetInputPort("v"))
    for name in ("q_d", "v_d"):
        builder.Connect(zero.get_output_port(), dut.GetInputPort(name))
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-10), simulator
    )
    duration = 3.7
    simulator.AdvanceTo(duration)
    integrals = dut.GetIntegrals(dut.GetMyContextFromRoot(simulator.get_context()))
    for i, (a, w) in enumerate(zip(AMPLITUDE, FREQUENCY, strict=True)):
        q = lambda t, a=a, w=w: abs(a * math.sin(w * t))  # noqa: E731
        v = lambda t, a=a, w=w: abs(a * w * math.cos(w * t))  # noqa: E731
        points = [k * math.pi / (2 * w) for k in range(1, int(duration * w) + 2)]
        for key, f, weight in (("iae_q", q, False), ("iae_v", v, False),
                               ("itae_q", q, True), ("itae_v", v, True)):  # fmt: skip
            g = (lambda t, f=f: t * f(t)) if weight else f
            expected = quad(g, 0, duration, points=points, limit=200)[0]
            assert integrals[key][i] == pytest.approx(expected, rel=1e-7), (key, i)
    # IAE of |sin| over whole half periods is exact: 2 |A| / w per half period.
    assert dut.get_integrals_output_port().size() == 12


def test_settling_time_of_a_decaying_oscillation():
    """e(t) = exp(-t) cos(3 t), sampled coarsely: the last crossing of |e| = eps
    equals the root of the closed form."""
    t = np.linspace(0.0, 10.0, 41)  # 0.25 s spacing
    e = np.exp(-t) * np.cos(3 * t)
    de = -np.exp(-t) * (np.cos(3 * t) + 3 * np.sin(3 * t))
    for threshold in (1e-2, 1e-3):

        def f(s, threshold=threshold):
            return abs(math.exp(-s) * math.cos(3 * s)) - threshold

        # The last time |e| comes back above the threshold: scan finely, then root.
        grid = np.linspace(0, 10, 200001)
        values = np.abs(np.exp(-grid) * np.cos(3 * grid)) - threshold
        last = np.flatnonzero(values > 0)[-1]
        expected = brentq(f, grid[last], grid[last + 1], xtol=1e-14)
        settled = CalcSettlingTime(t, e, de, threshold)
        assert settled == pytest.approx(expected, abs=2e-4)
    # Two coordinates: the later one decides.
    two = CalcSettlingTime(
        t, np.column_stack([e, 0.5 * e]), np.column_stack([de, 0.5 * de]), 1e-3
    )
    assert two == pytest.approx(CalcSettlingTime(t, e, de, 1e-3))


def test_settling_time_edge_cases():
    t = np.array([0.0, 1.0, 2.0])
    assert CalcSettlingTime(t, [1e-5, 1e-6, 0.0], [0, 0, 0], 1e-3) == 0.0
    assert CalcSettlingTime(t, [1.0, 0.5, 0.1], [0, 0, 0], 1e-3) is None
    # A linear error e = 1 - t reaches 0.25 at t = 0.75 exactly.
    assert CalcSettlingTime(t, [1.0, 0.0, 0.0], [-1.0, -1.0, 0.0], 0.25) == (
        pytest.approx(0.75, abs=1e-12)
    )


@pytest.mark.slow
def test_metrics_of_a_moving_reference_match_a_quadrature_of_a_tight_run():
    """IAE and ITAE of the robust loop on a moving reference, integrated at the
    default accuracy (1e-5), against an independent quadrature (the trapezoid of
    the per-step samples) of the same run at accuracy 1e-8: within 1e-4
    relative. The 12 s include 5 s after the arrivals, where the errors of an
    inexact holding law (1e-7 rad, 3e-6 rad/s) biased ITAE by up to 0.3%."""
    moving = DesiredTrajectory(amplitude=[0.1, 0.15, 0.2], frequency=[0.5, 0.7, 0.9])

    def run(accuracy):
        config = SimulatorConfig(
            integration_scheme="runge_kutta3", accuracy=accuracy, max_step_size=0.1
        )
        scenario = Scenario(duration=12.0, desired=moving, simulator_config=config)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the observer's condition report
            return SimulateClosedLoop(MakeClosedLoop(scenario))

    default, tight = run(1e-5), run(1e-8)
    t = tight.t
    for key, signal, weight in (("iae_q", "q", 1.0), ("iae_v", "v", 1.0),
                                ("itae_q", "q", t), ("itae_v", "v", t)):  # fmt: skip
        error = np.abs(tight[signal] - tight[f"{signal}_d"])
        expected = np.trapezoid(error * np.reshape(weight, (-1, 1)), t, axis=0)
        np.testing.assert_allclose(default.metrics[key], expected, rtol=1e-4)
