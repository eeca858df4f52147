"""The section "cost against n": one run of the robust controller per model
size, n = 3 (case 1, planar), 7 (spatial, free-floating) and 10 (spatial,
free-flying, both along `studies.spatial`'s capture move), per integrator
step and per derivative evaluation, next to the model evaluations one
derivative evaluation needs (M* and C* v of the nominal and the actual reduced
models; Drake's M and C v of the full plant), with the ratios to n = 3 and
power fits ~ n^p."""

import dataclasses
import time

import numpy as np

from diagrams.scenario import Scenario
from models import ResolveModelPath
from studies.benchmark.report import FormatOrNotAvailable
from studies.benchmark.runs import TimedRun
from studies.beyond import spatial
from studies.engine.scenarios import CaseScenario
from studies.engine.simulation import DETAIL
from systems.reduced_model_factory import LoadReducedModel

__all__ = [
    "CostScenarios",
    "ModelEvaluationCost",
    "PowerFitExponent",
    "COST_MEASURES",
    "CostAgainstN",
    "PrintCostAgainstN",
]


def CostScenarios(base: Scenario) -> dict[int, tuple[str, Scenario]]:
    """n -> (label, scenario): the robust controller on the planar benchmark's
    case 1 (n = 3) and on the spatial benchmark's capture move, free-floating
    (n = 7) and free-flying (n = 10)."""
    return {
        3: ("planar, case 1", CaseScenario(base, "case1", "robust")),
        7: (
            "spatial, free-floating",
            spatial.SpatialScenario(base, "free_floating", "robust"),
        ),
        10: (
            "spatial, free-flying",
            spatial.SpatialScenario(base, "free_flying", "robust"),
        ),
    }


def _MeanSeconds(evaluate, states) -> float:
    """Mean wall seconds of `evaluate(state)` over `states`, after a few
    untimed calls (first-call allocations and caches are not the steady cost)."""
    for state in states[:10]:
        evaluate(state)
    start = time.perf_counter()
    for state in states:
        evaluate(state)
    return (time.perf_counter() - start) / len(states)


def ModelEvaluationCost(scenario: Scenario, *, calls: int = 2000, seed=0) -> dict:
    """Mean seconds per call of the model terms of `scenario` at random states
    near its initial state: (M*, C* v) of the nominal and the actual reduced
    models (the unchecked calls the systems make), and Drake's CalcMassMatrix +
    CalcBiasTerm on the full (actual) plant."""
    rng = np.random.default_rng(seed)
    nominal, actual = (
        LoadReducedModel(
            ResolveModelPath(path), mode=scenario.mode, base_joint=scenario.base_joint
        )
        for path in (scenario.controller_model, scenario.plant_model)
    )
    n = nominal.num_reduced()
    # Near q0 (and away from the rpy singularity at pitch = +-pi/2).
    q = np.asarray(scenario.q0, float) + rng.uniform(-0.2, 0.2, (calls, n))
    v = rng.uniform(-0.5, 0.5, (calls, n))
    reduced = list(zip(q, v, strict=True))

    def Reduced(model):
        return lambda state: model.CalcMassMatrixAndBiasTermUnchecked(*state)

    plant = actual.plant()
    context = plant.CreateDefaultContext()
    # A full plant state from each reduced one, so the plant sees states like
    # the simulation's (the rpy base's angles stay small).
    full = [actual.PlantStateFromReducedState(*state) for state in reduced]

    def FullPlant(x):
        plant.SetPositionsAndVelocities(context, x)
        plant.CalcMassMatrix(context)
        plant.CalcBiasTerm(context)

    cost = {
        "n": n,
        "calls": calls,
        "nominal_reduced_seconds": _MeanSeconds(Reduced(nominal), reduced),
        "actual_reduced_seconds": _MeanSeconds(Reduced(actual), reduced),
        "full_plant_seconds": _MeanSeconds(FullPlant, full),
        "full_plant_nv": plant.num_velocities(),
    }
    cost["reduced_models_seconds"] = (
        cost["nominal_reduced_seconds"] + cost["actual_reduced_seconds"]
    )
    return cost


def PowerFitExponent(n, values) -> float:
    """p of the least-squares fit log(value) = p log(n) + c."""
    return float(np.polyfit(np.log(n), np.log(values), 1)[0])


#: What the cost-against-n section compares across n: per-step and
#: per-evaluation simulation cost, and the model computations per evaluation.
COST_MEASURES = (
    "wall_per_step_us",
    "wall_per_evaluation_us",
    "reduced_models_us",
    "full_plant_us",
)


def CostAgainstN(
    base: Scenario, *, horizon: float, calls: int = 2000, say=lambda message: None
) -> dict:
    """One run of `horizon` s (with the studies' DETAIL) per n of
    `CostScenarios(base)`, the model evaluation costs per n, their ratios to the
    smallest n and power-fit exponents across n, all measured in this process."""
    rows = {}
    for n, (label, scenario) in CostScenarios(base).items():
        say(f"  n = {n} ({label}): {horizon:g} s run, then {calls} model calls")
        run = TimedRun(dataclasses.replace(scenario, duration=horizon), detail=DETAIL)
        cost = ModelEvaluationCost(scenario, calls=calls)
        if cost["n"] != n:
            raise AssertionError(f"{label}: the model has n = {cost['n']}, not {n}")
        simulation = run["simulation_seconds"]
        rows[n] = {
            "label": label,
            **run,
            "wall_per_step_us": 1e6 * simulation / run["steps"],
            "wall_per_evaluation_us": 1e6 * simulation / run["derivative_evaluations"],
            "reduced_models_us": 1e6 * cost["reduced_models_seconds"],
            "full_plant_us": 1e6 * cost["full_plant_seconds"],
            "model_cost": cost,
        }
    smallest = rows[min(rows)]
    for row in rows.values():
        row["ratio_to_smallest_n"] = {
            key: row[key] / smallest[key] for key in COST_MEASURES
        }
    sizes = sorted(rows)
    return {
        "horizon": horizon,
        "detail": list(DETAIL),
        "rows": rows,
        "power_fit_exponent": {
            key: PowerFitExponent(sizes, [rows[n][key] for n in sizes])
            for key in COST_MEASURES
        },
    }


def PrintCostAgainstN(summary: dict) -> None:
    """The section's rows, the ratios to the smallest n and the power fits
    (nothing without the section's entry "cost_against_n")."""
    cost = summary.get("cost_against_n")
    if cost is None:
        return
    print(
        f"cost against n: one {cost['horizon']:g} s robust run per n (simulation "
        "wall time; per evaluation = per derivative evaluation), and the model "
        "computations one evaluation needs (reduced: M*, C* v of the nominal + the "
        "actual reduced models; full plant: Drake's CalcMassMatrix + CalcBiasTerm)"
    )
    print(
        f"  {'n':>3s} {'scenario':24s} {'wall s':>7s} {'steps':>7s} {'evals':>8s} "
        f"{'us/step':>8s} {'us/eval':>8s} {'reduced us':>10s} {'full us':>8s} "
        f"{'eval/reduced':>12s} {'wall yd':>8s}"
    )
    for n, row in cost["rows"].items():
        print(
            f"  {n:3d} {row['label']:24s} {row['simulation_seconds']:7.2f} "
            f"{row['steps']:7d} {row['derivative_evaluations']:8d} "
            f"{row['wall_per_step_us']:8.1f} {row['wall_per_evaluation_us']:8.1f} "
            f"{row['reduced_models_us']:10.1f} {row['full_plant_us']:8.1f} "
            f"{row['wall_per_evaluation_us'] / row['reduced_models_us']:12.1f} "
            f"{FormatOrNotAvailable(row['simulation_yardsticks'], '8.2f')}"
        )
    print(f"  ratios to n = {min(cost['rows'])}:")
    print(
        f"  {'n':>3s} {'per step':>9s} {'per eval':>9s} {'reduced':>9s} "
        f"{'full plant':>10s}"
    )
    for n, row in cost["rows"].items():
        ratio = row["ratio_to_smallest_n"]
        print(
            f"  {n:3d} {ratio['wall_per_step_us']:9.2f} "
            f"{ratio['wall_per_evaluation_us']:9.2f} "
            f"{ratio['reduced_models_us']:9.2f} {ratio['full_plant_us']:10.2f}"
        )
    p = cost["power_fit_exponent"]
    print(
        f"  power fit ~ n^p: per step p = {p['wall_per_step_us']:.2f}, per "
        f"evaluation p = {p['wall_per_evaluation_us']:.2f}, reduced models p = "
        f"{p['reduced_models_us']:.2f}, full plant p = {p['full_plant_us']:.2f}"
    )
