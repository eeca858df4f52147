"""The settling-time function T(x0) of the paper's fixed-time laws, measured
from initial errors 1e-3 to 1e10: does it stay bounded as the error grows?

1. The nominal error dynamics (18) per coordinate, against a finite-time law
   (the same law without h1, h2) and a linear PD law calibrated to the same
   settling time from a small error (`scalar_tasks.CalibrateLinearRate`).
2. The observer's error dynamics (16) with b = 0, a constant b = 0.9 mu2 / 2 and
   b = mu2 / 2 sin(15 t); with the bound computed from the theory (b = 0).
3. The closed loop (30) on the planar benchmark (`closed_loop`).

For every radius the worst direction of x0 in the plane is searched (a grid of
angles, then golden-section refinement inside the bracket around the grid's
worst), for both notions: settling (|x1|, |x2| below 1e-4 for good) and exact
arrival (`theory` explains the criterion). Runs go through
`studies.engine.run_engine.RunTasks` with a store under OUT/settling_time/runs/, so an
interrupted study resumes. Writes OUT/settling_time/summary.json,
settling_time.md (the supremum estimates) and figures/*.png/.pdf. The modules
named are studies.beyond.settling's.
"""

import json
from pathlib import Path

from studies.beyond.settling.running import DEFAULT_OUT, run
from studies.engine.command_line import (
    AddQuietAndDebugArguments,
    CommandLineErrors,
    StudyParser,
    Workers,
)
from studies.engine.run_store import Jsonable

__all__ = ["main"]


def main(argv=None):
    parser = StudyParser(__doc__)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="fewer radii, directions and closed-loop runs (~1-2 min) (default: "
        "the full study)",
    )
    parser.add_argument(
        "--workers",
        type=Workers,
        default=None,
        help="worker processes (default: one per core)",
    )
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help="output folder"
    )
    parser.add_argument(
        "--no-closed-loop",
        action="store_true",
        help="parts 1-2 only (the closed loop's runs are the costly ones) "
        "(default: all parts)",
    )
    AddQuietAndDebugArguments(parser, progress="progress")
    arguments = parser.parse_args(argv)
    with CommandLineErrors(
        debug=arguments.debug,
        interrupted="interrupted; the runs that ended are kept (a rerun resumes)",
    ):
        summary = run(
            out=arguments.out,
            quick=arguments.quick,
            workers=arguments.workers,
            progress=not arguments.quiet,
            closed_loop=not arguments.no_closed_loop,
        )
        print(f"wrote {arguments.out / 'settling_time' / 'summary.json'}")
        theorem3 = summary["theorem3"]
        print(json.dumps(Jsonable(theorem3), indent=1))
    return summary
