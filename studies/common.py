"""What the study scripts share: the command line, running and saving a run,
the metrics index. Storage guarantees are in studies.run_store."""

import argparse
import contextlib
import dataclasses
import json
import math
import sys
import time
import traceback
import warnings
from pathlib import Path

import numpy as np
import yaml
from pydrake.systems.framework import EventStatus

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop, SimulationResult
from diagrams.scenario import (
    PAPER_CASES,
    DumpScenario,
    LoadScenario,
    OverrideScenario,
    Scenario,
    ScenarioError,
)
from studies import run_store
from studies.command_line import StudyParser
from studies.run_engine import FormatSeconds
from studies.run_store import Jsonable, PrepareOutputFolder, UpdateMetrics, Warn
from systems.arguments import IsFinitePositive

__all__ = [
    "Jsonable",
    "PrepareOutputFolder",
    "UpdateMetrics",
    "DEFAULT_OUT",
    "SCENARIOS_YAML",
    "RUN_ARRAYS",
    "DETAIL",
    "RunOptions",
    "DEFAULT_OPTIONS",
    "RunStoppedError",
    "NamedScenarios",
    "LoadNamedScenario",
    "ParseOverride",
    "Overrides",
    "AddScenarioArguments",
    "STUDY_EPILOG",
    "ParseArguments",
    "RunFromCommandLine",
    "CommandLineErrors",
    "LoadStudyScenario",
    "ScenarioLabel",
    "CaseScenario",
    "ProgressReporter",
    "Simulate",
    "RunArrays",
    "MetricsRecord",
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
]

#: Where the studies write unless told otherwise (git ignores it).
DEFAULT_OUT = Path("output")

#: The named scenarios: name -> Scenario overrides (LoadNamedScenario).
SCENARIOS_YAML = Path(__file__).parent / "scenarios.yaml"

#: npz array name -> logged signal name.
RUN_ARRAYS = {
    "q": "q",
    "v": "v",
    "tau": "tau",
    "delta": "delta",
    "delta_hat": "deltahat",
    "q_d": "q_d",
    "v_d": "v_d",
    "d": "d",
    "observer_sliding": "observer_sliding",
    "arrived": "arrived",
    "base_pose": "base_pose",
}

#: The first DETAIL[0] s of every study run (the observer's transient) are
#: integrated with steps of at most DETAIL[1] s (or the scenario's max_step_size,
#: if smaller), so that the figures resolve it.
DETAIL = (0.3, 1e-3)


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How a study runs its simulations (not part of any result)."""

    progress: bool = True
    #: Wall-clock seconds a single run may take; None: no limit.
    max_wall: float | None = None
    #: Seconds of each run to check against brute force (studies.verify); None:
    #: no check.
    verify: float | None = None
    #: Print what a simulation warns about (it is recorded in its metrics
    #: either way).
    warn: bool = True
    #: Write each run's Meshcat animation, OUT/animations/<run>.html
    #: (studies.animate).
    animate: bool = False
    #: End the study with its one-line summary of the observer's condition
    #: (ReportExpected); the main job says it once for all its studies.
    summary: bool = True

    def __post_init__(self):
        for name in ("max_wall", "verify"):
            value = getattr(self, name)
            if value is not None and not IsFinitePositive(value):
                raise ValueError(f"{name}={value!r} must be a number of seconds > 0")


#: Progress on stderr, no wall-clock limit.
DEFAULT_OPTIONS = RunOptions()


class RunStoppedError(RuntimeError):
    """A run hit its wall-clock limit; what it computed was kept."""


def NamedScenarios() -> dict[str, dict]:
    """The named scenarios of studies/scenarios.yaml: name -> the Scenario
    overrides it applies (a nested mapping of Scenario keys)."""
    text = SCENARIOS_YAML.read_text(encoding="utf-8")
    # The scenario module's loader refuses a name (or key) given twice.
    from diagrams.scenario import _UniqueKeyLoader

    names = yaml.load(text, Loader=_UniqueKeyLoader)
    if not isinstance(names, dict) or not all(
        isinstance(value, dict) for value in names.values()
    ):
        raise ScenarioError(
            f"{SCENARIOS_YAML}: not a mapping of names to mappings of Scenario keys"
        )
    return names


def LoadNamedScenario(name: str, *, base: Scenario | None = None) -> Scenario:
    """The named scenario `name` of studies/scenarios.yaml: its overrides applied
    to `base` (default: the defaults, which are the paper's), validated as a
    YAML file is. An unknown name raises a ScenarioError listing the names."""
    names = NamedScenarios()
    if name not in names:
        raise ScenarioError(
            f"unknown scenario {name!r}; the named scenarios ({SCENARIOS_YAML.name}) "
            f"are {', '.join(names)}"
        )
    try:
        return OverrideScenario(Scenario() if base is None else base, names[name])
    except ScenarioError as error:
        raise ScenarioError(f"scenario {name!r}: {error}") from error


def ParseOverride(text: str) -> tuple[tuple[str, ...], object]:
    """KEY=VALUE, as --set takes it: a dotted key path (observer.mu2) and a YAML
    value (30, 1e-6, [0.1, 0.2, 0.3], {mu1: 18, mu2: 30}, sampled_data)."""
    key, equals, value = text.partition("=")
    keys = tuple(part.strip() for part in key.split("."))
    if not equals or not all(keys) or keys[0].startswith("_"):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not KEY=VALUE with a dotted Scenario key "
            "(e.g. observer.mu2=30)"
        )
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError as error:
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise argparse.ArgumentTypeError(
            f"{key}: {value!r} is not a YAML value ({problem})"
        ) from None
    return keys, parsed


def Overrides(overrides) -> dict:
    """The nested mapping of Scenario keys that `overrides` ((keys, value) pairs,
    as ParseOverride returns them) set; a later one wins."""
    nested = {}
    for keys, value in overrides:
        level = nested
        for key in keys[:-1]:
            if not isinstance(level.get(key), dict):
                level[key] = {}
            level = level[key]
        level[keys[-1]] = value
    return nested


def AddScenarioArguments(parser: argparse.ArgumentParser) -> None:
    """--config FILE, --scenario NAME and --set KEY=VALUE (LoadStudyScenario)."""
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="a Scenario YAML file (studies/paper.yaml lists every key); its "
        "values replace the defaults (default: none; the defaults reproduce the "
        "paper)",
    )
    parser.add_argument(
        "--scenario",
        default=None,
        metavar="NAME",
        help="a named scenario of studies/scenarios.yaml ("
        + ", ".join(NamedScenarios())
        + "), applied to the defaults or, with --config, to the file's scenario "
        "(default: none)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        type=ParseOverride,
        default=[],
        metavar="KEY=VALUE",
        help="override one Scenario value, applied last (after --config and "
        "--scenario); KEY is dotted, VALUE is YAML, e.g. --set observer.mu2=30 "
        "--set simulator_config.accuracy=1e-6 --set q0=[0.1,0.2,0.3]; repeatable "
        "(default: none)",
    )


#: The epilog of the studies that set controller, q0 and v0 per run.
STUDY_EPILOG = (
    "The scenario is --config FILE, then --scenario NAME, then each --set, over "
    "the defaults (the paper's); the studies then set controller, q0 and v0 per "
    "run (their cases), so --scenario case2 or --set q0=... changes nothing in "
    "them (python -m studies.run simulates a scenario as written)."
)


def ParseArguments(
    description: str, argv=None, *, add_arguments=None, epilog: str = STUDY_EPILOG
) -> argparse.Namespace:
    """A study's command line: --out, the scenario (AddScenarioArguments),
    --duration, --max-wall, --verify, --animate, --quiet, --debug, and what
    `add_arguments(parser)` adds."""
    parser = StudyParser(description, epilog=epilog)
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
        help="output folder: runs/, metrics.json, figures/, tables/",
    )  # fmt: skip
    AddScenarioArguments(parser)
    if add_arguments is not None:
        add_arguments(parser)
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="SECONDS",
        help="simulated seconds per run (default: the scenario's, 30 s)",
    )
    parser.add_argument(
        "--max-wall",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop a run that takes longer than this wall-clock time, keeping "
        "what it computed (marked incomplete; a rerun simulates it again) "
        "(default: no limit)",
    )
    parser.add_argument(
        "--verify",
        type=float,
        nargs="?",
        const=1.0,
        default=None,
        metavar="SECONDS",
        help="check the first SECONDS (1 if not given) of every run against a "
        "brute-force integration of the raw equations (python -m studies.verify); "
        "results in OUT/verify.json (default: no check)",
    )
    parser.add_argument(
        "--animate",
        action="store_true",
        help="write each run's Meshcat animation, a self-contained HTML page, to "
        "OUT/animations/<run>.html (python -m studies.animate) (default: none)",
    )
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="do not report progress on stderr (default: progress per tenth of "
        "each run, with the wall time left)",
    )
    parser.add_argument(
        "--debug",
        action="store_true",
        help="show the full traceback of an error (default: a one-line error)",
    )
    arguments = parser.parse_args(argv)
    if arguments.duration is not None and not (
        math.isfinite(arguments.duration) and arguments.duration > 0
    ):
        parser.error(f"--duration {arguments.duration} must be a finite number > 0")
    for flag, value in (("--max-wall", arguments.max_wall),
                        ("--verify", arguments.verify)):  # fmt: skip
        if value is not None and not (math.isfinite(value) and value > 0):
            parser.error(f"{flag} {value} must be a finite number > 0")
    return arguments


def RunFromCommandLine(
    run,
    description: str,
    argv=None,
    *,
    add_arguments=None,
    run_arguments=None,
    epilog: str = STUDY_EPILOG,
):
    """A study's main(): parses --out, --config, --scenario, --set, --duration,
    --max-wall, --quiet, --debug (and what `add_arguments(parser)` adds) and
    calls `run(scenario=..., out=..., options=..., **run_arguments(arguments))`;
    returns what `run` returns. An error is one line on stderr (exit status 1;
    3 for a run stopped by --max-wall) unless --debug asks for the traceback."""
    arguments = ParseArguments(
        description, argv, add_arguments=add_arguments, epilog=epilog
    )
    with CommandLineErrors(
        debug=arguments.debug,
        interrupted="interrupted; the runs that ended are kept",
        status=lambda error: 3 if isinstance(error, RunStoppedError) else 1,
    ):
        scenario = LoadStudyScenario(
            arguments.config,
            arguments.duration,
            scenario=arguments.scenario,
            overrides=arguments.overrides,
        )
        out = PrepareOutputFolder(arguments.out)
        options = RunOptions(
            progress=not arguments.quiet,
            max_wall=arguments.max_wall,
            verify=arguments.verify,
            animate=arguments.animate,
        )
        extra = {} if run_arguments is None else run_arguments(arguments)
        return run(scenario=scenario, out=out, options=options, **extra)


@contextlib.contextmanager
def CommandLineErrors(*, debug: bool, interrupted: str | None = None, status=None):
    """A study script's error handling: an exception is one line on stderr
    ("error: ...", or its traceback with `debug`) and exit status
    `status(error)` (default 1); with `interrupted`, Ctrl-C prints that message
    and exits with status 130 (without it, Ctrl-C propagates)."""
    try:
        yield
    except KeyboardInterrupt:
        if interrupted is None:
            raise
        print(interrupted, file=sys.stderr)
        raise SystemExit(130) from None
    except Exception as error:
        if debug:
            traceback.print_exc()
        else:
            print(f"error: {error}", file=sys.stderr)
        raise SystemExit(1 if status is None else status(error)) from None


def LoadStudyScenario(
    config: Path | None,
    duration: float | None,
    *,
    scenario: str | None = None,
    overrides=(),
) -> Scenario:
    """The base scenario of a study: the defaults (the paper's) <- the file
    `config` <- the named scenario `scenario` <- `overrides` ((keys, value) pairs
    of --set) <- `duration`, each validated as a YAML file is."""
    base = Scenario() if config is None else LoadScenario(filename=str(config))
    if scenario is not None:
        base = LoadNamedScenario(scenario, base=base)
    if overrides:
        try:
            base = OverrideScenario(base, Overrides(overrides))
        except ScenarioError as error:
            raise ScenarioError(f"--set: {error}") from error
    scenario = base
    if duration is not None:
        scenario = dataclasses.replace(scenario, duration=duration)
    return scenario


def ScenarioLabel(arguments: argparse.Namespace) -> str:
    """How a command line chose its scenario ("default" for the defaults)."""
    parts = [] if arguments.config is None else [str(arguments.config)]
    if arguments.scenario is not None:
        parts.append(f"--scenario {arguments.scenario}")
    for keys, value in arguments.overrides:
        parts.append(f"--set {'.'.join(keys)}={json.dumps(value, default=str)}")
    # A bare file name stays what verify.json called it before.
    return " ".join(parts) or "default"


def CaseScenario(base: Scenario, case: str, controller: str) -> Scenario:
    q0, v0 = PAPER_CASES[case]
    return dataclasses.replace(
        base.WithController(controller), q0=list(q0), v0=list(v0)
    )


class ProgressReporter:
    """A Simulator monitor: reports each tenth of the horizon (and, on a slow run,
    after its first second and then every `interval` wall seconds) on stderr with
    an estimate of the wall time left, and stops the simulation once it has taken
    `max_wall` seconds."""

    def __init__(
        self,
        name: str,
        duration: float,
        *,
        enabled: bool = True,
        max_wall: float | None = None,
        interval: float = 10.0,
    ):
        self._name, self._duration, self._enabled = name, duration, enabled
        self._max_wall, self._interval = max_wall, interval
        self._next = 0.1
        self._start = self._last = None

    def __call__(self, context):
        now = time.perf_counter()
        if self._start is None:
            # The first slow-run report comes after one second.
            self._start, self._last = now, now + 1.0 - self._interval
        t = context.get_time()
        elapsed = now - self._start
        if self._enabled and (
            t >= self._next * self._duration or now - self._last >= self._interval
        ):
            left = elapsed * (self._duration - t) / t if t > 0 else math.inf
            print(
                f"  {self._name}: t = {t:6.2f} / {self._duration:g} s, "
                f"{elapsed:.1f} s wall, about {FormatSeconds(left)} left",
                file=sys.stderr,
                flush=True,
            )
            self._last = now
            while self._next * self._duration <= t:
                self._next += 0.1
        if self._max_wall is not None and elapsed > self._max_wall:
            return EventStatus.ReachedTermination(
                None,
                f"stopped at t = {t:g} s of {self._duration:g} s after "
                f"{elapsed:.1f} s wall (--max-wall {self._max_wall:g})",
            )
        return EventStatus.Succeeded()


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


def RunArrays(result: SimulationResult) -> dict[str, np.ndarray]:
    """t (N,), the integrator's step times, and (N, n) arrays in reduced
    coordinates, SI units; delta_hat is NaN for controllers without an observer."""
    arrays = {"t": result.t}
    for key, signal in RUN_ARRAYS.items():
        if signal in result.signals:
            arrays[key] = result.signals[signal]
    if "delta_hat" not in arrays:
        arrays["delta_hat"] = np.full_like(result.signals["q"], np.nan)
    return arrays


def MetricsRecord(result: SimulationResult, scenario: Scenario) -> dict:
    """The metrics of one run, with its integrator statistics, wall time, the
    scenario that made it and whether it ran to the end."""
    return {
        **result.metrics,
        "integrator": dict(result.integrator),
        "wall_seconds": result.wall_seconds,
        "complete": result.complete,
        "stopped": result.stopped,
        "scenario": DumpScenario(scenario),
    }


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
    """With options.animate, writes run `name`'s animation (studies.animate);
    one that cannot be made (Meshcat does not start) is a warning, and the
    study goes on."""
    if not options.animate:
        return
    from studies import animate  # animate's page maker loads Meshcat

    animate.AnimateRecords(out, {name: record}, progress=options.progress)


def Verify(out: Path, name: str, scenario: Scenario, options: RunOptions) -> None:
    """With options.verify, checks run `name` against brute force (studies.verify)
    and records the result in out/verify.json; a deviation beyond the brute
    force's own error is a warning."""
    if options.verify is None:
        return
    from studies import verify  # verify builds on this module

    result = verify.VerifyScenario(scenario, seconds=options.verify)
    verify.RecordVerification(out, name, result)
    message = f"{name}: {verify.Describe(result)}"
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
