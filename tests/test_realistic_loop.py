"""The realism options of the closed loop (actuator limits, sensor noise,
quantization and delay, actuator faults): each changes the sampled-data loop as
specified, the continuous-time integrations refuse them, and the ideal loop is
the same diagram and the same run as without them."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import (
    ActuatorFaultParameters,
    ActuatorParameters,
    DumpScenario,
    LoadScenario,
    PdLike,
    RealismSummary,
    Robust,
    RobustContinuous,
    SampledRobust,
    Scenario,
    ScenarioError,
    SensorParameters,
    SlidingMode,
    ValidateScenario,
)
from systems.actuator_model import ActuatorModel
from systems.sensor_model import NOISE_BLOCK, SensorModel, SensorNoise

T = 1e-3


def _Run(duration: float = 2.0, **fields):
    scenario = Scenario(controller=SampledRobust(), duration=duration, **fields)
    return SimulateClosedLoop(MakeClosedLoop(scenario))


def _MeasuredAt(sensor: SensorModel, q, v, indices):
    """The sensor's (q, v) outputs at the instants j T for j in `indices`, for
    the constant inputs q, v (a sensor without delay: no state to advance)."""
    context = sensor.CreateDefaultContext()
    sensor.get_q_input_port().FixValue(context, q)
    sensor.get_v_input_port().FixValue(context, v)
    rows = []
    for j in indices:
        context.SetTime(j * T)
        rows.append(
            np.concatenate([
                sensor.get_q_measured_output_port().Eval(context),
                sensor.get_v_measured_output_port().Eval(context),
            ])
        )  # fmt: skip
    return np.array(rows)


def test_saturated_torque_never_exceeds_its_limit_and_reaches_it():
    limit = np.array([20.0, 10.0, 5.0])
    run = _Run(actuator=ActuatorParameters(torque_limit=limit.tolist()))
    applied = np.abs(run["tau_applied"])
    assert np.all(applied <= limit)
    # Not vacuous: the command exceeds every limit and the applied torque is at it.
    assert np.all(np.abs(run["tau"]).max(axis=0) > limit)
    np.testing.assert_array_equal(applied.max(axis=0), limit)
    np.testing.assert_array_equal(run.metrics["max_abs_tau_applied"], limit)


def test_rate_limit_bounds_the_change_per_sample():
    rate = 2000.0  # N m/s: 2 N m per 1 ms sample, far below case 1's first command
    run = _Run(duration=1.0, actuator=ActuatorParameters(rate_limit=[rate] * 3))
    change = np.abs(np.diff(run["tau_applied"], axis=0))
    assert change.max() <= rate * T * (1 + 1e-12)
    # Not vacuous: the limit is reached, and the command moves by more.
    assert change.max() >= rate * T * (1 - 1e-9)
    assert np.abs(np.diff(run["tau"], axis=0)).max() > 5 * rate * T
    assert np.abs(run["tau"] - run["tau_applied"]).max() > 10.0
    # The stage starts at rest: its first torque is one step from zero.
    np.testing.assert_allclose(np.abs(run["tau_applied"][0]), rate * T, rtol=1e-12)


def test_noise_has_the_given_std_and_depends_on_the_seed_only():
    std_q, std_v = [1e-3, 2e-3, 5e-4], [0.0, 1e-2, 3e-3]
    q, v = np.array([0.2, -0.3, 0.4]), np.array([0.04, 0.02, -0.03])
    indices = range(1, 4001)

    def Measured(seed, order=indices):
        params = SensorParameters(q_noise_std=std_q, v_noise_std=std_v, seed=seed)
        return _MeasuredAt(
            SensorModel(size=3, period=T, parameters=params), q, v, order
        )

    errors = Measured(7) - np.concatenate([q, v])
    std = np.array(std_q + std_v)
    # 4000 samples: the sample std is within 5% (over 4 of its own stds).
    np.testing.assert_allclose(errors.std(axis=0)[std > 0], std[std > 0], rtol=0.05)
    assert np.all(errors[:, std == 0] == 0.0)
    assert np.all(np.abs(errors.mean(axis=0)) <= 5 * std / np.sqrt(4000))
    # q and v noises are independent of each other (|correlation| small).
    assert abs(np.corrcoef(errors[:, 1], errors[:, 4])[0, 1]) < 0.1
    # The same seed gives the same sequence, in any order of evaluation.
    np.testing.assert_array_equal(Measured(7), errors + np.concatenate([q, v]))
    backwards = Measured(7, order=list(reversed(indices)))[::-1]
    np.testing.assert_array_equal(backwards, Measured(7))
    noisy = np.flatnonzero(std > 0)
    assert not np.any(Measured(8)[:, noisy] == Measured(7)[:, noisy])


def test_noise_blocks_give_every_sample_its_own_numbers():
    # Drawn a block at a time, the noise is still one pure function of
    # (seed, index): no two samples share numbers, across blocks and signs.
    indices = [0, 1, NOISE_BLOCK - 1, NOISE_BLOCK, NOISE_BLOCK + 1, 5 * NOISE_BLOCK,
               -1, -NOISE_BLOCK]  # fmt: skip
    draws = np.array([SensorNoise(3, j, 3) for j in indices])
    assert len({row.tobytes() for row in draws}) == len(indices)
    np.testing.assert_array_equal(draws[3], SensorNoise(3, NOISE_BLOCK, 3))
    assert not np.any(draws[1] == SensorNoise(4, 1, 3))


def test_noise_is_held_between_sampling_instants():
    params = SensorParameters(q_noise_std=[1e-3] * 3, seed=1)
    sensor = SensorModel(size=3, period=T, parameters=params)
    context = sensor.CreateDefaultContext()
    sensor.get_q_input_port().FixValue(context, np.zeros(3))
    sensor.get_v_input_port().FixValue(context, np.zeros(3))
    values = []
    for time in (5 * T, 5.5 * T, 5.999 * T, 6 * T):
        context.SetTime(time)
        values.append(sensor.get_q_measured_output_port().Eval(context).copy())
    np.testing.assert_array_equal(values[0], values[1])
    np.testing.assert_array_equal(values[0], values[2])
    assert not np.any(values[3] == values[0])


def test_quantization_gives_multiples_of_the_quantum():
    quanta_q, quanta_v = [1e-3, 2e-4, 5e-2], [1e-2, 1e-2, 1e-3]
    params = SensorParameters(
        q_quantization=quanta_q, v_quantization=quanta_v, q_noise_std=[1e-3] * 3
    )
    sensor = SensorModel(size=3, period=T, parameters=params)
    q, v = np.array([0.2, -0.31234, 0.4777]), np.array([0.04321, 0.0256, -0.03])
    measured = _MeasuredAt(sensor, q, v, range(200))
    quanta = np.array(quanta_q + quanta_v)
    units = measured / quanta
    np.testing.assert_allclose(units, np.round(units), rtol=0, atol=1e-9)
    # The nearest multiple: v (no noise) within half a quantum of the truth.
    assert np.all(np.abs(measured[:, 3:] - v) <= 0.5 * np.array(quanta_v) + 1e-15)
    assert np.all(measured[:, 3:] == measured[0, 3:])


@pytest.mark.parametrize("k", [0, 1, 3])
def test_delay_shifts_what_the_sampler_reads_by_exactly_k_samples(k):
    """A ramp x(t) = t through the sensor, read by a ZeroOrderHold sampling at
    the same instants as the controller (both read the sensor before their
    simultaneous updates): at t_j the hold reads x(t_j-k). The logger publishes
    at t_j before the updates at t_j, so it sees what the hold read at t_j-1:
    x(t_j-1-k)."""
    builder = DiagramBuilder()
    ramp = builder.AddSystem(
        TrajectorySource(
            PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, 1.0]] * 3))
        )
    )
    sensor = builder.AddSystem(
        SensorModel(size=3, period=T, parameters=SensorParameters(delay=k * T))
    )
    assert sensor.delay_samples() == k
    builder.Connect(ramp.get_output_port(), sensor.get_q_input_port())
    builder.Connect(ramp.get_output_port(), sensor.get_v_input_port())
    hold = builder.AddSystem(ZeroOrderHold(T, 3, T))
    builder.Connect(sensor.get_q_measured_output_port(), hold.get_input_port())
    logger = LogVectorOutput(hold.get_output_port(), builder, T)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.05)
    log = logger.FindLog(simulator.get_context())
    t, x = log.sample_times(), log.data()[0]
    later = t > (k + 1.5) * T
    assert later.sum() > 40
    np.testing.assert_allclose(x[later], t[later] - (k + 1) * T, rtol=0, atol=1e-12)
    # Before k samples were taken: the first measurement, x(0).
    early = (t > 0.5 * T) & (t < (k + 1.5) * T)
    np.testing.assert_array_equal(x[early], 0.0)


def test_delay_in_the_loop_changes_the_run_and_is_refused_off_the_grid():
    ideal = _Run(duration=0.3)
    delayed = _Run(duration=0.3, sensor=SensorParameters(delay=2 * T))
    # The torque reacts k samples late: equal at the first sample, not after.
    np.testing.assert_array_equal(delayed["tau"][0], ideal["tau"][0])
    assert not np.allclose(delayed["tau"][-1], ideal["tau"][-1], rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match=r"delay=0\.0015.*sampling_period=0\.001"):
        Scenario(controller=SampledRobust(), sensor=SensorParameters(delay=1.5e-3))


def test_noise_in_the_loop_is_reproducible_from_the_seed():
    def Torque(seed):
        sensor = SensorParameters(
            q_noise_std=[1e-4] * 3, v_noise_std=[1e-3] * 3, seed=seed
        )
        return _Run(duration=0.3, sensor=sensor)["tau"]

    first = Torque(4)
    np.testing.assert_array_equal(Torque(4), first)
    assert not np.allclose(Torque(5), first, rtol=0, atol=1e-9)


def _FaultRun(**fault):
    return _Run(duration=2.0, fault=ActuatorFaultParameters(start_time=1.0, **fault))


def test_stuck_actuator_holds_its_torque_from_start_time_on():
    run = _FaultRun(stuck=[False, False, True])
    t, applied, command = run.t, run["tau_applied"], run["tau"]
    # A log sample at t_j is published before the updates at t_j: it holds the
    # torque of the period ending at t_j, so the sample at 1.0 is the last before.
    before, after = t <= 1.0 + 1e-9, t > 1.0 + 1e-9
    np.testing.assert_array_equal(applied[before], command[before])
    held = applied[before][-1, 2]
    np.testing.assert_array_equal(applied[after, 2], held)
    np.testing.assert_array_equal(applied[after, :2], command[after, :2])
    # Not vacuous: the command moves on after the fault.
    assert np.ptp(command[after, 2]) > 1e-3


def test_effectiveness_scales_and_bias_adds_from_start_time_on():
    run = _FaultRun(effectiveness=[0.5, 1.0, 1.0], bias=[0.0, 0.2, -0.1])
    t, applied, command = run.t, run["tau_applied"], run["tau"]
    # A log sample at t_j is published before the updates at t_j: it holds the
    # torque of the period ending at t_j, so the sample at 1.0 is the last before.
    before, after = t <= 1.0 + 1e-9, t > 1.0 + 1e-9
    assert before.sum() > 100 and after.sum() > 100
    np.testing.assert_array_equal(applied[before], command[before])
    np.testing.assert_array_equal(applied[after, 0], 0.5 * command[after, 0])
    np.testing.assert_array_equal(applied[after, 1], command[after, 1] + 0.2)
    np.testing.assert_array_equal(applied[after, 2], command[after, 2] - 0.1)


OPTIONS = {
    "actuator.torque_limit": dict(actuator=ActuatorParameters(torque_limit=[9.0] * 3)),
    "actuator.rate_limit": dict(actuator=ActuatorParameters(rate_limit=[9.0] * 3)),
    "sensor.q_noise_std": dict(sensor=SensorParameters(q_noise_std=[1e-3] * 3)),
    "sensor.v_quantization": dict(sensor=SensorParameters(v_quantization=[1e-3] * 3)),
    "sensor.delay": dict(sensor=SensorParameters(delay=2e-3)),
    "fault.stuck": dict(fault=ActuatorFaultParameters(stuck=[True, False, False])),
    "fault.bias": dict(fault=ActuatorFaultParameters(bias=[0.1] * 3)),
}


@pytest.mark.parametrize("option", OPTIONS)
@pytest.mark.parametrize(
    "loop",
    [
        dict(controller=Robust()),
        dict(controller=RobustContinuous()),
        dict(controller=PdLike()),
        dict(controller=SlidingMode()),
    ],
)
def test_continuous_time_loops_refuse_every_option_naming_it(option, loop):
    with pytest.raises(ValueError, match=rf"{option}.*use a sampled-data one"):
        Scenario(**loop, **OPTIONS[option])


def test_a_scenario_changed_after_construction_is_refused_when_built():
    scenario = Scenario()  # event-driven
    scenario.fault.bias = [0.1, 0.1, 0.1]
    with pytest.raises(ValueError, match=r"fault\.bias.*sampled_robust"):
        ValidateScenario(scenario)
    with pytest.raises(ValueError, match=r"fault\.bias.*sampled_robust"):
        MakeClosedLoop(scenario)


@pytest.mark.parametrize(
    "section, values, message",
    [
        ("actuator", dict(torque_limit=[1.0, 0.0, 1.0]), r"torque_limit.*> 0"),
        ("actuator", dict(rate_limit=[1.0, float("nan")]), r"rate_limit.*> 0"),
        ("sensor", dict(q_noise_std=[-1e-3]), r"q_noise_std.*>= 0"),
        ("sensor", dict(v_quantization=[0.0]), r"v_quantization.*> 0"),
        ("sensor", dict(delay=-1e-3), r"delay.*>= 0"),
        ("sensor", dict(seed=-1), r"seed.*>= 0"),
        ("sensor", dict(seed=1.5), r"seed.*integer"),
        ("fault", dict(effectiveness=[1.2]), r"effectiveness.*\[0, 1\]"),
        ("fault", dict(bias=[float("inf")]), r"bias"),
        ("fault", dict(stuck=[1]), r"stuck.*booleans"),
        ("fault", dict(start_time=float("nan")), r"start_time"),
    ],
)
def test_bad_values_are_refused_naming_them(section, values, message):
    kind = {"actuator": ActuatorParameters, "sensor": SensorParameters,
            "fault": ActuatorFaultParameters}[section]  # fmt: skip
    with pytest.raises(ValueError, match=message):
        kind(**values)


def test_a_list_of_the_wrong_size_is_refused_naming_the_coordinates():
    scenario = Scenario(
        controller=SampledRobust(),
        actuator=ActuatorParameters(torque_limit=[1.0, 2.0]),
    )
    with pytest.raises(ValueError, match=r"actuator\.torque_limit has 2 .* 3 reduced"):
        MakeClosedLoop(scenario)


def test_the_options_load_from_yaml_and_round_trip():
    scenario = LoadScenario(
        data="""
controller: !SampledRobust {}
actuator: {torque_limit: [5, 5, 5], rate_limit: [200.0, 200.0, 200.0]}
sensor: {q_noise_std: [1.0e-4, 0, 0], delay: 0.002, seed: 3}
fault: {start_time: 1.0, effectiveness: [0.5, 1, 1], stuck: [false, false, true]}
"""
    )
    assert scenario.fault.stuck == [False, False, True]
    assert scenario.sensor.seed == 3
    text = DumpScenario(scenario)
    assert DumpScenario(LoadScenario(data=text)) == text
    assert "stuck: [false, false, true]" in text
    summary = RealismSummary(scenario)
    assert summary["actuator"] and summary["sensor"] and summary["fault"]
    assert (
        "fault.stuck" in summary["options"] and "fault.bias" not in summary["options"]
    )
    assert not scenario.IsIdealLoop()
    with pytest.raises(
        ScenarioError, match=r"sensor\.delay.*Robust \('robust'\).*sampled_robust"
    ):
        LoadScenario(data="sensor: {delay: 0.002}")


def test_the_ideal_loop_has_no_realism_system_and_runs_as_before():
    plain = Scenario(controller=SampledRobust(), duration=1.0)
    empty = LoadScenario(
        data="""
controller: !SampledRobust {}
duration: 1.0
actuator: {torque_limit: [], rate_limit: []}
sensor: {q_noise_std: [], v_noise_std: [], q_quantization: [], v_quantization: [],
         delay: 0.0, seed: 11}
fault: {start_time: 0.5, effectiveness: [], bias: [], stuck: []}
"""
    )
    assert plain.IsIdealLoop() and empty.IsIdealLoop()
    assert RealismSummary(empty) == {"ideal": True, "options": [], "actuator": False,
                                     "sensor": False, "fault": False}  # fmt: skip
    runs = []
    for scenario in (plain, empty):
        closed_loop = MakeClosedLoop(scenario)
        assert closed_loop.sensor is None and closed_loop.actuator is None
        systems = closed_loop.diagram.GetSystems()
        assert not any(isinstance(s, SensorModel | ActuatorModel) for s in systems)
        assert "tau_applied" not in closed_loop.loggers
        runs.append(SimulateClosedLoop(closed_loop))
    for name in ("q", "v", "tau"):
        np.testing.assert_array_equal(runs[1][name], runs[0][name])
    np.testing.assert_array_equal(runs[1].t, runs[0].t)
    assert "max_abs_tau_applied" not in runs[0].metrics


def test_actuator_alone_rate_limits_saturates_and_sticks_from_the_start():
    """A constant command 10 through the stage (rate 1000 N m/s: 1 N m per
    sample, limit 4.5, coordinate 1 stuck from t = 0 at the rest torque 0): the
    torque ramps 1, 2, 3, 4 then stays at 4.5."""
    builder = DiagramBuilder()
    command = builder.AddSystem(ConstantVectorSource(np.full(2, 10.0)))
    actuator = builder.AddSystem(
        ActuatorModel(
            size=2,
            period=T,
            limits=ActuatorParameters(torque_limit=[4.5, 4.5], rate_limit=[1e3, 1e3]),
            fault=ActuatorFaultParameters(stuck=[False, True]),
        )
    )
    builder.Connect(command.get_output_port(), actuator.get_tau_c_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    context = actuator.GetMyContextFromRoot(simulator.get_context())
    applied = []
    for j in range(7):
        simulator.AdvanceTo(j * T)
        applied.append(actuator.get_tau_applied_output_port().Eval(context).copy())
    applied = np.array(applied)
    # AdvanceTo(t_j) stops before the updates at t_j: the torque of the period
    # ending at t_j, one step of 1 N m per sample from rest, capped at 4.5.
    np.testing.assert_array_equal(applied[:, 0], [1.0, 1.0, 2.0, 3.0, 4.0, 4.5, 4.5])
    np.testing.assert_array_equal(applied[:, 1], 0.0)


def test_the_systems_refuse_a_list_that_is_not_one_per_coordinate():
    """Built outside a Scenario, the actuator and sensor models check their
    lists themselves: empty or one entry per reduced coordinate."""
    with pytest.raises(
        ValueError, match=r"bias=\[0\.1, 0\.2\] has 2 entries; expected 3"
    ):
        ActuatorModel(
            size=3,
            period=T,
            limits=ActuatorParameters(),
            fault=ActuatorFaultParameters(bias=[0.1, 0.2]),
        )
    with pytest.raises(ValueError, match=r"v_quantization=\[0\.1\] has 1 entries"):
        SensorModel(size=3, period=T, parameters=SensorParameters(v_quantization=[0.1]))
    # Empty lists and full ones are accepted.
    SensorModel(size=3, period=T, parameters=SensorParameters(q_noise_std=[0.0] * 3))
