"""python -m studies.settling_closed_loop: the closed loop's settling runs
(the settling-time study's part 3, studies.beyond.settling.closed_loop) alone."""

import json
from pathlib import Path

import studies.beyond.settling.closed_loop as closed_loop
from studies.beyond.settling.closed_loop_report import (
    MarkdownTable,
    PlotClosedLoop,
    SummarizeClosedLoop,
)
from studies.engine.command_line import (
    DEFAULT_OUT,
    AddQuietAndDebugArguments,
    CommandLineErrors,
    StudyParser,
    Workers,
)
from studies.engine.run_engine import RunTasks
from studies.engine.run_store import (
    Dumps,
    Jsonable,
    PrepareOutputFolder,
    WriteAtomically,
)

__all__ = ["run", "main"]


def run(
    *, out: Path, quick: bool = False, workers: int | None = None, progress=True
) -> dict:
    """Runs the tasks (studies.engine.run_engine, records stored and reused under
    out/runs), writes records.json,
    summary.json, summary.md and the figures into `out`; returns the summary."""
    out = PrepareOutputFolder(out)
    tasks = closed_loop.ClosedLoopTasks(quick=quick)
    records = RunTasks(
        tasks,
        store=out / "runs",
        workers=workers,
        progress=progress,
        label="closed-loop settling runs",
    )
    summary = SummarizeClosedLoop(records)
    WriteAtomically(out / "records.json", Dumps(Jsonable(records)).encode())
    WriteAtomically(out / "summary.json", Dumps(summary).encode())
    WriteAtomically(out / "summary.md", MarkdownTable(summary).encode())
    PlotClosedLoop(records, out=out / "figures")
    return summary


def main(argv=None):
    parser = StudyParser(closed_loop.__doc__)
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT / "settling_closed_loop",
        metavar="DIR", help="output folder: runs/, the summary, table and figure",
    )  # fmt: skip
    parser.add_argument(
        "--quick", action="store_true",
        help="a handful of runs (default: the full sweep)",
    )  # fmt: skip
    parser.add_argument(
        "--workers", type=Workers, default=None,
        help="worker processes (default: one per core; 1: serially in this process)",
    )  # fmt: skip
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
        )
        print(MarkdownTable(summary))
        print(json.dumps(summary["maxima"], indent=1))
    return summary
