"""The event-driven loop's shortcuts give the same results as what they replace:
small_linalg against numpy.linalg (bit for bit), LastValue's reuse, the modes'
copies against deepcopy, and the closed loop's reuse of repeated solutions."""

import copy

import numpy as np
import pytest

from systems.event_driven.arrival_modes import ArrivalModes
from systems.event_driven.observer_modes import ObserverModes
from systems.event_driven.robust_loop import EventDrivenLoopModes
from systems.last_value import ArraysKey, LastValue
from systems.small_linalg import Inverse, Solve


def _Matrices(n: int, count: int = 200):
    rng = np.random.default_rng(n)
    for _ in range(count):
        a = rng.normal(size=(n, n))
        yield a @ a.T + 0.1 * np.eye(n), rng.normal(size=n)


@pytest.mark.parametrize("n", [1, 3, 7, 13])
def test_small_linalg_is_numpy_linalg_bit_for_bit(n):
    for a, b in _Matrices(n):
        assert np.array_equal(Inverse(a), np.linalg.inv(a))
        assert np.array_equal(Solve(a, b), np.linalg.solve(a, b))
        # Transposed (Fortran-ordered) and sub-block operands, as the loop has.
        assert np.array_equal(Solve(a.T, b), np.linalg.solve(a.T, b))
        S = np.arange(n) % 2 == 0
        block = a[np.ix_(S, S)]
        assert np.array_equal(Solve(block, b[S]), np.linalg.solve(block, b[S]))


def test_small_linalg_refuses_a_singular_matrix_as_numpy_does():
    singular = np.array([[1.0, 2.0], [2.0, 4.0]])
    with pytest.warns(RuntimeWarning), pytest.raises(np.linalg.LinAlgError):
        Inverse(singular)
    with pytest.warns(RuntimeWarning), pytest.raises(np.linalg.LinAlgError):
        Solve(np.zeros((2, 2)), np.ones(2))


def test_last_value_reuses_only_equal_keys():
    calls = []
    memo = LastValue(2)

    def compute(x):
        calls.append(x)
        return object()

    a, b, c = (np.array([x, 1.0]) for x in (0.0, 1.0, 2.0))
    first = memo.Get(ArraysKey(a), lambda: compute(0))
    assert memo.Get(ArraysKey(a.copy()), lambda: compute(0)) is first
    memo.Get(ArraysKey(b), lambda: compute(1))
    assert memo.Get(ArraysKey(a), lambda: compute(0)) is first  # still held
    memo.Get(ArraysKey(c), lambda: compute(2))  # drops a, the oldest
    memo.Get(ArraysKey(a), lambda: compute(0))
    assert calls == [0, 1, 2, 0]
    # -0.0 and 0.0 are different bytes: recomputed, never confused.
    assert ArraysKey(np.array([0.0])) != ArraysKey(np.array([-0.0]))


def test_mode_copies_equal_deepcopy_and_are_independent():
    modes = EventDrivenLoopModes(
        ObserverModes(np.array([True, False, True]), np.array([1.0, -1.0, 1.0])),
        ArrivalModes(
            np.array([False, True, False]),
            np.array([True, False, False]),
            np.array([1.0, -1.0, -1.0]),
            np.array([-1.0, 1.0, 1.0]),
        ),
    )
    for copied in (modes.Copy(), copy.deepcopy(modes)):
        assert repr(copied) == repr(modes)
        copied.observer.sliding[0] = False
        copied.arrival.error_sign[1] = 1.0
        assert modes.observer.sliding[0] and modes.arrival.error_sign[1] == -1.0


def test_closed_loop_reuses_repeated_solutions_with_the_same_result():
    """Drake recomputes the loop's solution at unchanged inputs; the reused one
    is the one a recomputation gives."""
    from pydrake.systems.analysis import Simulator

    from diagrams.closed_loop import MakeClosedLoop
    from diagrams.scenario import Scenario

    closed_loop = MakeClosedLoop(Scenario())
    loop = closed_loop.controller
    simulator = Simulator(closed_loop.diagram)
    context = simulator.get_mutable_context()
    context.SetAccuracy(closed_loop.scenario.simulator_config.accuracy)
    closed_loop.SetInitialConditions(context)
    simulator.Initialize()
    simulator.AdvanceTo(0.05)
    loop_context = loop.GetMyContextFromRoot(context)
    first = loop.get_tau_c_output_port().Eval(loop_context).copy()
    # Invalidate without changing the state: the solution is reused.
    state = context.get_mutable_continuous_state_vector()
    state.SetFromVector(state.CopyToVector())
    assert np.array_equal(loop.get_tau_c_output_port().Eval(loop_context), first)
    # A fresh computation (no reuse) gives the same bits.
    loop._last_solution = LastValue(1)
    state.SetFromVector(state.CopyToVector())
    assert np.array_equal(loop.get_tau_c_output_port().Eval(loop_context), first)
