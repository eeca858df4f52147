"""The robust controller (30) as a Diagram and as the hybrid LeafSystem, the
plant acceleration model and the lumped-disturbance monitor, against the paper's
equations and the Drake plant."""

import copy

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from reference_equations import (
    PAPER_OBSERVER_GAINS,
    PAPER_PD_GAINS,
    ObserverRates,
    PdLikeTorque,
    RobustTorque,
)

from models import PLANAR_ACTUAL_SDF, PLANAR_NOMINAL_SDF
from models.parameters import ACTUAL_PARAMETERS, NOMINAL_PARAMETERS
from models.planar_reference import PlanarReferenceModel
from systems.event_driven.arrival_modes import (
    ArrivalEvent,
    DepartureTransition,
    ObserverExitArrivalTransition,
)
from systems.event_driven.integration import (
    LOOSEST_SUPPORTED_ACCURACY,
    MAX_ARRIVAL_POSITION_BAND,
    EventDrivenIntegration,
)
from systems.event_driven.observer_modes import ExitTransition, ObserverEvent
from systems.event_driven.plant_acceleration_model import (
    AffineAcceleration,
    AffineAccelerationRate,
    PlantAccelerationModel,
)
from systems.event_driven.robust_loop import EventDrivenLoopModes, EventDrivenRobustLoop
from systems.fixed_time_laws import (
    FixedTimeObserverParameters,
    FixedTimePDParameters,
)
from systems.lumped_disturbance import LumpedDisturbanceMonitor
from systems.reduced_dynamics import ReducedDynamics
from systems.robust_controller import RobustFixedTimeController

NOMINAL = ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)
ACTUAL = ReducedDynamics.FromSdf(PLANAR_ACTUAL_SDF)
REFERENCE = PlanarReferenceModel(NOMINAL_PARAMETERS)
ACTUAL_REFERENCE = PlanarReferenceModel(ACTUAL_PARAMETERS)
PD = FixedTimePDParameters()
OBSERVER = FixedTimeObserverParameters()
INPUTS = ("q", "v", "q_d", "v_d", "a_d")


def _robust_torque(M, bias, q_e, v_e, a_d, deltahat):
    """tau_c of (30) with the paper's gains."""
    return RobustTorque(
        M, PdLikeTorque(PAPER_PD_GAINS, M, bias, q_e, v_e, a_d), deltahat
    )


def _random_inputs(rng):
    return {name: rng.uniform(-0.5, 0.5, 3) for name in INPUTS}


def test_robust_diagram_outputs_and_derivatives_are_equations_30_and_27():
    dut = RobustFixedTimeController(
        nominal=NOMINAL, pd_parameters=PD, observer_parameters=OBSERVER
    )
    assert [dut.get_input_port(i).get_name() for i in range(5)] == list(INPUTS)
    assert [dut.get_output_port(i).get_name() for i in range(3)] == [
        "tau_c",
        "deltahat",
        "vhat_e",
    ]
    context = dut.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = _random_inputs(rng)
        for name, value in x.items():
            dut.GetInputPort(name).FixValue(context, value)
        vhat_e, deltahat = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, 3)
        dut.SetInitialEstimate(context, vhat_e=vhat_e, deltahat=deltahat)
        q_e, v_e = x["q"] - x["q_d"], x["v"] - x["v_d"]
        M, bias = (
            REFERENCE.CalcMassMatrix(x["q"]),
            REFERENCE.CalcBiasTerm(x["q"], x["v"]),
        )
        tau_c = _robust_torque(M, bias, q_e, v_e, x["a_d"], deltahat)
        np.testing.assert_allclose(
            dut.GetOutputPort("tau_c").Eval(context), tau_c, rtol=1e-10, atol=1e-12
        )
        # The observer is driven by tau_c itself.
        np.testing.assert_allclose(
            dut.EvalTimeDerivatives(context).CopyToVector(),
            ObserverRates(
                PAPER_OBSERVER_GAINS, M, bias, tau_c, vhat_e, deltahat, v_e, x["a_d"]
            ),
            rtol=1e-9,
            atol=1e-12,
        )


def _acceleration_model(q, v, d):
    M = ACTUAL_REFERENCE.CalcMassMatrix(q)
    gain = np.linalg.inv(M)
    return AffineAcceleration(gain @ (d - ACTUAL_REFERENCE.CalcBiasTerm(q, v)), gain)


def _hybrid_context(rng, dut):
    context = dut.CreateDefaultContext()
    x = _random_inputs(rng)
    for name, value in x.items():
        dut.GetInputPort(name).FixValue(context, value)
    dut.GetInputPort("j_d").FixValue(context, np.zeros(3))
    d = rng.uniform(-0.5, 0.5, 3)
    model = _acceleration_model(x["q"], x["v"], d)
    dut.get_acceleration_model_input_port().FixValue(context, AbstractValue.Make(model))
    dut.get_acceleration_model_rate_input_port().FixValue(
        context, AbstractValue.Make(AffineAccelerationRate(model, model, 1e-6))
    )
    return context, x, d


def test_hybrid_controller_in_free_mode_is_equations_30_and_27():
    """With every coordinate free and its sign held at sgn(vtilde), the hybrid
    controller's torque and observer derivatives are (30) and (27)."""
    dut = EventDrivenRobustLoop(
        nominal=NOMINAL, pd_parameters=PD, observer_parameters=OBSERVER
    )
    names = [dut.get_output_port(i).get_name() for i in range(dut.num_output_ports())]
    assert names == [
        "tau_c",
        "deltahat",
        "vhat_e",
        "observer_sliding",
        "arrived",
        "observer_condition",
    ]
    rng = np.random.default_rng(1)
    for _ in range(20):
        context, x, _ = _hybrid_context(rng, dut)
        vhat_e, deltahat = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, 3)
        dut.SetInitialEstimate(context, vhat_e=vhat_e, deltahat=deltahat)
        q_e, v_e = x["q"] - x["q_d"], x["v"] - x["v_d"]
        e = vhat_e - v_e
        modes = copy.deepcopy(dut.GetModes(context))
        modes.observer.sign[:] = np.sign(e)
        context.SetAbstractState(0, modes)
        M, bias = (
            REFERENCE.CalcMassMatrix(x["q"]),
            REFERENCE.CalcBiasTerm(x["q"], x["v"]),
        )
        tau_c = _robust_torque(M, bias, q_e, v_e, x["a_d"], deltahat)
        np.testing.assert_allclose(
            dut.GetOutputPort("tau_c").Eval(context), tau_c, rtol=1e-10, atol=1e-12
        )
        np.testing.assert_array_equal(
            dut.GetOutputPort("deltahat").Eval(context), deltahat
        )
        np.testing.assert_array_equal(dut.GetOutputPort("vhat_e").Eval(context), vhat_e)
        np.testing.assert_allclose(
            dut.EvalTimeDerivatives(context).CopyToVector(),
            ObserverRates(
                PAPER_OBSERVER_GAINS, M, bias, tau_c, vhat_e, deltahat, v_e, x["a_d"]
            ),
            rtol=1e-9,
            atol=1e-12,
        )


def test_hybrid_controller_sliding_outputs_hold_the_sliding_set():
    """Sliding coordinates output deltahat_i = delta_i for the torque they
    produce, with delta the plant's (reference model) lumped disturbance (13)."""
    dut = EventDrivenRobustLoop(
        nominal=NOMINAL, pd_parameters=PD, observer_parameters=OBSERVER
    )
    rng = np.random.default_rng(2)
    for sliding in ([True, False, True], [True, True, True], [False, True, False]):
        context, x, d = _hybrid_context(rng, dut)
        deltahat_state = rng.uniform(-0.5, 0.5, 3)
        dut.SetInitialEstimate(context, vhat_e=np.zeros(3), deltahat=deltahat_state)
        modes = copy.deepcopy(dut.GetModes(context))
        modes.observer.sliding[:] = sliding
        context.SetAbstractState(0, modes)
        tau_c = dut.GetOutputPort("tau_c").Eval(context)
        deltahat = dut.GetOutputPort("deltahat").Eval(context)
        vdot = ACTUAL_REFERENCE.CalcForwardDynamics(x["q"], x["v"], tau_c + d)
        M, bias = (
            REFERENCE.CalcMassMatrix(x["q"]),
            REFERENCE.CalcBiasTerm(x["q"], x["v"]),
        )
        delta = vdot - np.linalg.solve(M, tau_c - bias)
        S = np.array(sliding)
        np.testing.assert_allclose(deltahat[S], delta[S], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(deltahat[~S], deltahat_state[~S])
        v_e = x["v"] - x["v_d"]
        np.testing.assert_array_equal(
            dut.GetOutputPort("vhat_e").Eval(context)[S], v_e[S]
        )
        np.testing.assert_array_equal(
            dut.GetOutputPort("observer_sliding").Eval(context), S.astype(float)
        )


def test_hybrid_controller_rejects_bad_arguments():
    with pytest.raises(TypeError, match="observer_parameters must be of type"):
        EventDrivenRobustLoop(nominal=NOMINAL, pd_parameters=PD, observer_parameters=PD)
    with pytest.raises(ValueError, match=r"entry_tolerance=0.0 must be a finite"):
        EventDrivenIntegration(entry_tolerance=0.0)
    with pytest.raises(TypeError, match="integration must be of type EventDriven"):
        EventDrivenRobustLoop(
            nominal=NOMINAL,
            pd_parameters=PD,
            observer_parameters=OBSERVER,
            integration=OBSERVER,
        )
    dut = EventDrivenRobustLoop(
        nominal=NOMINAL, pd_parameters=PD, observer_parameters=OBSERVER
    )
    with pytest.raises(ValueError, match=r"vhat_e has shape \(4,\)"):
        dut.SetInitialEstimate(
            dut.CreateDefaultContext(), vhat_e=np.zeros(4), deltahat=np.zeros(3)
        )


def test_plant_acceleration_model_is_the_plants_forward_dynamics():
    dut = PlantAccelerationModel(plant_dynamics=ACTUAL, time_step=1e-6)
    context = dut.CreateDefaultContext()
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, v, d, d_rate, vdot = (rng.uniform(-1, 1, 3) for _ in range(5))
        for name, value in (
            ("q", q),
            ("v", v),
            ("d", d),
            ("d_rate", d_rate),
            ("vdot", vdot),
        ):
            dut.GetInputPort(name).FixValue(context, value)
        model = dut.get_acceleration_model_output_port().Eval(context)
        tau = rng.uniform(-1, 1, 3)
        np.testing.assert_allclose(
            model.offset + model.gain @ tau,
            ACTUAL_REFERENCE.CalcForwardDynamics(q, v, tau + d),
            rtol=1e-9,
            atol=1e-12,
        )
        rate = dut.get_acceleration_model_rate_output_port().Eval(context)
        h = 1e-6
        plus = _acceleration_model(q + h * v, v + h * vdot, d + h * d_rate)
        np.testing.assert_allclose(rate.plus.offset, plus.offset, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(
            rate.minus.gain,
            np.linalg.inv(ACTUAL_REFERENCE.CalcMassMatrix(q - h * v)),
            rtol=1e-9,
        )
    with pytest.raises(TypeError, match="plant_dynamics must be of type ReducedModel"):
        PlantAccelerationModel(plant_dynamics=PLANAR_ACTUAL_SDF)
    with pytest.raises(ValueError, match=r"time_step=inf must be a finite number"):
        PlantAccelerationModel(plant_dynamics=ACTUAL, time_step=float("inf"))


def test_lumped_disturbance_monitor_is_equation_13():
    dut = LumpedDisturbanceMonitor(nominal=NOMINAL)
    context = dut.CreateDefaultContext()
    rng = np.random.default_rng(4)
    for _ in range(10):
        q, v, tau, d = (rng.uniform(-1, 1, 3) for _ in range(4))
        vdot = ACTUAL_REFERENCE.CalcForwardDynamics(q, v, tau + d)
        for name, value in (("q", q), ("v", v), ("vdot", vdot), ("tau", tau)):
            dut.GetInputPort(name).FixValue(context, value)
        # (13): delta = M*^-1 (-dM qdd - dC qd + d), dM = M - M*, dC qd likewise.
        M_star, M = REFERENCE.CalcMassMatrix(q), ACTUAL_REFERENCE.CalcMassMatrix(q)
        dC = ACTUAL_REFERENCE.CalcBiasTerm(q, v) - REFERENCE.CalcBiasTerm(q, v)
        expected = np.linalg.solve(M_star, -(M - M_star) @ vdot - dC + d)
        np.testing.assert_allclose(
            dut.get_output_port().Eval(context), expected, rtol=1e-9, atol=1e-12
        )


def _active_events(dut, context, i):
    """The events whose witnesses are active for coordinate i."""
    return [event for event, j in dut.ActiveEvents(context) if j == i]


def test_loop_mode_logic_around_an_arrived_coordinate():
    """An arrived coordinate whose observer stops sliding departs: the crossing
    witnesses stay off (its errors are round-off of zero, their signs are noise)
    until the errors leave the arrival bands, and then start from the signs the
    errors have there."""
    dut = EventDrivenRobustLoop(
        nominal=NOMINAL, pd_parameters=PD, observer_parameters=OBSERVER
    )
    context, x, _ = _hybrid_context(np.random.default_rng(5), dut)
    context.SetAccuracy(1e-5)
    modes = copy.deepcopy(dut.GetModes(context))
    modes.observer.sliding[:] = True
    modes.arrival.arrived[0] = True
    context.SetAbstractState(0, modes)
    assert _active_events(dut, context, 0) == [ObserverEvent.EXIT]
    assert _active_events(dut, context, 1) == [
        ObserverEvent.EXIT,
        ArrivalEvent.ERROR_CROSSING,
        ArrivalEvent.VELOCITY_ERROR_CROSSING,
    ]
    assert len(dut.DoGetWitnessFunctions(context)) == 7
    after_exit = ExitTransition(modes.observer, 0, delta_rate=np.array([0.5, 0, 0]))
    assert after_exit.reset_to_sliding_set
    assert not after_exit.modes.sliding[0] and after_exit.modes.sign[0] == -1.0
    departing = ObserverExitArrivalTransition(modes.arrival, 0)
    assert departing.departing[0] and not departing.arrived[0]
    context.SetAbstractState(0, EventDrivenLoopModes(after_exit.modes, departing))
    assert _active_events(dut, context, 0) == [
        ObserverEvent.CROSSING,
        ObserverEvent.APPROACH,
        ArrivalEvent.DEPARTURE,
    ]
    # Leaving the bands (q_e,0 = x["q"][0] - x["q_d"][0] here, far outside them).
    q_e, v_e = x["q"] - x["q_d"], x["v"] - x["v_d"]
    position, velocity = dut.ArrivalBands(context)
    assert abs(q_e[0]) > position
    departed = DepartureTransition(
        departing, 0, q_e_i=q_e[0], v_e_i=v_e[0], v_e_rate_i=0.0
    )
    assert not departed.departing[0]
    assert departed.error_sign[0] == np.sign(q_e[0])
    assert departed.velocity_error_sign[0] == np.sign(v_e[0])
    context.SetAbstractState(0, EventDrivenLoopModes(after_exit.modes, departed))
    assert ArrivalEvent.ERROR_CROSSING in _active_events(dut, context, 0)


def test_robust_controllers_refuse_non_finite_initial_estimates():
    for dut in (
        RobustFixedTimeController(
            nominal=NOMINAL, pd_parameters=PD, observer_parameters=OBSERVER
        ),
        EventDrivenRobustLoop(
            nominal=NOMINAL, pd_parameters=PD, observer_parameters=OBSERVER
        ),
    ):
        context = dut.CreateDefaultContext()
        with pytest.raises(ValueError, match=r"vhat_e=\[0.0, nan, 0.0\] must be fin"):
            dut.SetInitialEstimate(context, vhat_e=[0, np.nan, 0], deltahat=np.zeros(3))
        with pytest.raises(ValueError, match=r"deltahat=\[inf, 0.0, 0.0\] must be fi"):
            dut.SetInitialEstimate(context, vhat_e=np.zeros(3), deltahat=[np.inf, 0, 0])


def test_non_finite_measurements_are_value_errors_not_drake_assertions():
    hybrid = EventDrivenRobustLoop(
        nominal=NOMINAL, pd_parameters=PD, observer_parameters=OBSERVER
    )
    context, _, _ = _hybrid_context(np.random.default_rng(6), hybrid)
    hybrid.GetInputPort("v").FixValue(context, [0.0, 0.0, np.nan])
    with pytest.raises(
        ValueError,
        match=r"event_driven_robust_loop: input v = \[0.0, 0.0, nan\] "
        "is not finite",
    ):
        hybrid.get_tau_c_output_port().Eval(context)
    model = PlantAccelerationModel(plant_dynamics=ACTUAL)
    context = model.CreateDefaultContext()
    for name in ("q", "v", "d", "d_rate", "vdot"):
        model.GetInputPort(name).FixValue(context, np.zeros(3))
    model.get_q_input_port().FixValue(context, [np.nan, 0.0, 0.0])
    for port in (
        model.get_acceleration_model_output_port(),
        model.get_acceleration_model_rate_output_port(),
    ):
        with pytest.raises(
            ValueError, match=r"plant_acceleration_model: input q = \[nan, 0.0, 0.0\]"
        ):
            port.Eval(context)
    with pytest.raises(ValueError, match=r"q=\[nan, 0.0, 0.0\] must be finite"):
        model.CalcAffineAcceleration([np.nan, 0, 0], np.zeros(3), np.zeros(3))


def _simulate_hybrid_alone(accuracy):
    """The hybrid controller alone on fixed inputs, the context at `accuracy`."""
    dut = EventDrivenRobustLoop(
        nominal=NOMINAL, pd_parameters=PD, observer_parameters=OBSERVER
    )
    context, _, _ = _hybrid_context(np.random.default_rng(7), dut)
    context.SetAccuracy(accuracy)
    simulator = Simulator(dut, context)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.AdvanceTo(0.05)
    return simulator


def test_hybrid_controller_refuses_an_accuracy_looser_than_the_convergence_study():
    """At 0.1 the velocity arrival band would be 1 rad/s: the numerical setting
    would change the controller. 1e-3 (the loosest the study checks) runs."""
    assert LOOSEST_SUPPORTED_ACCURACY == 1e-3
    refused = "integrator accuracy 0.1 is looser than 0.001, the loosest accuracy"
    with pytest.raises(ValueError, match=refused + " the convergence study checks"):
        _simulate_hybrid_alone(0.1)
    assert _simulate_hybrid_alone(1e-3).get_context().get_time() == 0.05


def test_arrival_bands_stay_small_whatever_the_gains():
    """The accuracy-derived bands are bounded at the loosest supported accuracy,
    and unchanged for the paper's gains (the stall band 2.5e-4 rad at 1e-3)."""

    def bands(pd_parameters):
        dut = EventDrivenRobustLoop(
            nominal=NOMINAL, pd_parameters=pd_parameters, observer_parameters=OBSERVER
        )
        context = dut.CreateDefaultContext()
        context.SetAccuracy(1e-3)
        return dut.ArrivalBands(context)

    position, velocity = bands(PD)
    assert position == pytest.approx((1e-3 * 2.0**2) ** 1.5, rel=1e-12)
    assert velocity == pytest.approx(1e-2, rel=1e-12)
    # k2 / k1 = 100: the stall estimate alone would be 31.6 rad.
    position, velocity = bands(FixedTimePDParameters(k1=0.01, k2=1.0))
    assert position == MAX_ARRIVAL_POSITION_BAND == 1e-3
    assert velocity == pytest.approx(1e-2, rel=1e-12)
