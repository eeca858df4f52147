"""The paper, reproduced: Section 4 of Yao (2022) (the comparison, Figures 4-7
and Tables II and III; the fixed-time tests, Figures 8-10 and the settling
times), the sampled-data robust controller, and beyond the paper the spatial
benchmark (a 7-joint arm on a satellite, free-flying and free-floating).

The studies' runs are simulated first, in parallel on every core (each run
saved as it ends, so a rerun reuses what an interrupted one finished); then each
study writes its figures and tables from them. Ends with a summary (also
written as OUT/summary.md and OUT/summary.json): the headline numbers per run
and where the main figures and tables are. The long studies are their own
commands: python -m studies.convergence, studies.settling_time,
studies.monte_carlo, studies.benchmark.
"""

import math
import sys
import time
from pathlib import Path

from diagrams.scenario import DumpScenario, LoadScenario, Scenario
from studies.beyond import spatial
from studies.engine import run_store
from studies.engine.command_line import RunFromCommandLine, Workers
from studies.engine.common import ObserverConditionLine, RunAndSave
from studies.engine.progress import FormatSeconds
from studies.engine.run_engine import RunTasks, Task
from studies.engine.scenarios import CombineFixedSettings
from studies.engine.simulation import DEFAULT_OPTIONS, RunOptions
from studies.engine.tables import MarkdownTable
from studies.paper import comparison, fixed_time, sampled_data

__all__ = [
    "STUDIES",
    "PaperRuns",
    "SimulateRun",
    "Summary",
    "run",
    "main",
    "MAIN_FIGURES",
    "MAIN_TABLES",
    "SUMMARY_HEADER",
    "FIXED",
]

#: The studies of the main job, in the order they write their outputs.
STUDIES = {
    "comparison": comparison,
    "fixed_time": fixed_time,
    "sampled_data": sampled_data,
    "spatial": spatial,
}

#: What the job's studies set in their runs themselves: a field one of them
#: sets is refused in the job's scenario settings (that study would drop it).
FIXED = CombineFixedSettings(*(study.FIXED for study in STUDIES.values()))

#: The main figures and tables, relative to the output folder.
MAIN_FIGURES = (
    "figures/fig4_position_tracking.png",
    "figures/fig7_lumped_disturbance.png",
    "figures/fig8_position_tracking_cases.png",
    "figures/sampled_data_position.png",
    "figures/spatial_free_flying_errors.png",
    "figures/spatial_free_floating_errors.png",
)
MAIN_TABLES = (
    "tables/table2_iae.md",
    "tables/table3_itae.md",
    "tables/settling_times.md",
    "tables/sampled_data.md",
    "tables/spatial_free_flying.md",
    "tables/spatial_free_floating.md",
)


def PaperRuns(scenario: Scenario) -> dict[str, Scenario]:
    """Every run of the main job's studies (a run two studies share, such as
    case1_robust, once), the slowest first so that the workers finish together."""
    runs = {}
    for study in reversed(STUDIES.values()):
        for name, run_scenario in study.Runs(scenario).items():
            if name in runs and DumpScenario(runs[name]) != DumpScenario(run_scenario):
                raise ValueError(f"two studies simulate run {name!r} differently")
            runs[name] = run_scenario
    return runs


def SimulateRun(*, out: str, name: str, scenario: str, max_wall=None) -> dict:
    """A run engine task: simulates run `name` of the scenario YAML `scenario`
    into the output folder `out` (or finds it there), as the studies do."""
    options = RunOptions(progress=False, max_wall=max_wall)
    record = RunAndSave(Path(out), name, LoadScenario(data=scenario), options=options)
    return {
        "steps": record["integrator"]["steps"],
        "wall_seconds": record["wall_seconds"],
    }


def _Headline(name: str, record: dict) -> list:
    return [
        name,
        max(record["final_abs_q_error"]),
        record["settling_time_1e-3"],
        record["settling_time_1e-4"],
        max(record["max_abs_tau"]),
    ]


def _Number(value) -> str:
    if isinstance(value, str):
        return value
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.4g}"


SUMMARY_HEADER = [
    "run",
    "final max abs(q_e) (rad)",
    "settling 1e-3 rad (s)",
    "settling 1e-4 rad (s)",
    "peak abs(tau) (N m)",
]


def Summary(
    out: Path, rows: list[list], walls: dict[str, float], *, condition=None
) -> str:
    """The main job's summary as Markdown: the headline `rows` (one per run,
    SUMMARY_HEADER's columns), what the runs say of the observer's condition
    (`condition`, ObserverConditionLine's line), the figures and tables, and
    how long each part took."""
    lines = [
        "# Section 4 of Yao (2022), the sampled-data and spatial studies",
        "",
        *MarkdownTable(SUMMARY_HEADER, rows, format=_Number),
    ]
    if condition:
        lines += ["", condition[0].upper() + condition[1:] + "."]
    lines += ["", "Main figures:"]
    lines += [f"- {out / path}" for path in MAIN_FIGURES if (out / path).exists()]
    lines += ["", "Tables:"]
    lines += [f"- {out / path}" for path in MAIN_TABLES if (out / path).exists()]
    lines += ["", "Wall time: " + ", ".join(
        f"{part} {FormatSeconds(seconds)}" for part, seconds in walls.items()
    )]  # fmt: skip
    return "\n".join(lines) + "\n"


def run(
    *,
    scenario: Scenario,
    out: Path,
    options: RunOptions = DEFAULT_OPTIONS,
    workers: int | None = None,
) -> dict[str, dict]:
    """Simulates every run of the four studies on `workers` processes (default:
    every core), then writes each study's figures and tables and the summary;
    returns the records by run name. Runs that fail are named in the error
    raised at the end; the studies whose runs all ended are written first."""
    start = time.perf_counter()
    runs = PaperRuns(scenario)
    tasks = [
        Task(
            key=name,
            function="studies.reproduce:SimulateRun",
            arguments={
                "out": str(out),
                "name": name,
                "scenario": DumpScenario(run_scenario),
                "max_wall": options.max_wall,
            },
        )
        for name, run_scenario in runs.items()
    ]
    results = RunTasks(
        tasks, workers=workers, progress=options.progress, label="paper runs"
    )
    walls = {"simulation": time.perf_counter() - start}
    failed = {k: r["error"] for k, r in results.items() if r["status"] != "ok"}
    # The studies find their runs in `out` (simulated above) and only draw; the
    # brute-force check and the animations, if asked for, happen here.
    study_options = RunOptions(
        progress=options.progress and (options.verify is not None or options.animate),
        verify=options.verify,
        animate=options.animate,
        warn=options.warn,
        summary=False,
    )
    records = {}
    drawing = time.perf_counter()
    for label, study in STUDIES.items():
        if failed.keys() & study.Runs(scenario).keys():
            continue
        records |= study.run(scenario=scenario, out=out, options=study_options)
        if options.progress:
            print(f"{label}: figures and tables written", file=sys.stderr, flush=True)
    walls["figures and tables"] = time.perf_counter() - drawing
    walls["total"] = time.perf_counter() - start
    rows = [_Headline(name, record) for name, record in records.items()]
    condition = ObserverConditionLine(records)
    summary = Summary(out, rows, walls, condition=condition)
    run_store.WriteAtomically(out / "summary.md", summary.encode())
    document = {"header": SUMMARY_HEADER, "rows": rows, "wall_seconds": walls}
    run_store.WriteAtomically(
        out / "summary.json", (run_store.Dumps(document) + "\n").encode()
    )
    print(summary, end="", flush=True)
    if failed:
        raise RuntimeError(
            f"{len(failed)} run(s) failed, their studies' figures were not "
            "written: "
            + "; ".join(
                f"{name}: {error.splitlines()[0]}" for name, error in failed.items()
            )
        )
    return records


def _AddArguments(parser) -> None:
    parser.add_argument(
        "--workers",
        type=Workers,
        default=None,
        metavar="N",
        help="simulate the runs on N processes (default: one per core)",
    )


def main(argv=None):
    return RunFromCommandLine(
        run,
        __doc__,
        argv,
        add_arguments=_AddArguments,
        run_arguments=lambda arguments: {"workers": arguments.workers},
        fixed=FIXED,
    )


if __name__ == "__main__":
    main()
