"""The region-of-attraction study (studies.beyond.region_of_attraction): the
energy and the level bound against closed forms and the hand-derived model
(models.planar_reference), the torque identity behind the bound, V and the
velocity bound along a simulated fixed-level run inside the region, a small
error that settles within the limits no sooner than the computed lower bound,
and the study and its docs region with a tiny setting."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import PAPER_CASES, Scenario
from models.parameters import ACTUAL_PARAMETERS, NOMINAL_PARAMETERS
from models.planar_reference import PlanarReferenceModel
from studies import docs
from studies.beyond.region_of_attraction import QUICK, run
from studies.beyond.region_of_attraction.bound import (
    LIMITS,
    CaseScaleInside,
    CubeBoundary,
    DisturbanceBound,
    Energy,
    EntryLevel,
    InversePositionIntegral,
    LevelBound,
    LevelGrid,
    PositionIntegral,
)
from studies.beyond.region_of_attraction.runs import (
    ArrivalFrom,
    LawAlongRun,
    RunScenario,
    TimeLowerBound,
)
from studies.beyond.region_of_attraction.study import ComputeRegion
from studies.beyond.settling.theory import ScalarLaw, SimulateSettling
from systems.bounded_robust_laws import PositionPart, VelocityPart
from systems.fixed_time_laws import FixedTimePDParameters

P = FixedTimePDParameters()
CASE1 = tuple(np.asarray(x, float) for x in PAPER_CASES["case1"])


@pytest.fixture(scope="module")
def region():
    return ComputeRegion(QUICK)


def _PaperPositionPart(s):
    """P(s) = k1 s^a1 + h1 s^b1, s >= 0, with Section 4.1's values."""
    return 0.4 * s ** (1 / 3) + 0.1 * s ** (5 / 3)


def test_position_integral_is_the_integral_of_the_saturated_part():
    for level in (0.02, 0.3, np.inf):
        q_a = (
            np.inf if level == np.inf
            else brentq(lambda s, a=level: _PaperPositionPart(s) - a, 0.0, 10.0,
                        xtol=1e-16)
        )  # fmt: skip
        for q in (1e-4, 0.05, 0.4, 2.0, -0.7):
            # The kink at q_A split off, so that the quadrature resolves it.
            pieces = [(0.0, min(abs(q), q_a)), (min(abs(q), q_a), abs(q))]
            expected = sum(
                quad(lambda s, c=level: min(_PaperPositionPart(s), c), a, b,
                     epsabs=1e-15, epsrel=1e-12, limit=200)[0]
                for a, b in pieces if b > a
            )  # fmt: skip
            got = float(PositionIntegral(P, q, level))
            assert got == pytest.approx(expected, rel=1e-9, abs=1e-15)
            assert InversePositionIntegral(P, got, level) == pytest.approx(
                abs(q), rel=1e-9
            )
    # The entry level: the smaller of the two saturated parts' energies.
    level = 0.05
    q_a, v_a = (0.05 / 0.4) ** 3, (0.05 / 0.8) ** 2  # leading terms only
    c = EntryLevel(P, level)
    assert abs(PositionPart(P, InversePositionIntegral(P, c, level))) <= level + 1e-12
    assert c <= 0.5 * (1.01 * v_a) ** 2 and c <= float(PositionIntegral(P, q_a, 1.0))


def test_the_command_with_deltahat_equal_to_delta_is_the_plants_torque():
    """With qdd = u, the lumped disturbance of MODEL.md, delta = qdd -
    M*^-1 (tau - C* v), makes the controller's tau_0 + M* u = M* (a_d -
    delta) + C* v + M* u equal M u + C v - d (the bound's identity), on the
    hand-derived closed-form models."""
    nominal = PlanarReferenceModel(NOMINAL_PARAMETERS)
    actual = PlanarReferenceModel(ACTUAL_PARAMETERS)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-0.3, 0.3, 3)
        u, d = rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.5, 0.5, 3)
        M, C_v = actual.CalcMassMatrix(q), actual.CalcBiasTerm(q, v)
        M_star, C_star_v = nominal.CalcMassMatrix(q), nominal.CalcBiasTerm(q, v)
        tau = M @ u + C_v - d
        # The plant's acceleration under tau and d is u ...
        np.testing.assert_allclose(np.linalg.solve(M, tau + d - C_v), u, atol=1e-12)
        delta = u - np.linalg.solve(M_star, tau - C_star_v)
        feedforward = M_star @ (0.0 - delta) + C_star_v
        np.testing.assert_allclose(feedforward + M_star @ u, tau, atol=1e-10)


def test_the_level_bound_against_the_hand_derived_model():
    """LevelGrid's row sums and largest |C(q, w) w| (Drake, by polarization)
    against the closed-form model evaluated at every cube point, and the
    level bound against the formula evaluated by hand on that grid."""
    grid = LevelGrid.Compute(angles=5, cube_points=5)
    actual = PlanarReferenceModel(ACTUAL_PARAMETERS)
    points = CubeBoundary(3, 5)
    room = np.array(LIMITS) - DisturbanceBound(Scenario())
    np.testing.assert_allclose(room, [39.5, 29.7, 14.8], rtol=1e-12)
    vbar = 0.2
    ratios = []
    for a, q1 in enumerate(grid.angles):
        for b, q2 in enumerate(grid.angles):
            q = np.array([0.0, q1, q2])
            rows = np.abs(actual.CalcMassMatrix(q)).sum(axis=1)
            bias = np.abs([actual.CalcBiasTerm(q, w) for w in points]).max(axis=0)
            np.testing.assert_allclose(grid.row_sum[a, b], rows, rtol=1e-9)
            np.testing.assert_allclose(grid.bias_size[a, b], bias, rtol=1e-8,
                                       atol=1e-9)  # fmt: skip
            ratios.append(((room - vbar**2 * bias) / (2.0 * rows)).min())
    assert LevelBound(grid, vbar)["level"] == pytest.approx(min(ratios), rel=1e-8)
    # The base's attitude does not enter.
    q = np.array([0.0, 0.3, -0.8])
    np.testing.assert_allclose(
        actual.CalcMassMatrix(q + [1.1, 0, 0]), actual.CalcMassMatrix(q), atol=1e-9
    )


def test_the_region_and_case_1s_scale(region):
    level, vbar = region["level"], region["vbar"]
    assert 0.0 < level < region["level_at_rest"]["level"]
    assert 0.0 < vbar < region["vbar_max"]
    s = region["case1_scale"]
    assert s >= QUICK.contains_scale
    energy = Energy(P, s * CASE1[0], s * CASE1[1], level).max()
    assert energy == pytest.approx(0.5 * vbar**2, rel=1e-9)
    assert CaseScaleInside(P, *CASE1, level=level, vbar=vbar) == pytest.approx(s)
    # Beyond the supremum vbar_max / max |v_i| no level's region holds case 1.
    assert region["case1_scale_supremum"] == pytest.approx(
        region["vbar_max"] / 0.04, rel=1e-12
    )


def _Simulate(region, scale, duration):
    scenario = RunScenario(q0=scale * CASE1[0], v0=scale * CASE1[1],
                           controller="bounded_robust", limits=LIMITS,
                           fixed_level=region["level"], duration=duration)  # fmt: skip
    return SimulateClosedLoop(MakeClosedLoop(scenario))


def test_energy_is_nonincreasing_inside_the_region(region):
    """Half of case 1 (inside the region), 3 s at the fixed level: V never
    grows by more than 1e-4 V(0) per sample (measured: it falls at every
    sample), |v_e,i| stays below vbar, and the unscaled command stays within
    the limits (lambda = 1) at every sample."""
    result = _Simulate(region, 0.5, 3.0)
    q_e = result.signals["q"] - result.signals["q_d"]
    v_e = result.signals["v"] - result.signals["v_d"]
    V = Energy(P, q_e, v_e, region["level"])
    assert V[0].max() <= 0.5 * region["vbar"] ** 2
    total = V.sum(axis=1)
    assert np.diff(total).max() <= 1e-4 * total[0]
    assert total[-1] < 0.99 * total[0]
    assert np.abs(v_e).max() <= region["vbar"]
    law = LawAlongRun(P, result.signals, limits=LIMITS, fixed_level=region["level"])
    assert law["unscaled"].all()
    assert np.all(np.abs(result.signals["tau"]) <= np.array(LIMITS))


def test_a_small_error_inside_settles_within_the_limits_after_the_lower_bound(
    region,
):
    """1/100 of case 1 at the fixed level: settled (1e-3) within 5 s, never
    before the computed lower bound (measured 3.33 s against 3.3 s), the
    torque at most 0.3 of the limits."""
    result = _Simulate(region, 0.01, 5.0)
    settled = result.metrics["settling_time_1e-3"]
    assert settled is not None and settled < 5.0
    bound = TimeLowerBound(P, 0.01 * CASE1[0], 0.01 * CASE1[1], region["level"])
    assert 2.0 < bound <= settled
    assert np.all(np.abs(result.signals["tau"]) <= 0.3 * np.array(LIMITS))


def test_time_lower_bound_closed_form():
    level = 0.02
    v_a = float(np.interp(level, VelocityPart(P, np.linspace(0, 1e-2, 200001)),
                          np.linspace(0, 1e-2, 200001)))  # fmt: skip
    # Toward zero faster than v_A: the initial speed sets the bound; away from
    # zero: v_A does.
    assert TimeLowerBound(P, [0.1, 0, 0], [-0.05, 0, 0], level) == pytest.approx(
        0.099 / 0.05
    )
    assert TimeLowerBound(P, [0.1, 0, 0], [0.05, 0, 0], level) == pytest.approx(
        0.099 / v_a, rel=1e-4
    )
    assert TimeLowerBound(P, [5e-4, 0, 0], [0.0, 0, 0], level) == 0.0


def test_arrival_from_a_state_matches_the_settling_studys():
    law = ScalarLaw("fixed_time")
    for x in ((0.5, 0.0), (0.1, -0.02)):
        expected = SimulateSettling(law, list(x), accuracy=1e-8)["arrival"]
        assert ArrivalFrom(*x) == pytest.approx(expected, abs=1e-3)


def test_the_study_and_its_docs_region(tmp_path):
    options = dataclasses.replace(QUICK, duration=0.3)
    summary = run(out=tmp_path, options=options, progress=False)
    folder = tmp_path / "region_of_attraction"
    text = (folder / "summary.md").read_text()
    assert "# Region of attraction" in text
    assert f"{summary['region']['level']:.6f}" in text
    assert "sha256" in text and len(summary["runs"]) == 3
    for run_row in summary["runs"]:
        assert run_row["result"]["max_abs_tau"] is not None
    assert (folder / "figures" / "region.png").is_file()
    # The docs region is filled from it; another study's region is kept.
    page = tmp_path / "page.md"
    start = "<!-- generated: {} (python -m studies.docs) -->"
    end = "<!-- end generated -->"
    page.write_text(
        f"# P\n\n{start.format('region_of_attraction')}\nold\n{end}\n\n"
        f"{start.format('monte_carlo')}\nkept\n{end}\n"
    )
    report = docs.run(out=tmp_path, docs=[page], figures=tmp_path / "figs")
    rewritten = page.read_text()
    assert "**Region of attraction" in rewritten and "\nkept\n" in rewritten
    assert any(line.startswith("updated: region_of_attraction") for line in report)
    assert any(line.startswith("kept: monte_carlo") for line in report)
    assert (tmp_path / "figs" / "region_of_attraction_region.png").is_file()
