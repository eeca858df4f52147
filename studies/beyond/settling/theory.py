"""The scalar error dynamics behind the fixed-time claims of Yao (2022) and
their settling times (the settling-time study, parts 1-2).

- The nominal error dynamics (18), per coordinate: q_e' = v_e,
  v_e' = `CalcFixedTimePDAcceleration` with the paper's gains; for contrast the
  same law without its high-degree terms (h1 = h2 = 0: a finite-time law) and a
  critically damped linear PD law.
- The observer's error dynamics, Lemma 2's system (16): x1' = -mu1 phi(x1) + x2,
  x2' = -mu2 phi'(x1) phi(x1) + b(t), phi = sig^1/2 + gamma sig^3/2 (the
  injections of (27), `CalcObserverRates`).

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

The observer's bound computed from the theory is in
studies.beyond.settling.observer_bound.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import EventStatus, LeafSystem

from systems.fixed_time_laws import (
    CalcFixedTimePDAcceleration,
    CalcObserverRates,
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
        # (16) is the observer (27) at vtilde_e = x1 with drift x2: its rates
        # are (27)'s, plus b(t) on the second.
        drift_rate, injection_rate = CalcObserverRates(_OBSERVER, a, velocity_drift=b)
        disturbance = self.b_offset + self.b_amplitude * np.sin(self.b_frequency * t)
        return np.array([drift_rate, injection_rate + disturbance])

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
        segment_steps, segment_evaluations = _SimulateSegment(
            law,
            times,
            states,
            accuracy=accuracy,
            scheme=scheme,
            stop_radius=stop_radius,
            max_time=max_time,
            max_steps=max_steps,
        )
        steps += segment_steps
        evaluations += segment_evaluations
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


def _SimulateSegment(
    law: ScalarLaw,
    times: list,
    states: list,
    *,
    accuracy: float,
    scheme: str,
    stop_radius: float,
    max_time: float,
    max_steps: int,
) -> tuple[int, int]:
    """One segment of `SimulateScalarError` at one scale, from the last of
    `times` and `states`, to which it appends its steps; returns its steps and
    derivative evaluations."""
    t, x = times[-1], states[-1]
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

    def Monitor(context):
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
    return integrator.get_num_steps_taken(), integrator.get_num_derivative_evaluations()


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
