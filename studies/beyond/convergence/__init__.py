"""The numerical convergence study (python -m studies.convergence): the
metrics of the paper's runs and of broader sets recomputed with Drake's
error-controlled schemes at a sequence of accuracies.

- sets: the sets of runs and the integration grids;
- simulations: each simulation as a task of the run engine;
- summary: the deviations from each set's reference and the verdicts;
- reporting: the tables, the figure and the closing report;
- running, command_line: the study's run and its command.
"""

from studies.beyond.convergence.command_line import main
from studies.beyond.convergence.running import run
from studies.beyond.convergence.sets import (
    ACCURACIES,
    BROAD_ACCURACIES,
    BROAD_RUNS,
    MOVING_REFERENCE,
    REFERENCE,
    RUNS,
    SCHEMES,
    SETS,
    SPATIAL_ACCURACIES,
    SPATIAL_REFERENCE,
    BroadScenario,
    SetScenarios,
)
from studies.beyond.convergence.simulations import (
    Simulation,
    Simulations,
    SimulationTasks,
)
from studies.beyond.convergence.summary import TOLERANCE, Deviation, Summarize

__all__ = [
    "SCHEMES",
    "ACCURACIES",
    "BROAD_ACCURACIES",
    "REFERENCE",
    "TOLERANCE",
    "RUNS",
    "MOVING_REFERENCE",
    "BROAD_RUNS",
    "SPATIAL_ACCURACIES",
    "SPATIAL_REFERENCE",
    "SETS",
    "BroadScenario",
    "SetScenarios",
    "Deviation",
    "Simulation",
    "Simulations",
    "SimulationTasks",
    "Summarize",
    "run",
    "main",
]
