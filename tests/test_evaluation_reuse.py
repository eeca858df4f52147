"""The shortcuts of the per-step evaluations give the same numbers, bit for bit,
as the computations they replace: the models' one-entry memo of (M, C v), the
observer's disturbance injection alone, the sampled controller's solve and the
TrackingMetrics derivatives."""

import numpy as np
import pytest
from pydrake.systems.framework import BasicVector
from reference_equations import (
    ObserverDisturbanceInjection,
    ObserverVelocityInjection,
    PdLikeErrorAcceleration,
)

from models import PLANAR_NOMINAL_SDF, SPATIAL_NOMINAL_SDF
from systems.fixed_time_laws import (
    CalcFixedTimePDAcceleration,
    CalcObserverDisturbanceInjection,
    CalcObserverInjection,
    FixedTimeObserverParameters,
    FixedTimePDParameters,
    sig,
)
from systems.free_floating_dynamics import FreeFloatingReducedDynamics
from systems.reduced_dynamics import ReducedDynamics
from systems.rpy_reduced_dynamics import RpyReducedDynamics
from systems.tracking_metrics import TrackingMetrics

MODELS = {
    "planar": lambda: ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF),
    "rpy": lambda: RpyReducedDynamics.FromSdf(SPATIAL_NOMINAL_SDF),
    "free_floating": lambda: FreeFloatingReducedDynamics.FromSdf(SPATIAL_NOMINAL_SDF),
}


def _states(model, seed, count):
    rng = np.random.default_rng(seed)
    n = model.num_reduced()
    for _ in range(count):
        yield rng.uniform(-1.0, 1.0, n), rng.uniform(-2.0, 2.0, n)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_memo_returns_the_checked_evaluation_and_independent_copies(name):
    model, fresh = MODELS[name](), MODELS[name]()
    for q, v in _states(model, 0, 20):
        expected = fresh.CalcMassMatrixAndBiasTerm(q, v)
        for _ in range(2):  # the second call is the memo's
            M, bias = model.CalcMassMatrixAndBiasTermUnchecked(q, v)
            np.testing.assert_array_equal(M, expected[0])
            np.testing.assert_array_equal(bias, expected[1])
            M[:] = np.nan  # the caller's copy: the memo is not changed
            bias[:] = np.nan
        # A changed input is a new evaluation, not the memo.
        v2 = v.copy()
        v2[0] += 1e-3
        np.testing.assert_array_equal(
            model.CalcMassMatrixAndBiasTermUnchecked(q, v2)[1],
            fresh.CalcMassMatrixAndBiasTerm(q, v2)[1],
        )


def test_memo_is_keyed_on_the_values_not_the_array_objects():
    model = MODELS["planar"]()
    q, v = np.array([0.2, -0.3, 0.4]), np.array([0.04, 0.02, -0.03])
    first = model.CalcMassMatrixAndBiasTermUnchecked(q, v)
    q[1] = 0.1  # same array object, new value
    second = model.CalcMassMatrixAndBiasTermUnchecked(q, v)
    np.testing.assert_array_equal(second[0], model.CalcMassMatrix(q))
    assert not np.array_equal(first[0], second[0])


def test_laws_are_the_elementwise_sig_expressions_bit_for_bit():
    rng = np.random.default_rng(1)
    pd, observer = FixedTimePDParameters(), FixedTimeObserverParameters()
    exponents = pd.Exponents()
    for _ in range(500):
        scale = 10.0 ** rng.uniform(-12, 1)
        q_e, v_e = rng.standard_normal(3) * scale, rng.standard_normal(3) * scale
        expected = PdLikeErrorAcceleration(pd, q_e, v_e, exponents=exponents, sig=sig)
        np.testing.assert_array_equal(
            CalcFixedTimePDAcceleration(pd, q_e, v_e), expected
        )
        for sign, period in ((None, 1.0), (np.sign(-v_e), 1e-3)):
            velocity, disturbance = CalcObserverInjection(observer, v_e, sign, period)
            s = np.sign(v_e) if sign is None else sign
            np.testing.assert_array_equal(
                velocity,
                ObserverVelocityInjection(observer, v_e, scale=period, sig=sig),
            )
            np.testing.assert_array_equal(
                disturbance,
                ObserverDisturbanceInjection(observer, v_e, s, scale=period, sig=sig),
            )
            np.testing.assert_array_equal(
                CalcObserverDisturbanceInjection(observer, v_e, sign, period),
                disturbance,
            )


def test_tracking_metrics_derivatives_are_the_integrands():
    n = 3
    metrics = TrackingMetrics(size=n, start_time=0.5)
    context = metrics.CreateDefaultContext()
    rng = np.random.default_rng(3)
    derivatives = metrics.AllocateTimeDerivatives()
    for _ in range(5):
        q, v, q_d, v_d = (rng.standard_normal(n) for _ in range(4))
        for port, value in zip(range(4), (q, v, q_d, v_d), strict=True):
            metrics.get_input_port(port).FixValue(context, BasicVector(value))
        context.SetTime(rng.uniform(0.5, 30.0))
        metrics.CalcTimeDerivatives(context, derivatives)
        q_e, v_e = np.abs(q - q_d), np.abs(v - v_d)
        t = context.get_time() - 0.5
        np.testing.assert_array_equal(
            derivatives.CopyToVector(), np.concatenate([q_e, v_e, t * q_e, t * v_e])
        )
