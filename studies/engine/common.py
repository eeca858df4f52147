"""What the studies share: running and saving a run (RunAndSave, which finds
a run of the same inputs already made), loading it, the observer's condition
line, and a study's runs, figures and tables in one call (RunStudy). Storage
guarantees are in studies.engine.run_store."""

import sys
import warnings
from pathlib import Path

import numpy as np

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop, SimulationResult
from diagrams.scenario import Scenario
from studies.engine import run_store, verification
from studies.engine.run_store import UpdateMetrics, Warn
from studies.engine.simulation import (
    DEFAULT_OPTIONS,
    DETAIL,
    MetricsRecord,
    ProgressReporter,
    RunArrays,
    RunOptions,
    RunStoppedError,
)

__all__ = [
    "Simulate",
    "LoadMetrics",
    "Identify",
    "RunAndSave",
    "Animate",
    "Verify",
    "LoadRun",
    "ReportReplacedFigures",
    "ReportExpected",
    "ObserverConditionLine",
    "WriteStudyOutputs",
    "RunStudy",
]


def Simulate(
    name: str, scenario: Scenario, *, options: RunOptions = DEFAULT_OPTIONS
) -> SimulationResult:
    if options.progress:
        print(
            f"{name}: simulating {scenario.duration:g} s", file=sys.stderr, flush=True
        )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = SimulateClosedLoop(
            MakeClosedLoop(scenario),
            monitor=ProgressReporter(
                name,
                scenario.duration,
                enabled=options.progress,
                max_wall=options.max_wall,
            ),
            detail=DETAIL,
        )
    # What the simulation warns about (e.g. a sustained violation of the
    # observer's condition; the brief ones are only recorded, and summarised by
    # ReportExpected) is said once, naming the run, whatever --quiet says.
    for warning in caught if options.warn else ():
        Warn(f"{name}: {warning.message}")
    return result


def LoadMetrics(out: Path) -> dict:
    return run_store.LoadMetrics(out)


def Identify(name: str, scenario: Scenario) -> run_store.RunIdentity:
    return run_store.Identify(name, scenario, detail=list(DETAIL))


def RunAndSave(
    out: Path, name: str, scenario: Scenario, *, options: RunOptions = DEFAULT_OPTIONS
) -> dict:
    """Simulates `scenario` as run `name` and writes its run file (arrays, record,
    scenario and hashes, atomically) and its metrics.json entry; returns the
    record. A complete run of the same inputs already in `out` is reused (e.g.
    case1_robust, shared by two studies). A run stopped by `options.max_wall` is
    kept, marked incomplete, and raises RunStoppedError."""
    identity = Identify(name, scenario)
    found = run_store.FindRun(out, identity)
    if found is not None:
        record, _ = found
        if options.progress:
            print(f"{name}: up to date in {out}", file=sys.stderr, flush=True)
        UpdateMetrics(out, {name: record})
        Verify(out, name, scenario, options)
        Animate(out, name, record, options)
        return record
    result = Simulate(name, scenario, options=options)
    record = {
        **MetricsRecord(result, scenario),
        "run": identity.Describe(),
        "run_file": str(run_store.RunPath(out, identity).relative_to(out)),
    }
    run_store.SaveRun(
        out, identity, RunArrays(result), record, complete=result.complete
    )
    if not result.complete:
        raise RunStoppedError(
            f"{name}: {result.stopped}; the partial run is kept in "
            f"{out / record['run_file']}"
        )
    UpdateMetrics(out, {name: record})
    if options.progress:
        print(
            f"{name}: {result.integrator['steps']} steps, "
            f"{result.wall_seconds:.2f} s wall",
            file=sys.stderr,
            flush=True,
        )
    Verify(out, name, scenario, options)
    Animate(out, name, record, options)
    return record


def Animate(out: Path, name: str, record: dict, options: RunOptions) -> None:
    """With options.animate, writes run `name`'s animation
    (studies.engine.animation); one that cannot be made (Meshcat does not
    start) is a warning, and the study goes on."""
    if not options.animate:
        return
    from studies.engine import animation  # the page maker loads Meshcat

    animation.AnimateRecords(out, {name: record}, progress=options.progress)


def Verify(out: Path, name: str, scenario: Scenario, options: RunOptions) -> None:
    """With options.verify, checks run `name` against brute force
    (studies.engine.verification) and records the result in out/verify.json; a
    deviation beyond the brute force's own error is a warning."""
    if options.verify is None:
        return
    if options.progress:
        print(f"{name}: --verify", file=sys.stderr, flush=True)
    result = verification.VerifyScenario(
        scenario, seconds=options.verify, progress=options.progress
    )
    verification.RecordVerification(out, name, result)
    message = f"{name}: {verification.Describe(result)}"
    if not result["consistent"]:
        Warn(message)
    elif options.progress:
        print(message, file=sys.stderr, flush=True)


def LoadRun(out: Path, record: dict) -> dict[str, np.ndarray]:
    """The arrays of the run that `record` (as RunAndSave returned it) describes;
    refuses a file that holds another run."""
    return run_store.LoadRun(out / record["run_file"], key=record["run"]["key"])


def ReportReplacedFigures(out: Path, study: str, records: dict[str, dict]) -> None:
    """Notes which runs `study`'s figures and tables in `out` are drawn from, and
    says so when they replace ones drawn from other runs (another configuration
    written into the same folder)."""
    keys = {name: record["run"]["key"] for name, record in records.items()}
    path = out / f".{study}.runs.json"
    previous = run_store.ReadJson(path)
    if previous is not None and previous != keys:
        Warn(
            f"the {study} figures and tables in {str(out)!r} were drawn from other "
            "runs; they now show this configuration's (the earlier runs stay in "
            f"{str(out / 'runs')!r})"
        )
    run_store.WriteAtomically(path, (run_store.Dumps(keys) + "\n").encode())


def ReportExpected(records: dict[str, dict], *, file=None) -> str | None:
    """Says `ObserverConditionLine(records)` on stderr (or `file`) and returns
    it; None (and nothing printed) if no run checks the condition."""
    line = ObserverConditionLine(records)
    if line is not None:
        print(line, file=sys.stderr if file is None else file, flush=True)
    return line


def ObserverConditionLine(records: dict[str, dict]) -> str | None:
    """One line on what the runs `records` (run name -> record) recorded about
    the observer's condition: the brief violations at the law's velocity-error
    crossings (expected, not warned about:
    `diagrams.analysis.ObserverViolationKind`) and which runs had sustained
    ones (warned about when they ran). None if no run checks the condition (no
    event-driven robust controller)."""
    checked = {
        name: record["observer_condition_violations"]
        for name, record in records.items()
        if "observer_condition_violations" in record
    }
    if not checked:
        return None
    brief = [
        v
        for violations in checked.values()
        for v in violations.values()
        if v["kind"] == "brief"
    ]
    runs_brief = sum(
        any(v["kind"] == "brief" for v in violations.values())
        for violations in checked.values()
    )
    sustained = [
        name
        for name, violations in checked.items()
        if any(v["kind"] == "sustained" for v in violations.values())
    ]
    runs = f"{len(checked)} run{'s' if len(checked) > 1 else ''}"
    line = f"observer's condition, checked in {runs}: "
    if brief:
        longest = max(v["longest_interval"] for v in brief)
        total = max(v["total_time"] for v in brief)
        line += (
            f"brief violations in {runs_brief} (intervals of at most "
            f"{longest * 1e3:.2g} ms, at most {total * 1e3:.2g} ms per "
            "coordinate) at the law's velocity-error crossings: expected"
            + ("" if sustained else ", the results unchanged")
            + " (observer_condition_violations in metrics.json)"
        )
    elif not sustained:
        line += "held throughout"
    if sustained:
        line += (
            f"{'; ' if brief else ''}sustained violations in {', '.join(sustained)}"
            " (see the warnings: the observer lost the disturbance there)"
        )
    return line


def WriteStudyOutputs(out: Path, study: str, records: dict[str, dict], *writers):
    """Under the output folder's figures lock, notes which runs `study`'s figures
    and tables are drawn from (`ReportReplacedFigures`), then calls each
    writer(out, records)."""
    with run_store.Locked(out, ".figures.lock"):
        ReportReplacedFigures(out, study, records)
        for write in writers:
            write(out, records)


def RunStudy(
    out: Path,
    study: str,
    runs: dict[str, Scenario],
    *writers,
    options: RunOptions = DEFAULT_OPTIONS,
) -> dict[str, dict]:
    """A study: simulates (or finds) each of `runs` (name -> scenario) in
    order, each saved as soon as it ends (`RunAndSave`), writes `study`'s
    figures and tables with `writers` (`WriteStudyOutputs`) and, with
    options.summary, ends with the observer's condition line
    (`ReportExpected`); returns the records by run name."""
    records = {
        name: RunAndSave(out, name, scenario, options=options)
        for name, scenario in runs.items()
    }
    WriteStudyOutputs(out, study, records, *writers)
    if options.summary:
        ReportExpected(records)
    return records
