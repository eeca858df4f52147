"""Benchmark: the project's default configuration (event-driven integration of
the robust closed loop, RK3 at the accuracy the convergence study chose; or the
settings of --config) against

(a) the naive configuration: Drake's error-controlled RK3 on the plain
    right-hand side (RobustFixedTimeController, sgn evaluated directly), and
(b) a hand-written NumPy/SciPy script: the closed-form planar model and the same
    controller integrated by scipy.integrate.solve_ivp (RK45),

all in one process. The default is timed as the studies run it (the first 0.3 s
with steps of at most 1 ms for the figures). The naive baselines cannot run the
30 s case in minutes, so
all three are compared on a short horizon by cost per simulated second and by
the metric error against the tightest converged run (event-driven, RK3 at 1e-9)
on that same horizon; the default is also timed on the full Section 4 (six 30 s
runs), and on 30 s against 120 s (cost linear in the horizon).

The section "cost against n" times one run of the robust controller for each
model size, n = 3 (case 1, planar), 7 (spatial, free-floating) and 10 (spatial,
free-flying, both along `studies.spatial`'s capture move), per integrator step
and per derivative evaluation, next to the cost of the model evaluations one
derivative evaluation needs (M* and C* v of the nominal and the actual reduced
models; Drake's M and C v of the full plant): the ratios to n = 3 and power fits
~ n^p show whether the step cost grows like the multibody computations or
faster. `--only cost_against_n` runs this section alone.

Every run is timed in seconds and in yardsticks (`studies.benchmark.yardstick`:
a fixed compiled workload, a fixed-step RK4 integration of the raw closed loop
of case 1, timed in the same process), so that the figures in yardsticks mean
the same on a busier machine. The section "yardstick" prints it and its IAE against the
exact (event-driven) run's; the section "profile" shows where the time of a
case 1 run goes (cProfile's own time, grouped by module into witness functions,
solves, model evaluations, small linear algebra, the integrator and framework,
and the rest), for the exact run and for the sampled-data controller at 1 kHz;
the section "floor" times the runs' time outside the project's arithmetic (the
functions of `studies.benchmark.floor.ARITHMETIC`, timed by a profiler in the
same run).

Prints a table with the ratios and writes benchmark.json into the output folder.
"""

from pathlib import Path

from diagrams.scenario import PAPER_CONTROLLERS
from studies.benchmark.running import run
from studies.benchmark.sections import SECTIONS
from studies.beyond.spatial import SPATIAL_FIELDS
from studies.engine.command_line import (
    DEFAULT_OUT,
    AddQuietAndDebugArguments,
    AddScenarioArguments,
    CommandLineErrors,
    StudyParser,
)
from studies.engine.run_store import PrepareOutputFolder
from studies.engine.scenarios import FixedSettings, LoadStudyScenario

__all__ = ["main", "FIXED"]


_SPATIAL = "the benchmark's spatial runs (cost against n) set {} to the spatial "
#: What the benchmark's runs set themselves (refused in its scenario settings).
FIXED = FixedSettings(
    {
        "q0": "the benchmark runs from the q0 of the paper's cases",
        "v0": "the benchmark runs from the v0 of the paper's cases",
        "controller": "the benchmark runs the paper's three controllers and the "
        "sampled-data one",
    }
    | {
        # q0 and v0 have their entries above.
        field: _SPATIAL.format(field) + "benchmark's"
        for field in SPATIAL_FIELDS
        if field not in ("q0", "v0")
    },  # fmt: skip
    controllers=(*PAPER_CONTROLLERS, "sampled_robust"),
)


def main(argv=None):
    parser = StudyParser(__doc__, prog="python -m studies.benchmark")
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT / "benchmark", metavar="DIR",
        help="output folder: benchmark.json, report.txt",
    )  # fmt: skip
    AddScenarioArguments(parser)
    parser.add_argument(
        "--short-horizon", type=float, default=0.5, metavar="SECONDS",
        help="simulated seconds of the short-horizon comparison (case 1, robust)",
    )  # fmt: skip
    parser.add_argument(
        "--full-horizon", type=float, default=30.0, metavar="SECONDS",
        help="simulated seconds of the Section 4, cost-against-n and floor runs",
    )  # fmt: skip
    parser.add_argument(
        "--wall-limit",
        type=float,
        default=60.0,
        help="seconds each hand-written run may take",
    )
    parser.add_argument(
        "--model-calls",
        type=int,
        default=2000,
        help="calls each model evaluation cost is averaged over (cost against n)",
    )
    parser.add_argument(
        "--only",
        choices=SECTIONS,
        default=None,
        help="run this section alone (default: all)",
    )
    parser.add_argument(
        "--yardstick",
        choices=("auto", "c", "python"),
        default="auto",
        help="the yardstick's kind: compiled C (auto: if a C compiler is "
        "available) or pure Python",
    )
    AddQuietAndDebugArguments(parser, progress="progress")
    arguments = parser.parse_args(argv)
    with CommandLineErrors(debug=arguments.debug):
        _Run(arguments)


def _Run(arguments) -> None:
    scenario = LoadStudyScenario(
        arguments.config,
        None,
        scenario=arguments.scenario,
        overrides=arguments.overrides,
        fixed=FIXED,
    )
    run(
        scenario=scenario,
        # Checked before the benchmark's minutes, not when its results are written.
        out=PrepareOutputFolder(arguments.out),
        short_horizon=arguments.short_horizon,
        full_horizon=arguments.full_horizon,
        wall_limit=arguments.wall_limit,
        model_calls=arguments.model_calls,
        only=arguments.only,
        progress=not arguments.quiet,
        yardstick_kind=arguments.yardstick,
    )
