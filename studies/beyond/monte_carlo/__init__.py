"""The Monte Carlo study of the robust fixed-time controller (python -m
studies.monte_carlo): its distributions (distributions, configuration and
monte_carlo.yaml), a run's inputs (sampling) and Scenario (scenario), one run
and the engine's task (metrics, run_one), the study (study), its outputs (rows,
summary, figures) and its command line (command_line)."""

from studies.beyond.monte_carlo.command_line import main
from studies.beyond.monte_carlo.study import run

__all__ = ["main", "run"]
