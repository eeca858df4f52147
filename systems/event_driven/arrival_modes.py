"""The fixed-time law's arrival at zero, event-driven (used by
`EventDrivenRobustLoop`).

With the observer sliding, (31) is (18) and each coordinate of the error reaches
q_e,i = v_e,i = 0 in finite time, along a curve where the law is infinitely
stiff. Each coordinate i carries:

- the held signs of q_e,i and v_e,i, whose zero crossings (ERROR_CROSSING,
  VELOCITY_ERROR_CROSSING) are the points where the law is not smooth;
- ARRIVED: its observer coordinate slides and both errors are within the arrival
  bands; a linear holding law takes over (checked at every step start, see
  `PerStepArrivalTransition`, or at an error crossing that jumped over the band);
- DEPARTING: it was arrived and its observer coordinate stopped sliding; its
  errors sit at round-off of zero, so their crossings are not watched until they
  leave the arrival bands (DEPARTURE).

Each event has one guard (a witness function) and one transition (a pure
function of the modes and the numbers it needs).
"""

import dataclasses
import enum

import numpy as np
from pydrake.systems.framework import EventStatus, WitnessFunctionDirection

from systems.event_driven.integration import (
    MAX_ARRIVAL_POSITION_BAND,
    ContextAccuracy,
    EventDrivenIntegration,
)
from systems.event_driven.witnesses import MakeEventWitnesses, ModesSlot
from systems.fixed_time_laws import FixedTimePDParameters

__all__ = [
    "ArrivalModes",
    "ArrivalBands",
    "WithinArrivalBands",
    "ArrivalEvent",
    "ActiveArrivalEvents",
    "ErrorCrossingWitness",
    "VelocityErrorCrossingWitness",
    "DepartureWitness",
    "SyncErrorSigns",
    "ErrorCrossingTransition",
    "VelocityErrorCrossingTransition",
    "DepartureTransition",
    "ObserverExitArrivalTransition",
    "ObserverEntryArrivalTransition",
    "ArrivalCandidates",
    "PerStepArrivalTransition",
    "ArrivalModeLogic",
]


@dataclasses.dataclass
class ArrivalModes:
    """Per coordinate of the law: whether it has arrived, or is departing, and
    the held signs of q_e,i and v_e,i."""

    arrived: np.ndarray
    departing: np.ndarray
    error_sign: np.ndarray
    velocity_error_sign: np.ndarray

    @staticmethod
    def AllMoving(n: int) -> "ArrivalModes":
        return ArrivalModes(
            np.zeros(n, bool), np.zeros(n, bool), np.ones(n), np.ones(n)
        )

    def Copy(self) -> "ArrivalModes":
        return ArrivalModes(
            self.arrived.copy(),
            self.departing.copy(),
            self.error_sign.copy(),
            self.velocity_error_sign.copy(),
        )

    def __deepcopy__(self, memo) -> "ArrivalModes":
        # As `ObserverModes.__deepcopy__`: the same copy, without the generic walk.
        return self.Copy()


def ArrivalBands(
    pd: FixedTimePDParameters, settings: EventDrivenIntegration, accuracy: float
) -> tuple[float, float]:
    """(position, velocity) bands of an arrival at the integrator's `accuracy`.

    Near zero the law's velocity error is slaved to the curve
    |v_e| = (k1 / k2)^(1/a2) |q_e|^(a1/a2) along which the arrival runs, with a
    stiffness ~ |v_e|^(-1/2). Once |v_e| on that curve falls to the
    integrator's resolution (~ accuracy), the computed v_e is noise and the
    arrival stalls; the position band is therefore at least the |q_e| where
    the curve's |v_e| equals the accuracy (8e-9 rad at 1e-6), and the velocity
    band at least ten times the accuracy.

    Bound on their effect: the accuracy is at most
    LOOSEST_SUPPORTED_ACCURACY (ContextAccuracy refuses a looser one) and the
    accuracy-derived position band at most MAX_ARRIVAL_POSITION_BAND, so the
    bands derived from the accuracy never exceed 1e-3 rad and 1e-2 rad/s
    (2.5e-4 rad and 1e-2 rad/s at 1e-3 with the paper's gains; the settings'
    own bands apply as given). From errors (P, V) within the bands the exact
    solution is zero, and the holding law with rate w (v_e' = u there, the
    observer sliding) keeps |q_e| <= P + V / (e w) and |v_e| <= V + w P / e:
    with the paper's gains at 1e-3, 4.4e-4 rad and 0.012 rad/s."""
    alpha1, alpha2, _, _ = pd.Exponents()
    stall = (accuracy * (pd.k2 / pd.k1) ** (1.0 / alpha2)) ** (alpha2 / alpha1)
    return (
        max(settings.arrival_position_band, min(stall, MAX_ARRIVAL_POSITION_BAND)),
        max(settings.arrival_velocity_band, 10.0 * accuracy),
    )


def WithinArrivalBands(q_e_i: float, v_e_i: float, bands) -> bool:
    """q_e,i within the position band with v_e,i within the velocity band: the
    end of the finite-time arrival, not a transversal crossing (|v_e,i| is then
    far larger)."""
    position, velocity = bands
    return bool(abs(q_e_i) <= position and abs(v_e_i) <= velocity)


class ArrivalEvent(enum.Enum):
    """The events of coordinate i of the law: ERROR_CROSSING (guard
    `ErrorCrossingWitness`, transition `ErrorCrossingTransition`),
    VELOCITY_ERROR_CROSSING (`VelocityErrorCrossingWitness`,
    `VelocityErrorCrossingTransition`) and DEPARTURE (`DepartureWitness`,
    `DepartureTransition`)."""

    ERROR_CROSSING = "error_crossing"
    VELOCITY_ERROR_CROSSING = "velocity_error_crossing"
    DEPARTURE = "departure"


def ActiveArrivalEvents(modes: ArrivalModes, i: int) -> tuple[ArrivalEvent, ...]:
    """The events watched for coordinate i: none once arrived; only the departure
    while departing (its errors' signs mean nothing until they leave the bands)."""
    if modes.departing[i]:
        return (ArrivalEvent.DEPARTURE,)
    if modes.arrived[i]:
        return ()
    return (ArrivalEvent.ERROR_CROSSING, ArrivalEvent.VELOCITY_ERROR_CROSSING)


def ErrorCrossingWitness(modes: ArrivalModes, q_e: np.ndarray, i: int) -> float:
    """sigma_q,i q_e,i: reaches zero when q_e,i crosses zero."""
    return float(modes.error_sign[i] * q_e[i])


def VelocityErrorCrossingWitness(modes: ArrivalModes, v_e: np.ndarray, i: int) -> float:
    """sigma_v,i v_e,i: reaches zero when v_e,i crosses zero."""
    return float(modes.velocity_error_sign[i] * v_e[i])


def DepartureWitness(q_e: np.ndarray, v_e: np.ndarray, i: int, bands) -> float:
    """max(|q_e,i| / position band, |v_e,i| / velocity band) - 1: rises through
    zero when the errors leave the arrival bands."""
    position, velocity = bands
    return float(max(abs(q_e[i]) / position, abs(v_e[i]) / velocity) - 1.0)


def SyncErrorSigns(
    modes: ArrivalModes, i: int, *, q_e_i: float, v_e_i: float, v_e_rate_i: float
) -> ArrivalModes:
    """The modes with the signs of q_e,i and v_e,i that their witnesses start
    from: the side each is on, or, at exactly zero, the side it moves to."""
    new = modes.Copy()
    pairs = (
        (new.error_sign, q_e_i, v_e_i),
        (new.velocity_error_sign, v_e_i, v_e_rate_i),
    )
    for signs, value, rate in pairs:
        direction = value if value != 0.0 else rate
        if direction != 0.0:
            signs[i] = np.sign(direction)
    return new


def ErrorCrossingTransition(
    modes: ArrivalModes, i: int, *, arrives: bool
) -> ArrivalModes:
    """q_e,i crossed zero: arrived if `arrives` (its observer coordinate slides
    and the errors are within the bands: a step that jumped over the band), else
    the held sign flips."""
    new = modes.Copy()
    if arrives:
        new.arrived[i] = True
    else:
        new.error_sign[i] = -new.error_sign[i]
    return new


def VelocityErrorCrossingTransition(modes: ArrivalModes, i: int) -> ArrivalModes:
    """v_e,i crossed zero: the held sign flips."""
    new = modes.Copy()
    new.velocity_error_sign[i] = -new.velocity_error_sign[i]
    return new


def DepartureTransition(
    modes: ArrivalModes, i: int, *, q_e_i: float, v_e_i: float, v_e_rate_i: float
) -> ArrivalModes:
    """The errors of a departing coordinate left the arrival bands: its crossings
    are watched again, from the signs the errors have there."""
    new = modes.Copy()
    new.departing[i] = False
    return SyncErrorSigns(new, i, q_e_i=q_e_i, v_e_i=v_e_i, v_e_rate_i=v_e_rate_i)


def ObserverExitArrivalTransition(modes: ArrivalModes, i: int) -> ArrivalModes:
    """Observer coordinate i stopped sliding: if arrived, it departs (law (17)
    resumes)."""
    new = modes.Copy()
    if new.arrived[i]:
        new.arrived[i], new.departing[i] = False, True
    return new


def ObserverEntryArrivalTransition(
    modes: ArrivalModes, i: int, *, within_bands: bool
) -> ArrivalModes:
    """Observer coordinate i started sliding: already within the arrival bands,
    it has arrived now."""
    new = modes.Copy()
    if within_bands:
        new.arrived[i], new.departing[i] = True, False
    return new


def ArrivalCandidates(modes: ArrivalModes, observer_sliding: np.ndarray) -> list[int]:
    """The coordinates the per-step check tests against the bands: observer
    sliding, neither arrived nor departing."""
    return [
        i
        for i in range(len(observer_sliding))
        if observer_sliding[i] and not (modes.arrived[i] or modes.departing[i])
    ]


def PerStepArrivalTransition(
    modes: ArrivalModes, arriving: list[int]
) -> ArrivalModes | None:
    """The per-step check: the candidates within the bands (`arriving`) have
    arrived; None if there are none (nothing changes)."""
    if not arriving:
        return None
    new = modes.Copy()
    new.arrived[arriving] = True
    return new


class ArrivalModeLogic:
    """The arrival logic declared on the loop `system`: for every coordinate i
    and every `ArrivalEvent` one witness function (its guard and its handler),
    and the per-step arrival check `CheckArrivals`.

    The loop declares `CheckArrivals` as a per-step event (after the
    observer's). It passes what they read: where its modes are (`modes`, a
    ModesSlot whose `part` is the ArrivalModes of an `EventDrivenLoopModes`: the
    observer's sliding set decides arrivals),
    its cache entry `solution` (q_e, v_e and vdot at a context, a
    `FilippovSolution`) and its input port `a_d`; the bands follow from `pd`,
    `settings` and the context's accuracy (`ArrivalBands`).

    Arrivals are checked at every step start, not located by a witness:
    q_e = q - q_d carries the round-off of q and q_d, so a witness on the band
    crossing at the slow end of an arrival (|v_e| ~ 1e-7 rad/s) cannot be
    isolated to the Simulator's time tolerance at tight accuracies (it thrashed
    in steps of 1e-10 s at accuracy 1e-8 on a moving reference). Nothing is
    lost: until the switch the law in force is (17) itself, and the steps near
    an arrival are far shorter than the band is wide."""

    def __init__(
        self,
        system,
        *,
        n: int,
        pd: FixedTimePDParameters,
        settings: EventDrivenIntegration,
        modes: ModesSlot,
        solution,
        a_d,
    ):
        self._pd = pd
        self._settings = settings
        self._slot = modes
        self._solution = solution
        self._a_d = a_d
        guards = {
            ArrivalEvent.ERROR_CROSSING: self.ErrorCrossingGuard,
            ArrivalEvent.VELOCITY_ERROR_CROSSING: self.VelocityErrorCrossingGuard,
            ArrivalEvent.DEPARTURE: self.DepartureGuard,
        }
        handlers = {
            ArrivalEvent.ERROR_CROSSING: self.OnErrorCrossing,
            ArrivalEvent.VELOCITY_ERROR_CROSSING: self.OnVelocityErrorCrossing,
            ArrivalEvent.DEPARTURE: self.OnDeparture,
        }
        # Every witness is positive while its mode lasts, but the departure
        # (leaving the arrival bands), which rises through zero.
        rises = WitnessFunctionDirection.kNegativeThenNonNegative
        self._witnesses = MakeEventWitnesses(
            system, ArrivalEvent, n, guards=guards, handlers=handlers,
            directions={ArrivalEvent.DEPARTURE: rises},
        )  # fmt: skip

    def Witness(self, event: ArrivalEvent, i: int):
        """The witness function of `event` for coordinate i."""
        return self._witnesses[event, i]

    def Bands(self, context) -> tuple[float, float]:
        """(position, velocity) bands of an arrival at the context's accuracy
        (`ArrivalBands`)."""
        return ArrivalBands(self._pd, self._settings, ContextAccuracy(context))

    def HasArrived(self, context, i: int) -> bool:
        """q_e,i and v_e,i are within the arrival bands (`WithinArrivalBands`)."""
        solution = self._solution.Eval(context)
        return WithinArrivalBands(solution.q_e[i], solution.v_e[i], self.Bands(context))

    def ErrorSignInputs(self, context, i: int) -> dict:
        """q_e,i, v_e,i and v_e,i' (for `SyncErrorSigns`)."""
        solution = self._solution.Eval(context)
        v_e_rate = solution.vdot[i] - self._a_d.Eval(context)[i]
        return dict(q_e_i=solution.q_e[i], v_e_i=solution.v_e[i], v_e_rate_i=v_e_rate)

    # The guards.

    def ErrorCrossingGuard(self, context, i: int) -> float:
        modes = self._slot.Part(self._slot.At(context))
        return ErrorCrossingWitness(modes, self._solution.Eval(context).q_e, i)

    def VelocityErrorCrossingGuard(self, context, i: int) -> float:
        modes = self._slot.Part(self._slot.At(context))
        return VelocityErrorCrossingWitness(modes, self._solution.Eval(context).v_e, i)

    def DepartureGuard(self, context, i: int) -> float:
        solution = self._solution.Eval(context)
        return DepartureWitness(solution.q_e, solution.v_e, i, self.Bands(context))

    # The handlers, each applying its transition to a copy of the modes of the
    # event's state (with the changes of the events handled before it).

    def _SetArrival(self, state, modes, arrival: ArrivalModes):
        return self._slot.Set(state, self._slot.WithPart(modes, arrival))

    def OnErrorCrossing(self, context, state, i: int):
        modes = self._slot.Get(state)
        arrives = modes.observer.sliding[i] and self.HasArrived(context, i)
        return self._SetArrival(
            state,
            modes,
            ErrorCrossingTransition(modes.arrival, i, arrives=arrives),
        )

    def OnVelocityErrorCrossing(self, context, state, i: int):
        modes = self._slot.Get(state)
        return self._SetArrival(
            state, modes, VelocityErrorCrossingTransition(modes.arrival, i)
        )

    def OnDeparture(self, context, state, i: int):
        modes = self._slot.Get(state)
        return self._SetArrival(
            state,
            modes,
            DepartureTransition(modes.arrival, i, **self.ErrorSignInputs(context, i)),
        )

    def CheckArrivals(self, context, state):
        """Per-step update: the coordinates of the law whose observer coordinate
        slides and whose errors are within the arrival bands have arrived.

        It writes into the modes of the event's `state`, which hold the changes
        of the observer's per-step check handled before it at this step start
        (`ObserverModeLogic.MissedCrossings`): writing the context's modes would
        undo them. A coordinate that check stopped sliding does not arrive."""
        modes = self._slot.At(context)
        arriving = [
            i
            for i in ArrivalCandidates(modes.arrival, modes.observer.sliding)
            if self.HasArrived(context, i)
        ]
        current = self._slot.Get(state)
        arriving = [i for i in arriving if current.observer.sliding[i]]
        arrival = PerStepArrivalTransition(current.arrival, arriving)
        if arrival is None:
            return EventStatus.DidNothing()
        return self._SetArrival(state, current, arrival)
