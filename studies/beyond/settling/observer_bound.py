"""The settling-time bound of the observer of Yao (2022) computed from the
theory (the settling-time study, part 2), and the search for the worst
direction of an initial error.

With zeta = (phi(x1), x2), b = 0 and d tau = phi'(x1) dt, Lemma 2's system (16)
is linear, d zeta / d tau = A zeta with A = [[-mu1, 1], [-mu2, 0]], so
T(x0) = integral_0^inf dtau / phi'(x1(tau)) along zeta(tau) = expm(A tau) zeta0
(`CalcObserverSettlingTime`).
"""

import math

import numpy as np

from systems.fixed_time_laws import FixedTimeObserverParameters, sig

__all__ = [
    "ObserverMatrix",
    "PhiInverseRoot",
    "Phi",
    "CalcObserverSettlingTime",
    "ObserverZeta",
    "WorstDirection",
    "ObserverBoundAtRadius",
    "ObserverBound",
]


def ObserverMatrix(p: FixedTimeObserverParameters) -> np.ndarray:
    """A of d zeta / d tau = A zeta (b = 0)."""
    return np.array([[-p.mu1, 1.0], [-p.mu2, 0.0]])


def PhiInverseRoot(p: FixedTimeObserverParameters, y):
    """s = sqrt|x| with phi(x) = y, the real root of gamma s^3 + s = |y|:
    s = 2 / sqrt(3 gamma) sinh(asinh(3 sqrt(3 gamma) |y| / 2) / 3) (the
    trigonometric form of Cardano's, free of cancellation at small |y|)."""
    g = p.gamma
    return (
        2.0
        / math.sqrt(3.0 * g)
        * np.sinh(np.arcsinh(1.5 * math.sqrt(3.0 * g) * np.abs(y)) / 3.0)
    )


def Phi(p: FixedTimeObserverParameters, x):
    return sig(x, 0.5) + p.gamma * sig(x, 1.5)


_GK_NODES, _GK_WEIGHTS, _G_WEIGHTS = (
    np.array(
        [
            0.991455371120813,
            0.949107912342759,
            0.864864423359769,
            0.741531185599394,
            0.586087235467691,
            0.405845151377397,
            0.207784955007898,
            0.0,
        ]
    ),
    np.array(
        [
            0.022935322010529,
            0.063092092629979,
            0.104790010322250,
            0.140653259715525,
            0.169004726639267,
            0.190350578064785,
            0.204432940075298,
            0.209482141084728,
        ]
    ),
    np.array(
        [
            0.0,
            0.129484966168870,
            0.0,
            0.279705391489277,
            0.0,
            0.381830050505119,
            0.0,
            0.417959183673469,
        ]
    ),
)


def _GaussKronrod(f, a: float, b: float, tolerance: float) -> float:
    """Adaptive 7-15 Gauss-Kronrod quadrature of a smooth f on [a, b]."""
    nodes = np.concatenate([-_GK_NODES[:-1], _GK_NODES[::-1]])
    kronrod = np.concatenate([_GK_WEIGHTS[:-1], _GK_WEIGHTS[::-1]])
    gauss = np.concatenate([_G_WEIGHTS[:-1], _G_WEIGHTS[::-1]])
    total, stack = 0.0, [(a, b)]
    while stack:
        lo, hi = stack.pop()
        half, mid = 0.5 * (hi - lo), 0.5 * (hi + lo)
        values = f(mid + half * nodes)
        k, g = half * kronrod @ values, half * gauss @ values
        # Pieces narrower than 1e-9 stop the recursion: there the integrand's
        # round-off (|zeta| eps near a crossing) dominates, and their error is
        # below 1e-9 times it.
        if abs(k - g) <= tolerance * (hi - lo) or hi - lo < 1e-9:
            total += k
        else:
            stack += [(lo, mid), (mid, hi)]
    return float(total)


def CalcObserverSettlingTime(
    zeta0, p: FixedTimeObserverParameters | None = None, *, tolerance: float = 1e-12
) -> float:
    """The exact arrival time of (16) with b = 0 from zeta0 = (phi(x1), x2),
    integral_0^inf dtau / phi'(phi^-1(zeta1(tau))) along
    zeta(tau) = V exp(Lambda tau) V^-1 zeta0 (A's eigenvalues are real and
    distinct when mu1^2 > 4 mu2). 1/phi' = 2 s / (1 + 3 gamma s^2), s =
    sqrt|x1|. The integral is split at the zero crossing of zeta1 (where the
    integrand has a kink); its tail beyond |zeta| < 1e-16 (1/phi' ~ 2 |zeta1|,
    zeta1 ~ c exp(lambda_slow tau)) is added in closed form."""
    p = p or FixedTimeObserverParameters()
    if not p.mu1**2 > 4.0 * p.mu2:
        raise ValueError(
            f"mu1={p.mu1!r}, mu2={p.mu2!r}: the closed form needs real eigenvalues "
            "(mu1^2 > 4 mu2)"
        )
    zeta0 = np.asarray(zeta0, float)
    if not np.any(zeta0):
        return 0.0
    root = math.sqrt(p.mu1**2 - 4.0 * p.mu2)
    slow, fast = (-p.mu1 + root) / 2.0, (-p.mu1 - root) / 2.0
    # Eigenvectors of A: (1, lambda + mu1), so that
    # zeta1(tau) = c_s e^(slow tau) + c_f e^(fast tau).
    V = np.array([[1.0, 1.0], [slow + p.mu1, fast + p.mu1]])
    c_s, c_f = np.linalg.solve(V, zeta0)

    def Integrand(tau):
        zeta1 = c_s * np.exp(slow * tau) + c_f * np.exp(fast * tau)
        s = PhiInverseRoot(p, zeta1)
        return 2.0 * s / (1.0 + 3.0 * p.gamma * s * s)

    size = float(np.max(np.abs(zeta0)))
    scale = max(abs(c_s), abs(c_f), size)
    # Integrate until both modes are below 1e-16 (absolute).
    end = math.log(max(scale, 1e-300) / 1e-16) / -slow if scale > 1e-16 else 0.0
    breaks = {0.0, end}
    if c_s != 0.0 and c_f != 0.0 and -c_f / c_s > 0.0:
        crossing = math.log(-c_f / c_s) / (slow - fast)
        if 0.0 < crossing < end:
            breaks.add(crossing)
    # Unit pieces keep every piece's integrand smooth on its own scale.
    breaks |= set(np.arange(0.0, end, 0.5).tolist())
    breaks = sorted(breaks)
    total = sum(
        _GaussKronrod(Integrand, lo, hi, tolerance)
        for lo, hi in zip(breaks[:-1], breaks[1:], strict=True)
    )
    zeta1_end = c_s * math.exp(slow * end) + c_f * math.exp(fast * end)
    return total + 2.0 * abs(zeta1_end) / -slow


def ObserverZeta(x0, p: FixedTimeObserverParameters | None = None) -> np.ndarray:
    p = p or FixedTimeObserverParameters()
    return np.array([Phi(p, float(x0[0])), float(x0[1])])


def _GoldenMaximum(f, a: float, b: float, iterations: int) -> tuple[float, float]:
    """(argmax, max) of f on [a, b] by golden-section search."""
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = f(d)
    return (c, fc) if fc >= fd else (d, fd)


def WorstDirection(f, *, angles: int, refinements: int, period: float = math.pi):
    """The grid of `angles` directions on [0, period), then a golden-section
    refinement inside the bracket around the grid's worst; returns (grid angles,
    grid values, worst angle, worst value)."""
    grid = np.arange(angles) * (period / angles)
    values = np.array([f(theta) for theta in grid])
    k = int(np.argmax(values))
    step = period / angles
    if refinements > 0:
        theta, value = _GoldenMaximum(f, grid[k] - step, grid[k] + step, refinements)
        if value < values[k]:
            theta, value = float(grid[k]), float(values[k])
    else:
        theta, value = float(grid[k]), float(values[k])
    return grid, values, float(theta % period), float(value)


def ObserverBoundAtRadius(
    radius: float, *, angles: int = 180, refinements: int = 40
) -> dict:
    """The supremum of `CalcObserverSettlingTime` over directions of zeta0 at
    |zeta0| = radius (b = 0; T is even in zeta0, so [0, pi) suffices)."""
    _, _, theta, value = WorstDirection(
        lambda th: CalcObserverSettlingTime(
            radius * np.array([math.cos(th), math.sin(th)])
        ),
        angles=angles,
        refinements=refinements,
    )
    return {"radius": radius, "worst_angle": theta, "bound": value}


def ObserverBound(*, radii=None, angles: int = 180, refinements: int = 40) -> dict:
    """The computed observer bound: the directional supremum at zeta-radii up
    to 1e40 and its limit. At large |zeta|, 1/phi' ~ |zeta1|^(-1/3), so the
    time spent above radius R is O(R^(-1/3)): T_sup(R) = T_inf - c R^(-1/3),
    extrapolated from the two largest radii (Richardson in R^(-1/3))."""
    radii = [10.0**k for k in range(-3, 41)] if radii is None else list(radii)
    rows = [
        ObserverBoundAtRadius(r, angles=angles, refinements=refinements) for r in radii
    ]
    (r0, t0), (r1, t1) = ((row["radius"], row["bound"]) for row in rows[-2:])
    w0, w1 = r0 ** (-1 / 3), r1 ** (-1 / 3)
    limit = t1 + (t1 - t0) * w1 / (w0 - w1)
    return {
        "rows": rows,
        "supremum": max(limit, max(row["bound"] for row in rows)),
        "extrapolated_limit": limit,
        "grid_angles": angles,
        "golden_refinements": refinements,
    }
