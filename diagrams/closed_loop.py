"""The closed loop of the paper's Section 4: the ACTUAL plant (a Drake
MultibodyPlant), the chosen controller built on the NOMINAL model, the external
disturbance, the desired trajectory, a lumped-disturbance monitor and loggers.

Torques reach the plant through its applied-generalized-force input: the base's
planar joint is multi-DoF and cannot carry a JointActuator, so one MatrixGain
maps the reduced torques [tau0, tau1, tau2] (+ the disturbance d) onto the
plant's generalized velocities (zero on the base translation).
"""

import dataclasses
import time
import warnings

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import (
    LogVectorOutput,
    MatrixGain,
    VectorLogSink,
)

from diagrams.composition import (
    AddReducedStateOutputs,
    AddReducedTorqueInput,
    ControllerTorqueOutput,
)
from diagrams.scenario import Scenario, ValidateScenario
from diagrams.sources import AddDesiredTrajectory, AddExternalDisturbance
from models import ResolveModelPath
from systems.arguments import RequireFinitePositive, RequireInstance
from systems.event_driven.robust_loop import (
    EventDrivenRobustLoop as HybridRobustFixedTimeController,
)
from systems.free_flying_plant import AddFreeFlyingPlant
from systems.lumped_disturbance import LumpedDisturbanceMonitor
from systems.plant_acceleration_model import PlantAccelerationModel
from systems.reduced_dynamics import ReducedDynamics
from systems.robust_controller import RobustFixedTimeController
from systems.sampled_robust_controller import SampledRobustFixedTimeController
from systems.tracking_controllers import FixedTimePDController, SlidingModeController
from systems.tracking_metrics import CalcSettlingTime, TrackingMetrics

#: Settling-time thresholds (rad) that SimulateClosedLoop reports, by name.
SETTLING_THRESHOLDS = {"1e-3": 1e-3, "1e-4": 1e-4}


@dataclasses.dataclass
class ClosedLoop:
    """Handles to the systems `AddClosedLoop` added (`diagram` once built)."""

    scenario: Scenario
    plant: MultibodyPlant
    actual: ReducedDynamics
    nominal: ReducedDynamics
    controller: object
    monitor: LumpedDisturbanceMonitor
    metrics: TrackingMetrics
    ports: dict[str, OutputPort]
    loggers: dict[str, VectorLogSink]
    diagram: Diagram | None = None

    def SetInitialConditions(self, root_context: Context) -> None:
        """Sets the plant to the scenario's reduced (q0, v0) with zero linear
        momentum and the observer (if any) to vhat_e(0) = v_e(0), deltahat(0) = 0."""
        scenario = self.scenario
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        self.actual.SetReducedState(plant_context, scenario.q0, scenario.v0)
        if scenario.controller == "robust":
            v_d0 = self.ports["v_d"].Eval(
                self.ports["v_d"].get_system().GetMyContextFromRoot(root_context)
            )
            self.controller.SetInitialEstimate(
                self.controller.GetMyMutableContextFromRoot(root_context),
                vhat_e=np.asarray(scenario.v0) - v_d0,
                deltahat=np.zeros(self.nominal.num_reduced()),
            )


def _check_sizes(scenario: Scenario, n: int, meaning: str) -> None:
    for name in ("q0", "v0"):
        size = len(getattr(scenario, name))
        if size != n:
            raise ValueError(
                f"Scenario.{name} has {size} entries; the controller model has n={n} "
                f"reduced coordinates {meaning}"
            )


def AddClosedLoop(builder: DiagramBuilder, scenario: Scenario) -> ClosedLoop:
    """Adds the closed loop of `scenario` to `builder`; returns the handles. The
    scenario is checked again (it may have been changed since it was built)."""
    scenario = ValidateScenario(RequireInstance("scenario", scenario, Scenario))
    actual_handles = AddFreeFlyingPlant(
        builder, sdf_path=ResolveModelPath(scenario.plant_model), name="plant"
    )
    plant = actual_handles.plant
    actual = ReducedDynamics(plant)
    nominal = ReducedDynamics.FromSdf(ResolveModelPath(scenario.controller_model))
    n = nominal.num_reduced()
    _check_sizes(scenario, n, "[base attitude, joint angles]")
    if actual.num_reduced() != n:
        raise ValueError(
            f"plant model {scenario.plant_model!r} has {actual.num_reduced()} reduced "
            f"coordinates, controller model {scenario.controller_model!r} has {n}"
        )

    # Plant state -> reduced q, v; plant acceleration -> reduced vdot.
    state = AddReducedStateOutputs(builder, plant=plant, reduced=actual)
    q_port, v_port = state.q, state.v
    acceleration_selector = np.zeros((n, plant.num_velocities()))
    acceleration_selector[np.arange(n), actual.reduced_velocity_indices()] = 1.0
    to_vdot = builder.AddNamedSystem("reduced_vdot", MatrixGain(acceleration_selector))
    builder.Connect(
        plant.get_generalized_acceleration_output_port(), to_vdot.get_input_port()
    )

    desired = AddDesiredTrajectory(
        builder,
        scenario.desired,
        size=n,
        start_time=scenario.simulator_config.start_time,
    )
    disturbance = AddExternalDisturbance(builder, scenario.disturbance, size=n)

    if scenario.controller == "robust" and scenario.robust_integration == "raw":
        controller = builder.AddSystem(
            RobustFixedTimeController(
                nominal=nominal,
                pd_parameters=scenario.fixed_time_pd,
                observer_parameters=scenario.observer,
            )
        )
    elif scenario.controller == "robust" and (
        scenario.robust_integration == "sampled_data"
    ):
        controller = builder.AddSystem(
            SampledRobustFixedTimeController(
                nominal=nominal,
                pd_parameters=scenario.fixed_time_pd,
                observer_parameters=scenario.observer,
                period=scenario.sampling_period,
            )
        )
    elif scenario.controller == "robust":
        controller = builder.AddSystem(
            HybridRobustFixedTimeController(
                nominal=nominal,
                pd_parameters=scenario.fixed_time_pd,
                observer_parameters=scenario.observer,
                integration=scenario.event_driven,
            )
        )
        plant_model = builder.AddSystem(
            PlantAccelerationModel(
                plant_dynamics=actual, time_step=scenario.event_driven.rate_time_step
            )
        )
        for name, port in (
            ("q", q_port),
            ("v", v_port),
            ("d", disturbance.d),
            ("d_rate", disturbance.d_rate),
            ("vdot", to_vdot.get_output_port()),
        ):
            builder.Connect(port, plant_model.GetInputPort(name))
        builder.Connect(desired.j_d, controller.GetInputPort("j_d"))
        for name in ("acceleration_model", "acceleration_model_rate"):
            builder.Connect(
                plant_model.GetOutputPort(name), controller.GetInputPort(name)
            )
    elif scenario.controller == "pd_like":
        controller = builder.AddSystem(
            FixedTimePDController(nominal=nominal, parameters=scenario.fixed_time_pd)
        )
    else:
        controller = builder.AddSystem(
            SlidingModeController(nominal=nominal, parameters=scenario.sliding_mode)
        )
    tau_port = ControllerTorqueOutput(controller)
    for name, port in (
        ("q", q_port),
        ("v", v_port),
        ("q_d", desired.q_d),
        ("v_d", desired.v_d),
        ("a_d", desired.a_d),
    ):
        builder.Connect(port, controller.GetInputPort(name))

    # tau_c + d -> the plant's generalized forces.
    torque = AddReducedTorqueInput(
        builder, plant=plant, reduced=actual, external_torque=True
    )
    builder.Connect(tau_port, torque.tau)
    builder.Connect(disturbance.d, torque.external_torque)

    monitor = builder.AddSystem(LumpedDisturbanceMonitor(nominal=nominal))
    for name, port in (
        ("q", q_port),
        ("v", v_port),
        ("vdot", to_vdot.get_output_port()),
        ("tau", tau_port),
    ):
        builder.Connect(port, monitor.GetInputPort(name))

    metrics = builder.AddSystem(
        TrackingMetrics(size=n, start_time=scenario.simulator_config.start_time)
    )
    for name, port in (("q", q_port), ("v", v_port), ("q_d", desired.q_d),
                       ("v_d", desired.v_d)):  # fmt: skip
        builder.Connect(port, metrics.GetInputPort(name))

    ports = {
        "q": q_port,
        "v": v_port,
        "q_d": desired.q_d,
        "v_d": desired.v_d,
        "a_d": desired.a_d,
        "tau": tau_port,
        "d": disturbance.d,
        "delta": monitor.GetOutputPort("delta"),
    }
    if scenario.controller == "robust":
        for name in ("deltahat", "vhat_e"):
            ports[name] = controller.GetOutputPort(name)
        if scenario.robust_integration == "event_driven":
            for name in ("observer_sliding", "arrived", "observer_condition"):
                ports[name] = controller.GetOutputPort(name)
    loggers = {}
    for name, port in ports.items():
        if name == "a_d":
            continue
        loggers[name] = LogVectorOutput(port, builder, scenario.logging_period)
        loggers[name].set_name(f"{name}_logger")
    return ClosedLoop(
        scenario=scenario,
        plant=plant,
        actual=actual,
        nominal=nominal,
        controller=controller,
        monitor=monitor,
        metrics=metrics,
        ports=ports,
        loggers=loggers,
    )


def MakeClosedLoop(scenario: Scenario) -> ClosedLoop:
    """Builds the closed-loop Diagram of `scenario`; returns it with handles."""
    builder = DiagramBuilder()
    closed_loop = AddClosedLoop(builder, scenario)
    closed_loop.diagram = builder.Build()
    closed_loop.diagram.set_name(f"closed_loop_{closed_loop.scenario.controller}")
    return closed_loop


@dataclasses.dataclass
class SimulationResult:
    """Logged signals (rows: samples, one per integrator step unless the scenario
    sets a logging period), the metrics of `TrackingMetrics` at the end,
    integrator statistics, and the wall time of the simulation."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    metrics: dict
    integrator: dict
    wall_seconds: float
    #: False if the monitor stopped the simulation early (`stopped` says why).
    complete: bool = True
    stopped: str | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


def _Crossing(t: np.ndarray, excess: np.ndarray, k: int, k1: int) -> float:
    """Where `excess` crosses zero between samples k and k1 (linearly)."""
    if excess[k] == excess[k1]:
        return float(t[k])
    return float(t[k] + (t[k1] - t[k]) * excess[k] / (excess[k] - excess[k1]))


def ObserverConditionViolations(t: np.ndarray, ratio: np.ndarray) -> dict:
    """Where the logged `observer_condition` (|d delta_i / dt| / (mu2 / 2) on the
    motion with coordinate i sliding) exceeds 1, per coordinate i (a key "i" only
    for coordinates that violate it): "intervals" [[start, end], ...] (s, the
    crossings of 1 interpolated linearly between the logged steps), their
    "total_time" and the "peak_ratio" over the logged steps."""
    violations = {}
    for i in range(ratio.shape[1]):
        excess = ratio[:, i] - 1.0
        above = excess > 0.0
        if not above.any():
            continue
        edges = np.flatnonzero(np.diff(above.astype(int)))
        starts = ([0] if above[0] else []) + [k + 1 for k in edges if above[k + 1]]
        ends = [k for k in edges if above[k]] + ([len(t) - 1] if above[-1] else [])
        intervals = [
            [_Crossing(t, excess, a - 1, a) if a > 0 else float(t[0]),
             _Crossing(t, excess, b, b + 1) if b < len(t) - 1 else float(t[-1])]
            for a, b in zip(starts, ends, strict=True)
        ]  # fmt: skip
        violations[str(i)] = {
            "intervals": intervals,
            "total_time": float(sum(end - start for start, end in intervals)),
            "peak_ratio": float(ratio[above, i].max()),
        }
    return violations


def SimulateClosedLoop(
    closed_loop: ClosedLoop,
    *,
    duration: float | None = None,
    monitor=None,
    detail: tuple[float, float] | None = None,
) -> SimulationResult:
    """Simulates `closed_loop` from its scenario's initial conditions for
    `duration` (default the scenario's) with the scenario's SimulatorConfig.
    `monitor(context)` is called after every step (e.g. to report progress).
    A monitor may stop the simulation (by returning
    `EventStatus.ReachedTermination`): the result then holds what was computed,
    with `complete` False and the monitor's message in `stopped`.
    `detail` = (seconds, max_step_size) caps the step size over the first
    seconds (the observer's transient) at max_step_size or the scenario's own
    max_step_size, whichever is smaller, so that the per-step log resolves it for
    figures. For an event-driven robust controller, metrics has
    "observer_condition_violations" (see `ObserverConditionViolations`), and a
    warning is issued when it is not empty."""
    scenario = closed_loop.scenario
    duration = scenario.duration if duration is None else duration
    RequireFinitePositive("duration", duration, what="a finite number of seconds > 0")
    simulator = Simulator(closed_loop.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    context = simulator.get_mutable_context()
    context.SetTime(scenario.simulator_config.start_time)
    # Witness functions are isolated in time to a tolerance set by the accuracy.
    context.SetAccuracy(scenario.simulator_config.accuracy)
    closed_loop.SetInitialConditions(context)
    if monitor is not None:
        simulator.set_monitor(monitor)
    start = time.perf_counter()
    simulator.Initialize()
    end = scenario.simulator_config.start_time + duration
    max_step_size = scenario.simulator_config.max_step_size
    phases = [(end, max_step_size)]
    if detail is not None:
        seconds, detail_step = detail
        phases.insert(0, (min(end, scenario.simulator_config.start_time + seconds),
                          min(detail_step, max_step_size)))  # fmt: skip
    stopped = None
    for target, phase_step in phases:
        if target <= context.get_time():
            continue
        simulator.get_mutable_integrator().set_maximum_step_size(phase_step)
        status = simulator.AdvanceTo(target)
        if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
            stopped = status.message()
            break
        if not status.succeeded():
            raise RuntimeError(f"simulation stopped early: {status.FormatMessage()}")
    wall = time.perf_counter() - start
    integrator = simulator.get_integrator()
    stats = {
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
    }
    signals = {}
    t = None
    for name, logger in closed_loop.loggers.items():
        log = logger.FindLog(context)
        t = log.sample_times().copy() if t is None else t
        signals[name] = log.data().T.copy()
    metrics_context = closed_loop.metrics.GetMyContextFromRoot(context)
    metrics = {
        key: value.tolist()
        for key, value in closed_loop.metrics.GetIntegrals(metrics_context).items()
    }
    q_e, v_e = signals["q"] - signals["q_d"], signals["v"] - signals["v_d"]
    for label, threshold in SETTLING_THRESHOLDS.items():
        metrics[f"settling_time_{label}"] = CalcSettlingTime(t, q_e, v_e, threshold)
    metrics["final_abs_q_error"] = np.abs(q_e[-1]).tolist()
    metrics["max_abs_tau"] = np.abs(signals["tau"]).max(axis=0).tolist()
    if "observer_condition" in signals:
        violations = ObserverConditionViolations(t, signals["observer_condition"])
        metrics["observer_condition_violations"] = violations
        if violations:
            warnings.warn(
                "the disturbance violates the observer's condition |d delta_i/dt| "
                "<= mu2/2 (no sliding there): "
                + "; ".join(
                    f"q{i} for {v['total_time']:.6g} s, peak "
                    f"{v['peak_ratio']:.4g} x mu2/2"
                    for i, v in violations.items()
                ),  # fmt: skip
                stacklevel=2,
            )
    return SimulationResult(
        t=t,
        signals=signals,
        metrics=metrics,
        integrator=stats,
        wall_seconds=wall,
        complete=stopped is None,
        stopped=stopped,
    )
