"""The closed loop's Filippov solution at one state: the law (17) (or the
arrived law), the observer's sliding components and the torque (30), and the
rate of the lumped disturbance along the flow. Plain functions of numpy arrays
(no Context): `EventDrivenRobustLoop` reads its inputs and state and calls them.

While observer coordinate i slides the exact solution has deltahat_i = delta_i,
where delta depends on the torque that deltahat itself produces: with tau_c =
tau - M* deltahat and the plant's vdot = a0 + K tau_c (`AffineAcceleration`),

    delta = c + (I - G) deltahat,   G = K M*,   c = a0 + K tau - (u + a_d),

so the sliding components S solve G_SS deltahat_S = c_S - G_SF deltahat_F.
The rate d delta / dt (for the exit test) is a central difference along the
flow, the modes held.
"""

import dataclasses

import numpy as np

from systems.event_driven.observer_modes import (
    CalcFreeObserverRates,
    ObserverErrors,
    SlidingRateLimit,
)
from systems.event_driven.plant_acceleration_model import (
    AffineAcceleration,
    AffineAccelerationRate,
)
from systems.fixed_time_laws import (
    CalcComputedTorque,
    CalcFixedTimePDAcceleration,
    CalcLumpedDisturbance,
    CalcRobustTorque,
    FixedTimeObserverParameters,
    FixedTimePDParameters,
)
from systems.last_value import ArraysKey
from systems.small_linalg import Solve

__all__ = [
    "LoopInputs",
    "FlowInputs",
    "LoopState",
    "FilippovSolution",
    "ClosedLoopLaw",
    "CalcLoopLaw",
    "SolveFilippov",
    "SolveAt",
    "SolutionKey",
    "CalcFreeLoopObserverRates",
    "CalcDeltaRate",
    "CalcSlidingRate",
    "CalcLoopObserverErrors",
    "CalcLoopObserverDerivatives",
    "CalcObserverCondition",
]


@dataclasses.dataclass
class LoopInputs:
    """The loop's inputs that the solution reads: q, v, q_d, v_d, a_d and the
    plant's acceleration map."""

    q: np.ndarray
    v: np.ndarray
    q_d: np.ndarray
    v_d: np.ndarray
    a_d: np.ndarray
    model: AffineAcceleration


@dataclasses.dataclass
class FlowInputs:
    """What the rate along the flow reads besides `LoopInputs`: the desired
    jerk j_d and the plant's maps one time step back and ahead."""

    j_d: np.ndarray
    model_rate: AffineAccelerationRate


@dataclasses.dataclass
class LoopState:
    """The observer's state [vhat_e; deltahat] (not its outputs)."""

    vhat_e: np.ndarray
    deltahat: np.ndarray


@dataclasses.dataclass
class FilippovSolution:
    """Everything the outputs, derivatives and witnesses need at one state."""

    q_e: np.ndarray
    v_e: np.ndarray
    u: np.ndarray  # the error acceleration of the law
    tau: np.ndarray  # the law (17) (or the arrived law), before compensation
    deltahat: np.ndarray  # output: state, with the sliding components solved
    tau_c: np.ndarray
    delta: np.ndarray  # the plant's lumped disturbance at this torque
    vdot: np.ndarray  # the plant's reduced acceleration at this torque


@dataclasses.dataclass
class ClosedLoopLaw:
    """What the solve needs of the loop: the nominal model (anything with
    CalcMassMatrixAndBiasTermUnchecked(q, v) -> (M*, C* v)), the law's and the
    observer's parameters and the arrived law's damping rate. `blocks` remembers
    np.ix_'s index arrays per sliding set (`_Blocks`)."""

    nominal: object
    pd: FixedTimePDParameters
    observer: FixedTimeObserverParameters
    arrival_damping_rate: float
    exponents: tuple = None
    blocks: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if self.exponents is None:
            self.exponents = self.pd.Exponents()


def CalcLoopLaw(law: ClosedLoopLaw, q_e, v_e, arrived) -> np.ndarray:
    """The error acceleration u: (17)'s bracket, or the arrived law."""
    u = CalcFixedTimePDAcceleration(law.pd, q_e, v_e, law.exponents)
    if arrived.any():
        w = law.arrival_damping_rate
        u = np.where(arrived, -(w * w * q_e + 2.0 * w * v_e), u)
    return u


def _Blocks(law: ClosedLoopLaw, S: np.ndarray) -> tuple:
    """np.ix_'s index arrays of the blocks (S, ~S) and (S, S) of a matrix,
    remembered per sliding set (indexing with the same arrays gives the
    same arrays, in the same memory order, so the same products)."""
    key = S.tobytes()
    blocks = law.blocks.get(key)
    if blocks is None:
        rows, free = np.ix_(S, ~S)
        blocks = law.blocks[key] = (rows, free, np.ix_(S, S)[1])
    return blocks


def SolveFilippov(
    law: ClosedLoopLaw, q, v, q_d, v_d, a_d, deltahat_state, model, modes
) -> FilippovSolution:
    """The solution at (q, v), the reference (q_d, v_d, a_d), the observer's
    deltahat state and the plant's map `model`, in `modes` (the observer's
    sliding set and the law's arrivals: `EventDrivenLoopModes`)."""
    M, bias = law.nominal.CalcMassMatrixAndBiasTermUnchecked(q, v)
    q_e, v_e = q - q_d, v - v_d
    u = CalcLoopLaw(law, q_e, v_e, modes.arrival.arrived)
    tau = CalcComputedTorque(M, bias, u, a_d)
    K = model.gain
    G = K @ M
    # (13) at the uncompensated torque tau, whose nominal prediction is u + a_d;
    # the compensation -M* deltahat then changes it by (I - G) deltahat.
    c = CalcLumpedDisturbance(model.offset + K @ tau, u + a_d)
    S = modes.observer.sliding
    if S.all():  # the usual case once the observer has converged
        deltahat = Solve(G, c)
    else:
        deltahat = deltahat_state.copy()
        if S.any():
            sliding_rows, free_columns, sliding_columns = _Blocks(law, S)
            rhs = c[S] - G[sliding_rows, free_columns] @ deltahat[~S]
            deltahat[S] = Solve(G[sliding_rows, sliding_columns], rhs)
    tau_c = CalcRobustTorque(M, tau, deltahat)
    delta = c + deltahat - G @ deltahat
    vdot = model.offset + K @ tau_c
    return FilippovSolution(q_e, v_e, u, tau, deltahat, tau_c, delta, vdot)


def SolveAt(law: ClosedLoopLaw, inputs: LoopInputs, state: LoopState, modes):
    """`SolveFilippov` at the loop's inputs and observer state."""
    return SolveFilippov(law, inputs.q, inputs.v, inputs.q_d, inputs.v_d,
                         inputs.a_d, state.deltahat, inputs.model, modes)  # fmt: skip


def SolutionKey(inputs: LoopInputs, state: LoopState, modes) -> bytes:
    """The key (`ArraysKey`) of everything `SolveAt` reads."""
    model = inputs.model
    return ArraysKey(inputs.q, inputs.v, inputs.q_d, inputs.v_d, inputs.a_d,
                     state.deltahat, model.offset, model.gain,
                     modes.observer.sliding, modes.arrival.arrived)  # fmt: skip


def CalcFreeLoopObserverRates(
    law: ClosedLoopLaw, solution: FilippovSolution, state: LoopState, sign
) -> tuple[np.ndarray, np.ndarray]:
    """(vhat_e', deltahat') of the observer with the held signs `sign` at
    `state` (`CalcFreeObserverRates`)."""
    # (27)'s M*^-1 (tau_c - C* v) + deltahat - a_d, using tau_c = M* (u + a_d -
    # deltahat_out) + C* v: it is u on every free coordinate.
    drift = solution.u - solution.deltahat + state.deltahat
    return CalcFreeObserverRates(law.observer, state.vhat_e - solution.v_e, sign, drift)


def CalcDeltaRate(
    law: ClosedLoopLaw,
    inputs: LoopInputs,
    flow: FlowInputs,
    state: LoopState,
    modes,
    solution: FilippovSolution,
) -> np.ndarray:
    """d delta / dt along the flow of the closed loop in `modes` (the rate on a
    sliding coordinate depends on the sliding set, since delta depends on
    deltahat through the torque), at `state` with `solution` its solution."""
    q, v, q_d, v_d, a_d = inputs.q, inputs.v, inputs.q_d, inputs.v_d, inputs.a_d
    deltahat = state.deltahat
    rate = flow.model_rate
    h = rate.time_step
    j_d = flow.j_d
    # The free coordinates' deltahat' (the sliding ones are solved for, and
    # with every coordinate sliding SolveFilippov does not read the state).
    if modes.observer.sliding.all():
        deltahat_rate = np.zeros(len(q))
    else:
        sign = modes.observer.sign
        deltahat_rate = CalcFreeLoopObserverRates(law, solution, state, sign)[1]
    deltas = []
    for s, model in ((-1.0, rate.minus), (1.0, rate.plus)):
        step = s * h
        shifted = SolveFilippov(
            law,
            q + step * v,
            v + step * solution.vdot,
            q_d + step * v_d,
            v_d + step * a_d,
            a_d + step * j_d,
            deltahat + step * deltahat_rate,
            model,
            modes,
        )
        deltas.append(shifted.delta)
    return (deltas[1] - deltas[0]) / (2.0 * h)


def CalcSlidingRate(
    law: ClosedLoopLaw,
    inputs: LoopInputs,
    flow: FlowInputs,
    state: LoopState,
    modes,
    i: int,
) -> tuple[float, FilippovSolution]:
    """d delta_i / dt with coordinate i sliding (the other coordinates as in
    `modes`), the rate the equivalent sgn must balance (it is -2 / mu2 times
    it), and the solution with coordinate i sliding."""
    candidate = modes.Copy()
    candidate.observer.sliding[i] = True
    solution = SolveAt(law, inputs, state, candidate)
    rate = CalcDeltaRate(law, inputs, flow, state, candidate, solution)
    return float(rate[i]), solution


def CalcLoopObserverErrors(
    state: LoopState, solution: FilippovSolution
) -> ObserverErrors:
    """(vtilde, deltatilde) of the observer state against the solution's v_e and
    delta, the values it takes on the sliding set."""
    return ObserverErrors(
        state.vhat_e - solution.v_e,
        state.deltahat - solution.delta,
        solution.v_e,
        solution.delta,
    )


def CalcLoopObserverDerivatives(
    law: ClosedLoopLaw, solution: FilippovSolution, state: LoopState, observer_modes
) -> np.ndarray:
    """[vhat_e'; deltahat'] with the free coordinates' rates
    (`CalcFreeLoopObserverRates` with their held signs) and zero on the sliding
    ones: those are held on the sliding set by the outputs, and their state is
    refreshed when they leave it."""
    sliding = observer_modes.sliding
    vhat_rate, deltahat_rate = CalcFreeLoopObserverRates(
        law, solution, state, observer_modes.sign
    )
    return np.concatenate(
        [
            np.where(sliding, 0.0, vhat_rate),
            np.where(sliding, 0.0, deltahat_rate),
        ]
    )


def CalcObserverCondition(
    law: ClosedLoopLaw,
    inputs: LoopInputs,
    flow: FlowInputs,
    state: LoopState,
    modes,
    delta_rate: np.ndarray,
) -> np.ndarray:
    """|d delta_i / dt| / (mu2 / 2) on the motion with coordinate i sliding (the
    magnitude of its equivalent sgn; above 1 where it cannot slide), from
    `delta_rate` (in `modes`) on the sliding coordinates and `CalcSlidingRate`
    on the free ones."""
    rate = delta_rate.copy()
    for i in np.flatnonzero(~modes.observer.sliding):
        rate[i] = CalcSlidingRate(law, inputs, flow, state, modes, i)[0]
    return np.abs(rate) / SlidingRateLimit(law.observer)
