"""The run engine's own cost: seconds per trivial task (builtins:dict, which
returns its arguments) for workers 1 and 2 and chunk sizes 1 and 50, pool
start-up included, and with a store (first call, then all reused); written to
OUT/engine_overhead.json."""

import json
import time
from pathlib import Path

from studies.engine.command_line import (
    AddDebugArgument,
    CommandLineErrors,
    StudyParser,
)
from studies.engine.run_engine import RunTasks, Task
from studies.engine.run_store import PrepareOutputFolder, WriteAtomically

__all__ = ["run", "main"]


def run(*, out: Path, tasks: int = 2000, progress: bool = False) -> dict:
    """Seconds per trivial task (builtins:dict, which returns its arguments) for
    workers 1 and 2 and chunk sizes 1 and 50, pool start-up included; written to
    out/engine_overhead.json."""
    out = PrepareOutputFolder(out)
    trivial = [Task(f"t{i}", "builtins:dict", {"i": i}) for i in range(tasks)]
    measured = []
    for workers in (1, 2):
        for chunk_size in (1, 50):
            start = time.perf_counter()
            records = RunTasks(
                trivial, workers=workers, chunk_size=chunk_size, progress=progress
            )
            wall = time.perf_counter() - start
            assert all(r["result"] == {"i": i} for i, r in enumerate(records.values()))
            measured.append(
                {
                    "workers": workers,
                    "chunk_size": chunk_size,
                    "tasks": tasks,
                    "wall_seconds": wall,
                    "seconds_per_task": wall / tasks,
                }
            )
    store = out / "store"
    for label in ("store, first call", "store, all reused"):
        start = time.perf_counter()
        RunTasks(trivial, workers=1, store=store, progress=progress)
        wall = time.perf_counter() - start
        measured.append(
            {
                "workers": 1,
                "chunk_size": 1,
                "tasks": tasks,
                "case": label,
                "wall_seconds": wall,
                "seconds_per_task": wall / tasks,
            }
        )
    WriteAtomically(
        out / "engine_overhead.json",
        (json.dumps(measured, indent=2) + "\n").encode(),
    )
    for row in measured:
        print(
            f"workers={row['workers']} chunk_size={row['chunk_size']:>2} "
            f"{row.get('case', ''):<18} {row['wall_seconds']:7.3f} s for "
            f"{tasks} tasks = {1e3 * row['seconds_per_task']:.3f} ms/task"
        )
    return {"runs": measured}


def main(argv=None):
    parser = StudyParser(__doc__)
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("output") / "engine_overhead",
        help="output folder (default: output/engine_overhead)",
    )
    parser.add_argument(
        "--tasks", type=int, default=2000, help="trivial tasks per case"
    )
    AddDebugArgument(parser)
    args = parser.parse_args(argv)
    with CommandLineErrors(debug=args.debug):
        return run(out=args.out, tasks=args.tasks)


if __name__ == "__main__":
    main()
