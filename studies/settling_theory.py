"""The scalar error dynamics behind the fixed-time claims of Yao (2022), and the
settling-time bound of its observer computed from the theory.

- The nominal error dynamics (18), per coordinate: q_e' = v_e,
  v_e' = `CalcFixedTimePDAcceleration` with the paper's gains; for contrast the
  same law without its high-degree terms (h1 = h2 = 0: a finite-time law) and a
  critically damped linear PD law.
- The observer's error dynamics, Lemma 2's system (16): x1' = -mu1 phi(x1) + x2,
  x2' = -mu2 phi'(x1) phi(x1) + b(t), phi = sig^1/2 + gamma sig^3/2.

Simulations use Drake's error-controlled integrators on the state scaled by
the current homogeneous size of the error (`SimulateScalarError`): Drake
measures the error estimate in absolute units, so from 1e10 rad a fixed scale
would ask for 20 significant digits; restarting with a new scale every time the
size changes by a decade keeps the control relative.

Exact arrival (both states exactly zero) is found from the times at which the
trajectory first enters the balls N(x) <= r_k (N the homogeneous norm of the
law's low-degree part, r_k decreasing by decades): near zero that part, of
degree d < 0, dominates and the time between two balls shrinks by the factor
10^d per decade, so the hitting times converge and their limit, the last one
plus the geometric tail, is the arrival time. A law that never arrives shows a
ratio of 1 (the linear law: ln(10) / rate per decade) and reports inf.

The computed observer bound: with zeta = (phi(x1), x2), b = 0 and
d tau = phi'(x1) dt, (16) is linear, d zeta / d tau = A zeta with
A = [[-mu1, 1], [-mu2, 0]], so T(x0) = integral_0^inf dtau / phi'(x1(tau))
along zeta(tau) = expm(A tau) zeta0 (`CalcObserverSettlingTime`).
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import EventStatus, LeafSystem

from systems.fixed_time_laws import (
    CalcFixedTimePDAcceleration,
    FixedTimeObserverParameters,
    FixedTimePDParameters,
    sig,
)
from systems.tracking_metrics import CalcSettlingTime

__all__ = [
    "THRESHOLD",
    "NOMINAL_LAWS",
    "BALL_DECADES",
    "ARRIVAL_RATIO",
    "SCHEMES",
    "SCHEME",
    "MAX_STEPS",
    "FiniteTimeAcceleration",
    "LinearAcceleration",
    "ScalarLaw",
    "SimulateScalarError",
    "FirstHittingTime",
    "SettlingTimes",
    "SimulateSettling",
    "ObserverMatrix",
    "PhiInverseRoot",
    "Phi",
    "CalcObserverSettlingTime",
    "ObserverZeta",
    "WorstDirection",
    "ObserverBoundAtRadius",
    "ObserverBound",
    "SweepRadius",
    "BoundAtRadius",
    "ConvergencePoint",
    "CalibrateLinearRate",
]

#: The settling threshold on |q_e| and |v_e| (rad, rad/s), as in Section 4.
THRESHOLD = 1e-4
NOMINAL_LAWS = ("fixed_time", "finite_time", "linear")
#: Balls N(x) <= 10^-k whose first hitting times give the arrival time.
BALL_DECADES = {"nominal": range(2, 9), "observer": range(2, 8)}
#: Below this measured ratio of successive ball-to-ball times the hitting times
#: converge (the homogeneous prediction is 10^d: 0.46 for the nominal laws,
#: 0.1 for the observer; a law that never arrives gives 1).
ARRIVAL_RATIO = 0.8
SCHEMES = ("runge_kutta3", "runge_kutta5", "radau3")
#: The sweep's scheme: near x1 = 0 with x2 != 0 the observer's (16) is stiff
#: (d x1'/d x1 = -mu1 / (2 sqrt|x1|)); runge_kutta3 at 1e-6 then chatters
#: across x1 = 0 and stalls on a spurious sliding motion (|b| near mu2 / 2),
#: runge_kutta5 does not.
SCHEME = "runge_kutta5"
#: Steps after which a run counts as unresolved (a stalled integration).
MAX_STEPS = 200_000


def FiniteTimeAcceleration(p: FixedTimePDParameters, q_e, v_e):
    """The law (17) without its high-degree terms (h1 = h2 = 0, which
    `FixedTimePDParameters` refuses): -(k1 sig^a1(q_e) + k2 sig^a2(v_e)), a
    finite-time law homogeneous of degree -1/3 everywhere."""
    alpha1, alpha2, _, _ = p.Exponents()
    return -(p.k1 * sig(q_e, alpha1) + p.k2 * sig(v_e, alpha2))


def LinearAcceleration(omega: float, q_e, v_e):
    """The critically damped linear PD law -(omega^2 q_e + 2 omega v_e)."""
    return -(omega * omega * q_e + 2.0 * omega * v_e)


@dataclasses.dataclass(frozen=True)
class ScalarLaw:
    """One coordinate's error dynamics: a nominal law of NOMINAL_LAWS (the
    paper's gains; `omega` the linear law's rate, rad/s) or the observer's
    (16) with b(t) = b_offset + b_amplitude sin(b_frequency t)."""

    name: str
    omega: float | None = None
    b_offset: float = 0.0
    b_amplitude: float = 0.0
    b_frequency: float = 0.0

    def __post_init__(self):
        names = (*NOMINAL_LAWS, "observer")
        if self.name not in names:
            raise ValueError(f"ScalarLaw.name={self.name!r} must be one of {names}")
        if self.name == "linear" and not (
            isinstance(self.omega, int | float) and self.omega > 0
        ):
            raise ValueError(
                f"ScalarLaw.omega={self.omega!r} must be a positive rate (rad/s) "
                "for the linear law"
            )
        if self.name != "observer" and (
            self.b_offset or self.b_amplitude or self.b_frequency
        ):
            raise ValueError(
                f"ScalarLaw {self.name!r}: b(t) belongs to the observer only "
                f"(got offset={self.b_offset!r}, amplitude={self.b_amplitude!r})"
            )

    def Rates(self, t: float, x: np.ndarray) -> np.ndarray:
        """x' at time t (x = (q_e, v_e) or (x1, x2)); vectorised over x[:, ...]."""
        a, b = x[0], x[1]
        if self.name == "fixed_time":
            return np.array([b, CalcFixedTimePDAcceleration(_PD, a, b, _PD_EXPONENTS)])
        if self.name == "finite_time":
            return np.array([b, FiniteTimeAcceleration(_PD, a, b)])
        if self.name == "linear":
            return np.array([b, LinearAcceleration(self.omega, a, b)])
        g, abs_a = _OBSERVER.gamma, np.abs(a)
        phi = sig(a, 0.5, abs_a) + g * sig(a, 1.5, abs_a)
        # phi' phi = 1/2 sgn + 2 gamma x + 3/2 gamma^2 sig^2, the second injection
        # of (27) (`CalcObserverDisturbanceInjection`).
        phi_dphi = 0.5 * np.sign(a) + 2 * g * a + 1.5 * g * g * sig(a, 2.0, abs_a)
        disturbance = self.b_offset + self.b_amplitude * np.sin(self.b_frequency * t)
        return np.array(
            [-_OBSERVER.mu1 * phi + b, -_OBSERVER.mu2 * phi_dphi + disturbance]
        )

    def Weights(self, at_zero: bool) -> tuple[float, float, float]:
        """(r1, r2, degree) of the homogeneous approximation at zero or at
        infinity (the dilation x -> (l^r1 x1, l^r2 x2))."""
        if self.name == "linear":
            return (1.0, 1.0, 0.0)
        if self.name == "observer":
            return (2.0, 1.0, -1.0) if at_zero else (2.0, 3.0, 1.0)
        a1 = _PD.alpha1
        if at_zero or self.name == "finite_time":
            return (1.0, (a1 + 1) / 2, (a1 - 1) / 2)
        return (1.0, (3 + 2 * a1) / 2, a1)  # beta1 = 2 a1 + 1: degree a1

    def Norm(self, x: np.ndarray, at_zero: bool = True) -> np.ndarray:
        """The homogeneous norm max(|x1|^(1/r1), |x2|^(1/r2)) (degree 1)."""
        r1, r2, _ = self.Weights(at_zero)
        return np.maximum(np.abs(x[0]) ** (1 / r1), np.abs(x[1]) ** (1 / r2))


_PD = FixedTimePDParameters()
_PD_EXPONENTS = _PD.Exponents()
_OBSERVER = FixedTimeObserverParameters()


class _ScaledErrorSystem(LeafSystem):
    """The law's two states divided by `scale`, so that Drake's absolute error
    estimate is relative to the size of the error (no ports: the run reads the
    continuous state).

    .. pydrake_system::

        name: _ScaledErrorSystem
    """

    def __init__(self, *, law: ScalarLaw, scale: np.ndarray):
        super().__init__()
        self._law, self._scale = law, scale
        self.DeclareContinuousState(2)

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().CopyToVector() * self._scale
        rates = self._law.Rates(context.get_time(), x)
        derivatives.get_mutable_vector().SetFromVector(rates / self._scale)


def SimulateScalarError(
    law: ScalarLaw,
    x0,
    *,
    accuracy: float,
    scheme: str = SCHEME,
    stop_radius: float,
    max_time: float,
    max_steps: int = MAX_STEPS,
) -> dict:
    """Simulates `law` from x0 until its norm at zero is below `stop_radius`, t =
    max_time or `max_steps` steps ("unresolved": True); returns the steps'
    times "t" (N,), states "x" (2, N) and rates "xdot" (2, N), "steps",
    "derivative_evaluations". Restarts with a new scale whenever the norm
    changes by a decade (see the module docstring)."""
    if scheme not in SCHEMES:
        raise ValueError(f"scheme={scheme!r} must be one of {SCHEMES}")
    t, x = 0.0, np.asarray(x0, float).copy()
    times, states = [t], [x.copy()]
    steps = evaluations = 0
    while law.Norm(x) > stop_radius and t < max_time and len(times) <= max_steps:
        size = float(law.Norm(x))
        at_zero = size < 1.0
        r1, r2, degree = law.Weights(at_zero)
        scaled = float(law.Norm(x, at_zero))
        scale = np.array([scaled**r1, scaled**r2])
        # The segment's time scale is size^-degree (homogeneity): the largest
        # step is a tenth of it, so that no feature of the motion is stepped over.
        system = _ScaledErrorSystem(law=law, scale=scale)
        simulator = Simulator(system)
        ApplySimulatorConfig(
            SimulatorConfig(
                integration_scheme=scheme,
                accuracy=accuracy,
                max_step_size=0.1 * scaled ** (-degree),
                use_error_control=True,
                target_realtime_rate=0.0,
            ),
            simulator,
        )
        context = simulator.get_mutable_context()
        context.SetTime(t)
        context.SetContinuousState(x / scale)
        # The segment ends when its own norm has changed by a decade (or the
        # state is inside the stopping ball).
        low, high = scaled / 10.0, scaled * 10.0

        def Monitor(
            context, system=system, scale=scale, low=low, high=high, at_zero=at_zero
        ):
            state = context.get_continuous_state_vector().CopyToVector() * scale
            times.append(context.get_time())
            states.append(state)
            norm = law.Norm(state, at_zero)
            if (
                norm <= low
                or norm >= high
                or law.Norm(state) <= stop_radius
                or len(times) > max_steps
            ):
                return EventStatus.ReachedTermination(system, "decade")
            return EventStatus.DidNothing()

        simulator.set_monitor(Monitor)
        simulator.Initialize()
        times.pop(), states.pop()  # Initialize() logs the start again
        simulator.AdvanceTo(max_time)
        integrator = simulator.get_integrator()
        steps += integrator.get_num_steps_taken()
        evaluations += integrator.get_num_derivative_evaluations()
        t, x = times[-1], states[-1]
    t_array = np.array(times)
    x_array = np.array(states).T
    xdot = np.array([law.Rates(ti, xi) for ti, xi in zip(times, states, strict=True)])
    return {
        "t": t_array,
        "x": x_array,
        "xdot": xdot.T,
        "steps": steps,
        "derivative_evaluations": evaluations,
        "unresolved": len(times) > max_steps,
    }


def _Hermite(t0, t1, y0, y1, d0, d1, t):
    h = t1 - t0
    s = (t - t0) / h
    return (
        (2 * s**3 - 3 * s**2 + 1) * y0
        + (s**3 - 2 * s**2 + s) * h * d0
        + (-2 * s**3 + 3 * s**2) * y1
        + (s**3 - s**2) * h * d1
    )


def FirstHittingTime(law: ScalarLaw, run: dict, radius: float) -> float:
    """The first time the norm at zero is <= radius (inf if never), located on
    the cubic Hermite interpolant of the step before by bisection."""
    t, x, xdot = run["t"], run["x"], run["xdot"]
    inside = np.flatnonzero(law.Norm(x) <= radius)
    if len(inside) == 0:
        return math.inf
    k = int(inside[0])
    if k == 0:
        return float(t[0])
    low, high = t[k - 1], t[k]
    for _ in range(60):
        middle = 0.5 * (low + high)
        point = np.array(
            [
                _Hermite(
                    t[k - 1],
                    t[k],
                    x[i, k - 1],
                    x[i, k],
                    xdot[i, k - 1],
                    xdot[i, k],
                    middle,
                )
                for i in range(2)
            ]
        )
        if law.Norm(point) <= radius:
            high = middle
        else:
            low = middle
    return float(high)


def SettlingTimes(law: ScalarLaw, run: dict, *, kind: str) -> dict:
    """Both settling notions of one run:

    - "settling": the first time after which |x1| and |x2| stay below THRESHOLD
      (`CalcSettlingTime` on each state with its rate as the derivative);
    - "arrival": the limit of the first hitting times of the balls
      N(x) <= 10^-k, k in BALL_DECADES[kind]: the last one plus the geometric
      tail with the homogeneous ratio 10^d, when the measured ratio of the last
      two ball-to-ball times is below ARRIVAL_RATIO; inf otherwise.
    """
    t, x, xdot = run["t"], run["x"], run["xdot"]
    settled = [CalcSettlingTime(t, x[i], xdot[i], THRESHOLD) for i in range(2)]
    settling = None if None in settled else max(settled)
    decades = list(BALL_DECADES[kind])
    hits = [FirstHittingTime(law, run, 10.0**-k) for k in decades]
    _, _, degree = law.Weights(True)
    predicted = 10.0**degree
    increments = np.diff(hits)
    measured = (
        float(increments[-1] / increments[-2])
        if len(hits) >= 3 and math.isfinite(hits[-1]) and increments[-2] > 0
        else math.nan
    )
    if math.isfinite(measured) and measured < ARRIVAL_RATIO:
        arrival = hits[-1] + increments[-1] * predicted / (1.0 - predicted)
    else:
        arrival = math.inf
    return {
        "settling": math.inf if settling is None else float(settling),
        "arrival": float(arrival),
        "ball_hits": hits,
        "ball_radii": [10.0**-k for k in decades],
        "measured_ratio": measured,
        "predicted_ratio": predicted,
    }


def SimulateSettling(
    law: ScalarLaw,
    x0,
    *,
    accuracy: float,
    scheme: str = SCHEME,
    max_time: float = 1e6,
) -> dict:
    """`SettlingTimes` of one simulation from x0, with its cost. A run that
    exceeds MAX_STEPS is tried once more at accuracy / 1000; if that one does
    too, both notions are nan and "unresolved" is True."""
    kind = "observer" if law.name == "observer" else "nominal"
    stop = 10.0 ** -max(BALL_DECADES[kind])
    for tried in (accuracy, accuracy / 1000.0):
        run = SimulateScalarError(
            law, x0, accuracy=tried, scheme=scheme, stop_radius=stop, max_time=max_time
        )
        if not run["unresolved"]:
            break
    if run["unresolved"]:
        return {
            "settling": math.nan,
            "arrival": math.nan,
            "measured_ratio": math.nan,
            "unresolved": True,
            "steps": run["steps"],
            "derivative_evaluations": run["derivative_evaluations"],
        }
    result = SettlingTimes(law, run, kind=kind)
    result["unresolved"] = False
    result["accuracy"] = tried
    result["steps"] = run["steps"]
    result["derivative_evaluations"] = run["derivative_evaluations"]
    return result


# The computed observer bound.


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


# Task functions of python -m studies.settling_time (JSON in, JSON out; inf and
# nan travel as None).


def _Json(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _Direction(radius: float, theta: float) -> np.ndarray:
    return radius * np.array([math.cos(theta), math.sin(theta)])


def SweepRadius(
    *,
    law: dict,
    radius: float,
    angles: int,
    refinements: int,
    accuracy: float,
    scheme: str = SCHEME,
    period: float = math.pi,
    compare_bound: bool = False,
) -> dict:
    """The worst case over directions x0 = radius (cos theta, sin theta) of both
    settling notions of `law` (ScalarLaw fields): `WorstDirection` on each
    notion (the grid shared, each notion refined on its own; a notion infinite
    on the whole grid is not refined). With `compare_bound` (the observer with
    b = 0) also the computed `CalcObserverSettlingTime` at every grid point."""
    law = ScalarLaw(**law)
    cache, cost = {}, {"simulations": 0, "steps": 0}

    def Result(theta):
        theta = float(theta)
        if theta not in cache:
            cache[theta] = SimulateSettling(
                law, _Direction(radius, theta), accuracy=accuracy, scheme=scheme
            )
            cost["simulations"] += 1
            cost["steps"] += cache[theta]["steps"]
        return cache[theta]

    def Value(theta, notion):
        # An unresolved run (nan) cannot be the worst: it is reported apart.
        value = Result(theta)[notion]
        return -math.inf if math.isnan(value) else value

    worst = {}
    grid = None
    for notion in ("settling", "arrival"):
        grid_now = np.arange(angles) * (period / angles)
        values = [Value(th, notion) for th in grid_now]
        finite = np.isfinite(values)
        if not finite.any() or refinements == 0:
            k = int(np.argmax(values))
            theta, value = float(grid_now[k]), float(values[k])
        else:
            _, _, theta, value = WorstDirection(
                lambda th, notion=notion: Value(th, notion),
                angles=angles,
                refinements=refinements,
                period=period,
            )
        worst[notion] = {"angle": theta, "value": _Json(value)}
        grid = grid_now
    result = {
        "radius": radius,
        "grid_angles": grid.tolist(),
        "grid_settling": [_Json(Result(float(th))["settling"]) for th in grid],
        "grid_arrival": [_Json(Result(float(th))["arrival"]) for th in grid],
        "grid_measured_ratio": [
            _Json(Result(float(th))["measured_ratio"]) for th in grid
        ],
        "worst": worst,
        "unresolved_angles": sorted(th for th, r in cache.items() if r["unresolved"]),
        **cost,
    }
    if compare_bound:
        computed = [
            CalcObserverSettlingTime(ObserverZeta(_Direction(radius, float(th))))
            for th in grid
        ]
        result["grid_computed"] = computed
        result["max_abs_simulated_minus_computed"] = float(
            max(
                abs(Result(float(th))["arrival"] - c)
                for th, c in zip(grid, computed, strict=True)
            )
        )
    return result


def BoundAtRadius(*, radius: float, angles: int, refinements: int) -> dict:
    """Task form of `ObserverBoundAtRadius`."""
    return ObserverBoundAtRadius(radius, angles=angles, refinements=refinements)


def ConvergencePoint(
    *, law: dict, radius: float, angle: float, accuracies: list, schemes: list
) -> dict:
    """Both settling notions from one x0 at each (scheme, accuracy)."""
    law = ScalarLaw(**law)
    rows = []
    for scheme, accuracy in zip(schemes, accuracies, strict=True):
        result = SimulateSettling(
            law, _Direction(radius, angle), accuracy=accuracy, scheme=scheme
        )
        rows.append(
            {
                "scheme": scheme,
                "accuracy": accuracy,
                "settling": _Json(result["settling"]),
                "arrival": _Json(result["arrival"]),
                "steps": result["steps"],
            }
        )
    return {"radius": radius, "angle": angle, "rows": rows}


def CalibrateLinearRate(*, accuracy: float, x0=(1e-3, 0.0)) -> dict:
    """The linear law's omega whose settling time to THRESHOLD from x0 equals
    the fixed-time law's (bisection on log omega; T decreases with omega)."""
    target = SimulateSettling(ScalarLaw("fixed_time"), x0, accuracy=accuracy)
    low, high = 1e-2, 1e3
    for _ in range(50):
        middle = math.sqrt(low * high)
        t = SimulateSettling(ScalarLaw("linear", omega=middle), x0, accuracy=accuracy)
        if t["settling"] > target["settling"]:
            low = middle
        else:
            high = middle
    return {
        "omega": math.sqrt(low * high),
        "x0": list(x0),
        "fixed_time_settling": target["settling"],
    }
