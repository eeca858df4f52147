"""The paper's exogenous signals from Drake's own source systems."""

import dataclasses
import math

import numpy as np
from pydrake.polynomial import Polynomial
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    Integrator,
    MatrixGain,
    Multiplexer,
    Sine,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial, Trajectory

from diagrams.scenario import DesiredTrajectory, ExternalDisturbance

__all__ = [
    "DesiredTrajectoryPorts",
    "DisturbancePorts",
    "AddExternalDisturbance",
    "AddDesiredTrajectory",
    "MoveProfile",
    "CONTINUITY_TOLERANCE",
    "CheckDesiredTrajectory",
    "HeldTrajectory",
    "AddDesiredTrajectorySource",
]


@dataclasses.dataclass
class DesiredTrajectoryPorts:
    """Output ports of the desired trajectory and its first three derivatives
    (`j_d` None where no controller needs it: `AddDesiredTrajectorySource` of
    order 2)."""

    q_d: OutputPort
    v_d: OutputPort
    a_d: OutputPort
    j_d: OutputPort | None


@dataclasses.dataclass
class DisturbancePorts:
    """Output ports of the external disturbance and its time derivative."""

    d: OutputPort
    d_rate: OutputPort


def AddExternalDisturbance(
    builder: DiagramBuilder, config: ExternalDisturbance, *, size: int
) -> DisturbancePorts:
    """Adds d(t) = amplitude cos(frequency t) + offset (a Sine with phase pi/2 plus
    a constant, summed by an Adder) and its exact rate (the Sine's derivative
    output); returns both ports. Disabled: zeros."""
    if len(config.amplitude) != size:
        raise ValueError(
            f"the disturbance has {len(config.amplitude)} components, the model "
            f"has {size} reduced coordinates"
        )
    if not config.enabled:
        zero = builder.AddNamedSystem(
            "external_disturbance", ConstantVectorSource(np.zeros(size))
        )
        return DisturbancePorts(zero.get_output_port(), zero.get_output_port())
    cosine = builder.AddNamedSystem(
        "external_disturbance_cosine",
        Sine(
            np.array(config.amplitude, float),
            np.array(config.frequency, float),
            np.full(size, math.pi / 2),
        ),
    )
    offset = builder.AddNamedSystem(
        "external_disturbance_offset",
        ConstantVectorSource(np.array(config.offset, float)),
    )
    adder = builder.AddNamedSystem("external_disturbance", Adder(2, size))
    builder.Connect(cosine.GetOutputPort("y0"), adder.get_input_port(0))
    builder.Connect(offset.get_output_port(), adder.get_input_port(1))
    return DisturbancePorts(adder.get_output_port(), cosine.GetOutputPort("y1"))


def AddDesiredTrajectory(
    builder: DiagramBuilder,
    config: DesiredTrajectory,
    *,
    size: int,
    start_time: float = 0.0,
    filter_rate: float = 10.0,
) -> DesiredTrajectoryPorts:
    """Adds q_d(t) = offset + amplitude sin(frequency t + phase) with its
    derivatives v_d, a_d and the jerk j_d; constant sources when it is constant.
    Returns the ports.

    A moving q_d is integrated with the plant (two Integrators holding q_d -
    offset and v_d, started on the sinusoid at `start_time`), driven by

        a_d = a_s - w^2 (q_d - q_s) - 2 w (v_d - v_s),   w = filter_rate,

    with (q_s, v_s, a_s) the analytic sinusoid (Drake's Sine). Its exact solution
    is the sinusoid itself; numerically the feedback holds it there to the
    integrator's truncation error (as the plant follows q_d). Why not the
    sinusoid itself: the plant integrates vdot = a_d + u with the same stages as
    q_d, so the tracking error q - q_d is integrated as its own error system;
    after the fixed-time law's arrival that is e'' = u(e, e') from e = 0, and
    the error stays zero to round-off (the exact solution), where against the
    analytic sinusoid it would be the integrator's truncation error of the
    trajectory (~1e-8 rad at accuracy 1e-5)."""
    config = config.Resized(size)
    offset = builder.AddNamedSystem(
        "desired_offset", ConstantVectorSource(np.array(config.offset, float))
    )
    if config.is_constant():
        zeros = builder.AddNamedSystem(
            "desired_rates", ConstantVectorSource(np.zeros(size))
        )
        rates = zeros.get_output_port()
        return DesiredTrajectoryPorts(offset.get_output_port(), rates, rates, rates)
    if config.is_move():
        return _AddDesiredMove(
            builder, config, size=size, start_time=start_time, filter_rate=filter_rate
        )
    amplitude, frequency, phase = (
        np.array(values, float)
        for values in (config.amplitude, config.frequency, config.phase)
    )
    sine = builder.AddNamedSystem("desired_sine", Sine(amplitude, frequency, phase))
    angle = frequency * start_time + phase
    p = builder.AddNamedSystem("desired_oscillation", Integrator(size))
    p.set_default_integral_value(amplitude * np.sin(angle))
    w = builder.AddNamedSystem("desired_velocity", Integrator(size))
    w.set_default_integral_value(amplitude * frequency * np.cos(angle))
    acceleration = _AddFilteredAcceleration(
        builder, size, filter_rate, p, w,
        [sine.GetOutputPort(name) for name in ("y0", "y1", "y2")],
    )  # fmt: skip
    jerk = _AddDesiredJerk(builder, size, filter_rate, frequency,
                           [w.get_output_port(), sine.GetOutputPort("y1"),
                            acceleration.get_output_port(),
                            sine.GetOutputPort("y2")])  # fmt: skip
    q_d = builder.AddNamedSystem("desired_position", Adder(2, size))
    builder.Connect(offset.get_output_port(), q_d.get_input_port(0))
    builder.Connect(p.get_output_port(), q_d.get_input_port(1))
    return DesiredTrajectoryPorts(
        q_d.get_output_port(),
        w.get_output_port(),
        acceleration.get_output_port(),
        jerk.get_output_port(),
    )


def _AddDesiredJerk(
    builder: DiagramBuilder, size: int, filter_rate: float, frequency, inputs: list
):
    """The jerk j_d of the filtered sinusoid, a MatrixGain of `inputs`
    [w, v_s, a_d, a_s] (the derivative of the filter's a_d)."""
    rate, square = filter_rate * np.eye(size), filter_rate**2 * np.eye(size)
    jerk_inputs = builder.AddNamedSystem("desired_jerk_inputs", Multiplexer([size] * 4))
    jerk = builder.AddNamedSystem(
        "desired_jerk",
        MatrixGain(np.hstack([-square, square - np.diag(np.square(frequency)),
                              -2 * rate, 2 * rate])),
    )  # fmt: skip
    for k, port in enumerate(inputs):
        builder.Connect(port, jerk_inputs.get_input_port(k))
    builder.Connect(jerk_inputs.get_output_port(), jerk.get_input_port())
    return jerk


def _AddFilteredAcceleration(
    builder: DiagramBuilder, size: int, filter_rate: float, position, velocity,
    reference: list,
):  # fmt: skip
    """The filter both moving trajectories integrate: a_d = a_s - w^2 (position
    - q_s) - 2 w (velocity - v_s) (a Multiplexer and a MatrixGain
    "desired_acceleration"), with `position`' = `velocity` (Integrators) and
    `velocity`' = a_d; `reference` = the exact [q_s, v_s, a_s] ports. Returns
    the MatrixGain."""
    eye = np.eye(size)
    rate, square = filter_rate * eye, filter_rate**2 * eye
    inputs = builder.AddNamedSystem(
        "desired_acceleration_inputs", Multiplexer([size] * 5)
    )
    acceleration = builder.AddNamedSystem(
        "desired_acceleration",
        MatrixGain(np.hstack([-square, -2 * rate, square, 2 * rate, eye])),
    )
    ports = [position.get_output_port(), velocity.get_output_port(), *reference]
    for k, port in enumerate(ports):
        builder.Connect(port, inputs.get_input_port(k))
    builder.Connect(inputs.get_output_port(), acceleration.get_input_port())
    builder.Connect(velocity.get_output_port(), position.get_input_port())
    builder.Connect(acceleration.get_output_port(), velocity.get_input_port())
    return acceleration


def MoveProfile(config: DesiredTrajectory) -> PiecewisePolynomial:
    """The rest-to-rest move of `config` (offset -> goal over [move_start,
    move_start + move_duration], s(x) = 35 x^4 - 84 x^5 + 70 x^6 - 20 x^7) as a
    PiecewisePolynomial; Drake holds its end values (and zero derivatives)
    outside the interval."""
    start, goal = np.array(config.offset, float), np.array(config.goal, float)
    t0, duration = config.move_start, config.move_duration
    # Coefficients of s in powers of x = (t - t0) / T, then of (t - t0).
    s = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])
    powers = s / duration ** np.arange(8)
    coefficients = np.zeros((len(start), 8))
    coefficients[:, 0] = start
    coefficients += np.outer(goal - start, powers)
    # Drake's segment polynomials are in the local time t - t0. A constant
    # segment after the move makes its derivatives there exactly zero (the
    # septic's, evaluated at its end, are round-off).
    move = np.array([[Polynomial(row)] for row in coefficients], dtype=object)
    rest = np.array([[Polynomial([value])] for value in goal], dtype=object)
    end = t0 + duration
    return PiecewisePolynomial([move, rest], [t0, end, end + max(1e9, abs(end))])


def _AddDesiredMove(
    builder: DiagramBuilder,
    config: DesiredTrajectory,
    *,
    size: int,
    start_time: float,
    filter_rate: float,
) -> DesiredTrajectoryPorts:
    """The move's q_d, integrated with the plant like the sinusoid's: a_d =
    a_s - w^2 (q_d - q_s) - 2 w (v_d - v_s), j_d = j_s - w^2 (v_d - v_s)
    - 2 w (a_d - a_s), with (q_s, v_s, a_s, j_s) the profile's exact values."""
    trajectory = MoveProfile(config)
    q_s, v_s, a_s, j_s = _AddTrajectoryDerivatives(
        builder, trajectory, size=size, order=3, name="desired_move"
    )
    # Started on the profile at the simulation's start time.
    q = builder.AddNamedSystem("desired_position", Integrator(size))
    q.set_default_integral_value(trajectory.value(start_time).ravel())
    v = builder.AddNamedSystem("desired_velocity", Integrator(size))
    v.set_default_integral_value(trajectory.EvalDerivative(start_time, 1).ravel())
    acceleration = _AddFilteredAcceleration(
        builder, size, filter_rate, q, v, [q_s, v_s, a_s]
    )
    eye = np.eye(size)
    rate, square = filter_rate * eye, filter_rate**2 * eye
    # j_d from [v_d, v_s, a_d, a_s, j_s].
    jerk_inputs = builder.AddNamedSystem("desired_jerk_inputs", Multiplexer([size] * 5))
    jerk = builder.AddNamedSystem(
        "desired_jerk",
        MatrixGain(np.hstack([-square, square, -2 * rate, 2 * rate, eye])),
    )
    for k, port in enumerate((v.get_output_port(), v_s, acceleration.get_output_port(),
                              a_s, j_s)):  # fmt: skip
        builder.Connect(port, jerk_inputs.get_input_port(k))
    builder.Connect(jerk_inputs.get_output_port(), jerk.get_input_port())
    return DesiredTrajectoryPorts(
        q.get_output_port(),
        v.get_output_port(),
        acceleration.get_output_port(),
        jerk.get_output_port(),
    )


def _AddTrajectoryDerivatives(
    builder: DiagramBuilder, trajectory: Trajectory, *, size: int, order: int,
    name: str,
) -> list[OutputPort]:  # fmt: skip
    """A TrajectorySource `name` of `trajectory` and its derivatives up to
    `order`, split by a Demultiplexer `name`_derivatives; returns its ports
    (value first)."""
    source = builder.AddNamedSystem(
        name, TrajectorySource(trajectory, output_derivative_order=order)
    )
    split = builder.AddNamedSystem(
        f"{name}_derivatives", Demultiplexer((order + 1) * size, size)
    )
    builder.Connect(source.get_output_port(), split.get_input_port())
    return [split.get_output_port(k) for k in range(order + 1)]


#: A jump of derivative k of a PiecewisePolynomial at a break counts as
#: continuous when it is at most this times max(1, the largest |derivative k|
#: at its breaks, either side) (in rad/s^k): round-off of Drake's spline solves
#: is ~1e-15 of that, a real jump (a corner, a step of acceleration) is O(1).
CONTINUITY_TOLERANCE = 1e-8

_DERIVATIVE_NAMES = ("q_d", "v_d", "a_d", "j_d")


def _Names(first: int, last: int) -> str:
    return ", ".join(_DERIVATIVE_NAMES[first : last + 1])


def _Segment(trajectory: PiecewisePolynomial, index: int) -> PiecewisePolynomial:
    return trajectory.slice(index, 1)


def _DerivativeJumps(trajectory: PiecewisePolynomial, k: int):
    """[(t, |left - right|), ...] of derivative k at each interior break and at
    the end time (where the trajectory is held: value kept, derivatives 0),
    with the tolerance of the check (CONTINUITY_TOLERANCE x the scale)."""
    times = trajectory.get_segment_times()
    last = trajectory.get_number_of_segments() - 1
    sides = []
    for i in range(1, last + 1):
        left = _Segment(trajectory, i - 1).EvalDerivative(times[i], k).ravel()
        right = _Segment(trajectory, i).EvalDerivative(times[i], k).ravel()
        sides.append((times[i], left, right))
    end = _Segment(trajectory, last).EvalDerivative(times[-1], k).ravel()
    sides.append((times[-1], end, end if k == 0 else np.zeros_like(end)))
    scale = max([1.0] + [float(np.abs(np.r_[a, b]).max()) for _, a, b in sides])
    jumps = [(t, float(np.abs(a - b).max())) for t, a, b in sides]
    return jumps, CONTINUITY_TOLERANCE * scale


def CheckDesiredTrajectory(
    trajectory: Trajectory, *, size: int, derivatives: int, continuous: int,
    user: str,
) -> None:  # fmt: skip
    """Raises a ValueError unless `trajectory` (the desired q_d(t) of `user`, a
    controller) is a `size` x 1 Trajectory with derivatives up to `derivatives`
    and, for a PiecewisePolynomial, derivatives 0..`continuous` continuous at
    every break and at its end time, where q_d is held (derivatives 1.. zero
    there). Continuity is checked numerically: a jump of derivative k is at
    most CONTINUITY_TOLERANCE x max(1, the largest |derivative k| at the
    breaks)."""
    if not isinstance(trajectory, Trajectory):
        raise TypeError(
            f"desired must be a pydrake Trajectory (e.g. a PiecewisePolynomial) of "
            f"q_d(t) or the output ports of your own source, got "
            f"{type(trajectory).__name__}"
        )
    shape = (trajectory.rows(), trajectory.cols())
    if shape != (size, 1):
        raise ValueError(
            f"desired is a {shape[0]} x {shape[1]} trajectory; q_d of the plant's "
            f"{size} reduced coordinates is {size} x 1"
        )
    if not trajectory.has_derivative():
        raise ValueError(
            f"desired, a {type(trajectory).__name__}, has no derivatives; {user} "
            f"needs derivatives up to {derivatives} ({_Names(1, derivatives)})"
        )
    if not isinstance(trajectory, PiecewisePolynomial):
        return
    needs = (
        f"{user} needs q_d's derivatives up to {derivatives} "
        f"({_Names(1, derivatives)}) with derivatives 0 to {continuous} "
        f"({_Names(0, continuous)}) continuous"
    )
    degree = max(
        trajectory.getSegmentPolynomialDegree(i)
        for i in range(trajectory.get_number_of_segments())
    )
    for k in range(continuous + 1):
        jumps, tolerance = _DerivativeJumps(trajectory, k)
        for t, jump in jumps:
            if jump <= tolerance:
                continue
            where = (
                f"at its end time t = {t:g} s (after which q_d is held: "
                "derivatives 1 and up zero)"
                if t == trajectory.end_time()
                else f"at the break t = {t:g} s"
            )
            low = (
                f"; its degree {degree} is too low for a continuous derivative "
                f"{continuous} and a nonzero derivative {derivatives}"
                if degree < derivatives
                else ""
            )
            raise ValueError(
                f"desired: {needs}; derivative {k} ({_DERIVATIVE_NAMES[k]}) of the "
                f"given PiecewisePolynomial jumps by {jump:.3g} {where}, more "
                f"than the tolerance {tolerance:.3g}{low}. Give a spline smooth "
                f"to derivative {continuous} that comes to rest at its end "
                "(e.g. PiecewisePolynomial.CubicWithContinuousSecondDerivatives"
                " with zero end velocities"
                + (")" if continuous < 2 else ", a constant last segment)")
            )


def HeldTrajectory(trajectory: PiecewisePolynomial) -> PiecewisePolynomial:
    """`trajectory` followed by a constant segment of its end value (until
    end_time + max(1e9, |end_time|) s), so that after its end q_d is held with
    derivatives exactly zero (Drake's own PiecewisePolynomial holds its end
    value but evaluates each derivative at the end time)."""
    held = trajectory.slice(0, trajectory.get_number_of_segments())
    end = trajectory.end_time()
    value = trajectory.value(end)
    held.ConcatenateInTime(
        PiecewisePolynomial.ZeroOrderHold(
            [end, end + max(1e9, abs(end))], np.hstack([value, value])
        )
    )
    return held


def AddDesiredTrajectorySource(
    builder: DiagramBuilder,
    trajectory: Trajectory,
    *,
    size: int,
    derivatives: int,
    continuous: int,
    user: str,
    name: str = "desired_trajectory",
) -> DesiredTrajectoryPorts:
    """Checks `trajectory` (`CheckDesiredTrajectory`) and adds a
    TrajectorySource `name` of it with its derivatives up to `derivatives` (2:
    q_d, v_d, a_d; 3: also j_d), held after its end (`HeldTrajectory`) if a
    PiecewisePolynomial; returns the ports. Unlike the Scenario's moving
    trajectories (`AddDesiredTrajectory`), q_d is the trajectory itself,
    evaluated, not integrated with the plant."""
    CheckDesiredTrajectory(
        trajectory, size=size, derivatives=derivatives, continuous=continuous,
        user=user,
    )  # fmt: skip
    if derivatives not in (2, 3):
        raise ValueError(f"derivatives={derivatives!r} must be 2 or 3")
    if isinstance(trajectory, PiecewisePolynomial):
        trajectory = HeldTrajectory(trajectory)
    ports = _AddTrajectoryDerivatives(
        builder, trajectory, size=size, order=derivatives, name=name
    )
    return DesiredTrajectoryPorts(*ports, *([None] * (4 - len(ports))))
