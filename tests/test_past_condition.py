"""Past the observer's condition, the event-driven loop against brute force on
drawn disturbance patterns (studies.beyond.past_condition: per-coordinate
amplitudes 0.01-40 N m, frequencies 5-50 rad/s, offsets -10 to 10 N m, past
the condition on one, two or all coordinates, with and without a moving
reference, on the planar benchmark and on the spatial one, free-floating).

Each case's first second is checked by `MeasureCase` (`VerifyScenario`: fixed
steps 1e-5, 2e-5, 4e-5 of the printed equations, extrapolated; the loop's own
run integrated again finer where it has leaves it did not resolve): consistent
means the loop's deviation is within the brute force's error estimate plus the
accuracy allowance. A case that is not consistent is a bug of the loop: none is
excluded or expected to fail.

Cost on the project's 2-core machine: the brute force takes about 80 s per
planar case and 130 s per spatial one when the machine is quiet (two to three
times that when shared), the loop up to 20 s planar and 150 s spatial where it
is integrated again. The suite runs DEFAULT_CASES (two planar cases drawn from
CASES with a fixed seed, one with a moving reference), about 4 minutes of one
core; the whole set, CASES (30 cases, the spatial ones included), with
PAST_CONDITION_CASES=all python -m pytest tests/test_past_condition.py -n 2
(about 50 minutes on 2 cores), or python -m studies.past_condition, which
writes the table. The broken exit rule's check adds about 2 minutes.
"""

import os
import random

import pytest

from studies.beyond.past_condition import DrawCase, MeasureCase, Summary, TableLine
from studies.engine import verification
from systems.event_driven import filippov_solve, loop_events, robust_loop

#: Every case (seed, benchmark, moving reference): 20 planar, 10 spatial.
CASES = [(seed, "planar", seed % 2 == 1) for seed in range(20)] + [
    (seed, "spatial", seed % 2 == 1) for seed in range(100, 110)
]
#: The subset run by default, drawn: a planar case with a moving reference and
#: one without (the spatial ones, up to 5 minutes each, run with the whole set;
#: tests/test_exact_integration.py checks the spatial case that found
#: `AfterSignChange`).
_PICK = random.Random(24)
DEFAULT_CASES = [
    _PICK.choice([case for case in CASES[:20] if case[2]]),
    _PICK.choice([case for case in CASES[:20] if not case[2]]),
]
SELECTED = CASES if os.environ.get("PAST_CONDITION_CASES") == "all" else DEFAULT_CASES


def _Id(case) -> str:
    seed, kind, moving = case
    return f"{kind}-{seed}{'-moving' if moving else ''}"


@pytest.mark.slow
@pytest.mark.parametrize("case", SELECTED, ids=[_Id(case) for case in SELECTED])
def test_the_loop_agrees_with_brute_force_past_the_condition(case):
    drawn = DrawCase(*case)
    # Past the condition on the drawn coordinates, by the drawing's bound.
    assert drawn.violated
    assert all(drawn.predicted_ratio[i] >= 1.5 for i in drawn.violated)
    record = MeasureCase(*case)
    assert record["consistent"], TableLine(record)


def test_the_summary_says_how_many_cases_are_consistent_and_the_largest_deviation():
    def Record(seed, kind, deviation, allowed, consistent, unresolved=0):
        return dict(
            seed=seed, kind=kind, violated=[1, 2], predicted_ratio=[0.4, 3.0, 4.4],
            moving_reference=False, deviation=deviation, allowed=allowed,
            consistent=consistent, configured_accuracy=1e-5,
            accuracy=1e-7 if unresolved else None, unresolved_leaves=unresolved,
            refinement_resolved=True, loop_seconds=4.0, brute_force_seconds=80.0,
        )  # fmt: skip

    records = [
        Record(0, "planar", 1e-4, 4e-4, True, unresolved=9),
        Record(1, "planar", 3e-4, 5e-4, True),
        Record(100, "spatial", 8e-4, 7e-4, False),
    ]
    text = Summary(records, ["past_condition_planar_2 (MemoryError)"])
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    assert len(rows) == 1 + 3  # the header and one line per case
    assert "| 0 | planar | [1, 2] | 0.4/3/4.4 | no | 9 | 1e-07 | 1.00e-04 |" in text
    assert "2 of 3 cases consistent" in text
    assert "Largest deviation 8.00e-04 (seed 100, spatial" in text
    assert "largest ratio to the allowance 1.14 (seed 100)" in text
    assert "1 runs had leaves" in text
    assert "Not measured (failed): past_condition_planar_2 (MemoryError)" in text


#: A drawn case whose coordinates enter and leave sliding within the first
#: second: with the exit rule broken, its loop departs by 4.7e-4 against
#: 3.0e-4 allowed (1.6 times; 2.2e-5 with the rule as it is).
EXIT_CASE = (16, "planar", False)


@pytest.mark.slow
def test_a_broken_exit_rule_is_found(monkeypatch):
    """The exit test's rate of delta computed with the sliding coordinates free
    (not on the sliding motion): the check says NOT consistent."""
    original = filippov_solve.CalcDeltaRate
    sliding_calls = []

    def RateWithCoordinatesFree(law, inputs, flow, state, modes, solution):
        sliding_calls.append(bool(modes.observer.sliding.any()))
        free = modes.Copy()
        free.observer.sliding[:] = False
        solution = filippov_solve.SolveAt(law, inputs, state, free)
        return original(law, inputs, flow, state, free, solution)

    # The rate the exit witnesses read (the loop's cache entry) and the one
    # the transitions' exits of inadmissible coordinates use.
    monkeypatch.setattr(robust_loop, "CalcDeltaRate", RateWithCoordinatesFree)
    monkeypatch.setattr(loop_events, "CalcDeltaRate", RateWithCoordinatesFree)
    drawn = DrawCase(*EXIT_CASE)
    result = verification.VerifyScenario(drawn.scenario, seconds=1.0)
    assert any(sliding_calls), "the case never slid: no exit was tested"
    assert not result["consistent"], verification.Describe(result)
    assert result["max_deviation"] > 1.3 * result["allowed_deviation"]


def test_the_study_measures_the_cases_of_this_test():
    """The seed list is this file's; the study (make past-condition) writes the
    table of the same cases."""
    from studies.beyond import past_condition

    assert tuple(CASES) == past_condition.CASES
