"""Monte Carlo study of the robust fixed-time controller (30) on the planar
benchmark: over sampled plant parameters (the ACTUAL plant; the controller keeps
the paper's NOMINAL model), initial states, disturbances and, with the
sampled_robust controller, actuator limits, sensor noise, quantization, delay
and actuator faults, how often does it settle, how fast, with how much torque,
and when does it fail?

The distributions are a YAML file (default
studies/beyond/monte_carlo/monte_carlo.yaml, which documents the format and the
default ranges). Run k of seed S draws its inputs from np.random.default_rng([S,
k]) alone, so a row is the same for any number of workers, any order and any
chunking, and `--only-run K` reproduces row K.

Controllers (--controller): "sampled_robust" (the default) is the sampled-data
robust law at 1 kHz with the sampled actuator and sensor models and faults
(what a flight computer runs); "robust" is the exact event-driven loop with
ideal actuators and sensors (the paper's setting; the actuator, sensor and
fault inputs are drawn but not applied); "bounded_robust" is the bounded,
rate-limited, anti-windup law (docs/bounded_robust.md) and
"sampled_sliding_mode" the sliding mode (38)-(40) sampled at 1 kHz, both on the
same realistic rows as sampled_robust, so that they compare run by run.

Writes DIR/monte_carlo/LABEL/ (LABEL, e.g.
seed1_sampled_robust_1000runs_full_1a2b3c4d: seed, controller, runs, horizon,
the configuration's hash; the study of make monte-carlo also DIR/monte_carlo/):
runs.csv (one row per run: inputs and metrics; also runs.parquet when pyarrow
is importable), summary.json and summary.md (percentiles, the failure rate with
its 95% Wilson interval, per-factor breakdowns, throughput), figures/ (ECDF of
the settling time, histograms, the worst runs' trajectories re-simulated from
their rows, settling time against the sampled parameters). Shared by every
study in DIR/monte_carlo/: models/ (each run's actual SDF, named by its content
hash) and runs/ (the run engine's store, every record under its full identity:
an interrupted study resumes, studies that differ keep each other's records).
A run that could not run (the wall limit, I/O, memory, a lost worker) is left
out of the failure rate; the study then exits 1 and the next one retries it.
"""

import json
import math
from pathlib import Path

from studies.beyond.monte_carlo.configuration import CONTROLLERS, LoadConfig
from studies.beyond.monte_carlo.run_one import RunOne, SetWallLimit
from studies.beyond.monte_carlo.study import MakeExecutor, run
from studies.beyond.monte_carlo.summary import NOT_RUN, SummaryMarkdown
from studies.engine.command_line import AddQuietAndDebugArguments, StudyParser
from studies.engine.run_store import PrepareOutputFolder

__all__ = ["MAX_RUNS", "CPU_SECONDS_PER_QUICK_RUN", "main"]

#: The most runs a study takes: beyond it, only building its tasks takes
#: minutes, and running them years.
MAX_RUNS = 1_000_000
#: CPU seconds of one run of the quick study (12 s simulated, sampled_robust),
#: measured with --only-run on a loaded two-core machine: 7 s; the estimate of
#: a refused run count scales it by the horizon.
CPU_SECONDS_PER_QUICK_RUN = 7.0
_QUICK_HORIZON = 12.0


def _AddStudyOptions(parser) -> None:
    """The study's size, where it runs and what it simulates."""
    parser.add_argument(
        "--runs", type=int, required=True, help="number of runs (required)"
    )
    parser.add_argument(
        "--seed", type=int, required=True, help="the study's seed (required)"
    )
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: every core; 1: serially "
                        "in this process)")  # fmt: skip
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on the Dask cluster at ADDRESS (needs the "
                        "montecarlo extra); --workers is then ignored (default: "
                        "worker processes on this machine)")  # fmt: skip
    parser.add_argument(
        "--quick",
        action="store_true",
        help="the file's short horizon (12 s) instead of 30 s (default: 30 s)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE.yaml",
        help="the distributions (default studies/beyond/monte_carlo/monte_carlo.yaml)",
    )
    parser.add_argument("--out", type=Path, default=Path("output"),
                        help="output folder (default output); the study writes "
                        "OUT/monte_carlo")  # fmt: skip
    parser.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default="sampled_robust",
        help="sampled_robust (the sampled-data robust law at 1 kHz with actuators, "
        "sensors, faults; the default), robust (event-driven, exact, ideal "
        "actuators and sensors), bounded_robust (bounded, rate-limited, "
        "anti-windup) or sampled_sliding_mode (38)-(40) at 1 kHz (both on the "
        "same rows as sampled_robust)",
    )


def _AddRunOptions(parser) -> None:
    """Each run's horizon and wall limit, a single run, the output."""
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated seconds per run, overriding the horizon (default: the horizon)",
    )
    parser.add_argument(
        "--max-wall",
        type=float,
        default=None,
        metavar="SECONDS",
        help="wall-clock limit per run (default: the file's)",
    )
    parser.add_argument("--only-run", type=int, default=None, metavar="K",
                        help="only simulate run K (in this process) and print its "
                        "row as JSON (default: all runs)")  # fmt: skip
    AddQuietAndDebugArguments(parser, progress="progress")


def _ParseArguments(argv):
    parser = StudyParser(__doc__)
    _AddStudyOptions(parser)
    _AddRunOptions(parser)
    arguments = parser.parse_args(argv)
    for flag, value in (("--duration", arguments.duration),
                        ("--max-wall", arguments.max_wall)):  # fmt: skip
        if value is not None and not (math.isfinite(value) and value > 0):
            parser.error(f"{flag} {value} must be a finite number > 0")
    if arguments.runs < 1:
        parser.error(f"--runs {arguments.runs} must be >= 1")
    if arguments.runs > MAX_RUNS:
        parser.error(_TooManyRuns(arguments))
    return arguments


def _TooManyRuns(arguments) -> str:
    """The refusal of --runs above MAX_RUNS, with an estimate of its time."""
    from studies.engine.workers import Cores

    horizon = arguments.duration or (_QUICK_HORIZON if arguments.quick else 30.0)
    seconds = arguments.runs * CPU_SECONDS_PER_QUICK_RUN * horizon / _QUICK_HORIZON
    days = seconds / Cores() / 86400
    return (
        f"--runs {arguments.runs} would take about {days:.3g} days on this "
        f"machine's {Cores()} cores ({CPU_SECONDS_PER_QUICK_RUN:g} CPU s per "
        f"{_QUICK_HORIZON:g} s run, measured on the quick study, scaled to "
        f"{horizon:g} s); at most {MAX_RUNS} runs per study"
    )


def _OnlyRun(arguments, config, duration: float) -> dict:
    """Simulates run --only-run in this process and prints its row as JSON."""
    folder = PrepareOutputFolder(arguments.out / "monte_carlo")
    row = RunOne(
        arguments.seed,
        arguments.only_run,
        config=config,
        controller=arguments.controller,
        duration=duration,
        models=(folder / "models").resolve(),
        max_wall=arguments.max_wall,
    )
    print(json.dumps(row, indent=1, default=str))
    return row


def _RunStudy(arguments, config, duration: float) -> dict:
    """Runs the study (on the --scheduler cluster if given) and prints its
    summary."""
    client = None
    try:
        executor = None
        if arguments.scheduler is not None:
            client, executor = MakeExecutor(arguments.scheduler)
            # The wall limit is no part of a task (of its identity): every
            # worker gets it from the client.
            max_wall = arguments.max_wall or config.document["max_wall"]
            client.run(SetWallLimit, max_wall)
        result = run(
            runs=arguments.runs,
            seed=arguments.seed,
            out=arguments.out,
            config=config,
            controller=arguments.controller,
            quick=arguments.quick,
            duration=duration,
            workers=arguments.workers,
            executor=executor,
            max_wall=arguments.max_wall,
            progress=not arguments.quiet,
        )
        print(SummaryMarkdown(result["summary"]))
        could_not_run = result["summary"]["could_not_run"]
        if could_not_run:
            first = next(r for r in result["rows"] if r["status"] == NOT_RUN)
            raise RuntimeError(
                f"{could_not_run} of {arguments.runs} runs could not run (run "
                f"{first['run_index']}: {first['reason']}); the summary leaves them "
                "out; run the study again to retry them"
            )
        return result
    finally:
        if client is not None:
            client.close()


def main(argv=None):
    arguments = _ParseArguments(argv)
    from studies.engine.command_line import (
        CommandLineErrors,  # loads Drake: the command only
    )

    with CommandLineErrors(
        debug=arguments.debug, interrupted="interrupted; the runs that ended are kept"
    ):
        config = LoadConfig(arguments.config)
        duration = (
            config.Horizon(quick=arguments.quick)
            if arguments.duration is None
            else arguments.duration
        )
        if arguments.only_run is not None:
            return _OnlyRun(arguments, config, duration)
        return _RunStudy(arguments, config, duration)
