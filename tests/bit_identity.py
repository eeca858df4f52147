"""Bit-for-bit check of a change: the runs of one revision against another's.

Records, through the project's commands only (so that any two revisions can be
compared however their code is arranged), the main job's runs (Section 4, the
sampled-data and the spatial runs), the moving-reference runs of three
controllers and two Monte Carlo rows of each of its two controllers, and
compares two such recordings: every array of every run with ``np.array_equal``,
every number of its metrics (integrator counts included) and of the Monte Carlo
rows for equality. Wall and CPU times, paths and the code's own hash are left
out. The Monte Carlo controller is chosen with the option the tree has
(--controller sampled_robust|robust, or --loop realistic|ideal before it), and
a `loop` column compares with the `controller` column of its value.

    python tests/bit_identity.py --base REV    # REV's runs against this tree's
    python tests/bit_identity.py record DIR    # this tree's runs into DIR
    python tests/bit_identity.py compare A B   # two recordings

Exits 1 and names every difference when the two are not identical.
"""

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: (folder, command) of a recording; each command's output goes to DIR/folder.
COMMANDS = (
    ("main", ["-m", "studies", "--workers", "2"]),
    (
        "moving",
        ["-m", "studies.run", "--scenario", "moving_reference", "--controller"]
        + ["robust", "pd_like", "sliding_mode", "--quiet"],
    ),
)
#: (folder, controller) of the Monte Carlo rows: the sampled-data robust law with
#: the actuator, sensor and fault models, and the exact event-driven loop.
MONTE_CARLO = (("mc_realistic", "sampled_robust"), ("mc_ideal", "robust"))
#: The controller of each value of --loop, the option of the trees from before
#: --controller (and the `loop` column of their rows).
LOOP_CONTROLLERS = {"realistic": "sampled_robust", "ideal": "robust"}
#: The Monte Carlo rows at the short horizon, in this process.
MONTE_CARLO_OPTIONS = ["--quick", "--workers", "1", "--quiet"]

#: What differs between two identical computations: the machine's times, the
#: paths of the tree and the hashes of its code.
UNCOMPARED = {
    "cpu_seconds",
    "wall_seconds",
    "engine_wall_seconds",
    "reused",
    "run",
    "run_file",
    "scenario",
    "path",
    "plant_model",
    "warnings",
    "wall",
    "cpu",
    "meta",
}


def _MonteCarloCommands(source: Path, environment: dict) -> list:
    """The (folder, command) of the Monte Carlo rows, with the option the tree
    at ``source`` has: --controller, or --loop in the trees from before it."""
    usage = subprocess.run(
        [sys.executable, "-m", "studies.monte_carlo", "--help"],
        cwd=source,
        env=environment,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    loops = {controller: loop for loop, controller in LOOP_CONTROLLERS.items()}
    commands = []
    for folder, controller in MONTE_CARLO:
        if "--controller" in usage:
            option = ["--controller", controller]
        else:
            option = ["--loop", loops[controller]]
        command = ["-m", "studies.monte_carlo", *option, "--runs", "2", "--seed", "1"]
        commands.append((folder, command))
    return commands


def Record(out: Path, *, source: Path = ROOT) -> None:
    """Runs the recording's commands with the code of ``source`` into ``out``."""
    environment = dict(os.environ, PYTHONPATH=str(source), MPLBACKEND="Agg")
    commands = [*COMMANDS, *_MonteCarloCommands(source, environment)]
    for folder, command in commands:
        extra = MONTE_CARLO_OPTIONS if folder.startswith("mc_") else []
        arguments = [sys.executable, *command, *extra, "--out", str(out / folder)]
        print(f"[{source}] {' '.join(arguments[1:])}", file=sys.stderr, flush=True)
        subprocess.run(
            arguments,
            cwd=source,
            env=environment,
            check=True,
            stdout=subprocess.DEVNULL,
        )


def _Leaves(value, where: str = ""):
    """The comparable leaves of a JSON value, by their dotted place."""
    if isinstance(value, dict):
        for key, item in value.items():
            if key not in UNCOMPARED and "wall" not in key:
                yield from _Leaves(item, f"{where}.{key}" if where else key)
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _Leaves(item, f"{where}[{index}]")
    else:
        yield where, value


def _Same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return a == b


def _CompareRuns(a: Path, b: Path, differences: list[str]) -> int:
    metrics_a = json.loads((a / "metrics.json").read_text())
    metrics_b = json.loads((b / "metrics.json").read_text())
    if sorted(metrics_a) != sorted(metrics_b):
        differences.append(f"{a.name}: runs {sorted(metrics_a)} != {sorted(metrics_b)}")
    compared = 0
    for name in sorted(set(metrics_a) & set(metrics_b)):
        leaves_a = dict(_Leaves(metrics_a[name]))
        leaves_b = dict(_Leaves(metrics_b[name]))
        for key in sorted(set(leaves_a) | set(leaves_b)):
            x, y = leaves_a.get(key), leaves_b.get(key)
            if not _Same(x, y):
                differences.append(f"{a.name}/{name}: {key} {x!r} != {y!r}")
        with (
            np.load(a / metrics_a[name]["run_file"]) as arrays_a,
            np.load(b / metrics_b[name]["run_file"]) as arrays_b,
        ):
            if sorted(arrays_a.files) != sorted(arrays_b.files):
                differences.append(
                    f"{a.name}/{name}: arrays {arrays_a.files} != {arrays_b.files}"
                )
            for key in sorted(set(arrays_a.files) & set(arrays_b.files) - UNCOMPARED):
                compared += 1
                x, y = arrays_a[key], arrays_b[key]
                if not np.array_equal(x, y, equal_nan=x.dtype.kind in "fc"):
                    differences.append(f"{a.name}/{name}: array {key} differs")
    return compared


def _Rows(path: Path) -> list[dict]:
    """The rows of a runs.csv, a `loop` column (the trees from before
    --controller) as the `controller` column of its value."""
    with path.open(newline="") as file:
        rows = list(csv.DictReader(file))
    for row in rows:
        if "loop" in row:
            loop = row.pop("loop")
            row["controller"] = LOOP_CONTROLLERS.get(loop, loop)
    return rows


def _RunsCsv(folder: Path) -> Path:
    """folder/runs.csv, or the one of the study's own folder (folder/<study
    label>/runs.csv) in the trees that keep each study's outputs apart."""
    own = sorted(folder.glob("seed*_*runs_*/runs.csv"))
    return (
        own[0]
        if not (folder / "runs.csv").is_file() and len(own) == 1
        else (folder / "runs.csv")
    )


def _CompareRows(a: Path, b: Path, differences: list[str]) -> int:
    rows_a, rows_b = _Rows(_RunsCsv(a)), _Rows(_RunsCsv(b))
    if len(rows_a) != len(rows_b):
        differences.append(f"{a.parent.name}: {len(rows_a)} rows != {len(rows_b)}")
    compared = 0
    for row_a, row_b in zip(rows_a, rows_b, strict=False):
        for key in sorted(set(row_a) | set(row_b)):
            if key in UNCOMPARED or "wall" in key:
                continue
            if (key in row_a) != (key in row_b) and (row_a | row_b)[key] == "":
                # A column one recording does not have and the other leaves
                # empty (one a newer tree adds for other controllers) says
                # nothing of these runs.
                continue
            compared += 1
            if row_a.get(key) != row_b.get(key):
                differences.append(
                    f"{a.parent.name}/row {row_a.get('run_index')}: "
                    f"{key} {row_a.get(key)!r} != {row_b.get(key)!r}"
                )
    return compared


def Compare(a: Path, b: Path) -> list[str]:
    """The differences between two recordings (empty when identical)."""
    differences: list[str] = []
    arrays = _CompareRuns(a / "main", b / "main", differences)
    arrays += _CompareRuns(a / "moving", b / "moving", differences)
    values = sum(
        _CompareRows(
            a / folder / "monte_carlo", b / folder / "monte_carlo", differences
        )
        for folder, _ in MONTE_CARLO
    )
    print(
        f"compared {arrays} run arrays and {values} Monte Carlo values", file=sys.stderr
    )
    return differences


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--base", metavar="REV", help="the revision to compare this tree with"
    )
    parser.add_argument("action", nargs="?", choices=("record", "compare"))
    parser.add_argument("folders", nargs="*", type=Path)
    arguments = parser.parse_args()
    if arguments.base:
        with tempfile.TemporaryDirectory(prefix="bit-identity-") as folder:
            folder = Path(folder)
            subprocess.run(
                [
                    "git",
                    "worktree",
                    "add",
                    "--detach",
                    str(folder / "base"),
                    arguments.base,
                ],
                cwd=ROOT,
                check=True,
                stdout=subprocess.DEVNULL,
            )
            try:
                Record(folder / "base_runs", source=folder / "base")
                Record(folder / "head_runs")
                differences = Compare(folder / "base_runs", folder / "head_runs")
            finally:
                subprocess.run(
                    ["git", "worktree", "remove", "--force", str(folder / "base")],
                    cwd=ROOT,
                )
    elif arguments.action == "record" and len(arguments.folders) == 1:
        Record(arguments.folders[0])
        return
    elif arguments.action == "compare" and len(arguments.folders) == 2:
        differences = Compare(*arguments.folders)
    else:
        parser.error("give --base REV, record DIR or compare A B")
    for line in differences:
        print(line)
    print("identical" if not differences else f"{len(differences)} differences")
    sys.exit(1 if differences else 0)


if __name__ == "__main__":
    main()
