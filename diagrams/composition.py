"""Wiring a tracking controller to a free-flyer plant in the user's own builder.

`AddTrackingController(builder, plant=, desired=, controller=, nominal=)` is the
one call for every controller: PD-like (17), sliding mode (38)-(40), robust (30)
continuous, sampled-data or the exact event-driven loop, between a MultibodyPlant
already in `builder` and the user's own q_d(t) (a PiecewisePolynomial, from which
it builds the TrajectorySource of q_d and its derivatives, checking that they
are as smooth as the variant needs). Its docstring is the documentation: which
to choose, examples, costs.

`AddFreeFlyerController(builder, plant=, controller=)` wires a controller
system the user built (any system with inputs q, v, q_d, v_d, a_d and one
torque output "tau" or "tau_c", but the event-driven loop) around the plant:

- the plant state -> reduced [q; v] map (a MatrixGain and a Demultiplexer
  into the reduced q and v output ports where the reduced model's maps are
  linear, a `ReducedStateFromPlant` system where they depend on the state),
- the controller (unless it is in the builder already), with q and v connected,
- optionally an Adder tau + tau_ext (an external torque input, e.g. for a
  disturbance), and the map from reduced torques to the plant's applied
  generalized forces (a MatrixGain, or a `GeneralizedForceFromReducedTorque`),

and returns handles to all of it, with the controller's desired-trajectory
inputs q_d, v_d, a_d to connect (or connected to `desired`). The halves are
public too (`AddReducedStateOutputs`, `AddReducedAccelerationOutput`,
`AddReducedTorqueInput`); `AddClosedLoop` and `AddTrackingController` use them.
"""

import dataclasses
import os
from collections.abc import Mapping

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import (
    Context,
    DiagramBuilder,
    InputPort,
    OutputPort,
    System,
)
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    MatrixGain,
)
from pydrake.trajectories import Trajectory

from diagrams.controllers import (  # noqa: F401  (CONTROLLER_INPUTS, re-exported)
    CONTROLLER_INPUTS,
    TORQUE_OUTPUTS,
    AddController,
    ControllerConfig,
    ControllerTorqueOutput,
    LoopSignals,
    RobustEventDrivenControl,
    SetInitialControllerState,
)
from diagrams.sources import (
    AddDesiredTrajectorySource,
    CheckDesiredTrajectory,
    DesiredTrajectoryPorts,
    DisturbancePorts,
)
from systems.arguments import RequireInstance
from systems.event_driven.plant_acceleration_model import PlantAccelerationModel
from systems.reduced_model import ReducedModel, RequireReducedModel
from systems.reduced_model_factory import LoadReducedModel, MakeReducedModel
from systems.reduced_plant_interface import (
    GeneralizedForceFromReducedTorque,
    ReducedAccelerationFromPlant,
    ReducedStateFromPlant,
)

__all__ = [
    "CONTROLLER_INPUTS",
    "TORQUE_OUTPUTS",
    "DESIRED_INPUTS",
    "ReducedStatePorts",
    "ReducedTorqueInput",
    "FreeFlyerControllerPorts",
    "ControllerTorqueOutput",
    "AddReducedStateOutputs",
    "AddReducedAccelerationOutput",
    "AddReducedTorqueInput",
    "AddFreeFlyerController",
    "TrackingControllerPorts",
    "AddTrackingController",
]

DESIRED_INPUTS = ("q_d", "v_d", "a_d")


@dataclasses.dataclass
class ReducedStatePorts:
    """What `AddReducedStateOutputs` added: plant state -> reduced q, v
    (`reduced_q_v` is None where `reduced_state` is a ReducedStateFromPlant)."""

    reduced: ReducedModel
    reduced_state: System
    reduced_q_v: Demultiplexer | None
    q: OutputPort
    v: OutputPort


@dataclasses.dataclass
class ReducedTorqueInput:
    """What `AddReducedTorqueInput` added: reduced torques -> the plant's
    applied generalized forces. `tau` is the input to connect the controller's
    torque to; `external_torque` (with an `applied_torque` Adder) is None unless
    asked for."""

    generalized_force_map: System
    applied_torque: Adder | None
    tau: InputPort
    external_torque: InputPort | None


@dataclasses.dataclass
class FreeFlyerControllerPorts:
    """Handles to what `AddFreeFlyerController` added and connected.

    `q_d`, `v_d`, `a_d` are the controller's input ports (already connected if
    `desired` was given); `external_torque` is an input port added to the
    controller's torque before the plant (None unless requested)."""

    controller: System
    reduced: ReducedModel
    reduced_state: System
    reduced_q_v: Demultiplexer | None
    generalized_force_map: System
    applied_torque: Adder | None
    q: OutputPort
    v: OutputPort
    tau: OutputPort
    q_d: InputPort
    v_d: InputPort
    a_d: InputPort
    external_torque: InputPort | None


def _Named(name: str | None, base: str) -> str:
    return base if name is None else f"{name}_{base}"


def _CheckReduced(plant, reduced) -> ReducedModel:
    RequireInstance("plant", plant, MultibodyPlant)
    if reduced is None:
        return MakeReducedModel(plant)
    RequireReducedModel("reduced", reduced, example="MakeReducedModel(plant, mode=...)")
    if reduced.plant() is not plant:
        raise ValueError(
            f"reduced is the {type(reduced).__name__} of plant "
            f"{reduced.plant().get_name()!r}, not of {plant.get_name()!r}; pass "
            "MakeReducedModel(plant, mode=...) or None"
        )
    return reduced


def _CheckForceInputFree(builder: DiagramBuilder, plant: MultibodyPlant) -> None:
    if not any(system is plant for system in builder.GetSystems()):
        raise ValueError(f"plant {plant.get_name()!r} is not in this builder")
    if builder.IsConnectedOrExported(plant.get_applied_generalized_force_input_port()):
        raise ValueError(
            f"the applied generalized force input of plant {plant.get_name()!r} is "
            "already connected; add other torques through external_torque=True"
        )


def _AddStateDependentMap(builder, plant, name: str, kind, reduced: ReducedModel):
    """Adds `kind(model=reduced)` (a systems.reduced_plant_interface system) named
    `name`, its plant_state input connected to `plant`'s state."""
    system = builder.AddNamedSystem(name, kind(model=reduced))
    builder.Connect(plant.get_state_output_port(), system.get_plant_state_input_port())
    return system


def AddReducedStateOutputs(
    builder: DiagramBuilder,
    *,
    plant: MultibodyPlant,
    reduced: ReducedModel | None = None,
    name: str | None = None,
) -> ReducedStatePorts:
    """Adds plant state -> [q; v] reduced (a MatrixGain "reduced_state") and a
    Demultiplexer "reduced_q_v" into q and v (names prefixed by `name_`); for a
    model with state-dependent maps, one ReducedStateFromPlant "reduced_state".
    `reduced` defaults to MakeReducedModel(plant) (free-flying)."""
    reduced = _CheckReduced(plant, reduced)
    n = reduced.num_reduced()
    maps = reduced.LinearPlantMaps()
    if maps is None:
        system = _AddStateDependentMap(
            builder,
            plant,
            _Named(name, "reduced_state"),
            ReducedStateFromPlant,
            reduced,
        )
        return ReducedStatePorts(
            reduced,
            system,
            None,
            system.get_q_output_port(),
            system.get_v_output_port(),
        )
    to_reduced = builder.AddNamedSystem(
        _Named(name, "reduced_state"), MatrixGain(maps.state_selector)
    )
    builder.Connect(plant.get_state_output_port(), to_reduced.get_input_port())
    split = builder.AddNamedSystem(_Named(name, "reduced_q_v"), Demultiplexer(2 * n, n))
    builder.Connect(to_reduced.get_output_port(), split.get_input_port())
    return ReducedStatePorts(
        reduced, to_reduced, split, split.get_output_port(0), split.get_output_port(1)
    )


def AddReducedAccelerationOutput(
    builder: DiagramBuilder,
    *,
    plant: MultibodyPlant,
    reduced: ReducedModel | None = None,
    name: str | None = None,
) -> OutputPort:
    """Adds the plant's generalized acceleration -> reduced q'' (a MatrixGain
    "reduced_vdot", or a ReducedAccelerationFromPlant); returns its output."""
    reduced = _CheckReduced(plant, reduced)
    maps = reduced.LinearPlantMaps()
    acceleration = plant.get_generalized_acceleration_output_port()
    if maps is None:
        system = _AddStateDependentMap(
            builder, plant, _Named(name, "reduced_vdot"), ReducedAccelerationFromPlant,
            reduced,
        )  # fmt: skip
        builder.Connect(acceleration, system.get_generalized_acceleration_input_port())
        return system.get_vdot_output_port()
    system = builder.AddNamedSystem(
        _Named(name, "reduced_vdot"), MatrixGain(maps.acceleration_selector)
    )
    builder.Connect(acceleration, system.get_input_port())
    return system.get_output_port()


def AddReducedTorqueInput(
    builder: DiagramBuilder,
    *,
    plant: MultibodyPlant,
    reduced: ReducedModel | None = None,
    external_torque: bool = False,
    name: str | None = None,
) -> ReducedTorqueInput:
    """Adds reduced torques -> the plant's applied generalized forces (a
    MatrixGain "generalized_force_map", or a GeneralizedForceFromReducedTorque
    for a model with state-dependent maps), with an Adder "applied_torque"
    (tau + external torque) in front if `external_torque`."""
    reduced = _CheckReduced(plant, reduced)
    _CheckForceInputFree(builder, plant)
    force_input = plant.get_applied_generalized_force_input_port()
    n = reduced.num_reduced()
    total = None
    if external_torque:
        total = builder.AddNamedSystem(_Named(name, "applied_torque"), Adder(2, n))
    maps = reduced.LinearPlantMaps()
    if maps is None:
        to_plant = _AddStateDependentMap(
            builder, plant, _Named(name, "generalized_force_map"),
            GeneralizedForceFromReducedTorque, reduced,
        )  # fmt: skip
        torque_in = to_plant.get_tau_input_port()
        force_out = to_plant.get_generalized_force_output_port()
    else:
        to_plant = builder.AddNamedSystem(
            _Named(name, "generalized_force_map"), MatrixGain(maps.force_map)
        )
        torque_in, force_out = to_plant.get_input_port(), to_plant.get_output_port()
    if total is not None:
        builder.Connect(total.get_output_port(), torque_in)
    builder.Connect(force_out, force_input)
    return ReducedTorqueInput(
        to_plant,
        total,
        torque_in if total is None else total.get_input_port(0),
        None if total is None else total.get_input_port(1),
    )


def _DesiredPorts(desired) -> dict[str, OutputPort]:
    if isinstance(desired, Mapping):
        ports = {n: desired.get(n) for n in DESIRED_INPUTS}
    elif isinstance(desired, (tuple, list)):
        if len(desired) != 3:
            raise ValueError(
                f"desired has {len(desired)} entries, expected 3 output ports "
                "(q_d, v_d, a_d)"
            )
        ports = dict(zip(DESIRED_INPUTS, desired, strict=True))
    else:
        ports = {n: getattr(desired, n, None) for n in DESIRED_INPUTS}
    for n, port in ports.items():
        if not isinstance(port, OutputPort):
            raise TypeError(
                f"desired must give output ports q_d, v_d, a_d (an object with these "
                f"attributes such as DesiredTrajectoryPorts, a mapping or a 3-tuple); "
                f"its {n} is {type(port).__name__}"
            )
    return ports


def AddFreeFlyerController(
    builder: DiagramBuilder,
    *,
    plant: MultibodyPlant,
    controller: System,
    reduced: ReducedModel | None = None,
    desired=None,
    external_torque: bool = False,
    name: str | None = None,
) -> FreeFlyerControllerPorts:
    """Wires `controller` to the free-flyer `plant` (already in `builder`):
    reduced q, v into the controller, its torque ("tau" or "tau_c") into the
    plant's applied generalized forces. `controller` is added to `builder`
    unless it is there already. `reduced` is the plant's reduced model
    (`MakeReducedModel(plant)`, free-flying, if None; pass
    `MakeReducedModel(plant, mode="free_floating")` for the other mode); the
    controller keeps its own (NOMINAL) model.
    `desired` (optional) gives output ports q_d, v_d, a_d to connect to the
    controller; otherwise connect the returned input ports yourself.
    `external_torque=True` adds an input for a torque added to the controller's
    (e.g. an external disturbance d). `name` prefixes the added systems' names.
    """
    RequireInstance("builder", builder, DiagramBuilder)
    RequireInstance("controller", controller, System)
    kind = type(controller).__name__
    if controller.HasInputPort("acceleration_model"):
        raise ValueError(
            f"{kind} {controller.get_name()!r} is the event-driven robust controller: "
            "it needs the plant's acceleration model (a PlantAccelerationModel of the "
            "simulated plant and the disturbance, inputs acceleration_model, "
            "acceleration_model_rate, j_d), which this function does not wire; use "
            "AddTrackingController(builder, plant=, desired=, controller='robust', "
            "nominal=), which adds the loop with its plant model"
        )
    tau = ControllerTorqueOutput(controller)
    reduced = _CheckReduced(plant, reduced)
    n = reduced.num_reduced()
    size = controller.GetInputPort("q").size()
    if size != n:
        raise ValueError(
            f"controller {controller.get_name()!r} has {size} reduced coordinates, "
            f"plant {plant.get_name()!r} has {n}"
        )
    _CheckForceInputFree(builder, plant)
    desired_ports = None if desired is None else _DesiredPorts(desired)
    state = AddReducedStateOutputs(builder, plant=plant, reduced=reduced, name=name)
    if not any(system is controller for system in builder.GetSystems()):
        builder.AddSystem(controller)
    builder.Connect(state.q, controller.GetInputPort("q"))
    builder.Connect(state.v, controller.GetInputPort("v"))
    if desired_ports is not None:
        for n_, port in desired_ports.items():
            builder.Connect(port, controller.GetInputPort(n_))
    torque = AddReducedTorqueInput(
        builder,
        plant=plant,
        reduced=reduced,
        external_torque=external_torque,
        name=name,
    )
    builder.Connect(tau, torque.tau)
    return FreeFlyerControllerPorts(
        controller=controller,
        reduced=reduced,
        reduced_state=state.reduced_state,
        reduced_q_v=state.reduced_q_v,
        generalized_force_map=torque.generalized_force_map,
        applied_torque=torque.applied_torque,
        q=state.q,
        v=state.v,
        tau=tau,
        q_d=controller.GetInputPort("q_d"),
        v_d=controller.GetInputPort("v_d"),
        a_d=controller.GetInputPort("a_d"),
        external_torque=torque.external_torque,
    )


@dataclasses.dataclass
class TrackingControllerPorts:
    """Handles to what `AddTrackingController` added and connected.

    `control` is the typed controller configuration (diagrams.controllers),
    `controller` its system (the EventDrivenRobustLoop for the exact loop),
    `desired` the q_d, v_d, a_d (and, for the exact loop, j_d) ports it reads,
    `desired_source` the TrajectorySource built from a trajectory (None when
    `desired` gave ports), `acceleration_model` the exact loop's
    PlantAccelerationModel (None otherwise), `outputs` the controller's further
    outputs by name (deltahat, vhat_e; the exact loop's observer_sliding,
    arrived, observer_condition)."""

    control: object
    controller: System
    plant: MultibodyPlant
    reduced: ReducedModel
    nominal: ReducedModel
    desired: DesiredTrajectoryPorts
    desired_source: System | None
    acceleration_model: PlantAccelerationModel | None
    reduced_state: System
    generalized_force_map: System
    applied_torque: Adder | None
    q: OutputPort
    v: OutputPort
    tau: OutputPort
    outputs: dict[str, OutputPort]

    def SetInitialState(self, root_context: Context, *, q, v, **placement) -> None:
        """Sets the plant to the reduced state (`q`, `v`) with the mode's zero
        momentum (`placement`: e.g. base_pose= for a free-floating plant; see
        the reduced model's PlantStateFromReducedState) and a robust
        controller's observer to vhat_e = v - v_d, deltahat = 0 at the
        context's time."""
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        self.plant.SetPositionsAndVelocities(
            plant_context, self.reduced.PlantStateFromReducedState(q, v, **placement)
        )
        SetInitialControllerState(
            self.control, self.controller, root_context, v0=v, v_d=self.desired.v_d
        )


def _NominalModel(nominal, reduced: ReducedModel, mode: str) -> ReducedModel:
    """`nominal` (a ReducedModel, or a model file loaded with the plant's base
    joint and reduced in `mode`), checked to have the plant's coordinates."""
    if isinstance(nominal, (str, os.PathLike)):
        base = reduced.base_joint().type_name()
        nominal = LoadReducedModel(
            os.fspath(nominal),
            mode=mode,
            base_joint={"planar": "planar", "rpy_floating": "rpy"}[base],
        )
    RequireReducedModel(
        "nominal", nominal, example="a model file path, or LoadReducedModel(path)"
    )
    if nominal.coordinate_names() != reduced.coordinate_names():
        raise ValueError(
            f"the nominal model has the reduced coordinates "
            f"{nominal.coordinate_names()}, plant {reduced.plant().get_name()!r} "
            f"(mode {mode!r}) has {reduced.coordinate_names()}; the two must "
            "describe the same joints in the same order"
        )
    return nominal


def _DesiredSourcePorts(desired, exact: bool, user: str) -> DesiredTrajectoryPorts:
    """The output ports q_d, v_d, a_d (and, for the exact loop, j_d) given by
    `desired` (an object with these attributes, or a mapping)."""
    names = DESIRED_INPUTS + (("j_d",) if exact else ())
    get = desired.get if isinstance(desired, Mapping) else (
        lambda n: getattr(desired, n, None)
    )  # fmt: skip
    ports = {n: get(n) for n in names}
    for n, port in ports.items():
        if not isinstance(port, OutputPort):
            raise TypeError(
                f"desired must be a pydrake Trajectory of q_d(t) (e.g. a "
                f"PiecewisePolynomial) or give the output ports {', '.join(names)} "
                f"({user} needs them; e.g. DesiredTrajectoryPorts or a mapping); its "
                f"{n} is {type(port).__name__}"
            )
    return DesiredTrajectoryPorts(**{"j_d": None, **ports})


def _DisturbanceSourcePorts(disturbance, exact: bool) -> DisturbancePorts:
    """(d, d_rate) from `disturbance`: an OutputPort d, a pair (d, d_rate), or
    an object/mapping with d and d_rate; the exact loop needs d_rate."""
    if isinstance(disturbance, OutputPort):
        d, d_rate = disturbance, None
    elif isinstance(disturbance, (tuple, list)) and len(disturbance) == 2:
        d, d_rate = disturbance
    elif isinstance(disturbance, Mapping):
        d, d_rate = disturbance.get("d"), disturbance.get("d_rate")
    else:
        d, d_rate = (getattr(disturbance, n, None) for n in ("d", "d_rate"))
    if not isinstance(d, OutputPort) or not (
        isinstance(d_rate, OutputPort) or (d_rate is None and not exact)
    ):
        raise TypeError(
            "disturbance must be None, the output port of a torque d(t) added to "
            "the controller's, or the pair (d, d_rate) of ports (or an object or "
            "mapping with d and d_rate, e.g. DisturbancePorts); the exact loop "
            "needs d_rate = d d/dt too (its plant acceleration model); got "
            f"{disturbance!r}"
        )
    return DisturbancePorts(d, d_rate)


def AddTrackingController(
    builder: DiagramBuilder,
    *,
    plant: MultibodyPlant,
    desired,
    controller,
    nominal,
    mode: str = "free_flying",
    robust_integration: str | None = None,
    disturbance=None,
    name: str | None = None,
) -> TrackingControllerPorts:
    """Wires a tracking controller, any of the five, between your own free-flyer
    `plant` (a MultibodyPlant already in `builder`, e.g. from
    `systems.free_flying_plant.AddFreeFlyingPlant`: free-flying or free-floating,
    planar or spatial) and your own desired trajectory `desired`; returns the
    added systems and ports (`TrackingControllerPorts`). The controller is
    built exactly as `AddClosedLoop` builds it (`diagrams.controllers.AddController`).

    Arguments (keyword-only):

    - `controller`: the variant and its gains, a typed configuration of
      `diagrams.controllers` (the Scenario's own parameter dataclasses inside):
      `PdLikeControl(pd_parameters=)` (17), `SlidingModeControl(parameters=)`
      (38)-(40), `RobustRawControl(pd_parameters=, observer_parameters=)`
      (30) continuous, `RobustSampledDataControl(..., period=)` (30) sampled,
      `RobustEventDrivenControl(..., integration=)` (30) integrated exactly. Or
      a Scenario name, with the Section 4.1 gains: "pd_like", "sliding_mode",
      "robust" with `robust_integration` "event_driven" (the default),
      "sampled_data" or "raw".
    - `nominal`: the controller's NOMINAL model: a model file (SDF or URDF,
      loaded with the plant's base joint and reduced in `mode`) or a
      ReducedModel; same reduced coordinates as the plant.
    - `mode`: "free_flying" (the default) or "free_floating" (an rpy base).
    - `desired`: q_d(t), a `pydrake.trajectories.PiecewisePolynomial` (or any
      Trajectory with derivatives) of the n reduced coordinates: the
      TrajectorySource of it and its derivatives v_d, a_d (and j_d for the
      exact loop) is added. q_d starts at the trajectory's start time (start
      the simulation there or later); after its end time q_d is held (a
      constant segment is appended, so that its derivatives are exactly zero
      there; another Trajectory type is used as it is, unchecked at breaks,
      with its own values outside its time span). A PiecewisePolynomial must be
      smooth enough for the variant, checked at every break and at the end time
      (a ValueError names the variant, the derivative and the break): the
      PD-like, sliding-mode, continuous and sampled-data controllers need q_d
      and v_d continuous (a_d bounded; a cubic spline with zero end velocities
      does); the exact loop also needs a_d continuous (it solves its sliding
      observer components algebraically, deltahat = delta, the observer's
      solution only where delta, hence a_d, is continuous) and uses the jerk
      j_d: e.g. a C2 cubic spline whose first and last segments are constant
      (the example below). A jump of derivative k counts as continuous up to
      `diagrams.sources.CONTINUITY_TOLERANCE` (1e-8) x max(1, the largest
      |derivative k| at the breaks). Or give your own source's output ports:
      an object or mapping with q_d, v_d, a_d (and j_d for the exact loop).
    - `disturbance`: optional external torque d(t) added to the controller's
      (an output port; for the exact loop the pair (d, d_rate), since the
      loop's plant acceleration model needs d and d d/dt).
    - `name`: prefixes the names of the added systems (two controllers in one
      builder).

    Then set the initial state with `SetInitialState(context, q=, v=)` (plant
    state and, for a robust controller, its observer: vhat_e = v - v_d,
    deltahat = 0) and simulate.

    Which to choose:

    - Simulation, exact results: the event-driven loop (`controller="robust"`,
      the default integration). It is exact up to the integrator's accuracy and
      cheap, but a simulation device, not a controller to deploy: it reads the
      simulated plant's acceleration model (a PlantAccelerationModel of your
      plant, added here, with vdot from the plant). The Simulator must tell it
      its accuracy: `context.SetAccuracy(accuracy)` (its witness functions and
      arrival bands scale with it; at most 1e-3); a
      `systems.event_driven.isolation.WitnessIsolationStepLimit` monitor makes
      its witness isolations a bisection (in the example below 765 steps
      instead of 1,302).
    - What a flight computer runs: the sampled-data controller
      (`robust_integration="sampled_data"`, 1 kHz by default): torque held
      between samples, implicit observer, no chattering; its error floor is its
      discretization (~1e-9 rad).
    - Not `robust_integration="raw"` (the continuous RobustFixedTimeController)
      under an error-controlled integrator: the observer's sgn chatters on its
      sliding set. Case 1 of the paper (Scenario(robust_integration="raw"),
      RK3 at accuracy 1e-4) took 95,976 steps (301,524 derivative
      evaluations, 155 s of CPU) for ONE simulated second, where the exact loop
      took 204 steps (0.9 s) and the sampled-data controller 1,000 (0.7 s),
      timed alike on one shared machine; 10 s did not finish in 15 minutes.
      Use the exact loop or the sampled-data controller instead.

    Example, the exact loop (a rest-to-rest move of the planar benchmark, then
    a hold; the spline through these samples is the cubic B-spline of control
    points q0, q0, q0, goal, goal, goal: C2 and constant on its first and last
    segments)::

        builder = DiagramBuilder()
        plant = AddFreeFlyingPlant(builder, sdf_path=PLANAR_ACTUAL_SDF).plant
        q0, v0 = np.array([0.2, -0.3, 0.4]), np.array([0.04, 0.02, -0.03])
        goal = np.array([0.5, 0.2, -0.3])
        samples = [q0, q0, (5 * q0 + goal) / 6, (q0 + 5 * goal) / 6, goal, goal]
        q_d = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            0.5 * np.arange(6), np.column_stack(samples), np.zeros((3, 1)),
            np.zeros((3, 1)))
        ports = AddTrackingController(
            builder, plant=plant, desired=q_d, controller="robust",
            nominal=PLANAR_NOMINAL_SDF)
        simulator = Simulator(builder.Build())
        config = SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-5)
        ApplySimulatorConfig(config, simulator)
        context = simulator.get_mutable_context()
        context.SetAccuracy(config.accuracy)
        ports.SetInitialState(context, q=q0, v=v0)
        simulator.set_monitor(WitnessIsolationStepLimit(simulator))
        simulator.AdvanceTo(4.0)  # |q - q_d| = 5.6e-17 rad, 765 steps, ~1.2 s CPU
        simulator.clear_monitor()

    The sampled-data controller, same plant and simulator settings, and a
    plain cubic (a_d may jump)::

        q_d = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            [0.0, 2.5], np.column_stack([q0, goal]), np.zeros((3, 1)),
            np.zeros((3, 1)))
        ports = AddTrackingController(
            builder, plant=plant, desired=q_d, controller="robust",
            robust_integration="sampled_data", nominal=PLANAR_NOMINAL_SDF)
        ...
        simulator.AdvanceTo(4.0)  # |q - q_d| = 2.0e-10 rad, 4,000 steps, ~0.8 s CPU
    """
    RequireInstance("builder", builder, DiagramBuilder)
    control = ControllerConfig(controller, robust_integration=robust_integration)
    exact = isinstance(control, RobustEventDrivenControl)
    user = control.label
    reduced = MakeReducedModel(RequireInstance("plant", plant, MultibodyPlant),
                               mode=mode)  # fmt: skip
    _CheckForceInputFree(builder, plant)
    nominal = _NominalModel(nominal, reduced, mode)
    n = reduced.num_reduced()
    smoothness = dict(
        size=n,
        derivatives=control.desired_derivatives,
        continuous=control.continuous_derivatives,
        user=user,
    )
    trajectory = desired if isinstance(desired, Trajectory) else None
    if trajectory is not None:
        CheckDesiredTrajectory(trajectory, **smoothness)
        desired_ports = None
    else:
        desired_ports = _DesiredSourcePorts(desired, exact, user)
    disturbance_ports = (
        None if disturbance is None else _DisturbanceSourcePorts(disturbance, exact)
    )
    # Everything is checked: add the systems.
    state = AddReducedStateOutputs(builder, plant=plant, reduced=reduced, name=name)
    desired_source = None
    if desired_ports is None:
        desired_ports = AddDesiredTrajectorySource(
            builder, trajectory, **smoothness, name=_Named(name, "desired_trajectory")
        )
        desired_source = desired_ports.q_d.get_system()
    vdot = None
    if exact:
        vdot = AddReducedAccelerationOutput(
            builder, plant=plant, reduced=reduced, name=name
        )
        if disturbance_ports is None:
            zero = builder.AddNamedSystem(
                _Named(name, "zero_disturbance"), ConstantVectorSource(np.zeros(n))
            ).get_output_port()
            model_disturbance = DisturbancePorts(zero, zero)
        else:
            model_disturbance = disturbance_ports
    loop = LoopSignals(
        actual=reduced,
        nominal=nominal,
        q=state.q,
        v=state.v,
        vdot=vdot,
        desired=desired_ports,
        disturbance=model_disturbance if exact else disturbance_ports,
    )
    added = AddController(control, builder, loop)
    if name is not None:
        for system in (added.system, added.plant_model):
            if system is not None:
                system.set_name(_Named(name, system.get_name()))
    torque = AddReducedTorqueInput(
        builder,
        plant=plant,
        reduced=reduced,
        external_torque=disturbance_ports is not None,
        name=name,
    )
    builder.Connect(added.tau, torque.tau)
    if disturbance_ports is not None:
        builder.Connect(disturbance_ports.d, torque.external_torque)
    return TrackingControllerPorts(
        control=control,
        controller=added.system,
        plant=plant,
        reduced=reduced,
        nominal=nominal,
        desired=desired_ports,
        desired_source=desired_source,
        acceleration_model=added.plant_model,
        reduced_state=state.reduced_state,
        generalized_force_map=torque.generalized_force_map,
        applied_torque=torque.applied_torque,
        q=state.q,
        v=state.v,
        tau=added.tau,
        outputs=added.outputs,
    )
