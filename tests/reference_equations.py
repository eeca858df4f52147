"""Independent definitions the tests check the project's equations against.

Written from Yao (2022) apart from `systems.fixed_time_laws` (which uses
np.copysign, derives the exponents in its parameters and orders the operations
for speed) so that a mistake there does not cancel in a comparison; one
definition of each equation for every test: the PD-like law (17), the
fixed-time disturbance observer (27) and the robust law (30). The gains are
read by name (k1, k2, h1, h2, alpha1 [, alpha2, beta1, beta2]; mu1, mu2,
gamma) from any object, e.g. the project's parameters or the paper's values
below. Every function works on numpy arrays and, per coordinate, on plain
floats (the brute-force integration of tests/test_exact_integration.py runs on
them).
"""

import numbers
import types

import numpy as np

#: The gains of the paper's Section 4.1 for (17) (and (30)).
PAPER_PD_GAINS = types.SimpleNamespace(
    k1=0.4, k2=0.8, h1=0.1, h2=0.2, alpha1=1 / 3, alpha2=1 / 2, beta1=5 / 3,
    beta2=5 / 4,
)  # fmt: skip
#: The gains of the paper's Section 4.1 for the observer (27).
PAPER_OBSERVER_GAINS = types.SimpleNamespace(mu1=18.0, mu2=27.0, gamma=1.0)


def sgn(x):
    """sgn(x) in {-1, 0, 1}: a float for a real number, elementwise for arrays."""
    if isinstance(x, numbers.Real):
        return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
    return np.sign(x)


def sig(x, a):
    """sig^a(x) = |x|^a sgn(x) of the paper; plain floats stay plain floats."""
    if isinstance(x, numbers.Real):
        return abs(x) ** a * sgn(x)
    return np.abs(x) ** a * np.sign(x)


def TheoremOneExponents(alpha1):
    """(alpha1, alpha2, beta1, beta2) of Theorem 1: alpha2 = 2 alpha1 / (alpha1 +
    1), beta1 = 2 alpha1 + 1, beta2 = (2 alpha1 + 1) / (alpha1 + 1)."""
    return (
        alpha1,
        2 * alpha1 / (alpha1 + 1),
        2 * alpha1 + 1,
        (2 * alpha1 + 1) / (alpha1 + 1),
    )


def _PdExponents(gains):
    """The exponents of `gains`: those it sets, Theorem 1's for the unset ones."""
    derived = TheoremOneExponents(gains.alpha1)
    given = [getattr(gains, name, None) for name in ("alpha2", "beta1", "beta2")]
    return (gains.alpha1,) + tuple(
        d if g is None else g for d, g in zip(derived[1:], given, strict=True)
    )


def PdLikeErrorAcceleration(gains, q_e, v_e, *, exponents=None, sig=sig):
    """The error acceleration of (17), -(k1 sig^alpha1(q_e) + k2 sig^alpha2(v_e)
    + h1 sig^beta1(q_e) + h2 sig^beta2(v_e)). `exponents` (alpha1, alpha2, beta1,
    beta2) default to those of `gains`; `sig` may be another implementation of
    sig^a (for a comparison bit for bit with it)."""
    a1, a2, b1, b2 = _PdExponents(gains) if exponents is None else exponents
    return -(
        gains.k1 * sig(q_e, a1)
        + gains.k2 * sig(v_e, a2)
        + gains.h1 * sig(q_e, b1)
        + gains.h2 * sig(v_e, b2)
    )


def _Times(M, x):
    """M x for an array, or for a list of rows and a list (plain floats)."""
    if isinstance(M, np.ndarray):
        return M @ x
    return [sum(row[j] * x[j] for j in range(len(x))) for row in M]


def ComputedTorque(M, bias, u, a_d):
    """M*(q) (u + a_d) + C*(q, v) v: the torque that gives the nominal model the
    acceleration u + a_d (bias = C*(q, v) v)."""
    w = [u[i] + a_d[i] for i in range(len(u))] if isinstance(u, list) else u + a_d
    Mw = _Times(M, w)
    return (
        [Mw[i] + bias[i] for i in range(len(Mw))]
        if isinstance(Mw, list)
        else (Mw + bias)
    )


def PdLikeTorque(gains, M, bias, q_e, v_e, a_d):
    """tau of (17): -M*(q) (the bracket) + M*(q) a_d + C*(q, v) v, with M = M*(q)
    and bias = C*(q, v) v."""
    return M @ PdLikeErrorAcceleration(gains, q_e, v_e) + M @ a_d + bias


def RobustTorque(M, tau, deltahat):
    """tau_c of (30): tau + tau_r with tau_r = -M*(q) deltahat."""
    Md = _Times(M, deltahat)
    if isinstance(Md, list):
        return [tau[i] - Md[i] for i in range(len(Md))]
    return tau - Md


def ObserverVelocityInjection(gains, e, *, scale=1.0, sig=sig):
    """The injection of (27)'s first row, mu1 (sig^1/2(e) + gamma sig^3/2(e)),
    e = vhat_e - v_e, times `scale` (e.g. a sampling period)."""
    return (scale * gains.mu1) * (sig(e, 0.5) + gains.gamma * sig(e, 1.5))


def ObserverDisturbanceInjection(gains, e, s, *, scale=1.0, sig=sig):
    """The injection of (27)'s second row, mu2 (s / 2 + 2 gamma sig(e) + 3/2
    gamma^2 sig^2(e)), with s the value taken for sgn(e), times `scale`."""
    g = gains.gamma
    return (scale * gains.mu2) * (0.5 * s + 2 * g * e + 1.5 * g * g * sig(e, 2.0))


def ObserverRates(gains, M, bias, tau, vhat_e, deltahat, v_e, a_d):
    """[vhat_e'; deltahat'] of (27) with sgn taken directly: M = M*(q), bias =
    C*(q, v) v, tau the torque applied, a_d the desired acceleration."""
    e = vhat_e - v_e
    vhat_e_dot = (
        np.linalg.solve(M, tau - bias)
        + deltahat
        - a_d
        - ObserverVelocityInjection(gains, e)
    )
    deltahat_dot = -ObserverDisturbanceInjection(gains, e, sgn(e))
    return np.concatenate([vhat_e_dot, deltahat_dot])
