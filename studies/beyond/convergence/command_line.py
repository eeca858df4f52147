"""Numerical convergence of the Section 4 results of Yao (2022) and of a broader
set of scenarios: the metrics of both sets of runs recomputed with Drake's
error-controlled integration schemes at a sequence of accuracies.

- The paper set: every run of the comparison and fixed-time studies
  (case1_robust, case1_pd_like, case1_sliding_mode, case2..4_robust), with three
  schemes at accuracies 1e-3 to 1e-8.
- The broader set (BROAD_RUNS): scenarios the paper does not run, where an
  integration can fail differently: moving references for all three
  controllers, tiny and large initial errors, a disturbance near the observer's
  condition and one past it; with the default scheme at accuracies 1e-4 to 1e-8.

For each set and (scheme, accuracy) it reports the largest relative deviation of
any metric (IAE and ITAE of q_e and v_e per coordinate, settling times to 1e-3
and 1e-4 rad, final |q_e| with errors below 1e-8 rad counted as zero) from the
reference (the tightest accuracy, runge_kutta3 at 1e-9; final errors as a
vector, relative to its largest entry), with the cost (steps, derivative
evaluations, wall time). Converged means: every metric of every run of the set
within 0.1% of the reference; the cheapest setting converged on both sets is
named, and the scenario's own setting (the one the figures use) is checked.

Each simulation is a task of the run engine (studies.engine.run_engine: its scenario
as YAML; the worker builds its own diagram), run on every core by default
(--workers N), costliest first, with one progress line (done/total, failures,
the time left for the whole study); its records do not depend on the worker
count. --sets, --schemes and --accuracies (--broad-accuracies,
--spatial-accuracies) run a part of the grid (each set's reference always runs).
It ends with a summary: each set's verdict, the cheapest converged setting,
whether the scenario's own setting is converged, and where the tables and the
figure are.

Writes convergence/metrics.json, convergence/runs/ (the engine's store: one
record per simulation, with its scenario and the content hashes of its models
and code, so an interrupted study resumes), convergence/summary.json,
convergence/tables/convergence.{csv,md} (paper set),
convergence/tables/convergence_broad.{csv,md} (broader set, per scenario) and
convergence/figures/convergence.{png,pdf} under the output folder.
"""

import argparse
import math
import time

from diagrams.scenario import PAPER_CONTROLLERS
from studies.beyond import spatial
from studies.beyond.convergence.reporting import Report
from studies.beyond.convergence.running import run
from studies.beyond.convergence.sets import (
    ACCURACIES,
    BROAD_ACCURACIES,
    SCHEMES,
    SETS,
    SPATIAL_ACCURACIES,
)
from studies.engine.command_line import RunFromCommandLine, Workers
from studies.engine.progress import FormatSeconds
from studies.engine.scenarios import CombineFixedSettings, FixedSettings
from studies.engine.simulation import RunOptions
from studies.paper import comparison, fixed_time

__all__ = ["main", "BROAD_FIXED"]


def _Positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number > 0")
    return value


def _AddArguments(parser: argparse.ArgumentParser) -> None:
    """The study's own options, after the scenario's (RunFromCommandLine adds
    --out, the scenario, --duration, --max-wall, --quiet and --debug)."""
    parser.add_argument(
        "--workers",
        type=Workers,
        default=None,
        metavar="N",
        help="simulate on N processes (default: every core; 1: serially in this "
        "process); the records do not depend on it",
    )
    parser.add_argument(
        "--sets", nargs="+", choices=SETS, default=list(SETS),
        help="the sets of runs (default: all three)",
    )  # fmt: skip
    parser.add_argument(
        "--schemes", nargs="+", choices=SCHEMES, default=list(SCHEMES),
        help="the paper set's schemes (default: all three)",
    )  # fmt: skip
    for flag, default, which in (
        ("--accuracies", ACCURACIES, "paper"),
        ("--broad-accuracies", BROAD_ACCURACIES, "broader"),
        ("--spatial-accuracies", SPATIAL_ACCURACIES, "spatial"),
    ):
        parser.add_argument(
            flag, nargs="+", type=_Positive, default=list(default), metavar="A",
            help=f"the {which} set's accuracies (default: "
            f"{' '.join(f'{a:g}' for a in default)}; its reference always runs)",
        )  # fmt: skip


def _RunArguments(arguments: argparse.Namespace) -> dict:
    return dict(
        schemes=tuple(arguments.schemes),
        accuracies=tuple(arguments.accuracies),
        broad_accuracies=tuple(arguments.broad_accuracies),
        spatial_accuracies=tuple(arguments.spatial_accuracies),
        sets=tuple(arguments.sets),
        workers=arguments.workers,
    )


_BROAD = "the convergence study's broader set "
#: What the broader set sets in its runs (the paper and spatial sets: what
#: their studies set).
BROAD_FIXED = FixedSettings(
    {
        "q0": _BROAD + "starts its runs from case 1's q0 (or a multiple of it)",
        "v0": _BROAD + "starts its runs from case 1's v0 (or a multiple of it)",
        "desired": _BROAD + "sets desired in its moving-reference runs",
        "disturbance": _BROAD + "sets disturbance near and past the observer's "
        "condition",
        "controller": _BROAD + "runs its three controllers",
    },
    controllers=PAPER_CONTROLLERS,
)


def _InThisStudy(fixed: FixedSettings, study: str, which: str) -> FixedSettings:
    """`fixed` of the study `study` (its words), said of this study's set."""
    words = f"the convergence study's {which} set (the {study} study's runs)"
    return FixedSettings(
        {k: v.replace(f"the {study} study", words) for k, v in fixed.fields.items()},
        fixed.controllers,
    )


def _Fixed(arguments: argparse.Namespace) -> FixedSettings:
    """What the sets of --sets set in their runs themselves."""
    by_set = {
        "paper": (
            _InThisStudy(comparison.FIXED, "comparison", "paper"),
            _InThisStudy(fixed_time.FIXED, "fixed-time", "paper"),
        ),
        "broad": (BROAD_FIXED,),
        "spatial": (_InThisStudy(spatial.FIXED, "spatial", "spatial"),),
    }
    return CombineFixedSettings(*(f for s in arguments.sets for f in by_set[s]))


def _RunAndReport(*, scenario, out, options: RunOptions, **arguments) -> dict:
    """`run`, then the few lines of `Report` and the wall time."""
    start = time.perf_counter()
    summary = run(
        scenario=scenario,
        out=out,
        options=RunOptions(progress=options.progress, max_wall=options.max_wall),
        **arguments,
    )
    print(Report(summary, out / "convergence"))
    print(f"wall time: {FormatSeconds(time.perf_counter() - start)}")
    return summary


def main(argv=None):
    return RunFromCommandLine(
        _RunAndReport,
        __doc__,
        argv,
        add_arguments=_AddArguments,
        run_arguments=_RunArguments,
        epilog=None,
        run_checks=False,
        fixed=_Fixed,
    )
