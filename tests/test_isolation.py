"""`WitnessIsolationStepLimit` on a system whose zero is known in closed form:
x' = 1 from x(0) = 0 with the witness ZERO - x, which falls through zero at
t = ZERO; with x linear the integrator's steps are its maximum step, so the
isolation alone decides how many steps the zero costs."""

import math
import warnings

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    EventStatus,
    LeafSystem,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

from systems.event_driven.isolation import WitnessIsolationStepLimit

ZERO = 0.337
ACCURACY = 1e-5
MAXIMUM_STEP = 0.1


class _Ramp(LeafSystem):
    """x' = 1; the witness ZERO - x records the time its event is handled."""

    def __init__(self):
        super().__init__()
        self.DeclareContinuousState(1)
        self.event_times = []
        self._witness = self.MakeWitnessFunction(
            "x reaches ZERO",
            WitnessFunctionDirection.kPositiveThenNonPositive,
            lambda context: ZERO - context.get_continuous_state_vector()[0],
            UnrestrictedUpdateEvent(self._Record),
        )

    def _Record(self, context, event, state):
        self.event_times.append(context.get_time())
        return EventStatus.Succeeded()

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.get_mutable_vector().SetAtIndex(0, 1.0)

    def DoGetWitnessFunctions(self, context):
        return [self._witness] if not self.event_times else []


def _Run(*, limited: bool, monitor=None, fixed_step: bool = False):
    ramp = _Ramp()
    simulator = Simulator(ramp)
    integrator = simulator.get_mutable_integrator()
    integrator.set_fixed_step_mode(fixed_step)
    integrator.set_target_accuracy(ACCURACY)
    context = simulator.get_mutable_context()
    context.SetAccuracy(ACCURACY)
    step_limit = None
    if limited:
        step_limit = WitnessIsolationStepLimit(simulator, monitor=monitor)
        step_limit.SetMaximumStepSize(MAXIMUM_STEP)
        simulator.set_monitor(step_limit)
    else:
        integrator.set_maximum_step_size(MAXIMUM_STEP)
    simulator.Initialize()
    status = simulator.AdvanceTo(0.6)
    return ramp, simulator, step_limit, status


def test_the_zero_is_isolated_to_the_same_window_in_a_bisection():
    # Drake's Simulator isolates a zero to 0.01 times the accuracy (in s).
    window = ACCURACY * 0.01
    plain, plain_simulator, _, _ = _Run(limited=False)
    ramp, simulator, step_limit, _ = _Run(limited=True)
    for system in (plain, ramp):
        assert len(system.event_times) == 1
        assert abs(system.event_times[0] - ZERO) <= window
    plain_steps = plain_simulator.get_integrator().get_num_steps_taken()
    steps = simulator.get_integrator().get_num_steps_taken()
    # Eleven steps to 0.6 without the zero (measured), and a bisection of the
    # bracketing step down to the window costs at most two integrator steps
    # per halving.
    halvings = math.ceil(math.log2(MAXIMUM_STEP / window))
    assert steps <= 11 + 2 * halvings < plain_steps
    assert step_limit.num_limited_steps() > 0
    # The limit is lifted after the zero: the last steps are the full ones.
    assert simulator.get_integrator().get_maximum_step_size() == MAXIMUM_STEP


def test_the_callers_monitor_runs_after_and_may_stop_the_simulation():
    seen = []

    def Stop(context):
        seen.append(context.get_time())
        if context.get_time() >= 0.2:
            return EventStatus.ReachedTermination(None, "stop at 0.2")
        return EventStatus.Succeeded()

    _, simulator, _, status = _Run(limited=True, monitor=Stop)
    # Called at the start and after every step, until the first at 0.2 or later.
    assert seen[0] == 0.0 and seen[-2] < 0.2 <= seen[-1]
    assert len(seen) == simulator.get_num_steps_taken() + 1
    assert simulator.get_context().get_time() == seen[-1]
    assert "stop at 0.2" in status.FormatMessage()


def test_in_fixed_step_mode_no_step_is_limited():
    _, _, step_limit, _ = _Run(limited=True, fixed_step=True)
    assert step_limit.num_limited_steps() == 0


def test_bad_arguments_are_refused():
    simulator = Simulator(_Ramp())
    with pytest.raises(TypeError, match="pydrake Simulator, got str"):
        WitnessIsolationStepLimit("simulator")
    with pytest.raises(TypeError, match="monitor must be callable"):
        WitnessIsolationStepLimit(simulator, monitor=3)
    step_limit = WitnessIsolationStepLimit(simulator)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match=f"maximum_step_size={bad!r}"):
            step_limit.SetMaximumStepSize(bad)


def _ModeSwitchTimes(result) -> list[tuple[int, float]]:
    """(coordinate, time) of every change of a logged observer_sliding flag."""
    sliding = result.signals["observer_sliding"]  # (samples, n)
    changed = sliding[1:] != sliding[:-1]
    return [
        (int(i), float(result.t[k + 1]))
        for k, i in zip(*changed.nonzero(), strict=True)
    ]


@pytest.mark.slow
def test_the_logged_mode_switches_of_the_closed_loop_are_converged():
    """Case 1's first 0.2 s (seven observer mode switches, two of them 8 us
    apart): the logs show every switch at the time of its event, whatever the
    accuracy, since the step after an isolated event is short."""
    import dataclasses

    from pydrake.systems.analysis import SimulatorConfig

    from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
    from diagrams.scenario import Scenario
    from studies.engine.scenarios import CaseScenario
    from studies.engine.simulation import DETAIL

    scenario = dataclasses.replace(
        CaseScenario(Scenario(), "case1", "robust"), duration=0.2
    )
    tight = dataclasses.replace(
        scenario,
        simulator_config=SimulatorConfig(
            integration_scheme="runge_kutta3", accuracy=1e-8, max_step_size=0.1
        ),
    )
    with warnings.catch_warnings():
        # The observer's condition fails only briefly, at the law's crossings:
        # recorded, not warned about.
        warnings.simplefilter("error")
        runs = [SimulateClosedLoop(MakeClosedLoop(s), detail=DETAIL)
                for s in (scenario, tight)]  # fmt: skip
    for run in runs:
        violations = run.metrics["observer_condition_violations"]
        assert {v["kind"] for v in violations.values()} == {"brief"}
    switches = [_ModeSwitchTimes(run) for run in runs]
    assert len(switches[0]) == 7
    assert [i for i, _ in switches[0]] == [i for i, _ in switches[1]]
    for (_, t), (_, t_tight) in zip(*switches, strict=True):
        assert abs(t - t_tight) < 5e-6
    assert runs[0].integrator["isolation_limited_steps"] > 0


@pytest.mark.slow
def test_a_crossing_no_witness_can_see_is_handled_at_the_next_step(monkeypatch):
    """RK5 at the loosest supported accuracy on case 3: after q2's exit at
    0.083 s a coarse step carries vtilde_2 across before its crossing witness
    is ever positive (`ObserverModeLogic.MissedCrossings`). Handled at the next
    step start, q2 slides again within 25 ms (RK3 at 1e-9: 0.106 s), and the
    run follows the reference; left alone, q2 stayed free with its sign on the
    wrong side until 3.5 s and the errors grew to 13.9 rad."""
    import dataclasses

    from pydrake.systems.analysis import SimulatorConfig

    from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
    from diagrams.scenario import Scenario
    from studies.engine.scenarios import CaseScenario
    from studies.engine.simulation import DETAIL
    from systems.event_driven.observer_events import ObserverModeLogic

    caught = []
    missed_crossings = ObserverModeLogic.MissedCrossings

    def Recorded(self, context):
        missed = missed_crossings(self, context)
        caught.extend((context.get_time(), i) for i in missed)
        return missed

    monkeypatch.setattr(ObserverModeLogic, "MissedCrossings", Recorded)
    scenario = dataclasses.replace(
        CaseScenario(Scenario(), "case3", "robust"),
        duration=0.2,
        simulator_config=SimulatorConfig(
            integration_scheme="runge_kutta5", accuracy=1e-3, max_step_size=0.1
        ),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # brief violations only (at the crossings)
        result = SimulateClosedLoop(MakeClosedLoop(scenario), detail=DETAIL)
    violations = result.metrics["observer_condition_violations"]
    assert {v["kind"] for v in violations.values()} == {"brief"}
    sliding = result.signals["observer_sliding"]  # (samples, n)
    after = result.t >= 0.11
    assert np.all(sliding[after] == 1.0)
    q_e = result.signals["q"] - result.signals["q_d"]
    assert np.abs(q_e).max() < 0.21
    # The catch fired on q2, just after its exit at 0.083 s.
    assert any(i == 2 and 0.083 < t < 0.084 for t, i in caught)
