"""The convergence study's simulations: each one a task of the run engine
(its scenario as YAML; the worker builds its own diagram), ordered costliest
first by a cost model."""

import dataclasses

from pydrake.systems.analysis import SimulatorConfig

from diagrams.scenario import DumpScenario, LoadScenario, Scenario
from studies.beyond.convergence.sets import (
    ACCURACIES,
    BROAD_ACCURACIES,
    REFERENCE,
    SCHEMES,
    SETS,
    SPATIAL_ACCURACIES,
    SPATIAL_REFERENCE,
    SetScenarios,
    SettingKey,
)
from studies.engine.common import Identify, Simulate
from studies.engine.run_engine import Task
from studies.engine.simulation import MetricsRecord, RunOptions, RunStoppedError

__all__ = [
    "TASK_FUNCTION",
    "ExpectedCost",
    "SimulateRecord",
    "Simulation",
    "Simulations",
    "SimulationTasks",
]


def _WithConfig(scenario: Scenario, scheme: str, accuracy: float) -> Scenario:
    config = scenario.simulator_config
    return dataclasses.replace(
        scenario,
        simulator_config=SimulatorConfig(
            integration_scheme=scheme,
            accuracy=accuracy,
            max_step_size=config.max_step_size,
            use_error_control=True,
            start_time=config.start_time,
        ),
    )


#: The function each of the study's simulations runs in a worker of the run
#: engine.
TASK_FUNCTION = "studies.beyond.convergence.simulations:SimulateRecord"

#: The cost model that orders the simulations longest first: derivative
#: evaluations per step of each scheme and how the step count grows as the
#: accuracy tightens (planar RK3 runs take about 17 + 1.05 accuracy^(-1/4)
#: steps per simulated second: the maximum step at loose accuracies, the error
#: control at tight ones).
_SCHEME_COST = {
    "runge_kutta3": (3.0, 0.25),
    "bogacki_shampine3": (3.0, 0.25),
    "runge_kutta5": (6.0, 0.15),
}
#: A spatial run's evaluation costs several times a planar one's.
_SET_COST = {"paper": 1.0, "broad": 1.0, "spatial": 4.0}
#: Runs whose events make a simulated second costlier: the first 3 s at RK3
#: 1e-6 took 26 and 3.1 times the CPU time of moving_reference_pd_like.
_RUN_COST = {"past_observer_condition_robust": 20.0,
             "near_observer_condition_robust": 3.0}  # fmt: skip


def ExpectedCost(which: str, name: str, scenario: Scenario) -> float:
    """The relative wall time of simulating `scenario` as run `name` of set
    `which` (it only orders the runs and weighs the estimate of the time left)."""
    config = scenario.simulator_config
    stages, growth = _SCHEME_COST.get(config.integration_scheme, (4.0, 0.25))
    steps = 17.0 + 1.05 * config.accuracy**-growth
    factor = _SET_COST[which] * _RUN_COST.get(name, 1.0)
    return factor * scenario.duration * stages * steps


def SimulateRecord(
    *, name: str, scenario: str, run_key: str, max_wall: float | None = None
) -> dict:
    """The record of run `name` of the scenario in YAML `scenario` (what a
    worker of the run engine computes): its metrics, integrator statistics,
    wall time, scenario and identity (models' and code's content hashes).
    `run_key` is the identity's key the study computed: a model file or the
    code changed since then is an error, not a record of other inputs."""
    run_scenario = LoadScenario(data=scenario)
    if DumpScenario(run_scenario) != scenario:
        raise ValueError(f"{name}: the scenario does not load back as it was written")
    identity = Identify(name, run_scenario)
    if identity.key != run_key:
        raise ValueError(
            f"{name}: its inputs changed since the study started (run {identity.key}, "
            f"expected {run_key}): a model file or the simulation code was edited"
        )
    # The grid's runs are recorded, not reported one by one (a condition
    # violation is in each record and counted in the summary).
    options = RunOptions(progress=False, warn=False, max_wall=max_wall)
    result = Simulate(name, run_scenario, options=options)
    if not result.complete:
        raise RunStoppedError(f"{name}: {result.stopped}")
    return {**MetricsRecord(result, run_scenario), "run": identity.Describe()}


@dataclasses.dataclass(frozen=True)
class Simulation:
    """One simulation of the study: run `name` of set `which` at `setting`."""

    which: str
    name: str
    setting: str
    scenario: Scenario

    @property
    def run_name(self) -> str:
        """The name its record and metrics.json entry carry."""
        return f"{self.name}@{self.setting}"

    @property
    def key(self) -> str:
        """Its task's key (the file name of its record in the store)."""
        scheme, accuracy = self.setting.split("@")
        return f"{self.which}.{self.name}.{scheme}.{accuracy}"


def Simulations(
    scenario: Scenario,
    *,
    schemes=SCHEMES,
    accuracies=ACCURACIES,
    broad_accuracies=BROAD_ACCURACIES,
    spatial_accuracies=SPATIAL_ACCURACIES,
    reference=REFERENCE,
    spatial_reference=SPATIAL_REFERENCE,
    sets=SETS,
) -> list[Simulation]:
    """Every simulation of the grids of `sets`, each with its reference first,
    set by set, setting by setting."""
    for which in sets:
        if which not in SETS:
            raise ValueError(f"sets: {which!r} is not one of {SETS}")
    grids = {
        "paper": [(s, a) for s in schemes for a in accuracies],
        "broad": [(REFERENCE[0], a) for a in broad_accuracies],
        "spatial": [(SPATIAL_REFERENCE[0], a) for a in spatial_accuracies],
    }
    references = {"paper": reference, "broad": reference, "spatial": spatial_reference}
    simulations = []
    for which in dict.fromkeys(sets):
        runs = SetScenarios(scenario, which)
        for scheme, accuracy in dict.fromkeys([references[which]] + grids[which]):
            simulations += [
                Simulation(which, name, SettingKey(scheme, accuracy),
                           _WithConfig(base, scheme, accuracy))
                for name, base in runs.items()
            ]  # fmt: skip
    return simulations


def SimulationTasks(
    simulations: list[Simulation], *, max_wall: float | None = None
) -> list[Task]:
    """The run engine's task of each simulation: plain data (its scenario as
    YAML, its identity's key), from which a worker builds its own diagram."""
    tasks = []
    for simulation in simulations:
        identity = Identify(simulation.run_name, simulation.scenario)
        tasks.append(
            Task(
                key=simulation.key,
                function=TASK_FUNCTION,
                arguments={
                    "name": simulation.run_name,
                    "scenario": identity.scenario_yaml,
                    "run_key": identity.key,
                    "max_wall": max_wall,
                },
                cost=ExpectedCost(
                    simulation.which, simulation.name, simulation.scenario
                ),
            )
        )
    return tasks
