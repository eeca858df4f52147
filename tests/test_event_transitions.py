"""The event-driven integration's transitions (systems/event_driven), each a pure
function of the modes and the numbers it needs, and the standalone observer's
active events."""

import numpy as np
import pytest

from models import PLANAR_NOMINAL_SDF
from systems.disturbance_observer import FixedTimeDisturbanceObserver
from systems.event_driven.arrival_modes import (
    ActiveArrivalEvents,
    ArrivalBands,
    ArrivalCandidates,
    ArrivalEvent,
    ArrivalModes,
    DepartureTransition,
    DepartureWitness,
    ErrorCrossingTransition,
    ErrorCrossingWitness,
    ObserverEntryArrivalTransition,
    ObserverExitArrivalTransition,
    PerStepArrivalTransition,
    SyncErrorSigns,
    VelocityErrorCrossingTransition,
    WithinArrivalBands,
)
from systems.event_driven.exact_sliding_observer import (
    ExactSlidingDisturbanceObserver,
)
from systems.event_driven.integration import (
    MAX_ARRIVAL_POSITION_BAND,
    EventDrivenIntegration,
)
from systems.event_driven.loop_events import EventDrivenLoopModes
from systems.event_driven.observer_events import GivenDisturbanceMotion
from systems.event_driven.observer_modes import (
    ActiveObserverEvents,
    ApproachTransition,
    CrossingTransition,
    CrossingWitness,
    ExitTransition,
    HandledAtThisStepStart,
    ObserverErrors,
    ObserverEvent,
    ObserverModes,
    PassesBySlidingSet,
    ShortOfSlidingSet,
)
from systems.event_driven.witnesses import ModesSlot
from systems.fixed_time_laws import FixedTimeObserverParameters, FixedTimePDParameters
from systems.reduced_dynamics import ReducedDynamics


def _observer_modes(sign=(1.0, -1.0), sliding=(False, False)):
    return ObserverModes(np.array(sliding), np.array(sign))


def _free(transition, modes, i, vtilde, deltatilde, **kw):
    before = modes.Copy()
    result = transition(
        modes, i, vtilde=np.array(vtilde), deltatilde=np.array(deltatilde), **kw
    )
    # Pure: the input modes are unchanged.
    np.testing.assert_array_equal(modes.sign, before.sign)
    np.testing.assert_array_equal(modes.sliding, before.sliding)
    return result


def test_crossing_flips_the_held_sign_only_when_deltatilde_points_away():
    modes = _observer_modes()
    away = _free(CrossingTransition, modes, 0, [0.0, 0.0], [-0.1, 0.0],
                 can_slide=False)  # fmt: skip
    assert away.modes.sign.tolist() == [-1.0, -1.0]
    assert not away.reset_to_sliding_set
    back = _free(CrossingTransition, modes, 0, [-1e-9, 0.0], [0.1, 0.0],
                 can_slide=False)  # fmt: skip
    assert back.modes.sign.tolist() == [1.0, -1.0]
    slide = _free(CrossingTransition, modes, 1, [0.0, 0.0], [0.0, 0.0],
                  can_slide=True)  # fmt: skip
    assert slide.modes.sliding.tolist() == [False, True]
    assert slide.reset_to_sliding_set


def test_a_missed_crossing_is_ended_once_at_a_step_start():
    """A free coordinate already across (its crossing witness negative) is
    handled as a crossing by the per-step check; its witness event at the same
    step start then sees its mode changed in the event's state and leaves it."""
    modes = _observer_modes()
    vtilde, deltatilde = np.array([-1e-9, 0.0]), np.array([-0.1, 0.0])
    assert CrossingWitness(modes, vtilde, deltatilde, 0) < 0.0
    crossed = _free(CrossingTransition, modes, 0, vtilde, deltatilde,
                    can_slide=False).modes  # fmt: skip
    assert HandledAtThisStepStart(modes, crossed, 0)
    assert not HandledAtThisStepStart(modes, crossed, 1)
    assert not HandledAtThisStepStart(modes, modes.Copy(), 0)
    entered = _free(CrossingTransition, modes, 0, [0.0, 0.0], [0.0, 0.0],
                    can_slide=True).modes  # fmt: skip
    assert HandledAtThisStepStart(modes, entered, 0)


def test_approach_flips_when_vtilde_is_already_on_the_other_side():
    modes = _observer_modes()
    noise = _free(ApproachTransition, modes, 1, [0.0, 1e-9], [0.0, -1e-3],
                  can_slide=False)  # fmt: skip
    assert noise.modes.sign.tolist() == [1.0, 1.0]
    same = _free(ApproachTransition, modes, 1, [0.0, -1e-9], [0.0, -1e-3],
                 can_slide=False)  # fmt: skip
    assert same.modes.sign.tolist() == [1.0, -1.0]
    assert not same.reset_to_sliding_set


def test_an_inadmissible_sliding_set_is_touched_and_left_to_the_given_side():
    """leave_sign takes precedence: no sliding, the sign set, the state reset."""
    for transition in (CrossingTransition, ApproachTransition):
        result = _free(transition, _observer_modes(), 0, [0.0, 0.0], [0.0, 0.0],
                       can_slide=False, leave_sign=-1.0)  # fmt: skip
        assert result.modes.sign[0] == -1.0 and not result.modes.sliding[0]
        assert result.reset_to_sliding_set


def test_a_pass_by_short_of_the_sliding_set_is_not_a_touch():
    """Where deltatilde_i reaches the entry tolerance with vtilde_i still on the
    held side by more than the integrator resolves (1.6e-5 at accuracy 1e-5,
    the pass-by that put q 2.1e-3 rad off a brute force), the free motion goes
    on; at integration-noise size (2e-6 with RK5 at 1e-3 on case 3), on the
    wrong side, or at zero it is on the set."""
    p, settings = FixedTimeObserverParameters(), EventDrivenIntegration()
    modes = _observer_modes()

    def Short(vtilde, i, accuracy):
        return ShortOfSlidingSet(
            p, settings, modes, np.array(vtilde), i, accuracy=accuracy
        )

    assert Short([1.6e-5, 0.0], 0, 1e-5)
    assert Short([0.0, -1.6e-5], 1, 1e-5)
    assert not Short([-1.6e-5, 0.0], 0, 1e-5)
    assert not Short([0.0, 0.0], 0, 1e-5)
    assert not Short([1e-7, 0.0], 0, 1e-5)
    assert not Short([2e-6, 0.0], 0, 1e-3)
    assert Short([2e-4, 0.0], 0, 1e-3)


def test_exit_leaves_to_the_side_opposite_to_the_disturbance_rate():
    modes = _observer_modes(sliding=(True, True))
    result = ExitTransition(modes, 1, delta_rate=np.array([0.0, -3.0]))
    assert result.modes.sliding.tolist() == [True, False]
    assert result.modes.sign.tolist() == [1.0, 1.0]
    assert result.reset_to_sliding_set
    assert modes.sliding.tolist() == [True, True]


def test_active_observer_events():
    modes = _observer_modes(sliding=(True, False))
    assert ActiveObserverEvents(modes, 0) == (ObserverEvent.EXIT,)
    assert ActiveObserverEvents(modes, 1) == (
        ObserverEvent.CROSSING,
        ObserverEvent.APPROACH,
    )


def _arrival(arrived=(False, False), departing=(False, False)):
    return ArrivalModes(np.array(arrived), np.array(departing), np.ones(2), np.ones(2))


def test_arrival_events_and_guards():
    assert ActiveArrivalEvents(_arrival(), 0) == (
        ArrivalEvent.ERROR_CROSSING,
        ArrivalEvent.VELOCITY_ERROR_CROSSING,
    )
    assert ActiveArrivalEvents(_arrival(arrived=(True, False)), 0) == ()
    assert ActiveArrivalEvents(_arrival(departing=(True, False)), 0) == (
        ArrivalEvent.DEPARTURE,
    )
    modes = _arrival()
    modes.error_sign[1] = -1.0
    assert ErrorCrossingWitness(modes, np.array([0.0, -0.5]), 1) == 0.5
    bands = (1e-3, 1e-2)
    q_e, v_e = np.array([2e-3, 0.0]), np.array([1e-2, 0.0])
    assert DepartureWitness(q_e, v_e, 0, bands) == pytest.approx(1.0)
    assert DepartureWitness(q_e, v_e, 1, bands) == -1.0
    assert WithinArrivalBands(1e-3, -1e-2, bands)
    assert not WithinArrivalBands(1e-3, 1.1e-2, bands)


def test_arrival_transitions():
    modes = _arrival()
    arrived = ErrorCrossingTransition(modes, 0, arrives=True)
    assert arrived.arrived.tolist() == [True, False] and arrived.error_sign[0] == 1
    crossed = ErrorCrossingTransition(modes, 0, arrives=False)
    assert not crossed.arrived[0] and crossed.error_sign[0] == -1.0
    assert VelocityErrorCrossingTransition(modes, 1).velocity_error_sign[1] == -1.0
    assert modes.error_sign.tolist() == [1.0, 1.0]  # pure
    departing = ObserverExitArrivalTransition(arrived, 0)
    assert departing.departing[0] and not departing.arrived[0]
    assert ObserverExitArrivalTransition(modes, 0).departing[0] == False  # noqa: E712
    # At exactly zero the sign is the side the error moves to.
    departed = DepartureTransition(departing, 0, q_e_i=0.0, v_e_i=-2.0, v_e_rate_i=3.0)
    assert not departed.departing[0]
    assert departed.error_sign[0] == -1.0 and departed.velocity_error_sign[0] == -1.0
    synced = SyncErrorSigns(modes, 1, q_e_i=0.0, v_e_i=0.0, v_e_rate_i=0.0)
    assert synced.error_sign[1] == 1.0 and synced.velocity_error_sign[1] == 1.0
    entered = ObserverEntryArrivalTransition(departing, 0, within_bands=True)
    assert entered.arrived[0] and not entered.departing[0]
    assert not ObserverEntryArrivalTransition(modes, 0, within_bands=False).arrived[0]


def test_per_step_arrival_check():
    modes = _arrival(arrived=(False, True, False), departing=(False, False, True))
    modes = ArrivalModes(modes.arrived, modes.departing, np.ones(3), np.ones(3))
    sliding = np.array([True, True, True])
    assert ArrivalCandidates(modes, sliding) == [0]
    assert ArrivalCandidates(modes, np.array([False, True, True])) == []
    assert PerStepArrivalTransition(modes, []) is None
    assert PerStepArrivalTransition(modes, [0]).arrived.tolist() == [True, True, False]


def test_arrival_bands():
    pd, settings = FixedTimePDParameters(), EventDrivenIntegration()
    position, velocity = ArrivalBands(pd, settings, 1e-3)
    assert position == pytest.approx((1e-3 * 2.0**2) ** 1.5, rel=1e-12)
    assert velocity == pytest.approx(1e-2, rel=1e-12)
    position, _ = ArrivalBands(FixedTimePDParameters(k1=0.01, k2=1.0), settings, 1e-3)
    assert position == MAX_ARRIVAL_POSITION_BAND


def test_standalone_observer_lists_its_active_events():
    nominal = ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)
    parameters = FixedTimeObserverParameters()
    plain = FixedTimeDisturbanceObserver(nominal=nominal, parameters=parameters)
    assert plain.GetWitnessFunctions(plain.CreateDefaultContext()) == []
    dut = ExactSlidingDisturbanceObserver(nominal=nominal, parameters=parameters)
    context = dut.CreateDefaultContext()
    modes = dut.GetModes(context).Copy()
    modes.sliding[1] = True
    context.SetAbstractState(0, modes)
    assert dut.ActiveEvents(context) == [
        (ObserverEvent.CROSSING, 0),
        (ObserverEvent.APPROACH, 0),
        (ObserverEvent.EXIT, 1),
        (ObserverEvent.CROSSING, 2),
        (ObserverEvent.APPROACH, 2),
    ]
    assert len(dut.DoGetWitnessFunctions(context)) == 5


def test_modes_slot_reads_and_writes_the_whole_modes_and_their_part():
    dut = ExactSlidingDisturbanceObserver(
        nominal=ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF),
        parameters=FixedTimeObserverParameters(),
    )
    context = dut.CreateDefaultContext()
    whole = ModesSlot(0)
    modes = whole.Get(context.get_state())
    assert modes is not whole.At(context)  # a copy to change
    modes.sliding[1] = True
    assert not whole.At(context).sliding[1]
    whole.Set(context.get_mutable_state(), modes)
    np.testing.assert_array_equal(dut.GetModes(context).sliding, [False, True, False])
    assert whole.Part(modes) is modes and whole.WithPart(modes, None) is None
    loop_modes = EventDrivenLoopModes.Initial(2)
    observer = ModesSlot(0, "observer")
    assert observer.Part(loop_modes) is loop_modes.observer
    new = _observer_modes(sliding=(True, False))
    assert observer.WithPart(loop_modes, new).observer is new


def test_given_disturbance_motion_slides_where_the_given_rate_is_admissible():
    parameters = FixedTimeObserverParameters()
    observer = ExactSlidingDisturbanceObserver(
        nominal=ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF), parameters=parameters
    )
    context = observer.CreateDefaultContext()
    context.SetAccuracy(1e-6)
    limit = 0.5 * parameters.mu2
    rate = np.array([0.5 * limit, 2.0 * limit, 0.0])
    rate_port = observer.GetInputPort("delta_rate")
    rate_port.FixValue(context, rate)
    dut = GivenDisturbanceMotion(parameters, EventDrivenIntegration(), rate_port)
    zero = np.zeros(3)
    errors = ObserverErrors(zero, zero, np.ones(3), np.ones(3))
    admissible, inadmissible = (dut.Entry(context, None, errors, i) for i in (0, 1))
    assert admissible.can_slide and not inadmissible.can_slide
    assert admissible.leave_sign is None and inadmissible.leave_sign is None
    assert admissible.values is errors
    np.testing.assert_array_equal(dut.InitialRate(context, errors), rate)


def _VtildeWhereDeltatildeVanishes(p, r: float, step: float = 2e-6) -> float:
    """vtilde / (D / mu1)^2 where deltatilde reaches zero on an arrival from a
    crossing (vtilde = 0, deltatilde = D = 1) of vtilde' = deltatilde - mu1
    sqrt(vtilde), deltatilde' = -r (fixed-step RK4; the system is homogeneous,
    so D sets only the scale)."""
    vtilde, deltatilde = 0.0, 1.0

    def Rate(v, d):
        return d - p.mu1 * np.sqrt(max(v, 0.0))

    for _ in range(int(1.0 / r / step)):
        k1 = Rate(vtilde, deltatilde)
        k2 = Rate(vtilde + 0.5 * step * k1, deltatilde - 0.5 * r * step)
        k3 = Rate(vtilde + 0.5 * step * k2, deltatilde - 0.5 * r * step)
        k4 = Rate(vtilde + step * k3, deltatilde - r * step)
        vtilde += step / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        deltatilde -= r * step
    return vtilde * p.mu1**2


def test_an_arrival_passes_by_the_sliding_set_where_r_exceeds_mu1_squared_over_8():
    """`PassesBySlidingSet` against an integration of the observer's local
    dynamics: with r = mu2 / 2 + sigma d delta_i / dt below mu1^2 / 8 an
    arrival reaches vtilde = deltatilde = 0 together (vtilde ~1e-9 of its scale
    where deltatilde vanishes, the RK4 step's error), above it vtilde is still a
    finite part of its scale there (0.018 at twice the bound)."""
    p = FixedTimeObserverParameters()
    bound = p.mu1**2 / 8.0
    assert not PassesBySlidingSet(p, bound - 0.5 * p.mu2 - 0.1)
    assert PassesBySlidingSet(p, bound - 0.5 * p.mu2 + 0.1)
    for fraction, passes in ((0.5, False), (2.0, True)):
        r = fraction * bound
        assert PassesBySlidingSet(p, r - 0.5 * p.mu2) == passes
        left = _VtildeWhereDeltatildeVanishes(p, r)
        assert (left > 1e-3) if passes else (abs(left) < 1e-6), (fraction, left)
