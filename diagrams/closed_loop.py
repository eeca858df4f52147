"""The closed loop of a free flyer (the paper's Section 4 by default, any
reduced model of `systems.reduced_model` in general): the ACTUAL plant (a
Drake MultibodyPlant), the chosen controller built on the NOMINAL model, the
external disturbance, the desired trajectory, a lumped-disturbance monitor and
loggers.

Torques reach the plant through its applied-generalized-force input: the base's
planar or floating joint is multi-DoF and cannot carry a JointActuator, so the
reduced torques (+ the disturbance d) are mapped onto the plant's generalized
forces (zero on the base translation; free-floating, zero on the whole base): one
MatrixGain where the map is constant, a `GeneralizedForceFromReducedTorque`
for roll-pitch-yaw coordinates.

Realism options (`Scenario.actuator`, `.sensor`, `.fault`; the sampled-data
robust controller only) add two systems, and only when set, so that the ideal
loop is the same diagram as without them: a `SensorModel` between the plant's
reduced q, v and the controller's inputs (the monitors and loggers read the
TRUE q, v), an `ActuatorModel` between tau_c and the plant (logged as
"tau_applied"; "tau" stays the controller's command).

`AddClosedLoop` is six named steps over typed configurations:

1. `AddPlant`: the plant and its reduced q, v, vdot outputs (+ nominal model);
2. `AddSources`: the desired trajectory and the external disturbance;
3. `AddController`: dispatched on the TYPE of `scenario.controller`, its
   variant (diagrams.controllers, one named builder per variant);
4. `AddActuation`: tau_c (through the actuator model, if any) + d -> the
   plant's generalized forces;
5. `AddMonitors`: the lumped disturbance (13) and the tracking integrals;
6. `AddLoggers`: one logger per signal of `LoggedPorts`.

Simulation and analysis are separate: `SimulateClosedLoop` integrates and
returns the logs and integrator statistics; its metrics come from
`diagrams.analysis.AnalyzeRun`, which takes logs only (no simulation).
"""

import dataclasses
import time
import warnings

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import LogVectorOutput, MatrixGain, VectorLogSink

from diagrams.analysis import (  # noqa: F401  (SETTLING_THRESHOLDS, re-exported)
    SETTLING_THRESHOLDS,
    AnalyzeRun,
    DescribeViolations,
    ObserverConditionViolations,
    ReadLogs,
    ReadTrackingIntegrals,
    SustainedViolations,
)
from diagrams.controllers import (
    AddController,
    ControllerGains,
    ControllerPorts,
    LoopSignals,
    SetInitialControllerState,
)
from diagrams.past_condition import Refine
from diagrams.reduced_plant_ports import (
    AddReducedAccelerationOutput,
    AddReducedStateOutputs,
    AddReducedTorqueInput,
)
from diagrams.scenario import Scenario, ValidateScenario
from diagrams.sources import (
    AddDesiredTrajectory,
    AddExternalDisturbance,
    DesiredTrajectoryPorts,
    DisturbancePorts,
)
from models import ResolveModelPath
from systems.actuator_model import ActuatorModel
from systems.arguments import RequireFinitePositive, RequireInstance
from systems.event_driven.isolation import WitnessIsolationStepLimit
from systems.event_driven.robust_loop import EventDrivenRobustLoop
from systems.free_flying_plant import AddFreeFlyingPlant
from systems.lumped_disturbance import LumpedDisturbanceMonitor
from systems.reduced_model import ReducedModel, SelectorMatrix
from systems.reduced_model_factory import LoadReducedModel, MakeReducedModel
from systems.sensor_model import SensorModel
from systems.tracking_metrics import TrackingMetrics

__all__ = [
    "ClosedLoop",
    "InitialPlantState",
    "PlantPorts",
    "Monitors",
    "AddPlant",
    "AddSources",
    "AddSensor",
    "AddActuatorModel",
    "AddActuation",
    "AddMonitors",
    "LoggedPorts",
    "AddLoggers",
    "AddClosedLoop",
    "MakeClosedLoop",
    "SimulationResult",
    "AdvanceInPhases",
    "SimulateClosedLoop",
]


@dataclasses.dataclass
class ClosedLoop:
    """Handles to the systems `AddClosedLoop` added (`diagram` once built);
    `controller` is the system `scenario.controller` (the variant) built."""

    scenario: Scenario
    plant: MultibodyPlant
    actual: ReducedModel
    nominal: ReducedModel
    controller: object
    monitor: LumpedDisturbanceMonitor
    metrics: TrackingMetrics
    ports: dict[str, OutputPort]
    loggers: dict[str, VectorLogSink]
    diagram: Diagram | None = None
    #: The realism systems (None where the scenario sets no such option).
    sensor: SensorModel | None = None
    actuator: ActuatorModel | None = None

    def SetInitialConditions(self, root_context: Context) -> None:
        """Sets the plant to the scenario's reduced (q0, v0) with zero linear
        momentum and the observer (if any) to vhat_e(0) = v_e(0), deltahat(0) = 0."""
        scenario = self.scenario
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        self.plant.SetPositionsAndVelocities(
            plant_context, InitialPlantState(scenario, self.actual)
        )
        SetInitialControllerState(
            scenario.controller, self.controller, root_context, v0=scenario.v0,
            v_d=self.ports["v_d"],
        )  # fmt: skip


def InitialPlantState(scenario: Scenario, actual: ReducedModel) -> np.ndarray:
    """The plant state at the scenario's reduced (q0, v0) with the mode's zero
    momentum: free-flying, the centre of mass at the origin; free-floating, the
    base at `base_pose0` (default the zero pose)."""
    if scenario.mode == "free_floating":
        return actual.PlantStateFromReducedState(
            scenario.q0, scenario.v0, base_pose=scenario.base_pose0 or None
        )
    return actual.PlantStateFromReducedState(scenario.q0, scenario.v0)


@dataclasses.dataclass
class PlantPorts:
    """Step 1's result: the actual plant, its reduced model and reduced
    q, v, vdot outputs, the base joint's positions, and the nominal model the
    controller uses."""

    plant: MultibodyPlant
    actual: ReducedModel
    nominal: ReducedModel
    q: OutputPort
    v: OutputPort
    vdot: OutputPort
    base_pose: OutputPort


@dataclasses.dataclass
class Monitors:
    """Step 5's result: the lumped-disturbance monitor and the tracking metrics."""

    lumped_disturbance: LumpedDisturbanceMonitor
    tracking: TrackingMetrics


def _CheckSizes(scenario: Scenario, actual: ReducedModel, nominal: ReducedModel):
    n = nominal.num_reduced()
    for name in ("q0", "v0"):
        size = len(getattr(scenario, name))
        if size != n:
            raise ValueError(
                f"Scenario.{name} has {size} entries; the controller model "
                f"{scenario.controller_model!r} in mode {scenario.mode!r} has n={n} "
                f"reduced coordinates {nominal.coordinate_names()}"
            )
    names = nominal.coordinate_names()
    sizes = {"disturbance": len(scenario.disturbance.amplitude),
             "desired": scenario.desired.size()}  # fmt: skip
    # The realism lists: each empty (option off) or one entry per coordinate.
    for section, fields in (
        ("actuator", ("torque_limit", "rate_limit")),
        ("sensor", ("q_noise_std", "v_noise_std", "q_quantization", "v_quantization")),
        ("fault", ("effectiveness", "bias", "stuck")),
    ):
        for field in fields:
            size = len(getattr(getattr(scenario, section), field))
            sizes[f"{section}.{field}"] = size or None
    for name, size in sizes.items():
        if size not in (None, n):
            raise ValueError(
                f"Scenario.{name} has {size} components, the model has {n} reduced "
                f"coordinates {names} (mode {scenario.mode!r}); give one entry per "
                "coordinate"
            )
    if actual.coordinate_names() != nominal.coordinate_names():
        raise ValueError(
            f"plant model {scenario.plant_model!r} has the reduced coordinates "
            f"{actual.coordinate_names()}, controller model "
            f"{scenario.controller_model!r} has {nominal.coordinate_names()}; the "
            "two must describe the same joints in the same order"
        )


def AddPlant(builder: DiagramBuilder, scenario: Scenario) -> PlantPorts:
    """Step 1: the ACTUAL plant (base joint `scenario.base_joint`) with its
    reduced model in `scenario.mode`, its reduced q, v and vdot outputs and a
    selector of the base joint's positions; the NOMINAL model, reduced alike."""
    plant = AddFreeFlyingPlant(
        builder,
        sdf_path=ResolveModelPath(scenario.plant_model),
        base_joint_type=scenario.base_joint,
        name="plant",
    ).plant
    actual = MakeReducedModel(plant, mode=scenario.mode)
    nominal = LoadReducedModel(
        ResolveModelPath(scenario.controller_model),
        mode=scenario.mode,
        base_joint=scenario.base_joint,
    )
    _CheckSizes(scenario, actual, nominal)
    state = AddReducedStateOutputs(builder, plant=plant, reduced=actual)
    vdot = AddReducedAccelerationOutput(builder, plant=plant, reduced=actual)
    nx = plant.num_positions() + plant.num_velocities()
    base = actual.base_position_indices()
    to_base = builder.AddNamedSystem(
        "base_pose", MatrixGain(SelectorMatrix(len(base), nx, base))
    )
    builder.Connect(plant.get_state_output_port(), to_base.get_input_port())
    return PlantPorts(
        plant, actual, nominal, state.q, state.v, vdot, to_base.get_output_port()
    )


def AddSources(
    builder: DiagramBuilder, scenario: Scenario, n: int
) -> tuple[DesiredTrajectoryPorts, DisturbancePorts]:
    """Step 2: the desired trajectory q_d(t) (and derivatives) and d(t)."""
    desired = AddDesiredTrajectory(
        builder,
        scenario.desired,
        size=n,
        start_time=scenario.simulator_config.start_time,
    )
    return desired, AddExternalDisturbance(builder, scenario.disturbance, size=n)


def AddSensor(
    builder: DiagramBuilder, scenario: Scenario, plant: PlantPorts
) -> SensorModel | None:
    """The sensor model on the plant's reduced q, v (None, and nothing added,
    when the scenario sets no sensor option)."""
    if not scenario.sensor.IsSet():
        return None
    sensor = builder.AddSystem(
        SensorModel(
            size=plant.nominal.num_reduced(),
            period=scenario.controller.sampling_period,
            parameters=scenario.sensor,
        )
    )
    builder.Connect(plant.q, sensor.get_q_input_port())
    builder.Connect(plant.v, sensor.get_v_input_port())
    return sensor


def AddActuatorModel(
    builder: DiagramBuilder, scenario: Scenario, n: int, tau_c: OutputPort
) -> ActuatorModel | None:
    """The actuator model on the controller's torque (None, and nothing
    added, when the scenario sets no actuator or fault option)."""
    if not (scenario.actuator.IsSet() or scenario.fault.IsSet()):
        return None
    actuator = builder.AddSystem(
        ActuatorModel(
            size=n,
            period=scenario.controller.sampling_period,
            limits=scenario.actuator,
            fault=scenario.fault,
        )
    )
    builder.Connect(tau_c, actuator.get_tau_c_input_port())
    return actuator


def AddActuation(
    builder: DiagramBuilder, plant: PlantPorts, tau: OutputPort, d: OutputPort
) -> None:
    """Step 4: tau (the controller's, or the actuator model's applied
    torque) + d -> the plant's applied generalized forces."""
    torque = AddReducedTorqueInput(
        builder, plant=plant.plant, reduced=plant.actual, external_torque=True
    )
    builder.Connect(tau, torque.tau)
    builder.Connect(d, torque.external_torque)


def AddMonitors(
    builder: DiagramBuilder,
    scenario: Scenario,
    plant: PlantPorts,
    desired: DesiredTrajectoryPorts,
    tau: OutputPort,
) -> Monitors:
    """Step 5: the lumped disturbance (13) of the nominal model, and the
    IAE/ITAE integrals of the tracking error."""
    monitor = builder.AddSystem(LumpedDisturbanceMonitor(nominal=plant.nominal))
    for name, port in (("q", plant.q), ("v", plant.v), ("vdot", plant.vdot),
                       ("tau", tau)):  # fmt: skip
        builder.Connect(port, monitor.GetInputPort(name))
    metrics = builder.AddSystem(
        TrackingMetrics(
            size=plant.nominal.num_reduced(),
            start_time=scenario.simulator_config.start_time,
        )
    )
    for name, port in (("q", plant.q), ("v", plant.v), ("q_d", desired.q_d),
                       ("v_d", desired.v_d)):  # fmt: skip
        builder.Connect(port, metrics.GetInputPort(name))
    return Monitors(monitor, metrics)


def LoggedPorts(
    plant: PlantPorts,
    desired: DesiredTrajectoryPorts,
    disturbance: DisturbancePorts,
    controller: ControllerPorts,
    monitors: Monitors,
    actuator: ActuatorModel | None = None,
) -> dict[str, OutputPort]:
    """The closed loop's named signals: the reduced state, the desired
    trajectory, the controller's torque command "tau", d, the lumped
    disturbance, the controller's own, and, with an actuator model, the torque
    it applies "tau_applied" (before d is added)."""
    applied = {}
    if actuator is not None:
        applied["tau_applied"] = actuator.get_tau_applied_output_port()
    return {
        "q": plant.q,
        "v": plant.v,
        "q_d": desired.q_d,
        "v_d": desired.v_d,
        "a_d": desired.a_d,
        "tau": controller.tau,
        "d": disturbance.d,
        "delta": monitors.lumped_disturbance.GetOutputPort("delta"),
        "base_pose": plant.base_pose,
        **controller.outputs,
        **applied,
    }


def AddLoggers(
    builder: DiagramBuilder, ports: dict[str, OutputPort], period: float
) -> dict[str, VectorLogSink]:
    """Step 6: a VectorLogSink "<name>_logger" per signal but a_d."""
    loggers = {}
    for name, port in ports.items():
        if name == "a_d":
            continue
        loggers[name] = LogVectorOutput(port, builder, period)
        loggers[name].set_name(f"{name}_logger")
    return loggers


def AddClosedLoop(builder: DiagramBuilder, scenario: Scenario) -> ClosedLoop:
    """Adds the closed loop of `scenario` to `builder`; returns the handles. The
    scenario is checked again (it may have been changed since it was built)."""
    scenario = ValidateScenario(RequireInstance("scenario", scenario, Scenario))
    plant = AddPlant(builder, scenario)
    n = plant.nominal.num_reduced()
    desired, disturbance = AddSources(builder, scenario, n)
    # The controller measures through the sensor model (if any); the monitors
    # and loggers read the true q, v.
    sensor = AddSensor(builder, scenario, plant)
    q, v = (
        (plant.q, plant.v)
        if sensor is None
        else (sensor.get_q_measured_output_port(), sensor.get_v_measured_output_port())
    )
    loop = LoopSignals(plant.actual, plant.nominal, q, v, plant.vdot,
                       desired, disturbance, scenario.actuator)  # fmt: skip
    controller = AddController(
        scenario.controller, builder, loop, ControllerGains.FromScenario(scenario)
    )
    actuator = AddActuatorModel(builder, scenario, n, controller.tau)
    applied = (
        controller.tau if actuator is None else actuator.get_tau_applied_output_port()
    )
    if controller.system.HasInputPort("tau_applied"):
        # A controller that reads the applied torque (BoundedRobust).
        builder.Connect(applied, controller.system.GetInputPort("tau_applied"))
    AddActuation(builder, plant, applied, disturbance.d)
    # The lumped disturbance is the one the observer estimates: relative to the
    # controller's command, so it includes the actuator's errors.
    monitors = AddMonitors(builder, scenario, plant, desired, controller.tau)
    ports = LoggedPorts(plant, desired, disturbance, controller, monitors, actuator)
    loggers = AddLoggers(builder, ports, scenario.logging_period)
    return ClosedLoop(
        scenario=scenario,
        plant=plant.plant,
        actual=plant.actual,
        nominal=plant.nominal,
        controller=controller.system,
        monitor=monitors.lumped_disturbance,
        metrics=monitors.tracking,
        ports=ports,
        loggers=loggers,
        sensor=sensor,
        actuator=actuator,
    )


def MakeClosedLoop(scenario: Scenario) -> ClosedLoop:
    """Builds the closed-loop Diagram of `scenario`; returns it with handles."""
    builder = DiagramBuilder()
    closed_loop = AddClosedLoop(builder, scenario)
    closed_loop.diagram = builder.Build()
    closed_loop.diagram.set_name(f"closed_loop_{closed_loop.scenario.controller.name}")
    return closed_loop


@dataclasses.dataclass
class SimulationResult:
    """Logged signals (rows: samples, one per integrator step unless the scenario
    sets a logging period), the metrics (`AnalyzeRun` of the logs and of the
    `TrackingMetrics` integrals at the end), integrator statistics, and the
    wall time of the simulation."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    metrics: dict
    integrator: dict
    wall_seconds: float
    #: False if the monitor stopped the simulation early (`stopped` says why).
    complete: bool = True
    stopped: str | None = None
    #: The TrackingMetrics integrals at the end (ReadTrackingIntegrals), so that
    #: AnalyzeRun(t, signals, integrals) gives `metrics` again.
    integrals: dict | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


def AdvanceInPhases(
    simulator: Simulator,
    *,
    end: float,
    max_step_size: float,
    detail: tuple[float, float] | None = None,
    monitor=None,
) -> tuple[str | None, WitnessIsolationStepLimit]:
    """Initializes `simulator` (its context set up) and advances it to `end`,
    with a `WitnessIsolationStepLimit` as its monitor (witness zeros are
    searched by bisection; systems/event_driven/isolation.py) and `monitor`
    after it. `detail` = (seconds, step) caps the step at min(step,
    max_step_size) over the first seconds from the context's time, then at
    max_step_size. Returns the message of a monitor that stopped the simulation
    (None if it reached `end`) and the step limit; a failed step raises."""
    context = simulator.get_mutable_context()
    step_limit = WitnessIsolationStepLimit(simulator, monitor=monitor)
    simulator.set_monitor(step_limit)
    phases = [(end, max_step_size)]
    if detail is not None:
        seconds, detail_step = detail
        phases.insert(0, (min(end, context.get_time() + seconds),
                          min(detail_step, max_step_size)))  # fmt: skip
    stopped = None
    try:
        simulator.Initialize()
        for target, phase_step in phases:
            if target <= context.get_time():
                continue
            step_limit.SetMaximumStepSize(phase_step)
            status = simulator.AdvanceTo(target)
            if (
                status.reason()
                == SimulatorStatus.ReturnReason.kReachedTerminationCondition
            ):
                stopped = status.message()
                break
            if not status.succeeded():
                raise RuntimeError(
                    f"simulation stopped early: {status.FormatMessage()}"
                )
    finally:
        # The monitor holds the integrator, the Simulator holds the monitor
        # (in C++, out of Python's collector's sight): break the cycle.
        simulator.clear_monitor()
    return stopped, step_limit


def _IntegratorStatistics(simulator, scenario, detail, step_limit) -> dict:
    """The integrator's settings and counts after a run (SimulationResult's
    `integrator`)."""
    integrator = simulator.get_integrator()
    return {
        "scheme": scenario.simulator_config.integration_scheme,
        "accuracy": scenario.simulator_config.accuracy,
        "max_step_size": scenario.simulator_config.max_step_size,
        "detail": None if detail is None else list(detail),
        "use_error_control": scenario.simulator_config.use_error_control,
        "steps": integrator.get_num_steps_taken(),
        "derivative_evaluations": integrator.get_num_derivative_evaluations(),
        "step_size_shrinkages_from_error_control": (
            integrator.get_num_step_shrinkages_from_error_control()
        ),
        "largest_step_size": integrator.get_largest_step_size_taken(),
        "smallest_adapted_step_size": integrator.get_smallest_adapted_step_size_taken(),
        "isolation_limited_steps": step_limit.num_limited_steps(),
    }


def SimulateClosedLoop(
    closed_loop: ClosedLoop,
    *,
    duration: float | None = None,
    monitor=None,
    detail: tuple[float, float] | None = None,
    refine: bool = True,
) -> SimulationResult:
    """Simulates `closed_loop` from its scenario's initial conditions for
    `duration` (default the scenario's) with the scenario's SimulatorConfig.
    The Simulator's monitor is a `WitnessIsolationStepLimit` (witness zeros are
    searched by bisection; systems/event_driven/isolation.py), and
    `monitor(context)` is called after it at every step (e.g. to report
    progress). A monitor may stop the simulation (by returning
    `EventStatus.ReachedTermination`): the result then holds what was computed,
    with `complete` False and the monitor's message in `stopped`.
    `detail` = (seconds, max_step_size) caps the step size over the first
    seconds (the observer's transient) at max_step_size or the scenario's own
    max_step_size, whichever is smaller, so that the per-step log resolves it for
    figures. The metrics are `diagrams.analysis.AnalyzeRun(t, signals,
    integrals)`. For an event-driven robust controller, metrics has
    "observer_condition_violations" (see `ObserverConditionViolations`: every
    violation, each classified by `ObserverViolationKind`), and a warning is
    issued for the sustained ones (the brief ones at the law's velocity-error
    crossings are expected and only recorded). Past the condition, a run whose
    leaves of the sliding set the integration did not resolve is integrated
    again finer (`diagrams.past_condition.Refine`; with `refine` False it is
    only reported, with a warning): metrics then has
    "past_condition_refinement", and `integrator["accuracy"]` is the accuracy
    of the run returned."""
    scenario = closed_loop.scenario
    duration = scenario.duration if duration is None else duration
    RequireFinitePositive("duration", duration, what="a finite number of seconds > 0")

    def Simulate(accuracy: float):
        return _SimulateAt(
            closed_loop, accuracy, duration=duration, monitor=monitor, detail=detail
        )

    accuracy = scenario.simulator_config.accuracy
    result, unresolved = Simulate(accuracy)
    if unresolved:
        result = Refine(Simulate, result, unresolved, accuracy=accuracy, refine=refine)
    metrics = result.metrics
    sustained = SustainedViolations(metrics.get("observer_condition_violations", {}))
    if sustained:
        warnings.warn(
            "the disturbance violates the observer's condition |d delta_i/dt| "
            "<= mu2/2 for longer than the law's velocity-error crossings do "
            "(sustained: the observer loses the disturbance there): "
            + DescribeViolations(sustained),
            stacklevel=2,
        )
    return result


def _SimulateAt(closed_loop: ClosedLoop, accuracy: float, *, duration, monitor, detail):
    """`SimulateClosedLoop` of one integration at `accuracy` (the scenario's
    SimulatorConfig otherwise): (SimulationResult, the event-driven loop's
    unresolved leaves at the end, empty for other controllers)."""
    scenario = closed_loop.scenario
    simulator = Simulator(closed_loop.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    if accuracy != scenario.simulator_config.accuracy:
        simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    context = simulator.get_mutable_context()
    context.SetTime(scenario.simulator_config.start_time)
    # Witness functions are isolated in time to a tolerance set by the accuracy.
    context.SetAccuracy(accuracy)
    closed_loop.SetInitialConditions(context)
    start = time.perf_counter()
    stopped, step_limit = AdvanceInPhases(
        simulator,
        end=scenario.simulator_config.start_time + duration,
        max_step_size=scenario.simulator_config.max_step_size,
        detail=detail,
        monitor=monitor,
    )
    wall = time.perf_counter() - start
    stats = _IntegratorStatistics(simulator, scenario, detail, step_limit)
    stats["accuracy"] = accuracy
    t, signals = ReadLogs(closed_loop, context)
    integrals = ReadTrackingIntegrals(closed_loop, context)
    result = SimulationResult(
        t=t,
        signals=signals,
        metrics=AnalyzeRun(t, signals, integrals),
        integrator=stats,
        wall_seconds=wall,
        complete=stopped is None,
        stopped=stopped,
        integrals=integrals,
    )
    unresolved = ()
    if isinstance(closed_loop.controller, EventDrivenRobustLoop):
        loop = closed_loop.controller
        unresolved = loop.UnresolvedLeaves(loop.GetMyContextFromRoot(context))
    return result, unresolved
