"""The closed-loop scenario: everything a simulation of the paper's benchmark
needs, as a dataclass that loads from YAML (`LoadScenario`)."""

import copy
import dataclasses
import math
import warnings
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from diagrams.controller_variants import (
    CONTROLLER_NAMES,
    CONTROLLER_VARIANTS,
    PAPER_CONTROLLERS,
    ControllerFromName,
    ControllerVariant,
    ControllerVariantOf,
    PdLike,
    Robust,
    RobustContinuous,
    SampledRobust,
    SlidingMode,
)
from diagrams.yaml_checks import (
    CheckYamlMapping,
    DuplicateKeyError,
    MergeMappings,
    ScenarioError,
    TaggedDumper,
    TaggedMapping,
    UniqueKeyLoader,
)
from systems.actuator_model import ActuatorFaultParameters, ActuatorParameters
from systems.arguments import (
    IsFiniteNumber,
    RequireFinitePositive,
    RequireInstance,
    RequireNumberList,
)
from systems.event_driven.integration import (
    LOOSEST_SUPPORTED_ACCURACY,
    RefuseLooserThanSupported,
)
from systems.fixed_time_laws import (
    FixedTimeObserverParameters,
    FixedTimePDParameters,
    SlidingModeParameters,
)
from systems.reduced_model import MODES
from systems.reduced_model_factory import BASE_JOINTS, CheckModeAndBaseJoint
from systems.sensor_model import DelaySamples, SensorParameters

__all__ = [
    "PAPER_CASES",
    "TIME_RESOLUTION",
    "ExternalDisturbance",
    "DesiredTrajectory",
    "Scenario",
    "RealismOptions",
    "RealismSummary",
    "Revalidate",
    "ValidateScenario",
    "ScenarioError",
    "LoadScenario",
    "DumpScenario",
    "OverrideScenario",
    # Re-exported: a Scenario's field types and its mode checks.
    "Robust",
    "RobustContinuous",
    "SampledRobust",
    "PdLike",
    "SlidingMode",
    "CONTROLLER_NAMES",
    "PAPER_CONTROLLERS",
    "ControllerFromName",
    "ActuatorFaultParameters",
    "ActuatorParameters",
    "SensorParameters",
    "MODES",
    "BASE_JOINTS",
    "CheckModeAndBaseJoint",
]

# LOOSEST_SUPPORTED_ACCURACY (systems.event_driven.integration) is the loosest
# integrator accuracy the convergence study (python -m studies.convergence: 1e-3 to 1e-8
# against a 1e-9 reference) checks; a Scenario refuses a looser one for every
# controller. Looser ones silently give wrong physics: with the event-driven
# robust loop, accuracy 0.1 ends case 1 with |q_e| = 1.6 rad after torques of
# 17,000 N m (the converged solution: 93 N m).

# The paper's four initial conditions (Section 4.2); case 1 is Section 4.1's.
PAPER_CASES = {
    "case1": ([0.2, -0.3, 0.4], [0.04, 0.02, -0.03]),
    "case2": ([-0.3, 0.4, -0.2], [0.05, -0.03, 0.04]),
    "case3": ([-0.1, -0.2, 0.2], [-0.01, -0.02, 0.03]),
    "case4": ([0.4, -0.1, -0.3], [0.03, 0.04, -0.01]),
}


def _check_lists(owner: str, **lists) -> None:
    """Each of `lists` is a list of finite numbers, all of the same length."""
    _check_finite_list(owner, **lists)
    lengths = [len(values) for values in lists.values()]
    if len(set(lengths)) != 1:
        raise ValueError(
            f"{owner}.{', '.join(lists)} must have the same length, got {lengths}"
        )


def _check_finite_list(owner: str, **lists) -> None:
    for name, values in lists.items():
        RequireNumberList(f"{owner}.{name}", values)


@dataclasses.dataclass
class ExternalDisturbance:
    """The external disturbance d_i(t) = amplitude_i cos(frequency_i t) +
    offset_i on the reduced coordinates. The three lists have one entry per
    reduced coordinate, all of the same length."""

    # Whether d acts at all (true/false). False: d = 0 (the lists are still
    # checked). Default true, as in the paper's Section 4.
    enabled: bool = True
    # amplitude_i (N m), any finite numbers. Default [0.4, 0.2, 0.1]: Section 4.
    amplitude: list[float] = dataclasses.field(default_factory=lambda: [0.4, 0.2, 0.1])
    # frequency_i (rad/s), any finite numbers. Default [1.2, 0.8, 0.9]: Section 4.
    frequency: list[float] = dataclasses.field(default_factory=lambda: [1.2, 0.8, 0.9])
    # offset_i (N m), a constant bias, any finite numbers. Default
    # [0.1, 0.1, 0.1]: Section 4.
    offset: list[float] = dataclasses.field(default_factory=lambda: [0.1, 0.1, 0.1])

    def __post_init__(self):
        _check_lists(
            "ExternalDisturbance",
            amplitude=self.amplitude,
            frequency=self.frequency,
            offset=self.offset,
        )


@dataclasses.dataclass
class DesiredTrajectory:
    """The desired trajectory, one of two kinds (the lists have one entry per
    reduced coordinate, all of the same length):

    - a sinusoid, q_d,i(t) = offset_i + amplitude_i sin(frequency_i t +
      phase_i), with its exact derivatives v_d, a_d (all zero amplitudes: the
      constant offset; the defaults, all zero, are the paper's regulation to
      q_d = 0);
    - a rest-to-rest move (a capture manoeuvre), given by `goal`: q_d goes from
      `offset` at `move_start` to `goal` at `move_start + move_duration` along
      the smooth profile s(x) = 35 x^4 - 84 x^5 + 70 x^6 - 20 x^7 (zero
      velocity, acceleration and jerk at both ends), and stays there.
    """

    # offset_i (rad), the trajectory's mean, or the move's start; with all
    # amplitudes zero and no goal the trajectory is this constant. Any finite
    # numbers. Each of offset, amplitude, frequency and phase may be empty
    # (the defaults): zeros, one per reduced coordinate, so that the default
    # is the paper's regulation to q_d = 0 for any n.
    offset: list[float] = dataclasses.field(default_factory=list)
    # amplitude_i (rad), any finite numbers; default empty (no motion).
    amplitude: list[float] = dataclasses.field(default_factory=list)
    # frequency_i (rad/s), any finite numbers; default empty.
    frequency: list[float] = dataclasses.field(default_factory=list)
    # phase_i (rad), any finite numbers; default empty.
    phase: list[float] = dataclasses.field(default_factory=list)
    # The move's end configuration goal_i (rad), as many finite numbers as
    # offset; empty (the default): no move. A move needs all amplitudes zero.
    goal: list[float] = dataclasses.field(default_factory=list)
    # When the move starts (s, finite); default 0.
    move_start: float = 0.0
    # How long the move takes (s, finite, > 0); default 10 s.
    move_duration: float = 10.0

    def __post_init__(self):
        # Empty lists are zeros (so that a model of any size needs none).
        _check_finite_list(
            "DesiredTrajectory",
            offset=self.offset,
            amplitude=self.amplitude,
            frequency=self.frequency,
            phase=self.phase,
            goal=self.goal,
        )
        given = {
            name: getattr(self, name)
            for name in ("offset", "amplitude", "frequency", "phase", "goal")
            if len(getattr(self, name)) > 0
        }
        if len(given) > 1:
            _check_lists("DesiredTrajectory", **given)
        if self.goal:
            if not all(a == 0.0 for a in self.amplitude):
                raise ValueError(
                    f"DesiredTrajectory.goal={self.goal!r} (a move) and amplitude="
                    f"{self.amplitude!r} (a sinusoid) are both given; a desired "
                    "trajectory is one of the two (set the amplitudes to zero)"
                )
        if not IsFiniteNumber(self.move_start):
            raise ValueError(
                f"DesiredTrajectory.move_start={self.move_start!r} must be a finite "
                "number of seconds"
            )
        RequireFinitePositive(
            "DesiredTrajectory.move_duration",
            self.move_duration,
            what="a finite number of seconds > 0",
        )

    def size(self) -> int | None:
        """The number of components the lists give (None: all empty)."""
        names = ("offset", "amplitude", "frequency", "phase", "goal")
        sizes = {len(getattr(self, name)) for name in names} - {0}
        return sizes.pop() if sizes else None

    def is_move(self) -> bool:
        return bool(self.goal)

    def is_constant(self) -> bool:
        return not self.goal and all(a == 0.0 for a in self.amplitude)

    def Resized(self, size: int) -> "DesiredTrajectory":
        """This trajectory with offset, amplitude, frequency and phase of `size`
        entries each (an empty list read as zeros; goal is kept as given); a
        ValueError if the given lists have another size."""
        if self.size() not in (None, size):
            raise ValueError(
                f"the desired trajectory has {self.size()} components, the model "
                f"has {size} reduced coordinates"
            )
        names = ("offset", "amplitude", "frequency", "phase")
        return dataclasses.replace(
            self, **{name: list(getattr(self, name)) or [0.0] * size for name in names}
        )


def _default_simulator_config() -> SimulatorConfig:
    # RK3 at 1e-5 is the cheapest setting whose Section 4 metrics agree with the
    # tightest one to 0.1% (python -m studies.convergence).
    return SimulatorConfig(
        integration_scheme="runge_kutta3", accuracy=1e-5, max_step_size=0.1
    )


@dataclasses.dataclass
class Scenario:
    """A closed-loop simulation of the free flyer; every field is documented
    where it is declared. The defaults are the paper's Section 4.1 benchmark
    (case 1, the robust controller)."""

    # The plant's model file: the ACTUAL parameters the simulation integrates. A
    # name without a directory is a file in models/. Default: the paper's
    # actual values (Section 4).
    plant_model: str = "planar_free_flyer_actual.sdf"
    # The model file the controller and the observer use: the NOMINAL
    # parameters (same naming rule). Default: the paper's nominal
    # values (Section 4).
    controller_model: str = "planar_free_flyer_nominal.sdf"
    # How both model files' base joins the world, one of BASE_JOINTS: "planar"
    # (a PlanarJoint: base x, y and angle, the paper's benchmark) or "rpy" (an
    # RpyFloatingJoint: a base free in space, attitude as roll-pitch-yaw
    # angles). Default "planar".
    base_joint: str = "planar"
    # The reduction, one of MODES: "free_flying" (the paper's: base attitude
    # actuated, zero linear momentum; q = [base attitude, joints], base_joint
    # planar or rpy) or "free_floating" (base unactuated, zero linear and
    # angular momentum; q = the joints; needs base_joint "rpy"). Default
    # "free_flying".
    mode: str = "free_flying"
    # Free-floating only: the base pose [roll, pitch, yaw (rad), x, y, z (m)] at
    # t = 0, six finite numbers (the base pose is not part of q). Empty (the
    # default): the zero pose. Must be empty in the free-flying mode (there q0
    # holds the attitude and the centre of mass starts at the origin).
    base_pose0: list[float] = dataclasses.field(default_factory=list)
    # The controller, one of the variants (diagrams.controller_variants; in
    # YAML a tagged mapping): !Robust (30), fixed-time PD plus observer,
    # integrated exactly by the event-driven loop (its tolerances in
    # `event_driven`); !RobustContinuous (30) as plain continuous systems;
    # !SampledRobust, the sampled-data robust law (torque held for
    # `sampling_period`, implicit observer: what a flight computer runs);
    # !BoundedRobust, that law within the actuator limits below;
    # !PdLike (17), the nominal law alone; !SlidingMode (39)-(40), the
    # conventional comparison (!SampledSlidingMode sampled). Default Robust().
    controller: ControllerVariant = dataclasses.field(default_factory=Robust)
    # Gains and exponents of the fixed-time PD-like law (17), used by the three
    # robust controllers and PdLike (see FixedTimePDParameters). Default:
    # Section 4.1.
    fixed_time_pd: FixedTimePDParameters = dataclasses.field(
        default_factory=FixedTimePDParameters
    )
    # Gains mu1, mu2, gamma of the fixed-time observer (27), used by the three
    # robust controllers (see FixedTimeObserverParameters). Default: Section 4.1.
    observer: FixedTimeObserverParameters = dataclasses.field(
        default_factory=FixedTimeObserverParameters
    )
    # Gains of the sliding-mode controller (38)-(40), used by SlidingMode (see
    # SlidingModeParameters). Default: Section 4.1.
    sliding_mode: SlidingModeParameters = dataclasses.field(
        default_factory=SlidingModeParameters
    )
    # Initial reduced positions (rad), one per reduced coordinate, finite. The
    # free flyer starts with zero total linear momentum. Default: the paper's
    # case 1 (PAPER_CASES; the studies set q0 per run).
    q0: list[float] = dataclasses.field(default_factory=lambda: PAPER_CASES["case1"][0])
    # Initial reduced velocities (rad/s), as many as q0, finite. Default: the
    # paper's case 1 (the studies set v0 per run).
    v0: list[float] = dataclasses.field(default_factory=lambda: PAPER_CASES["case1"][1])
    # The external disturbance d(t) (see ExternalDisturbance). Default:
    # Section 4's.
    disturbance: ExternalDisturbance = dataclasses.field(
        default_factory=ExternalDisturbance
    )
    # The desired trajectory q_d(t) (see DesiredTrajectory). Default: q_d = 0,
    # the paper's regulation problem.
    desired: DesiredTrajectory = dataclasses.field(default_factory=DesiredTrajectory)
    # Actuator limits: torque_limit and rate_limit, per coordinate (see
    # ActuatorParameters, systems.actuator_model). Default: none (ideal).
    # Any realism option (actuator, sensor, fault) needs a sampled-data
    # controller (SampledRobust, BoundedRobust, SampledSlidingMode).
    actuator: ActuatorParameters = dataclasses.field(default_factory=ActuatorParameters)
    # Sensor noise, quantization and delay of the measured q, v (see
    # SensorParameters, systems.sensor_model). Default: none (ideal).
    sensor: SensorParameters = dataclasses.field(default_factory=SensorParameters)
    # Actuator faults: stuck, effectiveness, bias from start_time on (see
    # ActuatorFaultParameters, systems.actuator_model). Default: none.
    fault: ActuatorFaultParameters = dataclasses.field(
        default_factory=ActuatorFaultParameters
    )
    # Period (s) of the signal loggers, a finite number >= 0. 0 logs every
    # integrator step; a positive period also caps the step size. Default 0.
    logging_period: float = 0.0
    # Simulated time (s), a finite number > 0. Default 30 s, the horizon of
    # Section 4's runs.
    duration: float = 30.0
    # Drake's SimulatorConfig: integration_scheme (one of Drake's schemes),
    # accuracy (in (0, LOOSEST_SUPPORTED_ACCURACY]), max_step_size (s, > 0,
    # .inf for none), use_error_control, start_time (s), target_realtime_rate
    # (>= 0). Default: RK3 at accuracy 1e-5 with steps of at most 0.1 s, the
    # cheapest setting python -m studies.convergence finds agreeing with the
    # tightest to 0.1%.
    simulator_config: SimulatorConfig = dataclasses.field(
        default_factory=_default_simulator_config
    )

    def __post_init__(self):
        _CheckController(self.controller)
        for name, kind in (("fixed_time_pd", FixedTimePDParameters),
                           ("observer", FixedTimeObserverParameters),
                           ("sliding_mode", SlidingModeParameters),
                           ("disturbance", ExternalDisturbance),
                           ("desired", DesiredTrajectory),
                           ("actuator", ActuatorParameters),
                           ("sensor", SensorParameters),
                           ("fault", ActuatorFaultParameters),
                           ("simulator_config", SimulatorConfig)):  # fmt: skip
            RequireInstance(f"Scenario.{name}", getattr(self, name), kind)
        for name in ("plant_model", "controller_model", "base_joint", "mode"):
            RequireInstance(f"Scenario.{name}", getattr(self, name), str)
        CheckModeAndBaseJoint(self.mode, self.base_joint, owner="Scenario")
        _check_finite_list("Scenario", base_pose0=self.base_pose0)
        if self.mode == "free_floating":
            if len(self.base_pose0) not in (0, 6):
                raise ValueError(
                    f"Scenario.base_pose0={self.base_pose0!r} has "
                    f"{len(self.base_pose0)} entries; expected 6 [roll, pitch, yaw, "
                    "x, y, z] or none (the zero pose)"
                )
        elif self.base_pose0:
            raise ValueError(
                f"Scenario.base_pose0={self.base_pose0!r} is given in mode "
                f"{self.mode!r}; only the free-floating mode takes a base pose (in "
                "the free-flying mode q0 holds the base attitude)"
            )
        _check_finite_list("Scenario", q0=self.q0, v0=self.v0)
        if len(self.q0) != len(self.v0):
            raise ValueError(
                f"Scenario.q0 has {len(self.q0)} entries but v0 has {len(self.v0)}"
            )
        for name, low in (("logging_period", 0.0), ("duration", None)):
            value = getattr(self, name)
            if not IsFiniteNumber(value) or (
                value < 0.0 if low is not None else value <= 0.0
            ):
                bound = ">= 0" if low is not None else "> 0"
                raise ValueError(
                    f"Scenario.{name}={value!r} must be a finite number {bound}"
                )
        _CheckSimulatorConfig(self.simulator_config)
        _CheckTimeResolution(self)
        _CheckRealism(self)

    def WithController(self, controller) -> "Scenario":
        """This scenario with `controller`: a variant, or a name of
        CONTROLLER_NAMES, which keeps this scenario's own variant (its
        tolerances, its sampling period) if it is the one named and is that
        variant's defaults otherwise."""
        variant = ControllerVariantOf(controller)
        if isinstance(controller, str) and type(self.controller) is type(variant):
            variant = self.controller
        return dataclasses.replace(self, controller=variant)

    def IsIdealLoop(self) -> bool:
        """True when no actuator, sensor or fault option is set (the closed
        loop then has no system of them, as before they existed)."""
        return not RealismOptions(self)


def RealismOptions(scenario: "Scenario") -> list[str]:
    """The realism options `scenario` sets, as dotted names (e.g.
    "actuator.torque_limit", "sensor.delay"); empty for the ideal loop."""
    options = []
    for section in ("actuator", "sensor", "fault"):
        config = getattr(scenario, section)
        for field in dataclasses.fields(config):
            if field.name in ("seed", "start_time"):
                continue  # no option by itself
            value = getattr(config, field.name)
            if (value != 0.0) if field.name == "delay" else bool(value):
                options.append(f"{section}.{field.name}")
    return options


def RealismSummary(scenario: "Scenario") -> dict:
    """Which realism options are on (JSON-able): {"ideal": bool, "options":
    [dotted names], "actuator": bool, "sensor": bool, "fault": bool}."""
    options = RealismOptions(scenario)
    summary = {"ideal": not options, "options": options}
    for section in ("actuator", "sensor", "fault"):
        summary[section] = any(o.startswith(f"{section}.") for o in options)
    return summary


def _CheckController(controller) -> None:
    if isinstance(controller, str):
        raise TypeError(
            f"Scenario.controller={controller!r} is a name; the field is a variant "
            f"(e.g. ControllerFromName({controller!r}), or one of "
            f"{', '.join(variant.__name__ for variant in CONTROLLER_VARIANTS)})"
        )
    if not isinstance(controller, CONTROLLER_VARIANTS):
        raise TypeError(
            f"Scenario.controller must be one of the variants "
            f"{', '.join(variant.__name__ for variant in CONTROLLER_VARIANTS)}, got "
            f"{type(controller).__name__}"
        )


def _CheckRealism(scenario: "Scenario") -> None:
    """The realism options need the sampled-data robust controller (a flight
    computer samples; the other integrations are continuous-time); the delay
    is a whole number of sampling periods."""
    options = RealismOptions(scenario)
    if not options:
        return
    if not scenario.controller.sampled_data:
        raise ValueError(
            f"Scenario {', '.join(options)} (actuator, sensor and fault options act "
            "at the sampling instants) cannot be used with the controller "
            f"{type(scenario.controller).__name__} ({scenario.controller.name!r}); "
            "use a sampled-data one: sampled_robust, bounded_robust or "
            "sampled_sliding_mode"
        )
    try:
        DelaySamples(scenario.sensor.delay, scenario.controller.sampling_period)
    except ValueError as error:
        raise ValueError(f"Scenario.sensor.{error}") from None


def _CheckSimulatorConfig(config: SimulatorConfig) -> None:
    owner = "Scenario.simulator_config"
    schemes = GetIntegrationSchemes()
    if config.integration_scheme not in schemes:
        raise ValueError(
            f"{owner}.integration_scheme={config.integration_scheme!r} is not one "
            f"of Drake's integration schemes {schemes}"
        )
    accuracy = config.accuracy
    RequireFinitePositive(f"{owner}.accuracy", accuracy)
    RefuseLooserThanSupported(
        accuracy,
        what=f"{owner}.accuracy={accuracy!r}",
        study=" (python -m studies.convergence: accuracies 1e-3 to 1e-8 against a "
        "1e-9 reference)",
        consequence=" for every controller; a looser accuracy can silently give "
        f"wrong physics. Use an accuracy in (0, {LOOSEST_SUPPORTED_ACCURACY:g}]",
    )
    step = config.max_step_size
    # Infinity is Drake's "no limit"; NaN, zero and negative steps mean nothing.
    if not step > 0.0:
        raise ValueError(
            f"{owner}.max_step_size={step!r} must be a number > 0 (.inf: no limit)"
        )
    if not IsFiniteNumber(config.start_time):
        raise ValueError(
            f"{owner}.start_time={config.start_time!r} must be a finite number"
        )
    rate = config.target_realtime_rate
    if not (IsFiniteNumber(rate) and rate >= 0.0):
        raise ValueError(
            f"{owner}.target_realtime_rate={rate!r} must be a finite number >= 0 "
            "(0: as fast as possible)"
        )
    if not config.use_error_control:
        # Accepted as before, but nothing checks its results.
        warnings.warn(
            f"{owner}.use_error_control=False: fixed-step integration (steps of "
            f"max_step_size={step!r} s) is outside what the convergence study "
            "(python -m studies.convergence) supports; the accuracy of the results "
            "is unchecked",
            UserWarning,
            stacklevel=4,
        )


#: The finest time step a run needs, as a fraction of its shortest period (the
#: duration, max_step_size, the sampling and logging periods): the spacing of
#: the floats from start_time to the end must be at most this fine.
TIME_RESOLUTION = 1e-6


def _CheckTimeResolution(scenario: "Scenario") -> None:
    """Refuses a start_time at which the run's times cannot be told apart: the
    end start_time + duration must be finite and the floats there spaced at
    most TIME_RESOLUTION of the run's shortest period."""
    start = scenario.simulator_config.start_time
    end = start + scenario.duration
    periods = [scenario.duration, scenario.simulator_config.max_step_size]
    periods += [
        scenario.logging_period,
        getattr(scenario.controller, "sampling_period", 0),
    ]
    shortest = min(p for p in periods if 0.0 < p < math.inf)
    spacing = math.ulp(max(abs(start), abs(end)))
    if not math.isfinite(end) or spacing > TIME_RESOLUTION * shortest:
        raise ValueError(
            f"Scenario.simulator_config.start_time={start!r} s with duration="
            f"{scenario.duration!r} s: times there are {spacing:.3g} s apart, "
            f"coarser than {TIME_RESOLUTION:g} of the run's shortest period "
            f"({shortest:g} s); use a start_time of magnitude below "
            f"{_LargestStartTime(shortest):.3g} s (e.g. 0)"
        )


def _LargestStartTime(shortest: float) -> float:
    """A magnitude below which start_time keeps TIME_RESOLUTION of `shortest`."""
    return 2.0 ** math.floor(math.log2(TIME_RESOLUTION * shortest / 2**-52))


def Revalidate(value):
    """Rebuilds nested dataclasses so that every __post_init__ check runs (a YAML
    load fills the fields of default instances without running them)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        changes = {
            field.name: Revalidate(getattr(value, field.name))
            for field in dataclasses.fields(value)
            if field.init
        }
        return type(value)(**changes)
    return value


def ValidateScenario(scenario: Scenario) -> Scenario:
    """A validated copy of `scenario`: every check of the Scenario and of its
    nested parameters (simulator_config included) re-run, for a scenario whose
    fields may have been changed after it was built. Raises ValueError or
    TypeError naming the bad value."""
    RequireInstance("scenario", scenario, Scenario)
    # The copy shares nothing mutable with `scenario`, so what was checked is
    # what the caller simulates.
    return Revalidate(copy.deepcopy(scenario))


#: The keys a Scenario had before its controller variants held them.
_REPLACED_KEYS = {
    "robust_integration": "the controller's variant replaced it: controller: "
    "!Robust {} (was event_driven), !RobustContinuous {} (raw) or !SampledRobust "
    "{} (sampled_data)",
    "sampling_period": "it moved into the sampled-data controller: controller: "
    "!SampledRobust {sampling_period: 0.001}",
    "event_driven": "it moved into the robust controller: controller: !Robust "
    "{event_driven: {...}}",
}


def _CheckReplacedKeys(document) -> None:
    """Refuses the keys of a Scenario before its controller variants, and a
    controller given by its name, saying what replaced them."""
    if not isinstance(document, dict):
        return
    for key, replacement in _REPLACED_KEYS.items():
        if key in document:
            raise ScenarioError(f"{key}: no longer a Scenario key; {replacement}")
    controller = document.get("controller")
    if isinstance(controller, str):
        try:
            tag = type(ControllerFromName(controller)).__name__
        except ValueError as error:
            raise ScenarioError(f"controller: {error}") from None
        raise ScenarioError(
            f"controller: {controller!r} is a controller's name; in YAML the "
            f"controller is its tagged mapping, controller: !{tag} {{}}"
        )


def LoadScenario(*, filename: str | None = None, data: str | None = None) -> Scenario:
    """Loads a Scenario from a YAML file or string; missing keys keep their
    defaults, and every value is validated. Unknown or duplicate keys, a null
    section and values of the wrong type or out of range raise a ScenarioError
    naming the file (if any), the key and the value."""
    if (filename is None) == (data is None):
        raise ValueError("LoadScenario needs exactly one of filename= or data=")
    if filename is not None:
        try:
            text = Path(filename).read_text(encoding="utf-8")
        except UnicodeDecodeError as error:
            raise ScenarioError(f"{filename}: not UTF-8 text ({error})") from None
    else:
        # A stream, as yaml_load_typed also takes, is read whole.
        text = data.read() if hasattr(data, "read") else data
        RequireInstance("LoadScenario data", text, str)
    try:
        return _LoadScenarioText(text)
    except (ValueError, TypeError) as error:
        if filename is None:
            raise
        raise ScenarioError(f"{filename}: {error}") from error


def _LoadScenarioText(text: str) -> Scenario:
    try:
        document = yaml.load(text, Loader=UniqueKeyLoader)
    except DuplicateKeyError as error:
        raise ScenarioError(str(error)) from None
    except yaml.YAMLError as error:
        # One line (PyYAML's own message spans several, quoting the input).
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        parts = (getattr(error, "context", None), getattr(error, "problem", None))
        problem = ", ".join(part for part in parts if part)
        raise ScenarioError(f"invalid YAML{where}: {problem or error}") from None
    if document is None:
        raise ScenarioError("the document is empty, not a mapping of Scenario keys")
    _CheckReplacedKeys(document)
    CheckYamlMapping("", document, Scenario)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except (RuntimeError, AssertionError) as error:
        raise ScenarioError(str(error)) from error
    try:
        return Revalidate(scenario)
    except (ValueError, TypeError) as error:
        raise ScenarioError(str(error)) from error


def DumpScenario(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario)


def _TaggedController(value, base: TaggedMapping | None = None):
    """The controller override `value` as a TaggedMapping variant: a controller name
    (ControllerFromName), an untagged mapping (the keys of `base`'s variant,
    or of the first variant) or a tagged one; anything else is left for the
    checks to refuse."""
    if isinstance(value, str):
        try:
            return TaggedMapping(type(ControllerFromName(value)).__name__, {})
        except ValueError as error:
            raise ScenarioError(f"controller: {error}") from None
    if isinstance(value, dict):
        tag = CONTROLLER_VARIANTS[0].__name__ if base is None else base.tag
        return TaggedMapping(tag, value)
    return value


def OverrideScenario(base: Scenario, overrides: dict) -> Scenario:
    """`base` with `overrides` (a nested mapping of Scenario keys, as a YAML file
    holds them) applied: nested mappings are merged key by key (the controller's
    when it stays the same variant), lists are replaced whole; the controller
    may also be given by its name (CONTROLLER_NAMES: "pd_like" for
    `!PdLike {}`). The result is validated as LoadScenario validates a file,
    so a ScenarioError names an unknown key or a bad value by its dotted path."""
    RequireInstance("base", base, Scenario)
    if not isinstance(overrides, dict):
        raise ScenarioError(
            f"the overrides {overrides!r} are not a mapping of Scenario keys"
        )
    data = yaml.load(DumpScenario(base), Loader=UniqueKeyLoader)
    data["controller"] = _TaggedController(data["controller"])
    _CheckReplacedKeys({k: v for k, v in overrides.items() if k != "controller"})
    if "controller" in overrides:
        overrides = overrides | {
            "controller": _TaggedController(overrides["controller"], data["controller"])
        }
    CheckYamlMapping("", overrides, Scenario)
    data = MergeMappings(data, overrides)
    return LoadScenario(data=yaml.dump(data, Dumper=TaggedDumper, sort_keys=False))
