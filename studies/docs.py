"""Refreshes the generated regions of README.md and docs/*.md from the studies'
output files, and copies the figures the pages show from the output folder to
docs/figures/, so that no result in the pages is typed by hand: a rerun of the
studies followed by `make docs` refreshes every table and figure.

A region is every line between a line

    <!-- generated: NAME (python -m studies.docs) -->

and the next line `<!-- end generated -->` (markers inside fenced code blocks
are text, not regions). REGIONS says which output file each NAME is built from
and which command writes that file. A region whose source file is missing is
left as it is and reported ("kept: NAME (no OUT/...: run make X)"), so running
this after `make reproduce` alone refreshes the paper's regions and keeps the
others. An unknown NAME, a marker that does not match the form above, an
unterminated region or an end marker without a region is refused, naming the
file and the line, before any file is written. Every file is written
atomically (studies.engine.run_store.WriteAtomically), and only if it changes.
"""

import contextlib
import csv
import dataclasses
import json
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from studies.beyond.bounded_study import (
    BOUNDED_STUDY,
    BOUNDED_STUDY_COMMAND,
    PAPER_STUDY,
    PAPER_STUDY_COMMAND,
    BoundedMonteCarloTable,
    CsvRows,
    StudyFolder,
)
from studies.engine.command_line import CommandLineErrors, StudyParser
from studies.engine.run_store import WriteAtomically

__all__ = [
    "ROOT",
    "DEFAULT_FIGURES",
    "START",
    "START_PREFIX",
    "END",
    "FENCE",
    "DocsError",
    "MissingSourceError",
    "BuildHeadline",
    "BuildConvergenceOverview",
    "BuildClosedLoopSettling",
    "BuildBoundedMonteCarlo",
    "BuildEngineOverhead",
    "BuildBenchmark",
    "Region",
    "REGIONS",
    "FIGURES",
    "Span",
    "FindRegions",
    "Changed",
    "Rewrite",
    "DefaultDocs",
    "CopyFigures",
    "run",
    "main",
]

#: The project's root (README.md, docs/).
ROOT = Path(__file__).resolve().parents[1]
DEFAULT_FIGURES = ROOT / "docs" / "figures"
START = re.compile(
    r"^<!-- generated: (?P<name>[A-Za-z0-9_.-]+) \(python -m studies\.docs\) -->$"
)
START_PREFIX = "<!-- generated:"
END = "<!-- end generated -->"
FENCE = re.compile(r"^\s*(```|~~~)")


class DocsError(ValueError):
    """A page whose region markers are malformed, unknown or unbalanced."""


class MissingSourceError(Exception):
    """A region's source file (or an entry in it) is not in the output folder."""

    def __init__(self, what: str):
        super().__init__(what)
        self.what = what


# Region builders: each takes the output folder and returns the region's
# Markdown, or raises MissingSourceError.


def _Read(out: Path, relative: str) -> str:
    path = out / relative
    if not path.is_file():
        raise MissingSourceError(f"no {path}")
    return path.read_text()


def _Caption(relative: str, command: str) -> str:
    return f"*Generated from `OUT/{relative}`, which `{command}` writes.*"


def _EscapePipes(text: str, path: Path) -> str:
    """`text` (a table studies.engine.tables.WriteTable wrote to `path`) with the
    pipes inside its cells (`max |tau|`) escaped, so that every row has as many
    cells as the header. The cells are read from the CSV twin, where a pipe is
    part of a cell; a text cell is written to the Markdown as it is."""
    twin = path.with_suffix(".csv")
    if not twin.is_file():
        return text
    with open(twin, newline="") as file:
        rows = list(csv.reader(file))
    lines = text.split("\n")
    if len(lines) < len(rows) + 1:
        return text
    for index, row in enumerate(rows):
        line = lines[index + (index > 0)]  # the separator follows the header
        for cell in row:
            if "|" in cell:
                line = line.replace(
                    f"| {cell} |", "| " + cell.replace("|", "\\|") + " |"
                )
        lines[index + (index > 0)] = line
    return "\n".join(lines)


def _MarkdownFile(relative: str, command: str) -> Callable[[Path], str]:
    """The Markdown a study wrote, as it wrote it (a heading made bold, so that
    it does not break the page's outline)."""

    def Build(out: Path) -> str:
        lines = []
        text = _EscapePipes(_Read(out, relative), out / relative)
        for line in text.rstrip().splitlines():
            heading = re.match(r"^#+\s+(.*)$", line)
            lines.append(f"**{heading.group(1)}**" if heading else line.rstrip())
        return "\n".join(lines) + "\n\n" + _Caption(relative, command)

    return Build


def _Json(out: Path, relative: str):
    text = _Read(out, relative)
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise MissingSourceError(f"unreadable {out / relative} ({error})") from None


def _Seconds(value) -> str:
    return "not settled" if value is None else f"{value:.4g} s"


def BuildHeadline(out: Path) -> str:
    """Final errors, settling times and peak torques of Section 4's six runs,
    from OUT/metrics.json."""
    from studies.paper import comparison, fixed_time
    from studies.paper.figures import CONTROLLER_LABELS

    index = _Json(out, "metrics.json")
    runs = dict(comparison.RUNS)  # name -> controller
    runs.update({name: "robust" for name in fixed_time.RUNS if name not in runs})
    lines = [
        "| run | controller | settling to 1e-3 rad | settling to 1e-4 rad | "
        "final max abs(q_e) | max abs(tau) |",
        "|---|---|--:|--:|--:|--:|",
    ]
    for name, controller in runs.items():
        record = index.get(name)
        if record is None:
            raise MissingSourceError(f"no {name} in {out / 'metrics.json'}")
        lines.append(
            f"| {name} | {CONTROLLER_LABELS.get(controller, controller)} | "
            f"{_Seconds(record['settling_time_1e-3'])} | "
            f"{_Seconds(record['settling_time_1e-4'])} | "
            f"{max(record['final_abs_q_error']):.2g} rad | "
            f"{max(record['max_abs_tau']):.3g} N m |"
        )
    return "\n".join(lines) + "\n\n" + _Caption("metrics.json", "make reproduce")


def _Scientific(value) -> str:
    return f"{value:.2g}" if value is not None else ""


def BuildConvergenceOverview(out: Path) -> str:
    """Per accuracy, the largest relative deviation of any metric from the
    reference and the derivative evaluations of each set and scheme, from
    OUT/convergence/summary.json."""
    relative = "convergence/summary.json"
    summary = _Json(out, relative)
    columns, cells, accuracies = [], {}, set()
    for which, content in summary["sets"].items():
        for row in content["rows"]:
            column = (which, row["scheme"])
            if column not in columns:
                columns.append(column)
            accuracies.add(row["accuracy"])
            text = (
                "reference"
                if row["is_reference"]
                else f"{_Scientific(row['max_deviation'])} "
                f"({row['derivative_evaluations']:,})"
            )
            cells[column, row["accuracy"]] = text
    header = " | ".join(f"{which} set, {scheme}" for which, scheme in columns)
    lines = [f"| accuracy | {header} |", "|---|" + "--:|" * len(columns)]
    for accuracy in sorted(accuracies, reverse=True):
        row = " | ".join(cells.get((c, accuracy), "") for c in columns)
        lines.append(f"| {f'{accuracy:g}'.replace('e-0', 'e-')} | {row} |")
    return (
        "\n".join(lines)
        + "\n\nEach cell: the largest relative deviation of any metric of any run "
        "of the set from the set's reference, and (in parentheses) the derivative "
        "evaluations of all the set's runs.\n\n"
        + _Caption(relative, "make convergence")
    )


def BuildClosedLoopSettling(out: Path) -> str:
    """The closed-loop part of the settling-time study, as
    studies.settling_closed_loop.MarkdownTable formats it, from
    OUT/settling_time/summary.json."""
    from studies.beyond.settling.closed_loop_report import MarkdownTable

    relative = "settling_time/summary.json"
    closed_loop = _Json(out, relative).get("closed_loop", {})
    if "groups" not in closed_loop:
        raise MissingSourceError(
            f"no closed-loop part in {out / relative} (it ran with --no-closed-loop)"
        )
    return (
        MarkdownTable(closed_loop).rstrip()
        + "\n\n"
        + _Caption(relative, "make settling")
    )


def _StudyTiming(summary: dict, rows: list[dict]) -> str:
    """ "96 min wall on 2 workers, 8.8 s CPU per run": a rerun that reused
    records measured no wall time of theirs (said so); their CPU time travels
    with each record."""
    wall = summary["throughput"]["study_wall_seconds"] / 60
    workers = summary["throughput"]["workers"]
    reused = sum(r["reused"] for r in rows)
    cpu = [float(r["cpu_seconds"]) for r in rows if r.get("cpu_seconds")]
    if reused == len(rows):
        timing = "every run reused from an earlier study (no wall time measured)"
    else:
        timing = f"{wall:.0f} min wall on {workers} workers"
        timing += f" ({reused} runs reused from an earlier study)" if reused else ""
    return timing + (f", {sum(cpu) / len(cpu):.1f} s CPU per run" if cpu else "")


def BuildBoundedMonteCarlo(out: Path) -> str:
    """The bounded controller's default study's groups and throughput
    (studies.beyond.bounded_study), from its runs.csv and summary.json, with
    the paper's controller's study of the same rows beside it where that
    study's runs.csv is there."""
    folder, paper = StudyFolder(out, BOUNDED_STUDY), StudyFolder(out, PAPER_STUDY)
    relative = folder.relative_to(out)
    if not (folder / "runs.csv").is_file():
        raise MissingSourceError(f"no {folder / 'runs.csv'}")
    summary = _Json(out, f"{relative}/summary.json")
    rows, paper_rows = CsvRows(folder / "runs.csv"), None
    captions = [_Caption(f"{relative}/runs.csv", BOUNDED_STUDY_COMMAND)]
    if (paper / "runs.csv").is_file():
        paper_rows = CsvRows(paper / "runs.csv")
        source = f"OUT/{paper.relative_to(out)}/runs.csv"
        captions.append(
            f"*The (30) column from `{source}`, which `{PAPER_STUDY_COMMAND}` writes.*"
        )
    return (
        f"{summary['runs']} runs of `{BOUNDED_STUDY_COMMAND} --workers "
        f"{summary['throughput']['workers']}` ({summary['duration']:g} s horizon), "
        f"{_StudyTiming(summary, rows)}.\n\n"
        + BoundedMonteCarloTable(rows, paper_rows)
        + "\n\n"
        + " ".join(captions)
    )


def BuildEngineOverhead(out: Path) -> str:
    """The run engine's cost per trivial task, from
    OUT/engine_overhead/engine_overhead.json."""
    relative = "engine_overhead/engine_overhead.json"
    rows = _Json(out, relative)
    lines = ["| workers | chunk_size | case | ms per task |", "|--:|--:|---|--:|"]
    for row in rows:
        lines.append(
            f"| {row['workers']} | {row['chunk_size']} | {row.get('case', 'no store')} "
            f"| {1e3 * row['seconds_per_task']:.3f} |"
        )
    command = "python -m studies.run_engine --out OUT/engine_overhead"
    return "\n".join(lines) + "\n\n" + _Caption(relative, command)


def BuildBenchmark(out: Path) -> str:
    """The benchmark's report as it printed it, from OUT/benchmark/report.txt
    (which it writes next to benchmark.json)."""
    relative = "benchmark/report.txt"
    return (
        "```text\n"
        + _Read(out, relative).rstrip()
        + "\n```\n\n"
        + _Caption(relative, "make benchmark")
    )


@dataclasses.dataclass(frozen=True)
class Region:
    """A generated region: what it is built from and which command writes it."""

    source: str
    command: str
    build: Callable[[Path], str]


def _Table(relative: str, command: str = "make reproduce") -> Region:
    return Region(relative, command, _MarkdownFile(relative, command))


REGIONS: dict[str, Region] = {
    "table2_iae": _Table("tables/table2_iae.md"),
    "table3_itae": _Table("tables/table3_itae.md"),
    "settling_times": _Table("tables/settling_times.md"),
    "headline": Region("metrics.json", "make reproduce", BuildHeadline),
    "sampled_data": _Table("tables/sampled_data.md"),
    "spatial_free_flying": _Table("tables/spatial_free_flying.md"),
    "spatial_free_floating": _Table("tables/spatial_free_floating.md"),
    "spatial_limits": _Table("tables/spatial_limits.md", "make spatial-limits"),
    "convergence": Region(
        "convergence/summary.json", "make convergence", BuildConvergenceOverview
    ),
    "settling_time": _Table("settling_time/settling_time.md", "make settling"),
    "settling_closed_loop": Region(
        "settling_time/summary.json", "make settling", BuildClosedLoopSettling
    ),
    "monte_carlo": _Table("monte_carlo/summary.md", "make monte-carlo"),
    "past_condition": _Table("past_condition/summary.md", "make past-condition"),
    "actuator_comparison": _Table(
        "actuator_comparison/summary.md", "make actuator-comparison"
    ),
    "bounded_monte_carlo": Region(
        "monte_carlo/seed1_bounded_robust_1000runs_full_*/runs.csv",
        BOUNDED_STUDY_COMMAND,
        BuildBoundedMonteCarlo,
    ),
    "region_of_attraction": _Table(
        "region_of_attraction/summary.md", "make region-of-attraction"
    ),
    "benchmark": Region("benchmark/report.txt", "make benchmark", BuildBenchmark),
    "engine_overhead": Region(
        "engine_overhead/engine_overhead.json",
        "python -m studies.run_engine --out OUT/engine_overhead",
        BuildEngineOverhead,
    ),
}

_REPRODUCE = "make reproduce"
_ANIMATE = "python -m studies.animate OUT/runs/RUN.npz --still SECONDS"
#: (name in docs/figures, file under the output folder, the command that writes
#: it); the figures the pages show.
FIGURES: tuple[tuple[str, str, str], ...] = (
    *(
        (f"{stem}.png", f"figures/{stem}.png", _REPRODUCE)
        for stem in (
            "fig4_position_tracking",
            "fig5_velocity_tracking",
            "fig6_control_torques",
            "fig7_lumped_disturbance",
            "fig8_position_tracking_cases",
            "fig9_velocity_tracking_cases",
            "fig10_control_torques_cases",
            "sampled_data_position",
            "sampled_data_estimate",
            "spatial_free_flying_errors",
            "spatial_free_flying_torques",
            "spatial_free_floating_errors",
            "spatial_free_floating_torques",
            "spatial_free_floating_base",
        )
    ),
    *(
        (f"{stem}.png", f"figures/{stem}.png", "make spatial-limits")
        for stem in (
            "spatial_limits_free_floating_errors",
            "spatial_limits_free_flying_errors",
            "spatial_limits_beyond_authority_errors",
        )
    ),
    ("convergence.png", "convergence/figures/convergence.png", "make convergence"),
    *(
        (f"settling_{stem}.png", f"settling_time/figures/{source}.png", "make settling")
        for stem, source in (
            ("nominal", "settling_nominal"),
            ("worst_direction", "worst_direction"),
            ("observer", "observer"),
            ("closed_loop_times", "settling_closed_loop_times"),
            ("closed_loop_observer", "settling_closed_loop_observer"),
        )
    ),
    *(
        (
            f"monte_carlo_{stem}.png",
            f"monte_carlo/figures/{stem}.png",
            "make monte-carlo",
        )
        for stem in (
            "settling_time_ecdf",
            "histograms",
            "worst_runs",
            "settling_time_scatter",
        )
    ),
    *(
        (
            f"actuator_comparison_{stem}.png",
            f"actuator_comparison/figures/{stem}.png",
            "make actuator-comparison",
        )
        for stem in ("settled_by_group", "settling_time_ecdf")
    ),
    *(
        (
            f"region_of_attraction_{stem}.png",
            f"region_of_attraction/figures/{stem}.png",
            "make region-of-attraction",
        )
        for stem in ("region", "runs")
    ),
    *(
        (f"animation_{run}.png", f"animations/{run}.png", _ANIMATE)
        for run in (
            "case1_robust",
            "case1_pd_like",
            "case1_sliding_mode",
            "spatial_free_flying_robust",
        )
    ),
)


# The pages.


@dataclasses.dataclass(frozen=True)
class Span:
    """A region in a page: its name and the indices of its marker lines."""

    name: str
    start: int
    end: int


def FindRegions(text: str, path: Path, names=REGIONS) -> list[Span]:
    """The regions of the page `text` (read from `path`, which the errors
    name), in order; raises DocsError for an unknown name, a malformed marker,
    a region inside another, an unterminated region or an end without one."""
    spans, opened, fenced = [], None, False
    for index, line in enumerate(text.splitlines()):
        where = f"{path}:{index + 1}"
        if FENCE.match(line):
            fenced = not fenced
            continue
        if fenced:
            continue
        stripped = line.strip()
        if stripped.startswith(START_PREFIX):
            match = START.match(stripped)
            if match is None:
                raise DocsError(
                    f"{where}: malformed region marker {stripped!r}; expected "
                    f"'<!-- generated: NAME (python -m studies.docs) -->'"
                )
            name = match["name"]
            if name not in names:
                raise DocsError(
                    f"{where}: unknown generated region {name!r}; known: "
                    f"{', '.join(sorted(names))}"
                )
            if opened is not None:
                raise DocsError(
                    f"{path}:{opened[1] + 1}: region {opened[0]!r} is not "
                    f"terminated: region {name!r} starts at line {index + 1} "
                    f"before its {END!r}"
                )
            opened = (name, index)
        elif stripped == END:
            if opened is None:
                raise DocsError(f"{where}: {END!r} without a region before it")
            spans.append(Span(opened[0], opened[1], index))
            opened = None
    if opened is not None:
        raise DocsError(
            f"{path}:{opened[1] + 1}: region {opened[0]!r} is not terminated: "
            f"no {END!r} after it"
        )
    return spans


def _Body(content: str) -> str:
    """A region's lines between its markers, for `content`."""
    return "\n" + content.strip("\n") + "\n\n"


def Changed(text: str, spans: list[Span], contents: dict[str, str]) -> set[str]:
    """The names of the regions of `spans` whose text `contents` changes."""
    lines = text.splitlines(keepends=True)
    return {
        span.name
        for span in spans
        if span.name in contents
        and "".join(lines[span.start + 1 : span.end]) != _Body(contents[span.name])
    }


def Rewrite(text: str, spans: list[Span], contents: dict[str, str]) -> str:
    """`text` with each region of `spans` whose name `contents` holds replaced
    by that content (the markers kept); the others unchanged."""
    lines = text.splitlines(keepends=True)
    result, position = [], 0
    for span in spans:
        result += lines[position : span.start + 1]
        if span.name in contents:
            result.append(_Body(contents[span.name]))
        else:
            result += lines[span.start + 1 : span.end]
        position = span.end
    result += lines[position:]
    return "".join(result)


def DefaultDocs(root: Path = ROOT) -> list[Path]:
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def _Shown(path: Path) -> str:
    with contextlib.suppress(ValueError):
        return str(Path(path).resolve().relative_to(Path.cwd()))
    return str(path)


def CopyFigures(out: Path, figures: Path) -> list[str]:
    """Copies FIGURES that the output folder holds into `figures` (only those
    that changed); one report line per command."""
    groups: dict[str, dict[str, list]] = {}
    for name, relative, command in FIGURES:
        group = groups.setdefault(command, {"copied": [], "same": [], "missing": []})
        source, target = out / relative, figures / name
        if not source.is_file():
            group["missing"].append(source)
            continue
        data = source.read_bytes()
        if target.is_file() and target.read_bytes() == data:
            group["same"].append(name)
            continue
        figures.mkdir(parents=True, exist_ok=True)
        WriteAtomically(target, data)
        group["copied"].append(name)
    report = []
    for command, group in groups.items():
        present = len(group["copied"]) + len(group["same"])
        if present:
            report.append(
                f"figures: {len(group['copied'])} copied, {len(group['same'])} "
                f"unchanged ({command})"
            )
        if group["missing"]:
            count = len(group["missing"])
            report.append(
                f"kept: {count} figure{'s' if count > 1 else ''} (no "
                f"{group['missing'][0]}{', ...' if len(group['missing']) > 1 else ''}"
                f": run {command})"
            )
    return report


def run(
    *,
    out: Path,
    docs: Sequence[Path] | None = None,
    figures: Path | None = DEFAULT_FIGURES,
    regions: dict[str, Region] = REGIONS,
) -> list[str]:
    """Rewrites the generated regions of `docs` (default: README.md and
    docs/*.md) from the output folder `out` and copies the figures to
    `figures` (None: no figures); returns the report, one line per region
    name ("updated: NAME", "kept: NAME (no ...: run ...)") and per figure
    group. Every page is checked before any is written."""
    out = Path(out)
    docs = DefaultDocs() if docs is None else [Path(d) for d in docs]
    pages = {}
    for path in docs:
        text = path.read_text()
        pages[path] = (text, FindRegions(text, _Shown(path), regions))
    names = list(dict.fromkeys(s.name for _, spans in pages.values() for s in spans))
    contents, lines = {}, {}
    for name in names:
        region = regions[name]
        try:
            contents[name] = region.build(out)
        except MissingSourceError as missing:
            lines[name] = f"kept: {name} ({missing.what}: run {region.command})"
    for path, (text, spans) in pages.items():
        new = Rewrite(text, spans, contents)
        if new != text:
            WriteAtomically(path, new.encode())
    for name in contents:
        changed = [_Shown(p) for p, (text, spans) in pages.items()
                   if name in Changed(text, spans, contents)]  # fmt: skip
        source = regions[name].source
        lines[name] = (
            f"updated: {name} (OUT/{source} -> {', '.join(changed)})"
            if changed
            else f"unchanged: {name}"
        )
    report = [lines[name] for name in names]
    if figures is not None:
        report += CopyFigures(out, Path(figures))
    return report


def main(argv=None):
    parser = StudyParser(__doc__)
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("output"),
        help="the studies' output folder (default: output)",
    )
    parser.add_argument(
        "--docs",
        type=Path,
        nargs="+",
        default=None,
        metavar="PAGE",
        help="the pages to rewrite (default: README.md and docs/*.md)",
    )
    parser.add_argument(
        "--figures",
        type=Path,
        default=DEFAULT_FIGURES,
        help="where the figures go (default: docs/figures)",
    )
    parser.add_argument(
        "--no-figures", action="store_true", help="do not copy the figures"
    )
    parser.add_argument(
        "--debug", action="store_true", help="show the full traceback of an error"
    )
    arguments = parser.parse_args(argv)
    with CommandLineErrors(debug=arguments.debug):
        if not arguments.out.is_dir():
            raise ValueError(f"--out {arguments.out}: no such folder")
        report = run(
            out=arguments.out,
            docs=arguments.docs,
            figures=None if arguments.no_figures else arguments.figures,
        )
    for line in report:
        print(line)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
