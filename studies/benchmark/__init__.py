"""The benchmark (`python -m studies.benchmark`; studies.benchmark.command_line
says what it measures): its sections as a table (sections.py), the timed runs
they share (runs.py), the hand-written solve_ivp baseline (hand_written.py),
the cost against n (cost_against_n.py), where the time goes (cProfile,
where_the_time_goes.py), the floor (floor.py), the report (report.py), the
run (running.py) and the yardstick (yardstick.py, yardstick.c)."""

from studies.benchmark import yardstick
from studies.benchmark.command_line import main
from studies.benchmark.cost_against_n import COST_MEASURES, CostAgainstN
from studies.benchmark.floor import ARITHMETIC, ArithmeticTimer, FloorRun
from studies.benchmark.hand_written import HandWrittenSolveIvp
from studies.benchmark.running import InYardsticks, run
from studies.benchmark.runs import (
    METRICS,
    ErrorControlledConfig,
    MetricError,
    SampledScenario,
    TimedRun,
)
from studies.benchmark.sections import BENCHMARK_SECTIONS, SECTIONS, Print
from studies.benchmark.where_the_time_goes import PROFILE_CATEGORIES, REST, REST_FILES

__all__ = [
    "ARITHMETIC",
    "BENCHMARK_SECTIONS",
    "COST_MEASURES",
    "METRICS",
    "PROFILE_CATEGORIES",
    "REST",
    "REST_FILES",
    "SECTIONS",
    "ArithmeticTimer",
    "CostAgainstN",
    "ErrorControlledConfig",
    "FloorRun",
    "HandWrittenSolveIvp",
    "InYardsticks",
    "MetricError",
    "Print",
    "SampledScenario",
    "TimedRun",
    "main",
    "run",
    "yardstick",
]
