"""FixedTimePDController (17), its compensated form (30), SlidingModeController
(38)-(40): ports, outputs against the paper's equations, parameter checks."""

import numpy as np
import pytest
from reference_equations import PAPER_PD_GAINS, PdLikeTorque, RobustTorque

from models import PLANAR_NOMINAL_SDF
from models.parameters import NOMINAL_PARAMETERS
from models.planar_reference import PlanarReferenceModel
from systems.fixed_time_laws import FixedTimePDParameters, SlidingModeParameters
from systems.reduced_dynamics import ReducedDynamics
from systems.tracking_controllers import FixedTimePDController, SlidingModeController

NOMINAL = ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)
REFERENCE = PlanarReferenceModel(NOMINAL_PARAMETERS)
INPUTS = ("q", "v", "q_d", "v_d", "a_d")


def _fix_random_inputs(dut, context, rng, names=INPUTS, scale=0.5):
    values = {name: rng.uniform(-scale, scale, 3) for name in names}
    for name, value in values.items():
        dut.GetInputPort(name).FixValue(context, value)
    return values


def test_pd_controller_ports():
    dut = FixedTimePDController(nominal=NOMINAL, parameters=FixedTimePDParameters())
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == (
        list(INPUTS)
    )
    assert dut.get_output_port().get_name() == "tau"
    assert all(dut.GetInputPort(name).size() == 3 for name in INPUTS)
    assert dut.get_tau_output_port().size() == 3
    with pytest.raises(RuntimeError, match="no deltahat input"):
        dut.get_deltahat_input_port()
    compensated = FixedTimePDController(
        nominal=NOMINAL, parameters=FixedTimePDParameters(), compensate_disturbance=True
    )
    assert compensated.get_deltahat_input_port().get_name() == "deltahat"
    assert compensated.num_input_ports() == 6


def test_pd_controller_output_is_equation_17():
    p = FixedTimePDParameters(k1=0.4, k2=0.8, h1=0.1, h2=0.2, alpha1=1 / 3)
    dut = FixedTimePDController(nominal=NOMINAL, parameters=p)
    context = dut.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = _fix_random_inputs(dut, context, rng)
        q_e, v_e = x["q"] - x["q_d"], x["v"] - x["v_d"]
        M = REFERENCE.CalcMassMatrix(x["q"])
        bias = REFERENCE.CalcBiasTerm(x["q"], x["v"])
        expected = PdLikeTorque(PAPER_PD_GAINS, M, bias, q_e, v_e, x["a_d"])
        np.testing.assert_allclose(
            dut.get_output_port().Eval(context), expected, rtol=1e-10, atol=1e-12
        )


def test_compensated_pd_controller_is_equation_30():
    p = FixedTimePDParameters()
    plain = FixedTimePDController(nominal=NOMINAL, parameters=p)
    dut = FixedTimePDController(
        nominal=NOMINAL, parameters=p, compensate_disturbance=True
    )
    plain_context, context = plain.CreateDefaultContext(), dut.CreateDefaultContext()
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = _fix_random_inputs(dut, context, rng)
        for name, value in x.items():
            plain.GetInputPort(name).FixValue(plain_context, value)
        deltahat = rng.uniform(-1, 1, 3)
        dut.get_deltahat_input_port().FixValue(context, deltahat)
        expected = RobustTorque(
            REFERENCE.CalcMassMatrix(x["q"]),
            plain.get_output_port().Eval(plain_context),
            deltahat,
        )
        np.testing.assert_allclose(
            dut.get_output_port().Eval(context), expected, rtol=1e-10, atol=1e-12
        )


def test_pd_controller_at_zero_error_is_the_feedforward():
    dut = FixedTimePDController(nominal=NOMINAL, parameters=FixedTimePDParameters())
    context = dut.CreateDefaultContext()
    q, v, a = np.array([0.1, 0.2, -0.3]), np.array([0.3, -0.1, 0.2]), np.ones(3)
    for name, value in (("q", q), ("v", v), ("q_d", q), ("v_d", v), ("a_d", a)):
        dut.GetInputPort(name).FixValue(context, value)
    expected = REFERENCE.CalcMassMatrix(q) @ a + REFERENCE.CalcBiasTerm(q, v)
    np.testing.assert_allclose(
        dut.get_output_port().Eval(context), expected, rtol=1e-10
    )


@pytest.mark.parametrize("s_scale", [0.003, 0.5])  # inside and outside the layer
def test_sliding_mode_output_is_equations_39_40(s_scale):
    p = SlidingModeParameters(mu=2.0, k=1.0, eta=0.1, epsilon=0.01)
    dut = SlidingModeController(nominal=NOMINAL, parameters=p)
    assert dut.get_output_port().get_name() == "tau"
    context = dut.CreateDefaultContext()
    rng = np.random.default_rng(2)
    for _ in range(30):
        x = _fix_random_inputs(dut, context, rng, scale=s_scale / 3)
        s = (x["v"] - x["v_d"]) + 2.0 * (x["q"] - x["q_d"])
        sat = np.where(np.abs(s) >= 0.01, np.sign(s), s / 0.01)
        M = REFERENCE.CalcMassMatrix(x["q"])
        expected = (
            -M @ (1.0 * s + 0.1 * sat)
            + M @ x["a_d"]
            + REFERENCE.CalcBiasTerm(x["q"], x["v"])
        )
        np.testing.assert_allclose(
            dut.get_output_port().Eval(context), expected, rtol=1e-10, atol=1e-12
        )


def test_pd_parameters_derive_and_check_theorem_1_exponents():
    p = FixedTimePDParameters(alpha1=1 / 3)
    assert p.Exponents() == pytest.approx((1 / 3, 1 / 2, 5 / 3, 5 / 4), rel=1e-15)
    assert FixedTimePDParameters(alpha1=0.5).Exponents() == pytest.approx(
        (0.5, 2 / 3, 2.0, 4 / 3)
    )
    FixedTimePDParameters(alpha1=1 / 3, alpha2=0.5, beta1=5 / 3, beta2=1.25)
    with pytest.raises(ValueError, match=r"alpha1=1.2 must lie in \(0, 1\)"):
        FixedTimePDParameters(alpha1=1.2)
    with pytest.raises(ValueError, match=r"alpha1=0.0 must lie in \(0, 1\)"):
        FixedTimePDParameters(alpha1=0.0)
    with pytest.raises(ValueError, match="beta1=2.0 contradicts Theorem 1"):
        FixedTimePDParameters(alpha1=1 / 3, beta1=2.0)
    with pytest.raises(ValueError, match=r"k2=-0.8 must be a finite number > 0"):
        FixedTimePDParameters(k2=-0.8)
    with pytest.raises(ValueError, match=r"h1=nan must be a finite number > 0"):
        FixedTimePDParameters(h1=float("nan"))
    with pytest.raises(ValueError, match=r"epsilon=0.0 must be a finite number > 0"):
        SlidingModeParameters(epsilon=0.0)
    with pytest.raises(ValueError, match=r"k1=True must be a finite number > 0"):
        FixedTimePDParameters(k1=True)
    with pytest.raises(ValueError, match=r"alpha2='x' must be a number or unset"):
        FixedTimePDParameters(alpha2="x")
    # numpy numbers are numbers.
    assert FixedTimePDParameters(k1=np.float32(0.4)).k1 == pytest.approx(0.4)


def test_constructors_reject_wrong_arguments():
    with pytest.raises(TypeError, match="nominal must be of type ReducedModel"):
        FixedTimePDController(
            nominal=PLANAR_NOMINAL_SDF, parameters=FixedTimePDParameters()
        )
    with pytest.raises(
        TypeError, match="parameters must be of type FixedTimePDParameters"
    ):
        FixedTimePDController(nominal=NOMINAL, parameters=SlidingModeParameters())
    with pytest.raises(
        TypeError, match="parameters must be of type SlidingModeParameters"
    ):
        SlidingModeController(nominal=NOMINAL, parameters=FixedTimePDParameters())
    with pytest.raises(TypeError):
        FixedTimePDController(NOMINAL, FixedTimePDParameters())  # keyword-only
    # Parameters edited after construction are checked again by the system.
    p = FixedTimePDParameters()
    p.k1 = -1.0
    with pytest.raises(ValueError, match="k1=-1.0"):
        FixedTimePDController(nominal=NOMINAL, parameters=p)


def test_nominal_terms_are_computed_once_per_context():
    calls = []
    original = NOMINAL.CalcMassMatrixAndBiasTermUnchecked

    class CountingNominal(ReducedDynamics):
        def CalcMassMatrixAndBiasTermUnchecked(self, q, v):
            calls.append(1)
            return original(q, v)

    counting = CountingNominal(NOMINAL.plant())
    dut = FixedTimePDController(
        nominal=counting,
        parameters=FixedTimePDParameters(),
        compensate_disturbance=True,
    )
    context = dut.CreateDefaultContext()
    _fix_random_inputs(dut, context, np.random.default_rng(3))
    dut.get_deltahat_input_port().FixValue(context, np.zeros(3))
    dut.get_output_port().Eval(context)
    dut.get_deltahat_input_port().FixValue(context, np.ones(3))
    dut.get_output_port().Eval(context)  # deltahat changed, q and v did not
    assert len(calls) == 1
    dut.get_input_port(0).FixValue(context, np.zeros(3))
    dut.get_output_port().Eval(context)
    assert len(calls) == 2


@pytest.mark.parametrize(
    "port, value, shown",
    [("q", [np.nan, 0, 0], r"q = \[nan, 0.0, 0.0\]"),
     ("v", [0, 0, -np.inf], r"v = \[0.0, 0.0, -inf\]")],
)  # fmt: skip
def test_non_finite_measurement_is_a_value_error_not_a_drake_assertion(
    port, value, shown
):
    """A NaN q would reach MultibodyPlant::SetPositions, whose assertion ends the
    process with SystemExit (not caught by `except Exception`)."""
    dut = FixedTimePDController(nominal=NOMINAL, parameters=FixedTimePDParameters())
    context = dut.CreateDefaultContext()
    _fix_random_inputs(dut, context, np.random.default_rng(4))
    dut.GetInputPort(port).FixValue(context, value)
    with pytest.raises(
        ValueError, match=rf"fixed_time_pd_controller: input {shown} is not finite"
    ):
        dut.get_output_port().Eval(context)
