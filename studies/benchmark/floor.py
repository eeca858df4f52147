"""The section "floor": what a run costs besides the project's arithmetic,
i.e. Drake's steps, the plant, the loggers, the calls into the Python systems
and their input evaluations, below which no change to that arithmetic can
bring the run.

Each run is timed twice: as run, and under a profiler (`ArithmeticTimer`,
sys.setprofile) that times the calls of the functions of ARITHMETIC, with all
they call; the floor is the profiled run's simulation time minus the time
inside them, measured in the same run. The profiler changes no result (the
section checks the same steps and metrics), only the times: it adds a cost to
every call and return, inside and outside the arithmetic alike."""

import dataclasses
import importlib
import inspect
import sys
import time
from types import CodeType

from diagrams.scenario import Scenario
from studies.benchmark.report import InYardsticksText
from studies.benchmark.runs import (
    SampledScenario,
    Section4Scenarios,
    TimedRun,
)
from studies.engine.scenarios import CaseScenario
from studies.engine.simulation import DETAIL

__all__ = [
    "ARITHMETIC",
    "ArithmeticName",
    "ArithmeticCode",
    "EVALUATIONS",
    "ArithmeticTimer",
    "FloorRun",
    "RequireEveryArithmeticCalled",
    "SampledFloor",
    "ExactFloor",
    "FloorSection",
    "PrintFloor",
]

#: The project's arithmetic, each function as (module, qualified name): a
#: floor run's time inside any of them (with everything they call) is its
#: arithmetic. The sampled-data controller's update and the lumped-disturbance
#: monitor's value (the 1 kHz run); the event-driven loop's solution (the law,
#: the sliding solve and the torque), its free observer rates, the plant
#: acceleration model's affine map and the monitor's value (the exact runs).
#: When one of them moves or is renamed, this table is the one place to change.
ARITHMETIC = (
    ("systems.sampled_robust_controller", "SampledRobustFixedTimeController._Sample"),
    ("systems.lumped_disturbance", "LumpedDisturbanceMonitor._CalcDelta"),
    ("systems.event_driven.filippov_solve", "SolveFilippov"),
    ("systems.event_driven.observer_modes", "CalcFreeObserverRates"),
    (
        "systems.event_driven.plant_acceleration_model",
        "PlantAccelerationModel._AffineUnchecked",
    ),
)


def ArithmeticName(module: str, qualified_name: str) -> str:
    return f"{module}.{qualified_name}"


def ArithmeticCode(module: str, qualified_name: str) -> CodeType:
    """The code object of the function `qualified_name` of `module` (a
    ValueError names an entry of ARITHMETIC that is not a Python function)."""
    name = ArithmeticName(module, qualified_name)
    try:
        value = importlib.import_module(module)
        for part in qualified_name.split("."):
            value = inspect.getattr_static(value, part)
    except (ImportError, AttributeError) as error:
        raise ValueError(
            f"the floor's arithmetic names {name}, which does not exist "
            f"({type(error).__name__}: {error}); update studies.benchmark.floor"
            ".ARITHMETIC"
        ) from None
    function = inspect.unwrap(getattr(value, "__func__", value))
    if not inspect.isfunction(function):
        raise ValueError(
            f"the floor's arithmetic names {name}, which is a "
            f"{type(function).__name__}, not a Python function"
        )
    return function.__code__


#: Drake's evaluations (the pydrake methods of ports and cache entries) whose
#: time, when the arithmetic calls them, is the framework's: the input
#: evaluations and what Drake computes for them (a function of ARITHMETIC that
#: runs within counts again).
EVALUATIONS = frozenset({"Eval", "EvalVectorInput", "EvalAbstractInput"})


class ArithmeticTimer:
    """A profiler (sys.setprofile) timing the calls of `functions` ((module,
    qualified name) pairs) between enable() and disable(): `calls` and
    `seconds` per function, the seconds being its own (without the time of
    another of `functions` it calls, which counts as that one's, and without
    the EVALUATIONS it calls, which are the framework's), so that they add up
    to the time inside the arithmetic (`Total`). `events` counts the
    profiler's events (every Python call and return, and every call into
    compiled code and its return), inside and outside the arithmetic: the
    profiler's cost grows with them."""

    def __init__(self, functions=ARITHMETIC):
        self._names = {ArithmeticCode(*f): ArithmeticName(*f) for f in functions}
        self.seconds = dict.fromkeys(self._names.values(), 0.0)
        self.calls = dict.fromkeys(self._names.values(), 0)
        self.events = {"inside": 0, "outside": 0}

    def _Hook(self):
        """The profile function, and a function returning its event counts.
        Its stack holds the active calls of `functions` (by name) and the
        evaluations they made (the pydrake function): the arithmetic's clock
        runs while a function's name is on top."""
        names, seconds, calls = self._names, self.seconds, self.calls
        clock = time.perf_counter
        stack, start, counting, inside, outside = [], 0.0, False, 0, 0

        def Hook(frame, event, argument):
            nonlocal start, counting, inside, outside
            if counting:
                inside += 1
            else:
                outside += 1
            if event == "call":
                name = names.get(frame.f_code)
                if name is not None:
                    now = clock()
                    if counting:
                        seconds[stack[-1]] += now - start
                    calls[name] += 1
                    stack.append(name)
                    start, counting = now, True
            elif event == "return":
                if counting and frame.f_code in names:
                    now = clock()
                    seconds[stack.pop()] += now - start
                    start, counting = now, bool(stack) and isinstance(stack[-1], str)
            elif event == "c_call":
                if counting and getattr(argument, "__name__", None) in EVALUATIONS:
                    seconds[stack[-1]] += clock() - start
                    stack.append(argument)
                    counting = False
            elif stack and stack[-1] is argument:  # c_return, c_exception
                stack.pop()
                start, counting = clock(), bool(stack) and isinstance(stack[-1], str)

        def Events():
            return {"inside": inside, "outside": outside}

        return Hook, Events

    def enable(self) -> None:
        if sys.getprofile() is not None:
            raise RuntimeError("another profiler is active; the floor needs its own")
        hook, self._events = self._Hook()
        sys.setprofile(hook)

    def disable(self) -> None:
        sys.setprofile(None)
        counted = self._events()
        self.events = {key: self.events[key] + counted[key] for key in self.events}

    def Total(self) -> float:
        """Seconds inside the arithmetic."""
        return sum(self.seconds.values())


def FloorRun(scenario: Scenario, *, detail=None, functions=ARITHMETIC) -> dict:
    """`scenario` as run, then again under an `ArithmeticTimer` of
    `functions`: the profiled run's simulation time, the time inside the
    arithmetic, and the rest, the floor (a RuntimeError if the run called none
    of `functions`, or if the profiled run took other steps or gave other
    metrics)."""
    full = TimedRun(scenario, detail=detail)
    timer = ArithmeticTimer(functions)
    profiled = TimedRun(scenario, detail=detail, profile=timer)
    if not any(timer.calls.values()):
        raise RuntimeError(
            f"the floor's run of {scenario.duration:g} s called none of "
            f"{', '.join(timer.calls)}: it would measure no arithmetic"
        )
    if (profiled["steps"], profiled["metrics"]) != (full["steps"], full["metrics"]):
        raise RuntimeError("the profiled run differs from the run: not a floor")
    simulation = profiled["simulation_seconds"]
    arithmetic = timer.Total()
    return {
        "as_run": full,
        "profiled": profiled,
        "profiler_overhead": simulation / full["simulation_seconds"],
        "arithmetic_simulation_seconds": arithmetic,
        "floor_simulation_seconds": simulation - arithmetic,
        "floor_share": (simulation - arithmetic) / simulation,
        "arithmetic_calls": timer.calls,
        "arithmetic_seconds_per_function": timer.seconds,
        "profiler_events": timer.events,
        "events_inside_share": timer.events["inside"] / sum(timer.events.values()),
    }


def RequireEveryArithmeticCalled(runs, functions=ARITHMETIC) -> None:
    """A RuntimeError naming each function of `functions` that none of the
    `FloorRun` records `runs` called (moved or renamed: the floor would count
    its time as framework)."""
    missing = [
        ArithmeticName(*f)
        for f in functions
        if not any(run["arithmetic_calls"][ArithmeticName(*f)] for run in runs)
    ]
    if missing:
        raise RuntimeError(
            f"the floor's runs never called {', '.join(missing)}: update "
            "studies.benchmark.floor.ARITHMETIC to the functions the runs call"
        )


def SampledFloor(base: Scenario, horizon: float) -> dict:
    """`FloorRun` of case 1 sampled at 1 kHz for `horizon` s as the studies
    run it (with DETAIL)."""
    scenario = dataclasses.replace(SampledScenario(base), duration=horizon)
    return FloorRun(scenario, detail=DETAIL)


def ExactFloor(base: Scenario, horizon: float) -> dict:
    """`FloorRun` of case 1 robust as a sweep runs it (event-driven, no
    detail phase) and of Section 4's six runs as the studies run them (with
    DETAIL), `horizon` s each, with Section 4's totals."""
    case1 = dataclasses.replace(CaseScenario(base, "case1", "robust"),
                                duration=horizon)  # fmt: skip
    section4 = {
        name: FloorRun(scenario, detail=DETAIL)
        for name, scenario in Section4Scenarios(base, horizon).items()
    }
    totals = {
        key: sum(run[key] for run in section4.values())
        for key in ("floor_simulation_seconds", "arithmetic_simulation_seconds")
    }
    profiled = sum(run["profiled"]["simulation_seconds"] for run in section4.values())
    return {
        "horizon": horizon,
        "case1_robust_no_detail": FloorRun(case1),
        "section4_runs": section4,
        "section4_simulation_seconds": sum(
            run["as_run"]["simulation_seconds"] for run in section4.values()
        ),
        "section4_profiled_simulation_seconds": profiled,
        "section4_floor_simulation_seconds": totals["floor_simulation_seconds"],
        "section4_floor_share": totals["floor_simulation_seconds"] / profiled,
    }


def FloorSection(base: Scenario, horizon: float, *, say=print) -> dict:
    """The section "floor": `SampledFloor` and `ExactFloor`, `horizon` s runs,
    every function of ARITHMETIC called by one of them."""
    say(f"floor: case 1 sampled at 1 kHz, {horizon:g} s, as run and under the "
        "arithmetic's profiler")  # fmt: skip
    sampled = SampledFloor(base, horizon)
    say(f"floor: case 1 exact and Section 4, {horizon:g} s each, as run and "
        "under the arithmetic's profiler")  # fmt: skip
    exact = ExactFloor(base, horizon)
    RequireEveryArithmeticCalled(
        [sampled, exact["case1_robust_no_detail"], *exact["section4_runs"].values()]
    )
    return {"horizon": horizon, "sampled": sampled, "exact": exact}


def _AsRunAndProfiled(run: dict) -> str:
    full, profiled = run["as_run"], run["profiled"]
    return (
        f"simulation {full['simulation_seconds']:.2f} s "
        f"({InYardsticksText(full['simulation_yardsticks'])}) as run, "
        f"{profiled['simulation_seconds']:.2f} s profiled "
        f"({run['profiler_overhead']:.2f} x, {run['events_inside_share']:.0%} of "
        "its events in the arithmetic)"
    )


def _Floor(run: dict) -> str:
    return (
        f"{run['floor_simulation_seconds']:.2f} s "
        f"({InYardsticksText(run['floor_simulation_yardsticks'])}) outside"
    )


def PrintFloor(summary: dict) -> None:
    """The floor of each run (nothing without the section's entry "floor")."""
    floor = summary.get("floor")
    if floor is None:
        return
    sampled = floor["sampled"]
    print(
        f"floor: case 1 sampled at 1 kHz, {floor['horizon']:g} s: "
        f"{_AsRunAndProfiled(sampled)}; {_Floor(sampled)} the per-sample "
        f"arithmetic ({sampled['floor_share']:.0%} of the profiled run: Drake's "
        "steps, the plant, the loggers and the Python callbacks)"
    )
    exact = floor["exact"]
    case1 = exact["case1_robust_no_detail"]
    print(
        f"floor: case 1 exact (no detail phase), {floor['horizon']:g} s: "
        f"{_AsRunAndProfiled(case1)}; {_Floor(case1)} the loop's arithmetic "
        f"({case1['floor_share']:.0%}; "
        f"{sum(case1['arithmetic_calls'].values()):,} arithmetic calls)"
    )
    print(
        f"floor: Section 4, six runs: simulation "
        f"{exact['section4_simulation_seconds']:.2f} s "
        f"({InYardsticksText(exact['section4_simulation_yardsticks'])}) as run, "
        f"{exact['section4_profiled_simulation_seconds']:.2f} s profiled; "
        f"{exact['section4_floor_simulation_seconds']:.2f} s "
        f"({InYardsticksText(exact['section4_floor_simulation_yardsticks'])}) "
        f"outside the arithmetic ({exact['section4_floor_share']:.0%})"
    )
