"""Parameters and right-hand sides of the paper's control laws, as plain
functions of numpy arrays (the Drake systems of this package wrap them).

Equation numbers refer to Yao (2022). All laws act per coordinate; the nominal
model terms M*(q), C*(q, v) v come from the caller.
"""

import dataclasses

import numpy as np

from systems.arguments import IsNumber, RequirePositiveFields

__all__ = [
    "sig",
    "sat",
    "FixedTimePDParameters",
    "FixedTimeObserverParameters",
    "SlidingModeParameters",
    "CalcFixedTimePDAcceleration",
    "CalcSlidingModeAcceleration",
    "CalcObserverInjection",
    "CalcObserverDisturbanceInjection",
    "CalcObserverRates",
    "CalcComputedTorque",
    "CalcRobustTorque",
    "CalcLumpedDisturbance",
]

_EXPONENT_TOLERANCE = 1e-9


def sig(x: np.ndarray, a: float, abs_x: np.ndarray | None = None) -> np.ndarray:
    """sig^a(x) = |x|^a sgn(x), elementwise; `abs_x` may pass |x| when the
    caller takes several powers of the same x."""
    return np.copysign((np.abs(x) if abs_x is None else abs_x) ** a, x)


def sat(x: np.ndarray) -> np.ndarray:
    """sat(x) = sgn(x) for |x| >= 1, x otherwise (the paper's (40) with x = s/eps)."""
    return np.clip(x, -1.0, 1.0)


@dataclasses.dataclass
class FixedTimePDParameters:
    """Gains and exponents of the nominal fixed-time PD-like law (17).

    Theorem 1 requires 0 < alpha1 < 1, alpha2 = 2 alpha1 / (alpha1 + 1),
    beta1 = 2 alpha1 + 1, beta2 = (2 alpha1 + 1) / (alpha1 + 1). Leave alpha2,
    beta1, beta2 as None to derive them; values that are given are checked.
    Defaults: the paper's Section 4.1.
    """

    k1: float = 0.4
    k2: float = 0.8
    h1: float = 0.1
    h2: float = 0.2
    alpha1: float = 1.0 / 3.0
    alpha2: float | None = None
    beta1: float | None = None
    beta2: float | None = None

    def __post_init__(self):
        RequirePositiveFields(
            "FixedTimePDParameters", k1=self.k1, k2=self.k2, h1=self.h1, h2=self.h2
        )
        a1 = self.alpha1
        if not (IsNumber(a1) and 0.0 < a1 < 1.0):
            raise ValueError(
                f"FixedTimePDParameters.alpha1={a1!r} must lie in (0, 1) (Theorem 1)"
            )
        for name, required in self._RequiredExponents().items():
            given = getattr(self, name)
            if given is not None and not IsNumber(given):
                raise ValueError(
                    f"FixedTimePDParameters.{name}={given!r} must be a number or "
                    "unset (derived from alpha1)"
                )
            if given is not None and not abs(given - required) <= _EXPONENT_TOLERANCE:
                raise ValueError(
                    f"FixedTimePDParameters.{name}={given!r} contradicts Theorem 1: "
                    f"with alpha1={a1!r} it must be {required!r} (or leave it unset)"
                )

    def _RequiredExponents(self) -> dict[str, float]:
        a1 = self.alpha1
        return {
            "alpha2": 2 * a1 / (a1 + 1),
            "beta1": 2 * a1 + 1,
            "beta2": (2 * a1 + 1) / (a1 + 1),
        }

    def Exponents(self) -> tuple[float, float, float, float]:
        """(alpha1, alpha2, beta1, beta2), the unset ones derived from alpha1."""
        required = self._RequiredExponents()
        return (self.alpha1,) + tuple(
            required[name] if getattr(self, name) is None else getattr(self, name)
            for name in ("alpha2", "beta1", "beta2")
        )


@dataclasses.dataclass
class FixedTimeObserverParameters:
    """Gains of the fixed-time disturbance observer (27); defaults: Section 4.1."""

    mu1: float = 18.0
    mu2: float = 27.0
    gamma: float = 1.0

    def __post_init__(self):
        RequirePositiveFields(
            "FixedTimeObserverParameters", mu1=self.mu1, mu2=self.mu2, gamma=self.gamma
        )


@dataclasses.dataclass
class SlidingModeParameters:
    """Gains of the conventional sliding-mode controller (38)-(40); defaults:
    Section 4.1."""

    mu: float = 2.0
    k: float = 1.0
    eta: float = 0.1
    epsilon: float = 0.01

    def __post_init__(self):
        RequirePositiveFields(
            "SlidingModeParameters",
            mu=self.mu,
            k=self.k,
            eta=self.eta,
            epsilon=self.epsilon,
        )


def CalcFixedTimePDAcceleration(
    p: FixedTimePDParameters, q_e: np.ndarray, v_e: np.ndarray, exponents=None
) -> np.ndarray:
    """The bracket of (17) with its sign, i.e. the closed-loop error acceleration
    of (18): -(k1 sig^a1(q_e) + k2 sig^a2(v_e) + h1 sig^b1(q_e) + h2 sig^b2(v_e)).
    `exponents` may pass p.Exponents() precomputed."""
    alpha1, alpha2, beta1, beta2 = exponents or p.Exponents()
    abs_q, abs_v = np.abs(q_e), np.abs(v_e)
    return -(
        p.k1 * sig(q_e, alpha1, abs_q)
        + p.k2 * sig(v_e, alpha2, abs_v)
        + p.h1 * sig(q_e, beta1, abs_q)
        + p.h2 * sig(v_e, beta2, abs_v)
    )


def CalcSlidingModeAcceleration(
    p: SlidingModeParameters, q_e: np.ndarray, v_e: np.ndarray
) -> np.ndarray:
    """-(k s + eta sat(s / eps)) with s = v_e + mu q_e, (38)-(40)."""
    s = v_e + p.mu * q_e
    return -(p.k * s + p.eta * sat(s / p.epsilon))


def CalcObserverInjection(
    p: FixedTimeObserverParameters,
    v_tilde: np.ndarray,
    sign: np.ndarray | None = None,
    scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The output-injection terms of the observer (27) at vtilde_e = vhat_e - v_e,

        (mu1 (sig^1/2 + gamma sig^3/2),
         mu2 (1/2 sgn + 2 gamma sig + 3/2 gamma^2 sig^2)),

    each gain multiplied by `scale` (1: the rates' terms; the sampling period T:
    their integral over one implicit step). `sign` is the value taken for
    sgn(vtilde_e), the only difference between the three observers: None
    evaluates it (the continuous observer, `FixedTimeDisturbanceObserver`), a
    held sign in {-1, +1} (the event-driven observer's free mode), or the value
    selected from the set-valued Sgn (the implicit sampled-data step)."""
    g = p.gamma
    abs_v = np.abs(v_tilde)
    velocity = (scale * p.mu1) * (
        sig(v_tilde, 0.5, abs_v) + g * sig(v_tilde, 1.5, abs_v)
    )
    return velocity, CalcObserverDisturbanceInjection(p, v_tilde, sign, scale, abs_v)


def CalcObserverDisturbanceInjection(
    p: FixedTimeObserverParameters,
    v_tilde: np.ndarray,
    sign: np.ndarray | None = None,
    scale: float = 1.0,
    abs_v_tilde: np.ndarray | None = None,
) -> np.ndarray:
    """The second term of `CalcObserverInjection` alone (the disturbance
    estimate's injection of (27)): scale mu2 (1/2 sgn + 2 gamma sig + 3/2
    gamma^2 sig^2) at vtilde_e; `abs_v_tilde` may pass |vtilde_e| precomputed."""
    g = p.gamma
    if sign is None:
        sign = np.sign(v_tilde)
    abs_v = np.abs(v_tilde) if abs_v_tilde is None else abs_v_tilde
    return (scale * p.mu2) * (
        0.5 * sign + 2 * g * v_tilde + 1.5 * g * g * sig(v_tilde, 2.0, abs_v)
    )


def CalcObserverRates(
    p: FixedTimeObserverParameters,
    v_tilde: np.ndarray,
    velocity_drift: np.ndarray,
    sign: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(vhat_e', deltahat') of the observer (27): velocity_drift minus the
    velocity injection, and minus the disturbance injection (see
    `CalcObserverInjection` for `sign`); velocity_drift = M*^-1 (tau - C* v) +
    deltahat - a_d."""
    velocity, disturbance = CalcObserverInjection(p, v_tilde, sign)
    return velocity_drift - velocity, -disturbance


def CalcComputedTorque(
    M: np.ndarray, bias: np.ndarray, u: np.ndarray, a_d: np.ndarray
) -> np.ndarray:
    """The computed torque tau = M*(q) (u + a_d) + C*(q, v) v of the nominal law
    (17) (u: `CalcFixedTimePDAcceleration`) and of the sliding-mode law (39)
    (u: `CalcSlidingModeAcceleration`); bias = C*(q, v) v."""
    return M @ (u + a_d) + bias


def CalcRobustTorque(
    M: np.ndarray, tau: np.ndarray, deltahat: np.ndarray
) -> np.ndarray:
    """The robust fixed-time integrated torque (30), tau_c = tau + tau_r with the
    compensation tau_r = -M*(q) deltahat, tau from `CalcComputedTorque` (17):
    tau_c = M* (u + a_d - deltahat) + C* v."""
    return tau - M @ deltahat


def CalcLumpedDisturbance(vdot: np.ndarray, nominal_vdot: np.ndarray) -> np.ndarray:
    """The lumped disturbance (13) as the plant realises it: the part of the
    plant's reduced acceleration `vdot` that the nominal model does not predict
    for the applied torque, nominal_vdot = M*^-1 (tau - C* v) (so that
    v' = M*^-1 (tau - C* v) + delta, the paper's (12))."""
    return vdot - nominal_vdot
