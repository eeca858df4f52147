"""studies.docs (python -m studies.docs): the generated regions of the
pages are rewritten from the studies' output files, regions whose source is
missing are kept, and malformed pages are refused before anything is written."""

import json
import re

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from studies import docs  # noqa: E402
from studies.engine.tables import WriteTable  # noqa: E402
from studies.paper.figures import SaveFigure  # noqa: E402

START = "<!-- generated: {} (python -m studies.docs) -->"
END = "<!-- end generated -->"


def Page(*regions: tuple[str, str], before="# A page\n\nIntro.\n") -> str:
    text = before
    for name, body in regions:
        text += f"\n{START.format(name)}\n{body}\n{END}\n\nAfter {name}.\n"
    return text


@pytest.fixture
def out(tmp_path):
    """An output folder holding a real table, written as the comparison study
    writes its Table II."""
    folder = tmp_path / "out"
    WriteTable(
        folder / "tables",
        "table2_iae",
        ["controller", "IAE q_e0", "IAE v_e0"],
        [["robust", 0.4351868078, 0.2043430712], ["pd_like", 0.434251, None]],
    )
    return folder


def Cells(line: str) -> list[str]:
    """The cells of a Markdown table row."""
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def Region(text: str, name: str) -> str:
    start = text.index(START.format(name)) + len(START.format(name))
    return text[start : text.index(END, start)]


def test_a_region_is_replaced_by_the_table_the_study_wrote(out, tmp_path):
    page = tmp_path / "page.md"
    page.write_text(Page(("table2_iae", "| an old | hand-typed table |")))
    report = docs.run(out=out, docs=[page], figures=None)
    text = page.read_text()
    table = (out / "tables" / "table2_iae.md").read_text().strip()
    region = Region(text, "table2_iae")
    assert table in region
    assert "0.435187" in region and "n/a" in region  # the table's own formatting
    assert "hand-typed" not in text
    # Outside the region nothing moves.
    assert text.startswith("# A page\n\nIntro.\n")
    assert text.endswith(f"{END}\n\nAfter table2_iae.\n")
    assert report == [f"updated: table2_iae (OUT/tables/table2_iae.md -> {page})"]
    # A second run finds nothing to change.
    mtime = page.stat().st_mtime_ns
    assert docs.run(out=out, docs=[page], figures=None) == ["unchanged: table2_iae"]
    assert page.read_text() == text and page.stat().st_mtime_ns == mtime


def test_a_region_whose_source_is_missing_is_kept_and_reported(out, tmp_path):
    page = tmp_path / "page.md"
    kept = "| a table from an earlier run |\n\nRun make monte-carlo && make docs."
    page.write_text(Page(("monte_carlo", kept), ("table2_iae", "old")))
    report = docs.run(out=out, docs=[page], figures=None)
    text = page.read_text()
    assert Region(text, "monte_carlo") == f"\n{kept}\n"
    assert "0.435187" in Region(text, "table2_iae")
    assert (
        f"kept: monte_carlo (no {out / 'monte_carlo' / 'summary.md'}: "
        "run make monte-carlo)"
    ) in report


def test_pipes_in_a_tables_cells_are_escaped(tmp_path):
    out = tmp_path / "out"
    header = ["controller", "final max |q_e| (rad)", "max |tau| (N m)"]
    rows = [["robust", 1e-20, 1673.0], ["at |x0| = 1", None, 2.5]]
    WriteTable(out / "tables", "spatial_free_flying", header, rows)
    page = tmp_path / "page.md"
    page.write_text(Page(("spatial_free_flying", "old")))
    docs.run(out=out, docs=[page], figures=None)
    region = Region(page.read_text(), "spatial_free_flying")
    table = [line for line in region.splitlines() if line.startswith("|")]
    assert table[0] == r"| controller | final max \|q_e\| (rad) | max \|tau\| (N m) |"
    # Every row has as many cells as the header.
    assert {len(re.split(r"(?<!\\)\|", line)) for line in table} == {5}
    assert table[2] == "| robust | 1e-20 | 1673 |"
    assert table[3] == r"| at \|x0\| = 1 | n/a | 2.5 |"


def test_the_same_region_in_two_pages_is_written_in_both(out, tmp_path):
    pages = [tmp_path / "a.md", tmp_path / "b.md"]
    for page in pages:
        page.write_text(Page(("table2_iae", "old")))
    report = docs.run(out=out, docs=pages, figures=None)
    assert all("0.435187" in Region(p.read_text(), "table2_iae") for p in pages)
    assert len(report) == 1  # one line per region name


@pytest.mark.parametrize(
    "text, line, message",
    [
        (f"# x\n\n{START.format('table2_iae')}\nold\n", 3, "is not terminated"),
        (
            f"{START.format('table2_iae')}\n{START.format('table3_itae')}\n{END}\n",
            1,
            "is not terminated",
        ),
        (f"a\n{START.format('table_9')}\n{END}\n", 2, "unknown generated region"),
        (f"a\nb\n{END}\n", 3, "without a region"),
        ("<!-- generated: table2_iae -->\n<!-- end generated -->\n", 1, "malformed"),
    ],
)
def test_malformed_pages_are_refused_naming_file_and_line(
    out, tmp_path, text, line, message
):
    good, bad = tmp_path / "good.md", tmp_path / "bad.md"
    good.write_text(Page(("table2_iae", "old")))
    bad.write_text(text)
    with pytest.raises(docs.DocsError, match=message) as error:
        docs.run(out=out, docs=[good, bad], figures=None)
    assert str(error.value).startswith(f"{bad}:{line}: ")
    # Nothing was written, not even the good page.
    assert Region(good.read_text(), "table2_iae") == "\nold\n"
    assert bad.read_text() == text


def test_markers_in_a_code_block_are_text(out, tmp_path):
    page = tmp_path / "page.md"
    example = f"```markdown\n{START.format('no_such_region')}\n```\n"
    page.write_text(example + Page(("table2_iae", "old"), before=""))
    docs.run(out=out, docs=[page], figures=None)
    text = page.read_text()
    assert text.startswith(example)
    assert "0.435187" in Region(text, "table2_iae")


def test_the_command_line_reports_a_bad_page_in_one_line(out, tmp_path, capsys):
    page = tmp_path / "page.md"
    page.write_text(f"{START.format('nonsense')}\n{END}\n")
    with pytest.raises(SystemExit) as exit:
        docs.main(["--out", str(out), "--docs", str(page), "--no-figures"])
    assert exit.value.code == 1
    error = capsys.readouterr().err.strip()
    assert error.startswith(f"error: {page}:1: unknown generated region 'nonsense'")
    assert "\n" not in error


def test_figures_are_copied_from_the_output_folder(out, tmp_path):
    figure, axis = plt.subplots()
    axis.plot([0, 1], [1, 0])
    (png, _) = SaveFigure(figure, out / "figures", "fig4_position_tracking")
    target = tmp_path / "figures"
    report = docs.run(out=out, docs=[], figures=target)
    assert (target / "fig4_position_tracking.png").read_bytes() == png.read_bytes()
    # Only the figures the folder holds: the others are reported, not made up.
    assert [p.name for p in target.iterdir()] == ["fig4_position_tracking.png"]
    assert any(line.startswith("figures: 1 copied") for line in report)
    missing = out / "convergence" / "figures" / "convergence.png"
    assert f"kept: 1 figure (no {missing}: run make convergence)" in report
    assert docs.run(out=out, docs=[], figures=target)[0].startswith(
        "figures: 0 copied, 1 unchanged"
    )


def test_every_figure_the_pages_show_is_one_the_copy_knows_or_a_drawing():
    """The pages show docs/figures/*.png that `make docs` refreshes; the only
    other one is the closed-loop diagram, which Graphviz draws."""
    known = {name for name, _, _ in docs.FIGURES} | {"closed_loop_diagram.png"}
    image = re.compile(r"!\[[^\]]*\]\((?:docs/)?figures/([\w.-]+\.png)\)")
    shown = set()
    for page in docs.DefaultDocs():
        shown |= set(image.findall(page.read_text()))
    assert shown, "no page shows a figure"
    assert shown <= known, shown - known


def test_the_pages_regions_are_well_formed_and_known():
    for page in docs.DefaultDocs():
        docs.FindRegions(page.read_text(), page)


def test_the_headline_is_built_from_the_runs_metrics(tmp_path):
    """Section 4's six runs on a short horizon: the headline lists each run's
    settling times, final error and peak torque as metrics.json holds them."""
    from diagrams.scenario import Scenario
    from studies.engine.run_store import LoadMetrics
    from studies.engine.simulation import RunOptions
    from studies.paper import comparison, fixed_time

    out, quiet = tmp_path / "out", RunOptions(progress=False, warn=False)
    comparison.run(scenario=Scenario(duration=0.05), out=out, options=quiet)
    page = tmp_path / "page.md"
    page.write_text(Page(("headline", "old")))
    report = docs.run(out=out, docs=[page], figures=None)
    assert report[0].startswith("kept: headline (no case2_robust in ")
    fixed_time.run(scenario=Scenario(duration=0.05), out=out, options=quiet)
    docs.run(out=out, docs=[page], figures=None)
    rows = [
        Cells(line)
        for line in Region(page.read_text(), "headline").splitlines()
        if line.startswith("| case")
    ]
    index = LoadMetrics(out)
    assert [row[0] for row in rows] == [
        "case1_robust", "case1_pd_like", "case1_sliding_mode",
        "case2_robust", "case3_robust", "case4_robust",
    ]  # fmt: skip
    for row in rows:
        record = index[row[0]]
        # 0.05 s: nothing settles to 1e-4 rad.
        assert row[3] == "not settled" and record["settling_time_1e-4"] is None
        assert float(row[4].removesuffix(" rad")) == pytest.approx(
            max(record["final_abs_q_error"]), rel=0.06
        )
        assert float(row[5].removesuffix(" N m")) == pytest.approx(
            max(record["max_abs_tau"]), rel=0.006
        )


def test_the_convergence_overview_is_built_from_the_studys_summary(tmp_path):
    from diagrams.scenario import Scenario
    from studies.beyond import convergence
    from studies.engine.simulation import RunOptions

    out = tmp_path / "out"
    summary = convergence.run(
        scenario=Scenario(duration=0.2),
        out=out,
        schemes=("runge_kutta3", "bogacki_shampine3"),
        accuracies=(1e-3,),
        reference=("runge_kutta3", 1e-5),
        sets=("paper",),
        options=RunOptions(progress=False),
    )
    page = tmp_path / "page.md"
    page.write_text(Page(("convergence", "old")))
    docs.run(out=out, docs=[page], figures=None)
    lines = Region(page.read_text(), "convergence").strip().splitlines()
    assert lines[0] == (
        "| accuracy | paper set, runge_kutta3 | paper set, bogacki_shampine3 |"
    )
    cells = {row[0]: row[1:] for row in map(Cells, lines[2:4])}
    assert cells["1e-5"] == ["reference", ""]
    rows = {(r["scheme"], r["accuracy"]): r for r in summary["sets"]["paper"]["rows"]}
    for column, scheme in enumerate(("runge_kutta3", "bogacki_shampine3")):
        row = rows[scheme, 1e-3]
        deviation, evaluations = cells["0.001"][column].split()
        assert float(deviation) == pytest.approx(row["max_deviation"], rel=0.06)
        count = int(evaluations.strip("()").replace(",", ""))
        assert count == row["derivative_evaluations"]


@pytest.mark.filterwarnings("ignore:the disturbance violates the observer")
def test_the_benchmark_region_is_the_report_the_benchmark_printed(tmp_path, capsys):
    from studies import benchmark

    out = tmp_path / "out"
    benchmark.run(
        out=out / "benchmark", only="yardstick", yardstick_steps=3000, progress=False
    )
    printed = capsys.readouterr().out.strip()
    assert printed.startswith("default: event-driven")
    page = tmp_path / "page.md"
    page.write_text(Page(("benchmark", "old")))
    docs.run(out=out, docs=[page], figures=None)
    region = Region(page.read_text(), "benchmark")
    assert region.lstrip("\n").startswith(f"```text\n{printed}\n```\n")


def _BoundedRow(index, settled, saturated=False, rate_limited=False, fault="none",
                **more):  # fmt: skip
    """One hand-made row of a Monte Carlo study's runs.csv. Limits [10, 20]; a
    row at its limit applied 20 N m on coordinate 1."""
    applied = more.get("applied", [5.0, 5.0])
    return {"run_index": index, "cpu_seconds": 1.0 + index % 2,
            "status": more.get("status", "ok"), "reused": more.get("reused", False),
            "plant_model": f"plant_{index}.sdf", "settled": settled,
            "saturated": saturated,
            "saturation_reached": more.get("reached", False),
            "rate_limited": rate_limited, "fault_kind": fault,
            "stuck_reported": more.get("reported", -1),
            "fault_coordinate": more.get("coordinate", ""),
            "q0_0": more.get("q0", 0.1),
            "torque_limit_0": 10.0 if saturated else "",
            "torque_limit_1": 20.0 if saturated else "",
            "max_abs_tau_applied_0": applied[0],
            "max_abs_tau_applied_1": applied[1]}  # fmt: skip


def _WriteStudy(out, study, rows):
    import csv

    from studies.beyond.bounded_study import StudyFolder

    folder = StudyFolder(out, study)
    folder.mkdir(parents=True)
    with open(folder / "runs.csv", "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    throughput = {"workers": 2, "study_wall_seconds": 120.0}
    summary = {"runs": len(rows), "duration": 30.0, "throughput": throughput}
    (folder / "summary.json").write_text(json.dumps(summary))


def _BoundedRegionCells(tmp_path, out):
    page = tmp_path / "page.md"
    page.write_text(Page(("bounded_monte_carlo", "old")))
    docs.run(out=out, docs=[page], figures=None)
    text = Region(page.read_text(), "bounded_monte_carlo")
    cells = {c[0]: c[1:] for c in map(Cells, text.splitlines()) if len(c) == 4}
    return text, cells


def _WilsonCell(k, n):
    from studies.beyond.monte_carlo.summary import WilsonInterval

    low, high = WilsonInterval(k, n)
    return f"{k}/{n} = {k / n:.3f} [{low:.3f}, {high:.3f}]"


#: Six rows of the bounded controller's study.
_BOUNDED_ROWS = [
    _BoundedRow(0, True, saturated=True, applied=[5.0, 20.0]),
    _BoundedRow(1, False, saturated=True),
    _BoundedRow(2, True, rate_limited=True),
    _BoundedRow(3, True),
    _BoundedRow(4, False, saturated=True, fault="stuck", coordinate=2, reported=2,
                applied=[10.0 * (1 - 1e-10), 1.0]),
    _BoundedRow(5, False, fault="stuck", coordinate=0),
]  # fmt: skip


def test_the_bounded_monte_carlo_region_counts_the_rows_groups(tmp_path):
    """Six hand-made rows of the bounded controller's study: the region's cells
    are the counts by hand, with their Wilson intervals; without the paper's
    controller's study its column is empty and its group absent."""
    import shutil

    from studies.beyond.bounded_study import BOUNDED_STUDY, StudyFolder

    out = tmp_path / "out"
    _WriteStudy(out, BOUNDED_STUDY, _BOUNDED_ROWS)
    text, cells = _BoundedRegionCells(tmp_path, out)
    Cell = _WilsonCell
    assert cells["all runs"] == ["-", Cell(3, 6), Cell(3, 6)]
    assert cells["no stuck actuator"] == ["-", Cell(3, 4), Cell(1, 4)]
    assert cells["torque limits drawn"] == ["-", Cell(1, 3), Cell(2, 3)]
    assert cells["rate limited"] == ["-", Cell(1, 1), Cell(0, 1)]
    assert cells["no limit, no fault"] == ["-", Cell(1, 1), Cell(0, 1)]
    assert "(30) reached a torque limit" not in cells
    # The first row and the stuck one (10 (1 - 1e-10) N m is within 1e-9 of
    # its 10 N m limit).
    assert cells["its applied torque reached a limit"] == ["-", Cell(1, 2), Cell(1, 2)]
    assert "right coordinate: 1 of 2; reports in runs without one: 0." in text
    assert "horizon), 2 min wall on 2 workers, 1.5 s CPU per run." in text

    # Rerun, reusing four records, then all: the wall time is that run's, and
    # said so; the CPU time travels with each record.
    for reused, said in (
        (4, "2 min wall on 2 workers (4 runs reused from an earlier study), 1.5 s"),
        (6, "every run reused from an earlier study (no wall time measured), 1.5 s"),
    ):
        rows = [{**row, "reused": row["run_index"] < reused} for row in _BOUNDED_ROWS]
        shutil.rmtree(StudyFolder(out, BOUNDED_STUDY))
        _WriteStudy(out, BOUNDED_STUDY, rows)
        assert said in _BoundedRegionCells(tmp_path, out)[0]

    # A run that could not run is no result: left out, and counted.
    rows = [{**row, "status": "not_run" if row["run_index"] == 3 else "ok"}
            for row in _BOUNDED_ROWS]  # fmt: skip
    shutil.rmtree(StudyFolder(out, BOUNDED_STUDY))
    _WriteStudy(out, BOUNDED_STUDY, rows)
    text, cells = _BoundedRegionCells(tmp_path, out)
    assert cells["all runs"] == ["-", Cell(2, 5), Cell(3, 5)]
    assert "Left out: 1 runs that could not run" in text


def test_the_bounded_monte_carlo_region_reads_the_paper_rows_of_the_same_runs(
    tmp_path,
):
    """With the paper's controller's study of the same rows, its settled
    fractions stand beside the bounded ones and the group where (30) reached a
    limit is the bounded rows of the indices where the paper's row says so;
    rows of one index drawn from different inputs are refused by name."""
    import shutil

    from studies.beyond.bounded_study import (
        BOUNDED_STUDY,
        PAPER_STUDY,
        DifferentRowsError,
        StudyFolder,
    )

    # (30) reached a limit in runs 0, 1 and 4, settled in 2 and 3 only; its
    # outputs (CPU time, the plant file written once a run is built) differ.
    reached = {0, 1, 4}
    paper = [{**row, "settled": row["run_index"] in (2, 3),
              "saturation_reached": row["run_index"] in reached,
              "cpu_seconds": 7.0, "plant_model": "" if row["run_index"] == 1
              else row["plant_model"]}
             for row in _BOUNDED_ROWS]  # fmt: skip
    out = tmp_path / "out"
    _WriteStudy(out, BOUNDED_STUDY, _BOUNDED_ROWS)
    _WriteStudy(out, PAPER_STUDY, paper)
    text, cells = _BoundedRegionCells(tmp_path, out)
    Cell = _WilsonCell
    assert cells["all runs"] == [Cell(2, 6), Cell(3, 6), Cell(3, 6)]
    assert cells["(30) reached a torque limit"] == [Cell(0, 3), Cell(1, 3), Cell(2, 3)]
    assert cells["its applied torque reached a limit"] == [
        Cell(0, 2), Cell(1, 2), Cell(1, 2)]  # fmt: skip
    assert "The (30) column from `OUT/monte_carlo/seed1_sampled_robust_" in text

    # A run the paper's study could not run is left out of both columns.
    paper[2]["status"] = "not_run"
    shutil.rmtree(StudyFolder(out, PAPER_STUDY))
    _WriteStudy(out, PAPER_STUDY, paper)
    text, cells = _BoundedRegionCells(tmp_path, out)
    assert cells["all runs"] == [Cell(1, 5), Cell(2, 5), Cell(3, 5)]
    assert "Left out: 1 runs that could not run" in text

    for change, refused in (
        (lambda rows: rows[3].update(q0_0=0.2), r"run 3: q0_0 is '0.2' in the paper"),
        (lambda rows: rows.pop(4), r"indices .*\(missing: \[4\], extra: \[\]\)"),
    ):  # fmt: skip
        changed = [dict(row) for row in paper]
        change(changed)
        shutil.rmtree(StudyFolder(out, PAPER_STUDY))
        _WriteStudy(out, PAPER_STUDY, changed)
        with pytest.raises(DifferentRowsError, match=refused):
            _BoundedRegionCells(tmp_path, out)
