"""The closed loop's controller variants: one dataclass per controller, the
type of `Scenario.controller` (a YAML tag each, `!Robust`, `!PdLike`, ...).

=====================  ====================  ==================================
name (--controller)    variant               system `AddController` builds
=====================  ====================  ==================================
"robust"               `Robust`              EventDrivenRobustLoop, (30)
                                             integrated exactly (+ the
                                             PlantAccelerationModel it reads)
"robust_continuous"    `RobustContinuous`    RobustFixedTimeController, (30)
                                             as a plain right-hand side
"sampled_robust"       `SampledRobust`       SampledRobustFixedTimeController:
                                             torque held, implicit observer
"bounded_robust"       `BoundedRobust`       BoundedRobustFixedTimeController:
                                             (30) bounded, rate-limited,
                                             anti-windup, stuck detection
"pd_like"              `PdLike`              FixedTimePDController, law (17)
"sliding_mode"         `SlidingMode`         SlidingModeController, (38)-(40)
"sampled_sliding_mode" `SampledSlidingMode`  SlidingModeController + a
                                             ZeroOrderHold: (38)-(40) sampled
=====================  ====================  ==================================

The sampled-data variants (`sampled_data`: SampledRobust, BoundedRobust,
SampledSlidingMode) are the ones the realism options (actuator, sensor, fault
models) run with.

A variant holds what only its controller uses (the event-driven tolerances,
the sampling period); the gains stay in the Scenario's shared blocks
(`fixed_time_pd`, `observer`, `sliding_mode`), since one scenario is run with
several controllers. Each variant says what it needs of the desired
trajectory: `desired_derivatives` (2: q_d, v_d, a_d; 3: also the jerk j_d) and
`continuous_derivatives` (the derivatives of q_d that must be continuous), and
names itself for messages (`label`). `name` is its one name on command lines,
in run names and in the documentation; `ControllerFromName` reads it.
"""

import dataclasses
from typing import ClassVar

from systems.arguments import (
    RequireFinitePositive,
    RequireInstance,
    ValidatedArgument,
)
from systems.bounded_robust_controller import BoundedRobustDesign
from systems.event_driven.integration import EventDrivenIntegration

__all__ = [
    "Robust",
    "RobustContinuous",
    "SampledRobust",
    "BoundedRobust",
    "PdLike",
    "SlidingMode",
    "SampledSlidingMode",
    "ControllerVariant",
    "CONTROLLER_VARIANTS",
    "CONTROLLER_NAMES",
    "PAPER_CONTROLLERS",
    "ControllerFromName",
    "ControllerVariantOf",
]


@dataclasses.dataclass
class Robust:
    """The robust law (30), (17) plus the fixed-time observer (27), integrated
    exactly, mode by mode, by the event-driven loop (it reads the simulated
    plant's acceleration model): exact and cheap, the paper's proposal."""

    name: ClassVar[str] = "robust"
    label: ClassVar[str] = (
        "the exact event-driven robust loop (30) (Robust, EventDrivenRobustLoop)"
    )
    # Its sliding observer components are solved for (deltahat_S = delta_S),
    # the observer's solution only where delta, hence a_d, is continuous; the
    # exit test differentiates delta along the flow, with j_d.
    desired_derivatives: ClassVar[int] = 3
    continuous_derivatives: ClassVar[int] = 2
    has_observer: ClassVar[bool] = True
    sampled_data: ClassVar[bool] = False

    # Tolerances of the event-driven integration (see EventDrivenIntegration
    # for each one's unit and meaning). Default: far below the studies' error
    # levels.
    event_driven: EventDrivenIntegration = dataclasses.field(
        default_factory=EventDrivenIntegration
    )

    def __post_init__(self):
        RequireInstance(
            "Robust.event_driven", self.event_driven, EventDrivenIntegration
        )


@dataclasses.dataclass
class RobustContinuous:
    """The robust law (30) as plain continuous systems, its right-hand side left
    to the integrator (whose error control chatters on the observer's sliding
    set: a reference, not a loop to simulate long)."""

    name: ClassVar[str] = "robust_continuous"
    label: ClassVar[str] = (
        "the continuous robust controller (30) (RobustContinuous, "
        "RobustFixedTimeController)"
    )
    # The observer absorbs a jump of a_d (a jump of the lumped disturbance) and
    # converges again in fixed time.
    desired_derivatives: ClassVar[int] = 2
    continuous_derivatives: ClassVar[int] = 1
    has_observer: ClassVar[bool] = True
    sampled_data: ClassVar[bool] = False


@dataclasses.dataclass
class SampledRobust:
    """The sampled-data robust law: torque held for `sampling_period`, the
    observer integrated implicitly; what a flight computer runs."""

    name: ClassVar[str] = "sampled_robust"
    label: ClassVar[str] = (
        "the sampled-data robust controller (30) (SampledRobust, "
        "SampledRobustFixedTimeController)"
    )
    desired_derivatives: ClassVar[int] = 2
    continuous_derivatives: ClassVar[int] = 1
    has_observer: ClassVar[bool] = True
    # Sampled at the flight computer's rate: the realism options (actuator,
    # sensor, fault models) act at its sampling instants.
    sampled_data: ClassVar[bool] = True

    # Sampling period (s), a finite number > 0. Default 1e-3 s (1 kHz).
    sampling_period: float = 1e-3

    def __post_init__(self):
        RequireFinitePositive("SampledRobust.sampling_period", self.sampling_period)


@dataclasses.dataclass
class BoundedRobust:
    """The sampled-data robust law made for real actuators: bounded by the
    scenario's torque limits, rate-limited by its rate limits, its observer
    driven by the torque the actuator applies (anti-windup), a stuck actuator
    detected (systems.bounded_robust_controller). Sampled data, like
    SampledRobust (the realism options apply to it), but not a subclass of it:
    a Scenario's YAML names each variant by its own tag. Without limits or
    faults it is (30), sample for sample."""

    name: ClassVar[str] = "bounded_robust"
    label: ClassVar[str] = (
        "the bounded robust controller (BoundedRobust, "
        "BoundedRobustFixedTimeController)"
    )
    desired_derivatives: ClassVar[int] = 2
    continuous_derivatives: ClassVar[int] = 1
    has_observer: ClassVar[bool] = True
    sampled_data: ClassVar[bool] = True

    # Sampling period (s), a finite number > 0. Default 1e-3 s (1 kHz).
    sampling_period: float = 1e-3
    # The design settings (see BoundedRobustDesign); the limits are the
    # scenario's actuator limits. Default: docs/bounded_robust.md's.
    design: BoundedRobustDesign = dataclasses.field(default_factory=BoundedRobustDesign)

    def __post_init__(self):
        RequireFinitePositive("BoundedRobust.sampling_period", self.sampling_period)
        self.design = ValidatedArgument(
            "BoundedRobust.design", self.design, BoundedRobustDesign
        )


@dataclasses.dataclass
class PdLike:
    """The nominal fixed-time PD-like law (17) alone."""

    name: ClassVar[str] = "pd_like"
    label: ClassVar[str] = "the PD-like controller (17) (PdLike)"
    # a_d enters the computed torque: it must be bounded (v_d continuous).
    desired_derivatives: ClassVar[int] = 2
    continuous_derivatives: ClassVar[int] = 1
    has_observer: ClassVar[bool] = False
    sampled_data: ClassVar[bool] = False


@dataclasses.dataclass
class SlidingMode:
    """The conventional sliding-mode comparison (38)-(40)."""

    name: ClassVar[str] = "sliding_mode"
    label: ClassVar[str] = "the sliding-mode controller (38)-(40) (SlidingMode)"
    desired_derivatives: ClassVar[int] = 2
    continuous_derivatives: ClassVar[int] = 1
    has_observer: ClassVar[bool] = False
    sampled_data: ClassVar[bool] = False


@dataclasses.dataclass
class SampledSlidingMode:
    """The sliding mode (38)-(40) sampled like the sampled-data robust law: its
    torque computed from the sampled measurement and held for
    `sampling_period` (a ZeroOrderHold), so that it runs with the same
    actuator, sensor and fault models (the Monte Carlo study's baseline)."""

    name: ClassVar[str] = "sampled_sliding_mode"
    label: ClassVar[str] = (
        "the sampled-data sliding-mode controller (38)-(40) (SampledSlidingMode)"
    )
    desired_derivatives: ClassVar[int] = 2
    continuous_derivatives: ClassVar[int] = 1
    has_observer: ClassVar[bool] = False
    sampled_data: ClassVar[bool] = True

    # Sampling period (s), a finite number > 0. Default 1e-3 s (1 kHz).
    sampling_period: float = 1e-3

    def __post_init__(self):
        RequireFinitePositive(
            "SampledSlidingMode.sampling_period", self.sampling_period
        )


#: The type of Scenario.controller (the first member is the default, which
#: YAML writes untagged).
ControllerVariant = (
    Robust
    | RobustContinuous
    | SampledRobust
    | BoundedRobust
    | PdLike
    | SlidingMode
    | SampledSlidingMode
)
#: The variant classes, in ControllerVariant's order.
CONTROLLER_VARIANTS = (
    Robust, RobustContinuous, SampledRobust, BoundedRobust, PdLike, SlidingMode,
    SampledSlidingMode,
)  # fmt: skip
#: Their names, the one vocabulary of command lines and run names.
CONTROLLER_NAMES = tuple(variant.name for variant in CONTROLLER_VARIANTS)

#: The three laws the paper compares (Section 4), by name.
PAPER_CONTROLLERS = tuple(variant.name for variant in (Robust, PdLike, SlidingMode))


def ControllerFromName(name: str) -> ControllerVariant:
    """The variant called `name` (one of CONTROLLER_NAMES), with its defaults."""
    for variant in CONTROLLER_VARIANTS:
        if name == variant.name:
            return variant()
    raise ValueError(
        f"controller {name!r} is not one of the controller names "
        f"{', '.join(CONTROLLER_NAMES)}"
    )


def ControllerVariantOf(controller) -> ControllerVariant:
    """`controller` if it is a variant, else the variant it names (a string of
    CONTROLLER_NAMES, with the variant's defaults)."""
    if isinstance(controller, CONTROLLER_VARIANTS):
        return controller
    if isinstance(controller, str):
        return ControllerFromName(controller)
    raise TypeError(
        f"controller={controller!r} is neither a controller variant ("
        f"{', '.join(variant.__name__ for variant in CONTROLLER_VARIANTS)}) nor "
        f"one of the names {', '.join(CONTROLLER_NAMES)}"
    )
