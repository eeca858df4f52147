"""The settling-time study: the computed observer bound and the Drake
simulations of the scalar error dynamics against independent scipy
integrations, the finite-time/fixed-time contrast, and a tiny run of
python -m studies.settling_time (studies.beyond.settling)."""

import json
import math

import numpy as np
import pytest
from reference_equations import (
    ObserverDisturbanceInjection,
    ObserverVelocityInjection,
    sgn,
)
from scipy.integrate import solve_ivp

from studies.beyond.settling import SweepSize, observer_bound, run, theory
from systems.fixed_time_laws import (
    CalcObserverDisturbanceInjection,
    FixedTimeObserverParameters,
)

P = FixedTimeObserverParameters()
#: A rounded-up estimate of sup T (exact arrival) of the fixed-time law (18)
#: with the paper's gains: the full sweep of python -m studies.settling_time
#: finds 33.4 s (docs/settling_time.md).
FIXED_TIME_SUPREMUM = 34.0


def test_observer_rates_are_the_papers_16():
    law = theory.ScalarLaw("observer")
    x1 = np.array([-7.0, -0.3, -1e-6, 1e-6, 0.2, 40.0])
    x2 = np.linspace(-3.0, 3.0, len(x1))
    # (16) from the tests' oracle of (27): the settling theory calls the
    # project's equation module, so the oracle is the independent side.
    drift_rate = x2 - ObserverVelocityInjection(P, x1)
    delta_rate = -ObserverDisturbanceInjection(P, x1, sgn(x1))
    rates = law.Rates(0.0, np.array([x1, x2]))
    np.testing.assert_allclose(rates[0], drift_rate, rtol=1e-14)
    np.testing.assert_allclose(rates[1], delta_rate, rtol=1e-14)
    # phi' phi is the second injection of (27) (central difference of phi).
    h = 1e-7 * np.abs(x1)
    dphi = (observer_bound.Phi(P, x1 + h) - observer_bound.Phi(P, x1 - h)) / (2 * h)
    np.testing.assert_allclose(
        dphi * observer_bound.Phi(P, x1),
        CalcObserverDisturbanceInjection(P, x1) / P.mu2,
        rtol=1e-6,
    )


def test_phi_inverse_root():
    y = np.concatenate([-np.logspace(-12, 30, 50), np.logspace(-12, 30, 50)])
    s = observer_bound.PhiInverseRoot(P, y)
    np.testing.assert_allclose(observer_bound.Phi(P, np.sign(y) * s * s), y, rtol=1e-12)


def _ObserverArrivalBySolveIvp(x0, radius=1e-6):
    """First time max(sqrt|x1|, |x2|) <= radius; from there the rest of the
    motion takes about 1.2 radius (1/phi' ~ 2 |zeta1| on the slow mode)."""
    law = theory.ScalarLaw("observer")

    def Inside(t, x):
        return max(math.sqrt(abs(x[0])), abs(x[1])) - radius

    Inside.terminal = True
    solution = solve_ivp(
        lambda t, x: law.Rates(t, x),
        (0.0, 20.0),
        x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-16,
        events=Inside,
    )
    return float(solution.t_events[0][0])


@pytest.mark.parametrize(
    "x0", [(1.0, 0.0), (-0.3, 2.0), (0.02, -0.5), (6e5, -8e5), (-1e6, 3e3)]
)
def test_computed_bound_against_independent_simulation(x0):
    computed = observer_bound.CalcObserverSettlingTime(observer_bound.ObserverZeta(x0))
    simulated = _ObserverArrivalBySolveIvp(np.array(x0, float))
    # The ball's remaining time (<= ~1.2e-6 s) plus integration error.
    assert abs(computed - simulated) < 5e-6, (computed, simulated)


def test_drake_observer_arrival_matches_computed_bound():
    x0 = np.array([6e5, -8e5])
    result = theory.SimulateSettling(theory.ScalarLaw("observer"), x0, accuracy=1e-7)
    computed = observer_bound.CalcObserverSettlingTime(observer_bound.ObserverZeta(x0))
    assert abs(result["arrival"] - computed) < 1e-6
    assert abs(result["measured_ratio"] - 0.1) < 1e-3


def test_observer_crosses_zero_once_without_sliding():
    """From x0 = (1, 0) zeta1 = c_s e^(slow tau) + c_f e^(fast tau) changes sign
    once (c_s = -0.2245, c_f = 2.2245): the simulated (16) crosses x1 = 0 once
    and then arrives along the slow mode, without sliding on x1 = 0 (its
    arrival time is the linear flow's)."""
    law = theory.ScalarLaw("observer")
    run_ = theory.SimulateScalarError(
        law, [1.0, 0.0], accuracy=1e-8, stop_radius=1e-7, max_time=10.0
    )
    signs = np.sign(run_["x"][0])
    assert np.count_nonzero(np.diff(signs[signs != 0])) == 1
    result = theory.SettlingTimes(law, run_, kind="observer")
    computed = observer_bound.CalcObserverSettlingTime(
        observer_bound.ObserverZeta([1.0, 0.0])
    )
    assert abs(result["arrival"] - computed) < 1e-7


def test_observer_bound_converges_with_radius():
    bound = observer_bound.ObserverBound(
        radii=[1e20, 1e30, 1e40], angles=24, refinements=20
    )
    values = [row["bound"] for row in bound["rows"]]
    assert values[0] < values[1] < values[2] < bound["extrapolated_limit"]
    # T_sup(R) = T_inf - c R^(-1/3): the increments shrink by 10^(-10/3).
    ratio = (values[2] - values[1]) / (values[1] - values[0])
    assert abs(ratio - 10 ** (-10 / 3)) < 1e-4
    assert bound["extrapolated_limit"] - values[2] < 1e-9


def _NominalBySolveIvp(x0):
    law = theory.ScalarLaw("fixed_time")

    def Inside(t, x):
        return float(law.Norm(np.asarray(x))) - 1e-8

    Inside.terminal = True
    solution = solve_ivp(
        lambda t, x: law.Rates(t, x),
        (0.0, 100.0),
        x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-20,
        events=Inside,
        dense_output=True,
    )
    # The last time max(|q_e|, |v_e|) > THRESHOLD, on a fine grid then bisection.
    t = np.linspace(0.0, solution.t[-1], 200001)
    above = np.flatnonzero(np.abs(solution.sol(t)).max(axis=0) > theory.THRESHOLD)
    low, high = t[above[-1]], t[above[-1] + 1]
    for _ in range(60):
        middle = 0.5 * (low + high)
        if np.abs(solution.sol(middle)).max() > theory.THRESHOLD:
            low = middle
        else:
            high = middle
    return high, float(solution.t_events[0][0])


def test_nominal_settling_against_solve_ivp():
    x0 = np.array([1e-2, -5e-3])
    settling, hit = _NominalBySolveIvp(x0)
    result = theory.SimulateSettling(theory.ScalarLaw("fixed_time"), x0, accuracy=1e-8)
    assert abs(result["settling"] - settling) < 1e-5
    assert abs(result["ball_hits"][-1] - hit) < 1e-5
    # Arrival comes after the last ball; the tail is 0.46 / 0.54 of the last
    # ball-to-ball time.
    assert hit < result["arrival"] < hit + 0.02


def test_finite_time_arrival_scales_with_homogeneity():
    """h1 = h2 = 0 leaves a law homogeneous of degree -1/3 everywhere:
    T(lambda q0, lambda^(2/3) v0) = lambda^(1/3) T(q0, v0) exactly."""
    law = theory.ScalarLaw("finite_time")
    base = theory.SimulateSettling(law, [0.3, -0.2], accuracy=1e-8)["arrival"]
    scaled = theory.SimulateSettling(law, [0.3e3, -0.2e2], accuracy=1e-8)["arrival"]
    # Relative 1e-4: the tail extrapolated past the last ball differs slightly.
    assert abs(scaled / base / 10.0 - 1.0) < 1e-4


def test_finite_time_grows_fixed_time_stays_bounded():
    fixed, finite = theory.ScalarLaw("fixed_time"), theory.ScalarLaw("finite_time")
    theta = 2.2
    fixed_t, finite_t = [], []
    for radius in (1e2, 1e6, 1e10):
        x0 = radius * np.array([math.cos(theta), math.sin(theta)])
        fixed_t.append(theory.SimulateSettling(fixed, x0, accuracy=1e-6)["arrival"])
        finite_t.append(theory.SimulateSettling(finite, x0, accuracy=1e-6)["arrival"])
    # Finite-time: ~ R^(1/3), a factor of 10^(4/3) = 21.5 per 4 decades.
    assert finite_t[1] / finite_t[0] > 15 and finite_t[2] / finite_t[1] > 15
    assert all(t < FIXED_TIME_SUPREMUM for t in fixed_t)
    assert fixed_t[2] - fixed_t[1] < 2.0
    linear = theory.ScalarLaw("linear", omega=7.0)
    assert math.isinf(
        theory.SimulateSettling(linear, [1.0, 0.0], accuracy=1e-6)["arrival"]
    )


TINY = SweepSize(
    radii_per_decade=1,
    lowest=-3,
    highest=-2,
    angles=2,
    observer_angles=2,
    refinements=1,
    bound_step=50,
    bound_angles=4,
    bound_refinements=1,
    accuracy=1e-4,
    tight_convergence=False,
    closed_loop_quick=True,
)


@pytest.mark.slow
def test_tiny_study_writes_outputs_and_is_independent_of_workers(tmp_path):
    one = run(
        out=tmp_path / "one", size=TINY, workers=1, progress=False, closed_loop=False
    )
    folder = tmp_path / "one" / "settling_time"
    summary = json.loads((folder / "summary.json").read_text())
    assert set(summary["laws"]) == {
        "nominal.fixed_time",
        "nominal.finite_time",
        "nominal.linear",
        "observer.b0",
        "observer.b_constant",
        "observer.b_sinusoid",
    }
    assert summary["laws"]["nominal.linear"]["arrival"]["supremum"] is None  # inf
    for stem in ("settling_nominal", "worst_direction", "observer"):
        assert (folder / "figures" / f"{stem}.png").stat().st_size > 10000
    assert "computed bound" in (folder / "settling_time.md").read_text()
    two = run(
        out=tmp_path / "two", size=TINY, workers=2, progress=False, closed_loop=False
    )
    assert json.dumps(one["laws"], sort_keys=True) == json.dumps(
        two["laws"], sort_keys=True
    )
    assert one["observer_bound"] == two["observer_bound"]
