"""The section "profile": where the time of a case 1 run goes, cProfile's
own time of every function grouped by module into categories (witness
functions, solves, model evaluations, small linear algebra, the integrator and
framework, the rest), for the exact run and for the sampled-data controller at
1 kHz."""

import cProfile
import dataclasses
import pstats
from pathlib import Path

from diagrams.scenario import Scenario
from studies.benchmark.report import InYardsticksText
from studies.benchmark.runs import SampledScenario, TimedRun
from studies.engine.scenarios import CaseScenario
from studies.engine.simulation import DETAIL

__all__ = [
    "PROFILE_CATEGORIES",
    "REST",
    "REST_FILES",
    "ProfileCategory",
    "WhereTheTimeGoes",
    "ProfileRun",
    "ProfileScenarios",
    "ProfileSection",
    "PrintProfile",
]


#: Where the time goes: each category's module files (systems/ and
#: systems/event_driven/ stems) and, for functions without a Python file (C++
#: methods of pydrake, NumPy), patterns of their names. A function belongs to
#: the first category that matches; grouping by file keeps the categories
#: right when functions are renamed or added, and every file of systems/ is in
#: a category or in REST_FILES (tests/test_studies.py checks it).
PROFILE_CATEGORIES = {
    "witness functions": {
        "files": (
            "observer_modes",
            "arrival_modes",
            "observer_events",
            "loop_events",
            "witnesses",
        ),
        "names": (),
    },
    "solves (loop, controllers, observer)": {
        "files": (
            "robust_loop",
            "filippov_solve",
            "exact_sliding_observer",
            "robust_arguments",
            "sampled_robust_controller",
            "bounded_robust_controller",
            "bounded_robust_laws",
            "robust_controller",
            "disturbance_observer",
            "fixed_time_laws",
            "lumped_disturbance",
            "tracking_controllers",
        ),
        "names": (),
    },
    "model evaluations": {
        "files": (
            "reduced_dynamics",
            "rpy_reduced_dynamics",
            "free_floating_dynamics",
            "reduced_model",
            "reduced_model_factory",
            "plant_acceleration_model",
            "nominal_terms",
            "free_flying_plant",
            "reduced_plant_interface",
        ),
        "names": ("CalcMassMatrix", "CalcBiasTerm", "CalcInverseDynamics"),
    },
    "small linear algebra (numpy.linalg)": {
        "folders": ("numpy/linalg",),
        "files": (),
        "names": ("numpy.linalg", "_umath_linalg"),
    },
    "other NumPy (array helpers, ufunc methods)": {
        "folders": ("numpy/",),
        "files": (),
        "names": ("numpy",),
    },
    "integrator and framework (AdvanceTo, Eval, ports)": {
        "folders": ("pydrake",),
        "files": ("ports", "integration"),
        "names": ("pydrake",),
    },
}
REST = "the rest"
#: The files of systems/ whose time is "the rest": the evaluation shortcuts, the
#: argument checks, the witness isolation's monitor, the tracking metrics and
#: the realistic loop's actuator and sensor models.
REST_FILES = (
    "last_value",
    "small_linalg",
    "arguments",
    "isolation",
    "tracking_metrics",
    "actuator_model",
    "sensor_model",
)


def ProfileCategory(function: tuple[str, int, str]) -> str:
    """The PROFILE_CATEGORIES name (or REST) of a pstats key (file, line,
    name)."""
    filename, _, name = function
    path = Path(filename)
    in_project = "systems" in path.parts
    for category, rule in PROFILE_CATEGORIES.items():
        if in_project and path.stem in rule["files"]:
            return category
        if any(
            folder in filename.replace("\\", "/") for folder in rule.get("folders", ())
        ):
            return category
        if filename == "~" and any(pattern in name for pattern in rule["names"]):
            return category
    return REST


def _FunctionLabel(function: tuple[str, int, str]) -> str:
    filename, line, name = function
    if filename == "~":
        return name
    return f"{Path(filename).parent.name}/{Path(filename).name}:{line}({name})"


def WhereTheTimeGoes(stats: pstats.Stats, *, top: int = 3) -> dict:
    """Own time (tottime) per PROFILE_CATEGORIES category, summed over every
    profiled function (so the categories add up to the total), with each
    category's `top` functions."""
    seconds = dict.fromkeys([*PROFILE_CATEGORIES, REST], 0.0)
    functions = {category: [] for category in seconds}
    for function, (_, calls, own, _, _) in stats.stats.items():
        category = ProfileCategory(function)
        seconds[category] += own
        functions[category].append((own, calls, _FunctionLabel(function)))
    total = sum(seconds.values())
    return {
        "total_own_seconds": total,
        "categories": {
            category: {
                "seconds": seconds[category],
                "fraction": seconds[category] / total if total else 0.0,
                "top_functions": [
                    {"function": label, "own_seconds": own, "calls": calls}
                    for own, calls, label in sorted(functions[category], reverse=True)[
                        :top
                    ]
                ],
            }
            for category in seconds
        },
    }


def ProfileRun(scenario: Scenario) -> dict:
    """One run of `scenario` (with the studies' DETAIL), its simulation under
    cProfile (the diagram is built outside it): the run's record (its times
    include the profiler's overhead) and WhereTheTimeGoes."""
    profile = cProfile.Profile()
    run = TimedRun(scenario, detail=DETAIL, profile=profile)
    return {"run": run, **WhereTheTimeGoes(pstats.Stats(profile))}


def ProfileScenarios(base: Scenario, horizon: float) -> dict[str, Scenario]:
    """The profiled runs: case 1 exact (robust, event-driven) and case 1 with
    the sampled-data controller at 1 kHz, `horizon` s each."""
    return {
        "case1 exact": dataclasses.replace(
            CaseScenario(base, "case1", "robust"), duration=horizon
        ),
        "case1 sampled 1 kHz": dataclasses.replace(
            SampledScenario(base), duration=horizon
        ),
    }


def ProfileSection(base: Scenario, horizon: float, *, say) -> dict:
    """`ProfileRun` of each of `ProfileScenarios(base, horizon)`."""
    profile = {}
    for name, scenario in ProfileScenarios(base, horizon).items():
        say(f"profile: {name}, {horizon:g} s under cProfile")
        profile[name] = ProfileRun(scenario)
    return profile


def PrintProfile(summary: dict) -> None:
    """Each profiled run's own time per category (nothing without the
    section's entry "profile")."""
    for name, record in summary.get("profile", {}).items():
        run = record["run"]
        print(
            f"where the time goes: {name}, {run['horizon']:g} s ({run['steps']} "
            f"steps, {run['derivative_evaluations']} evaluations), "
            f"simulation {run['simulation_seconds']:.2f} s under cProfile "
            f"({InYardsticksText(run['simulation_yardsticks'])}); own time per "
            "category:"
        )
        print(f"  {'category':52s} {'s':>7s} {'%':>6s}  largest own times")
        for category, row in record["categories"].items():
            top = "; ".join(
                f"{f['function']} {f['own_seconds']:.2f} s"
                for f in row["top_functions"][:2]
            )
            print(
                f"  {category:52s} {row['seconds']:7.2f} "
                f"{100 * row['fraction']:6.1f}  {top}"
            )
        print(f"  {'total':52s} {record['total_own_seconds']:7.2f} {100.0:6.1f}")
