"""The main job (python -m studies, studies.reproduce): every run of its four
studies simulated through the run engine, then the studies' figures, tables and
the summary."""

import json

import pytest

from diagrams.scenario import DumpScenario, Scenario
from studies import reproduce
from studies.beyond import spatial
from studies.engine.simulation import RunOptions
from studies.paper import comparison, fixed_time, sampled_data


def test_the_main_job_runs_each_study_run_once_with_the_studies_scenarios():
    scenario = Scenario()
    runs = reproduce.PaperRuns(scenario)
    expected = {}
    for study in (comparison, fixed_time, sampled_data, spatial):
        expected |= study.Runs(scenario)
    assert set(runs) == set(expected)
    # case1_robust is in both the comparison and the sampled-data study.
    assert len(runs) == 14
    for name, run_scenario in runs.items():
        assert DumpScenario(run_scenario) == DumpScenario(expected[name])
    # The spatial runs (the slowest) are handed to the workers first.
    assert list(runs)[0].startswith("spatial_")


@pytest.mark.slow
def test_the_main_job_writes_the_studies_outputs_and_a_summary(tmp_path, capsys):
    scenario = Scenario(duration=0.05)
    options = RunOptions(progress=False)
    records = reproduce.run(scenario=scenario, out=tmp_path, options=options, workers=2)
    assert set(records) == set(reproduce.PaperRuns(scenario))
    for path in reproduce.MAIN_TABLES + reproduce.MAIN_FIGURES:
        assert (tmp_path / path).is_file(), path
    summary = json.loads((tmp_path / "summary.json").read_text())
    rows = {row[0]: row for row in summary["rows"]}
    assert set(rows) == set(records)
    for name, record in records.items():
        assert rows[name][1] == max(record["final_abs_q_error"])
        assert rows[name][4] == max(record["max_abs_tau"])
    printed = capsys.readouterr().out
    assert printed == (tmp_path / "summary.md").read_text()
    assert "| case1_robust |" in printed and "tables/table2_iae.md" in printed
    # The observer's condition is said once, for every run that checks it.
    assert printed.count("Observer's condition, checked in 6 runs") == 1


def test_a_run_that_fails_is_named_and_the_others_are_kept(tmp_path):
    options = RunOptions(progress=False, max_wall=1e-9)
    with pytest.raises(RuntimeError, match=r"14 run\(s\) failed.*case1_robust"):
        reproduce.run(
            scenario=Scenario(duration=0.05), out=tmp_path, options=options, workers=1
        )
    # Each stopped run kept what it computed, and the summary was written.
    assert len(list((tmp_path / "runs").glob("case1_robust-*.npz"))) == 1
    assert (tmp_path / "summary.md").is_file()
