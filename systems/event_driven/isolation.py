"""`WitnessIsolationStepLimit`: a Simulator monitor that turns Drake's search for
a witness function's zero into a bisection.

Drake's Simulator isolates a zero that a step [t0, tf] brackets by halving from
the step's start: it integrates again from t0 to c = (t0 + b) / 2 (b = tf at
first) and, while the zero lies in [t0, c], sets b = c; once it lies beyond c
the step ends at c, the zero now known to lie in (c, b]. The next step is again
the integrator's own step, which overshoots the zero about as far as the first:
its search starts over from a wider interval, and the halvings of one zero add
up like a triangle. In the paper's case 1 the observer's first entry took seven
such steps of 3, 5, 7, 8, 9, 12 and 13 integrator steps, 57 in all, against the
log2((tf - t0) / window) ~ 12 of a bisection; the isolations were half of the
run's integrator steps.

After a step that ended that way (it took more than one integrator step) the
next step is limited to its length, c - t0 = b - c, i.e. to the interval known
to hold the zero, and the limit is lifted after that step. Drake's search then
halves that interval, and the sequence is a bisection. (When the search has
isolated the zero, its event is handled at the next step's start and the limit
costs one short step after it.) Drake isolates the zero to the same window, 0.01
times the context's accuracy in seconds; the same witness functions and events
act on the same solution. Only the integrator's steps before a zero change, so
results move by their integration error (docs/exact_integration.md). The limit
only ever shortens a step. It does nothing in fixed-step mode, where the maximum
step is the step.
"""

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, EventStatus

from systems.arguments import RequireFinitePositive

__all__ = ["WitnessIsolationStepLimit"]


class WitnessIsolationStepLimit:
    """The monitor of `simulator` (install it with simulator.set_monitor) that
    limits the step after an interrupted witness isolation (module docstring).
    `monitor(context)`, if given, is called after it at every step, and its
    EventStatus is returned (e.g. to stop the simulation). Set the largest step
    through `SetMaximumStepSize`, not on the integrator, so that a lifted limit
    restores it. Build it after the integrator is chosen (ApplySimulatorConfig
    or reset_integrator): it holds the integrator it found."""

    def __init__(self, simulator: Simulator, *, monitor=None):
        if not isinstance(simulator, Simulator):
            raise TypeError(
                f"simulator must be a pydrake Simulator, got {type(simulator).__name__}"
            )
        if monitor is not None and not callable(monitor):
            raise TypeError(f"monitor must be callable or None, got {monitor!r}")
        self._integrator = simulator.get_mutable_integrator()
        self._monitor = monitor
        self._maximum = self._integrator.get_maximum_step_size()
        self._limited = False
        self._last = None  # (time, integrator steps) at the last call
        self._limits = 0

    def SetMaximumStepSize(self, maximum_step_size: float) -> None:
        """The integrator's largest step from now on (a limit in force is
        lifted)."""
        RequireFinitePositive("maximum_step_size", maximum_step_size,
                              what="a step in seconds > 0")  # fmt: skip
        self._maximum = float(maximum_step_size)
        self._integrator.set_maximum_step_size(self._maximum)
        self._limited = False

    def num_limited_steps(self) -> int:
        """How many times a step limit was set so far (a limit set after the
        last step of a simulation never acts)."""
        return self._limits

    def __call__(self, context: Context) -> EventStatus:
        integrator = self._integrator
        time, steps = context.get_time(), integrator.get_num_steps_taken()
        if self._limited:
            integrator.set_maximum_step_size(self._maximum)
            self._limited = False
        if self._last is not None and not integrator.get_fixed_step_mode():
            start, start_steps = self._last
            # More than one integrator step: the isolation integrated again from
            # the step's start and stopped short of the zero, which lies within
            # the step's length after its end (or it isolated the zero).
            if steps - start_steps > 1:
                integrator.set_maximum_step_size(min(self._maximum, time - start))
                self._limited = True
                self._limits += 1
        self._last = (time, steps)
        if self._monitor is not None:
            return self._monitor(context)
        return EventStatus.Succeeded()
