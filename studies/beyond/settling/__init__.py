"""The settling-time study (python -m studies.settling_time): the settling-time
function of the paper's fixed-time laws against the size of the initial error.

- theory: the scalar error dynamics (18) and (16) and their settling times;
- observer_bound: the observer's bound computed from the theory;
- scalar_tasks: the run engine's task functions of parts 1-2;
- sweep: the sweep's size, tasks and summary;
- reporting: its figures and the table of the supremum estimates;
- closed_loop, closed_loop_report: the closed loop's runs (part 3) and their
  summary, table and figures; closed_loop_command runs them alone
  (python -m studies.settling_closed_loop);
- running, command_line: the study's run and its command.
"""

from studies.beyond.settling.command_line import main
from studies.beyond.settling.running import run
from studies.beyond.settling.sweep import FULL, QUICK, SweepSize

__all__ = ["FULL", "QUICK", "SweepSize", "run", "main"]
