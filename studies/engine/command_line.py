"""The study scripts' command line: argument parsers named after the command
that runs them (python -m studies.<name>), every option's help ending with its
default; the scenario's options (--config, --scenario, --set), --workers, the
options every study shares and its main() (RunFromCommandLine), and the one-line
error of a failed command (CommandLineErrors)."""

import argparse
import contextlib
import json
import math
import sys
import textwrap
import traceback
from pathlib import Path

import yaml

from studies.engine.run_store import PrepareOutputFolder
from studies.engine.scenarios import FixedSettings, LoadStudyScenario, NamedScenarios
from studies.engine.simulation import RunOptions, RunStoppedError

__all__ = [
    "StudyProg",
    "HelpFormatter",
    "StudyParser",
    "AddQuietAndDebugArguments",
    "AddDebugArgument",
    "DEFAULT_OUT",
    "Workers",
    "ParseOverride",
    "AddScenarioArguments",
    "STUDY_EPILOG",
    "StudyEpilog",
    "SET_EXAMPLES",
    "ParseArguments",
    "RunFromCommandLine",
    "CommandLineErrors",
    "ScenarioLabel",
]

#: Where the studies write unless told otherwise (git ignores it).
DEFAULT_OUT = Path("output")


def StudyProg(argv0: str | None = None) -> str | None:
    """The command that runs the script `argv0` (default sys.argv[0]): "python
    -m studies" for studies/__main__.py, "python -m studies.<name>" for
    studies/<name>.py, "python -m studies.<package>[.<name>]" for a script (or
    a package's __main__.py) in a subpackage; None (argparse's own name) for
    anything else."""
    path = Path(sys.argv[0] if argv0 is None else argv0)
    folders = path.parent.parts
    if "studies" not in folders or path.suffix != ".py":
        return None
    package = folders[len(folders) - 1 - folders[::-1].index("studies") :]
    module = [*package, *([] if path.stem == "__main__" else [path.stem])]
    return "python -m " + ".".join(module)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the description's lines (a study's docstring) and ends each
    option's help with its default, "(default: VALUE)", unless the help
    already says it (names "default"); a flag's default is "off". An
    option whose default is None must say in its help what leaving it out does
    (the tests check that every study option's help names its default)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if (
            "default" in text
            or not action.option_strings
            or action.default is argparse.SUPPRESS
        ):
            return text
        if action.nargs == 0:
            return f"{text} (default: off)"
        if action.default is None:
            return text
        return f"{text} (default: %(default)s)"


def StudyParser(description: str | None, **options) -> argparse.ArgumentParser:
    """An ArgumentParser named for its command (`StudyProg`) that names each
    option's default (`HelpFormatter`) and keeps the description's lines (the
    epilog is wrapped); `options` go to ArgumentParser."""
    if options.get("epilog"):
        options["epilog"] = textwrap.fill(options["epilog"], width=79)
    options.setdefault("prog", StudyProg())
    options.setdefault("formatter_class", HelpFormatter)
    return argparse.ArgumentParser(description=description, **options)


def Workers(text: str) -> int:
    """--workers N, as argparse's type: N processes, an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer >= 1")
    return value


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


#: The --set examples of a study's help: settings every study honours.
SET_EXAMPLES = ("observer.mu2=30", "simulator_config.accuracy=1e-6")


def AddScenarioArguments(
    parser: argparse.ArgumentParser, *, set_examples: tuple[str, ...] = SET_EXAMPLES
) -> None:
    """--config FILE, --scenario NAME and --set KEY=VALUE (LoadStudyScenario);
    the help of --set shows `set_examples` (each one the study honours: the
    tests run every example through the study's checks)."""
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
        "--scenario); KEY is dotted, VALUE is YAML, e.g. "
        + " ".join(f"--set {example}" for example in set_examples)
        + "; repeatable (default: none)",
    )


#: How a study's scenario is built, the start of its epilog.
STUDY_EPILOG = (
    "The scenario is --config FILE, then --scenario NAME, then each --set, over "
    "the defaults (the paper's)."
)


def StudyEpilog(fixed: FixedSettings | None) -> str:
    """A study's epilog: STUDY_EPILOG and the fields the study sets itself
    (`fixed`), whose settings it refuses."""
    if fixed is None or not fixed.fields:
        return STUDY_EPILOG
    kept = (
        f" (a setting of the controller is kept for the controllers it runs: "
        f"{', '.join(fixed.controllers)})"
        if "controller" in fixed.fields
        else ""
    )
    return (
        f"{STUDY_EPILOG} This study sets {', '.join(fixed.fields)} itself in every "
        f"run, so a --config, --scenario or --set that changes them is refused"
        f"{kept}; to simulate such a setting use {fixed.instead}."
    )


def AddQuietAndDebugArguments(parser: argparse.ArgumentParser, *, progress: str):
    """--quiet (no progress on stderr; `progress` says what is reported
    otherwise) and --debug (`AddDebugArgument`)."""
    parser.add_argument(
        "--quiet",
        action="store_true",
        help=f"do not report progress on stderr (default: {progress})",
    )
    AddDebugArgument(parser)


def AddDebugArgument(parser: argparse.ArgumentParser) -> None:
    """--debug: a full traceback instead of a one-line error."""
    parser.add_argument(
        "--debug",
        action="store_true",
        help="show the full traceback of an error (default: a one-line error)",
    )


def _AddRunCheckArguments(parser: argparse.ArgumentParser) -> None:
    """--verify and --animate: what a study can do with each run it keeps."""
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


def ParseArguments(
    description: str,
    argv=None,
    *,
    add_arguments=None,
    epilog: str = STUDY_EPILOG,
    run_checks: bool = True,
    set_examples: tuple[str, ...] = SET_EXAMPLES,
) -> argparse.Namespace:
    """A study's command line: --out, the scenario (AddScenarioArguments,
    with `set_examples`), --duration, --max-wall, --verify and --animate
    (unless `run_checks` is False: a study whose runs keep only their metrics),
    --quiet, --debug, and what `add_arguments(parser)` adds."""
    parser = StudyParser(description, epilog=epilog)
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
        help="output folder: runs/, metrics.json, figures/, tables/",
    )  # fmt: skip
    AddScenarioArguments(parser, set_examples=set_examples)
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
    if run_checks:
        _AddRunCheckArguments(parser)
    AddQuietAndDebugArguments(
        parser, progress="progress per tenth of each run, with the wall time left"
    )
    arguments = parser.parse_args(argv)
    if arguments.duration is not None and not (
        math.isfinite(arguments.duration) and arguments.duration > 0
    ):
        parser.error(f"--duration {arguments.duration} must be a finite number > 0")
    if not run_checks:
        arguments.verify, arguments.animate = None, False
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
    epilog: str | None = "",
    run_checks: bool = True,
    fixed=None,
    set_examples: tuple[str, ...] = SET_EXAMPLES,
):
    """A study's main(): parses --out, --config, --scenario, --set, --duration,
    --max-wall, --verify and --animate (with `run_checks`), --quiet, --debug
    (and what `add_arguments(parser)` adds) and
    calls `run(scenario=..., out=..., options=..., **run_arguments(arguments))`;
    returns what `run` returns. The fields the study sets itself (`fixed`, a
    FixedSettings or a function of the parsed arguments that returns one) are
    refused in the scenario's settings (LoadStudyScenario) and named in the
    epilog (StudyEpilog, unless `epilog` is given or `fixed` is a function).
    An error is one line on stderr (exit status 1; 3 for a run stopped by
    --max-wall; 130 for Ctrl-C) unless --debug asks for the traceback."""
    arguments = ParseArguments(
        description,
        argv,
        add_arguments=add_arguments,
        epilog=StudyEpilog(None if callable(fixed) else fixed)
        if epilog == ""
        else epilog,
        run_checks=run_checks,
        set_examples=set_examples,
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
            fixed=fixed(arguments) if callable(fixed) else fixed,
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
def CommandLineErrors(*, debug: bool, interrupted: str = "interrupted", status=None):
    """A study script's error handling: an exception is one line on stderr
    ("error: ...", or its traceback with `debug`) and exit status
    `status(error)` (default 1); Ctrl-C prints `interrupted` (after the
    traceback with `debug`) and exits with status 130."""
    try:
        yield
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print(interrupted, file=sys.stderr)
        raise SystemExit(130) from None
    except Exception as error:
        if debug:
            traceback.print_exc()
        else:
            print(f"error: {error}", file=sys.stderr)
        raise SystemExit(1 if status is None else status(error)) from None


def ScenarioLabel(arguments: argparse.Namespace) -> str:
    """How a command line chose its scenario ("default" for the defaults)."""
    parts = [] if arguments.config is None else [str(arguments.config)]
    if arguments.scenario is not None:
        parts.append(f"--scenario {arguments.scenario}")
    for keys, value in arguments.overrides:
        parts.append(f"--set {'.'.join(keys)}={json.dumps(value, default=str)}")
    # A bare file name stays what verify.json called it before.
    return " ".join(parts) or "default"
