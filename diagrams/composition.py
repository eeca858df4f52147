"""Wiring a tracking controller to a free-flyer plant in the user's own builder.

`AddTrackingController(builder, plant=, desired=, controller=, nominal=)` is the
one call for every controller: PD-like (17), sliding mode (38)-(40), robust (30)
continuous, sampled-data or the exact event-driven loop, between a MultibodyPlant
already in `builder` (e.g. from `systems.free_flying_plant.AddFreeFlyingPlant`:
free-flying or free-floating, planar or spatial) and the user's own q_d(t) (a
PiecewisePolynomial, from which it builds the TrajectorySource of q_d and its
derivatives, checking that they are as smooth as the variant needs).

- `controller`: a variant of `diagrams.controller_variants` or its name:
  `Robust()` ("robust", (30) integrated exactly), `RobustContinuous()`
  ("robust_continuous"), `SampledRobust(sampling_period=)` ("sampled_robust"),
  `PdLike()` ("pd_like", (17)), `SlidingMode()` ("sliding_mode", (38)-(40)).
  `gains`: a `diagrams.controllers.ControllerGains` (the Scenario's parameter
  dataclasses fixed_time_pd, observer, sliding_mode; default Section 4.1's).
- `nominal`: the controller's NOMINAL model: a model file (SDF or URDF, loaded
  with the plant's base joint and reduced in `mode`) or a ReducedModel; same
  reduced coordinates as the plant. `mode`: "free_flying" (the default) or
  "free_floating" (an rpy base).
- `desired`: q_d(t), a `pydrake.trajectories.PiecewisePolynomial` (or any
  Trajectory with derivatives) of the n reduced coordinates: the
  TrajectorySource of it and its derivatives v_d, a_d (and j_d for the exact
  loop) is added. q_d starts at the trajectory's start time (start the
  simulation there or later); after its end time q_d is held (a constant
  segment is appended, so that its derivatives are exactly zero there; another
  Trajectory type is used as it is, unchecked at breaks, with its own values
  outside its time span). A PiecewisePolynomial must be smooth enough for the
  variant, checked at every break and at the end time (a ValueError names the
  variant, the derivative and the break): the PD-like, sliding-mode,
  continuous and sampled-data controllers need q_d and v_d continuous (a_d
  bounded; a cubic spline with zero end velocities does); the exact loop also
  needs a_d continuous (it solves its sliding observer components
  algebraically, deltahat = delta, the observer's solution only where delta,
  hence a_d, is continuous) and uses the jerk j_d: e.g. a C2 cubic spline whose
  first and last segments are constant (the example below). A jump of
  derivative k counts as continuous up to `diagrams.sources.CONTINUITY_TOLERANCE`
  (1e-8) x max(1, the largest |derivative k| at the breaks). Or give your own
  source's output ports: an object or mapping with q_d, v_d, a_d (and j_d for
  the exact loop).
- `disturbance`: optional external torque d(t) added to the controller's (an
  output port; for the exact loop the pair (d, d_rate), since the loop's plant
  acceleration model needs d and d d/dt). `name`: prefixes the names of the
  added systems (two controllers in one builder).

Then set the initial state with `SetInitialState(context, q=, v=)` (plant state
and, for a robust controller, its observer: vhat_e = v - v_d, deltahat = 0) and
simulate.

Which to choose:

- Simulation, exact results: the event-driven loop (`controller="robust"`, the
  default). It is exact up to the integrator's accuracy and cheap, but a
  simulation device, not a controller to deploy: it reads the simulated plant's
  acceleration model (a PlantAccelerationModel of your plant, added here, with
  vdot from the plant). The Simulator must tell it its accuracy:
  `context.SetAccuracy(accuracy)` (its witness functions and arrival bands
  scale with it; at most 1e-3); a
  `systems.event_driven.isolation.WitnessIsolationStepLimit` monitor makes its
  witness isolations a bisection (in the example below 765 steps instead of
  1,302).
- What a flight computer runs: the sampled-data controller
  (`controller="sampled_robust"`, 1 kHz by default): torque held between
  samples, implicit observer, no chattering; its error floor is its
  discretization (~1e-9 rad).
- Not `controller="robust_continuous"` (the continuous
  RobustFixedTimeController) under an error-controlled integrator: the
  observer's sgn chatters on its sliding set. Case 1 of the paper
  (Scenario(controller=RobustContinuous()), RK3 at accuracy 1e-4) took 95,976
  steps (301,524 derivative evaluations, 155 s of CPU) for ONE simulated
  second, where the exact loop took 204 steps (0.9 s) and the sampled-data
  controller 1,000 (0.7 s), timed alike on one shared machine; 10 s did not
  finish in 15 minutes. Use the exact loop or the sampled-data controller
  instead.

Example, the exact loop (a rest-to-rest move of the planar benchmark, then a
hold; the spline through these samples is the cubic B-spline of control points
q0, q0, q0, goal, goal, goal: C2 and constant on its first and last segments)::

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

The sampled-data controller, same plant and simulator settings, and a plain
cubic (a_d may jump)::

    q_d = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        [0.0, 2.5], np.column_stack([q0, goal]), np.zeros((3, 1)),
        np.zeros((3, 1)))
    ports = AddTrackingController(
        builder, plant=plant, desired=q_d, controller="sampled_robust",
        nominal=PLANAR_NOMINAL_SDF)
    ...
    simulator.AdvanceTo(4.0)  # |q - q_d| = 2.0e-10 rad, 4,000 steps, ~0.8 s CPU

`AddFreeFlyerController(builder, plant=, controller=)` wires a controller
system the user built (any system with inputs q, v, q_d, v_d, a_d and one
torque output "tau" or "tau_c", but the event-driven loop) around the plant:
the plant state -> reduced [q; v] map, the controller (unless it is in the
builder already) with q and v connected, optionally an Adder tau + tau_ext (an
external torque input, e.g. for a disturbance), and the map from reduced
torques to the plant's applied generalized forces; it returns handles to all of
it, with the controller's desired-trajectory inputs q_d, v_d, a_d to connect
(or connected to `desired`). The maps are `diagrams.reduced_plant_ports`'
(`AddReducedStateOutputs`, `AddReducedAccelerationOutput`,
`AddReducedTorqueInput`, re-exported here); `AddClosedLoop` uses them too.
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
)
from pydrake.trajectories import Trajectory

from diagrams.controller_variants import ControllerVariantOf
from diagrams.controllers import (  # noqa: F401  (CONTROLLER_INPUTS, re-exported)
    CONTROLLER_INPUTS,
    TORQUE_OUTPUTS,
    AddController,
    ControllerGains,
    ControllerPorts,
    ControllerTorqueOutput,
    LoopSignals,
    Robust,
    SetInitialControllerState,
)
from diagrams.reduced_plant_ports import (  # noqa: F401  (re-exported)
    AddReducedAccelerationOutput,
    AddReducedStateOutputs,
    AddReducedTorqueInput,
    PrefixedName,
    ReducedModelOfPlant,
    ReducedStatePorts,
    ReducedTorqueInput,
    RequireFreeForceInput,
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


def _RefuseEventDrivenLoop(controller: System) -> None:
    if controller.HasInputPort("acceleration_model"):
        raise ValueError(
            f"{type(controller).__name__} {controller.get_name()!r} is the "
            "event-driven robust controller: it needs the plant's acceleration model "
            "(a PlantAccelerationModel of the simulated plant and the disturbance, "
            "inputs acceleration_model, acceleration_model_rate, j_d), which this "
            "function does not wire; use AddTrackingController(builder, plant=, "
            "desired=, controller='robust', nominal=), which adds the loop with its "
            "plant model"
        )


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
    _RefuseEventDrivenLoop(controller)
    tau = ControllerTorqueOutput(controller)
    reduced = ReducedModelOfPlant(plant, reduced)
    n = reduced.num_reduced()
    size = controller.GetInputPort("q").size()
    if size != n:
        raise ValueError(
            f"controller {controller.get_name()!r} has {size} reduced coordinates, "
            f"plant {plant.get_name()!r} has {n}"
        )
    RequireFreeForceInput(builder, plant)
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

    `variant` is the controller's variant (diagrams.controller_variants),
    `controller` its system (the EventDrivenRobustLoop for the exact loop),
    `desired` the q_d, v_d, a_d (and, for the exact loop, j_d) ports it reads,
    `desired_source` the TrajectorySource built from a trajectory (None when
    `desired` gave ports), `acceleration_model` the exact loop's
    PlantAccelerationModel (None otherwise), `outputs` the controller's further
    outputs by name (deltahat, vhat_e; the exact loop's observer_sliding,
    arrived, observer_condition)."""

    variant: object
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
            self.variant, self.controller, root_context, v0=v, v_d=self.desired.v_d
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


@dataclasses.dataclass
class _TrackingInputs:
    """AddTrackingController's arguments, checked (nothing added yet)."""

    plant: MultibodyPlant
    reduced: ReducedModel
    nominal: ReducedModel
    exact: bool
    smoothness: dict
    trajectory: Trajectory | None
    desired: DesiredTrajectoryPorts | None
    disturbance: DisturbancePorts | None


def _CheckTrackingInputs(
    builder, variant, *, plant, desired, nominal, mode, disturbance
) -> _TrackingInputs:
    """Step 1: every argument checked; a ValueError or TypeError names the bad
    one before anything is added to `builder`."""
    # Only the exact loop reads j_d and the plant's acceleration model.
    exact = isinstance(variant, Robust)
    reduced = MakeReducedModel(RequireInstance("plant", plant, MultibodyPlant),
                               mode=mode)  # fmt: skip
    RequireFreeForceInput(builder, plant)
    nominal = _NominalModel(nominal, reduced, mode)
    smoothness = dict(
        size=reduced.num_reduced(),
        derivatives=variant.desired_derivatives,
        continuous=variant.continuous_derivatives,
        user=variant.label,
    )
    trajectory = desired if isinstance(desired, Trajectory) else None
    if trajectory is not None:
        CheckDesiredTrajectory(trajectory, **smoothness)
        desired_ports = None
    else:
        desired_ports = _DesiredSourcePorts(desired, exact, variant.label)
    disturbance_ports = (
        None if disturbance is None else _DisturbanceSourcePorts(disturbance, exact)
    )
    return _TrackingInputs(plant, reduced, nominal, exact, smoothness, trajectory,
                           desired_ports, disturbance_ports)  # fmt: skip


def _AddTrackingSignals(
    builder, inputs: _TrackingInputs, name: str | None
) -> tuple[LoopSignals, System | None, ReducedStatePorts]:
    """Step 2: the reduced q, v (and, for the exact loop, vdot) of the plant and
    the desired trajectory's source (None when `desired` gave ports): what the
    controller reads; and the reduced state's systems."""
    plant, reduced = inputs.plant, inputs.reduced
    state = AddReducedStateOutputs(builder, plant=plant, reduced=reduced, name=name)
    desired, desired_source = inputs.desired, None
    if desired is None:
        desired = AddDesiredTrajectorySource(
            builder, inputs.trajectory, **inputs.smoothness,
            name=PrefixedName(name, "desired_trajectory"),
        )  # fmt: skip
        desired_source = desired.q_d.get_system()
    vdot, disturbance = None, inputs.disturbance
    if inputs.exact:
        vdot = AddReducedAccelerationOutput(
            builder, plant=plant, reduced=reduced, name=name
        )
        if disturbance is None:
            # The plant's acceleration model needs d: zero without one.
            zero = builder.AddNamedSystem(
                PrefixedName(name, "zero_disturbance"),
                ConstantVectorSource(np.zeros(reduced.num_reduced())),
            ).get_output_port()
            disturbance = DisturbancePorts(zero, zero)
    loop = LoopSignals(actual=reduced, nominal=inputs.nominal, q=state.q,
                       v=state.v, vdot=vdot, desired=desired,
                       disturbance=disturbance)  # fmt: skip
    return loop, desired_source, state


def _AddTrackingTorque(
    builder, inputs: _TrackingInputs, added: ControllerPorts, name: str | None
) -> ReducedTorqueInput:
    """Step 4: the controller's torque (+ the external disturbance, if any) ->
    the plant's applied generalized forces."""
    external = inputs.disturbance is not None
    torque = AddReducedTorqueInput(builder, plant=inputs.plant,
                                   reduced=inputs.reduced, external_torque=external,
                                   name=name)  # fmt: skip
    builder.Connect(added.tau, torque.tau)
    if external:
        builder.Connect(inputs.disturbance.d, torque.external_torque)
    return torque


def AddTrackingController(
    builder: DiagramBuilder,
    *,
    plant: MultibodyPlant,
    desired,
    controller,
    nominal,
    mode: str = "free_flying",
    gains: ControllerGains | None = None,
    disturbance=None,
    name: str | None = None,
) -> TrackingControllerPorts:
    """Wires a tracking controller, any of the five, between your own free-flyer
    `plant` (a MultibodyPlant already in `builder`) and your own desired
    trajectory `desired` (a PiecewisePolynomial of q_d(t), or your source's
    ports); returns the added systems and ports. The controller is built
    exactly as `AddClosedLoop` builds it (`diagrams.controllers.AddController`).
    `controller` is a variant (`Robust()`, `SampledRobust(sampling_period=)`,
    ...) or its name ("robust", "sampled_robust", ...; `ControllerFromName`),
    `gains` its gains (default: Section 4.1's), `nominal` its NOMINAL model
    (a model file or a ReducedModel), `mode` "free_flying" or "free_floating",
    `disturbance` an optional external torque d (the exact loop: the pair
    (d, d_rate)), `name` a prefix of the added systems' names. The module's
    docstring says which controller to choose, what each needs of q_d, and
    shows examples."""
    RequireInstance("builder", builder, DiagramBuilder)
    variant = ControllerVariantOf(controller)
    gains = ControllerGains() if gains is None else gains
    RequireInstance("gains", gains, ControllerGains)
    inputs = _CheckTrackingInputs(
        builder, variant, plant=plant, desired=desired, nominal=nominal, mode=mode,
        disturbance=disturbance,
    )  # fmt: skip
    # Everything is checked: add the systems.
    loop, desired_source, state = _AddTrackingSignals(builder, inputs, name)
    added = AddController(variant, builder, loop, gains)
    if name is not None:
        for system in (added.system, added.plant_model):
            if system is not None:
                system.set_name(PrefixedName(name, system.get_name()))
    torque = _AddTrackingTorque(builder, inputs, added, name)
    return TrackingControllerPorts(
        variant=variant,
        controller=added.system,
        plant=plant,
        reduced=inputs.reduced,
        nominal=inputs.nominal,
        desired=loop.desired,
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
