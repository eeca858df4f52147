"""The region-of-attraction study (python -m studies.region_of_attraction):
the initial errors from which the bounded robust law with a constant level
converges within the torque limits, computed and checked in the closed loop.

- bound: the energy of the saturated error dynamics, the level bound and the
  region;
- runs: the closed-loop runs (a run-engine task) and what the argument
  predicts along them;
- study: the study's run, summary and figures;
- command_line: its command.
"""

from studies.beyond.region_of_attraction.command_line import main
from studies.beyond.region_of_attraction.study import QUICK, RegionOptions, run

__all__ = ["QUICK", "RegionOptions", "run", "main"]
