"""The equations of the bounded robust controller
(systems.bounded_robust_controller, docs/bounded_robust.md), each in one named
function: (17)'s acceleration bounded and with a bounded gain near zero, the
bounded torque of (30), the rate-limited command, the observer's drift with
the applied torque, and the actuator-fault estimate and its inverse."""

import dataclasses

import numpy as np

from systems.fixed_time_laws import (
    CalcComputedTorque,
    CalcFixedTimePDAcceleration,
    CalcRobustTorque,
    FixedTimePDParameters,
    sig,
)
from systems.small_linalg import Solve

__all__ = [
    "LinearLayerSig",
    "PositionPart",
    "VelocityPart",
    "SaturationLevel",
    "CalcBoundedAcceleration",
    "CalcBoundedTorque",
    "ScaleFactor",
    "RateLimitedCommand",
    "AppliedTorqueDrift",
    "FilteredEstimate",
    "ActuatorFaultSums",
    "UpdateActuatorFaultSums",
    "ActuatorFaultEstimate",
    "InvertActuator",
    "DeliverableLimit",
    "ReallocatedTorque",
]


def LinearLayerSig(x: np.ndarray, a: float, width: float) -> np.ndarray:
    """sig^a(x) = |x|^a sgn(x) outside |x| < width, and inside it the line
    width^(a-1) x that meets it at +-width (width 0: sig^a itself). For a < 1
    the slope of sig^a is unbounded at 0; the layer bounds it by width^(a-1),
    so that measurement noise and a torque-rate limit see a finite gain."""
    abs_x = np.abs(x)
    powered = sig(x, a, abs_x)
    if width == 0.0:
        return powered
    return np.where(abs_x < width, width ** (a - 1.0) * x, powered)


def _PowerPair(k, a, h, b, x, width: float) -> np.ndarray:
    """k sig^a(x) + h sig^b(x), sig^a with the linear layer of `width`."""
    x = np.asarray(x, float)
    return k * LinearLayerSig(x, a, width) + h * sig(x, b)


def PositionPart(p: FixedTimePDParameters, q_e, width: float = 0.0) -> np.ndarray:
    """P(q) = k1 sig^a1(q) + h1 sig^b1(q), (17)'s position part, sig^a1 with
    the linear layer of `width` (`LinearLayerSig`; 0: none)."""
    alpha1, _, beta1, _ = p.Exponents()
    return _PowerPair(p.k1, alpha1, p.h1, beta1, q_e, width)


def VelocityPart(p: FixedTimePDParameters, v_e, width: float = 0.0) -> np.ndarray:
    """D(v) = k2 sig^a2(v) + h2 sig^b2(v), (17)'s velocity part, sig^a2 with
    the linear layer of `width` (`LinearLayerSig`; 0: none)."""
    _, alpha2, _, beta2 = p.Exponents()
    return _PowerPair(p.k2, alpha2, p.h2, beta2, v_e, width)


def SaturationLevel(
    M: np.ndarray,
    slack: np.ndarray,
    level_factor: float = 2.0,
    fixed_level: float | None = None,
) -> float:
    """The level A of `CalcBoundedAcceleration`: `fixed_level`, or
    level_factor min_i s_i / M_ii over the coordinates with slack s_i > 0 (0
    if none has any): a coordinate the limits cannot hold does not stop the
    others' feedback."""
    if fixed_level is not None:
        return fixed_level
    authority = (slack / np.diag(M))[slack > 0.0]
    return level_factor * float(authority.min()) if authority.size else 0.0


def CalcBoundedAcceleration(
    p: FixedTimePDParameters,
    q_e: np.ndarray,
    v_e: np.ndarray,
    level: float,
    layer: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """-(sat_level(P(q_e)) + sat_level(D(v_e))), P(q) = k1 sig^a1(q) + h1
    sig^b1(q), D(v) = k2 sig^a2(v) + h2 sig^b2(v): (17)'s acceleration with its
    position and velocity parts each saturated at `level` (>= 0), the
    fractional powers a1, a2 < 1 taken with `LinearLayerSig` of widths
    `layer` = (position, velocity). level inf and no layer: (17) bit for bit."""
    if level == np.inf and layer == (0.0, 0.0):
        return CalcFixedTimePDAcceleration(p, q_e, v_e)
    position = PositionPart(p, q_e, layer[0])
    velocity = VelocityPart(p, v_e, layer[1])
    return -(np.clip(position, -level, level) + np.clip(velocity, -level, level))


def CalcBoundedTorque(
    p: FixedTimePDParameters,
    M: np.ndarray,
    bias: np.ndarray,
    q_e: np.ndarray,
    v_e: np.ndarray,
    a_d: np.ndarray,
    deltahat: np.ndarray,
    torque_limit: np.ndarray | None,
    level_factor: float = 2.0,
    layer: tuple[float, float] = (0.0, 0.0),
    fixed_level: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(tau, authority_exceeded): (30) with `CalcBoundedAcceleration` at the
    level A = level_factor min_i s_i / M_ii, s = L - |tau_0|, tau_0 = M (a_d -
    deltahat) + bias (or A = `fixed_level`, the constant level of the
    convergence argument), its feedback M u then scaled by the largest lambda in
    [0, 1] that keeps tau_0 + lambda M u within L (`ScaleFactor`), so |tau|
    <= L whenever s > 0; a coordinate with s_i <= 0 is flagged (1.0) and its
    command clipped to L, the level and the scale then taken over the others.
    torque_limit None: (30) (with the layer, if any), no flags."""
    n = len(q_e)
    if torque_limit is None:
        u = CalcBoundedAcceleration(p, q_e, v_e, np.inf, layer)
        return CalcRobustTorque(M, CalcComputedTorque(M, bias, u, a_d), deltahat), (
            np.zeros(n)
        )
    feedforward = M @ (a_d - deltahat) + bias
    slack = torque_limit - np.abs(feedforward)
    has_slack = slack > 0.0
    # A coordinate the limits cannot hold is clipped; the level and the scale
    # are the others' (else one such coordinate would stop every feedback).
    level = SaturationLevel(M, slack, level_factor, fixed_level)
    feedback = M @ CalcBoundedAcceleration(p, q_e, v_e, level, layer)
    scale = ScaleFactor(feedforward, feedback, torque_limit, considered=has_slack)
    tau = feedforward + scale * feedback
    return np.clip(tau, -torque_limit, torque_limit), (~has_slack).astype(float)


def ScaleFactor(
    feedforward: np.ndarray,
    feedback: np.ndarray,
    torque_limit: np.ndarray,
    considered: np.ndarray | None = None,
) -> float:
    """The largest lambda in [0, 1] with |feedforward + lambda feedback| <=
    torque_limit for each `considered` coordinate (a mask; None: all), whose
    feedforward must be within the limit."""
    room = np.where(feedback > 0.0, torque_limit - feedforward,
                    -torque_limit - feedforward)  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(feedback != 0.0, room / feedback, np.inf)
    if considered is not None:
        ratios = ratios[considered]
    return float(np.clip(np.min(ratios, initial=1.0), 0.0, 1.0))


def RateLimitedCommand(
    tau: np.ndarray, previous: np.ndarray, max_step: np.ndarray | None
) -> np.ndarray:
    """previous + clip(tau - previous, -max_step, max_step) (None: tau)."""
    if max_step is None:
        return tau
    return previous + np.clip(tau - previous, -max_step, max_step)


def AppliedTorqueDrift(
    drift_commanded: np.ndarray,
    M: np.ndarray,
    tau_c: np.ndarray,
    tau_applied: np.ndarray,
) -> np.ndarray:
    """The observer's drift over the last interval with the torque tau_a the
    actuator applied: M*^-1 (tau_a - C* v) - a_d = drift(tau_c) + M*^-1 (tau_a
    - tau_c), M = M* at the interval's start (drift(tau_c) itself, bit for bit,
    when tau_a = tau_c)."""
    if np.array_equal(tau_applied, tau_c):
        return drift_commanded
    return drift_commanded + Solve(M, tau_applied - tau_c)


def FilteredEstimate(
    filtered: np.ndarray, deltahat: np.ndarray, period: float, time_constant: float
) -> np.ndarray:
    """One step of the first-order filter of deltahat with `time_constant` (s;
    0: deltahat itself), exact for a held input: filtered + (1 - exp(-T /
    time_constant)) (deltahat - filtered)."""
    if time_constant == 0.0:
        return deltahat
    return filtered + (-np.expm1(-period / time_constant)) * (deltahat - filtered)


@dataclasses.dataclass
class ActuatorFaultSums:
    """The exponentially weighted sums of the least-squares fit tau_a = e tau_c
    + b per coordinate (each an array over the coordinates)."""

    cc: np.ndarray
    c: np.ndarray
    one: np.ndarray
    ac: np.ndarray
    a: np.ndarray

    @classmethod
    def Zero(cls, n: int) -> "ActuatorFaultSums":
        return cls(*(np.zeros(n) for _ in range(5)))

    def Vector(self) -> np.ndarray:
        return np.concatenate([self.cc, self.c, self.one, self.ac, self.a])

    @classmethod
    def FromVector(cls, values: np.ndarray) -> "ActuatorFaultSums":
        return cls(*np.split(np.asarray(values, float), 5))


def UpdateActuatorFaultSums(
    sums: ActuatorFaultSums, tau_c: np.ndarray, tau_a: np.ndarray, forgetting: float
) -> ActuatorFaultSums:
    """The sums after the pair (tau_c, tau_a): the command held over the last
    interval and the torque the actuator applied over it, older pairs weighted
    by `forgetting` in (0, 1] per sample."""
    lam = forgetting
    return ActuatorFaultSums(
        cc=lam * sums.cc + tau_c * tau_c,
        c=lam * sums.c + tau_c,
        one=lam * sums.one + 1.0,
        ac=lam * sums.ac + tau_a * tau_c,
        a=lam * sums.a + tau_a,
    )


def ActuatorFaultEstimate(
    sums: ActuatorFaultSums, prior_weight: float
) -> tuple[np.ndarray, np.ndarray]:
    """(e, b): the weighted least-squares fit of tau_a = e tau_c + b with the
    prior e = 1, b = 0 of weight `prior_weight` (N m^2 on e, 1 on b; > 0), so
    that the fit is defined before the command has varied: the normal
    equations [cc + w, c; c, one + 1] [e; b] = [ac + w; a]."""
    w = prior_weight
    a11, a12, a22 = sums.cc + w, sums.c, sums.one + 1.0
    r1, r2 = sums.ac + w, sums.a
    det = a11 * a22 - a12 * a12
    return (a22 * r1 - a12 * r2) / det, (a11 * r2 - a12 * r1) / det


def InvertActuator(
    tau: np.ndarray, effectiveness: np.ndarray, bias: np.ndarray
) -> np.ndarray:
    """The command (tau - b) / e that an actuator applying e tau_c + b turns
    into tau (the fault accommodated by the inverse of its estimate)."""
    return (tau - bias) / effectiveness


def DeliverableLimit(
    torque_limit: np.ndarray, effectiveness: np.ndarray, bias: np.ndarray
) -> np.ndarray:
    """The torque an actuator that applies e clip(tau_c, +-L) + b delivers for
    any sign: e L - |b| per coordinate (<= 0: none in one direction)."""
    return effectiveness * torque_limit - np.abs(bias)


def ReallocatedTorque(
    M: np.ndarray,
    bias: np.ndarray,
    tau: np.ndarray,
    stuck: np.ndarray,
    held: np.ndarray,
) -> np.ndarray:
    """The torque with the stuck coordinates (boolean mask) at their `held`
    torque and the healthy ones reallocated so that their accelerations are
    those `tau` gives with every actuator: with a = M^-1 (tau - bias) and the
    partition h (healthy), s (stuck), the second block row of M a' = tau' -
    bias gives a'_s, and the first tau'_h = (M_hh - M_hs M_ss^-1 M_sh) a_h +
    M_hs M_ss^-1 (held_s - bias_s) + bias_h (a Schur complement)."""
    h, s = ~stuck, stuck
    if not s.any():
        return tau
    a = Solve(M, tau - bias)
    M_hs_over_ss = M[np.ix_(h, s)] @ np.linalg.inv(M[np.ix_(s, s)])
    schur = M[np.ix_(h, h)] - M_hs_over_ss @ M[np.ix_(s, h)]
    result = np.array(held, float)
    result[h] = schur @ a[h] + M_hs_over_ss @ (held[s] - bias[s]) + bias[h]
    return result
