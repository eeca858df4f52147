"""Your own scenario from the command line: simulates a Scenario exactly as
written (its robot, initial state q0/v0, reference, disturbance, gains and
integration; --config FILE, --scenario NAME and --set KEY=VALUE as in the other
studies) with one or more controllers, e.g.

    python -m studies.run --config studies/paper.yaml --controller robust sliding_mode

(studies/paper.yaml lists every key: a copy of it, edited, is your robot.)
Writes one run per controller, <name>_<controller> (name: the config file's
stem, else the --scenario name, else "paper"), into OUT/runs/ with its
metrics.json entry, and, like the comparison study (Figures 4-7, Tables II and
III): figures/<name>_{position_tracking,velocity_tracking,control_torques}
(and <name>_lumped_disturbance with the robust controller), PNG and PDF, and
tables/<name>_{iae,itae} (CSV and Markdown). Planar and spatial robots alike
(e.g. a copy of a spatial run's scenario from its metrics.json entry).
"""

import functools
import re
from pathlib import Path

from diagrams.scenario import CONTROLLER_NAMES, Scenario, ScenarioError
from studies.engine.command_line import RunFromCommandLine
from studies.engine.common import RunStudy
from studies.engine.simulation import DEFAULT_OPTIONS, RunOptions
from studies.paper import comparison

__all__ = [
    "DEFAULT_NAME",
    "Controllers",
    "Figures",
    "Tables",
    "run",
    "EPILOG",
    "main",
]

#: The name of the runs of a scenario from neither a file nor a named scenario.
DEFAULT_NAME = "paper"


def Controllers(controllers) -> tuple[str, ...]:
    """`controllers` (names of CONTROLLER_NAMES, duplicates dropped) in their order;
    an unknown name raises a ValueError listing the valid ones."""
    controllers = tuple(dict.fromkeys(controllers))
    valid = ", ".join(CONTROLLER_NAMES)
    if not controllers:
        raise ValueError(f"no controller given; the controllers are {valid}")
    for controller in controllers:
        if controller not in CONTROLLER_NAMES:
            raise ValueError(
                f"unknown controller {controller!r}; the controllers are {valid}"
            )
    return controllers


def Figures(name: str) -> dict[str, tuple[str, str]]:
    """The comparison's figures (`comparison.FIGURES`) for the runs of `name`."""
    return {
        "position": (f"{name}_position_tracking", f"Position tracking ({name})"),
        "velocity": (f"{name}_velocity_tracking", f"Velocity tracking ({name})"),
        "torques": (f"{name}_control_torques", f"Control torques ({name})"),
        "disturbance": (
            f"{name}_lumped_disturbance",
            f"Actual lumped disturbance and its estimate (robust controller, {name})",
        ),
    }


def Tables(name: str) -> dict[str, tuple[str, str]]:
    """The comparison's tables (`comparison.TABLES`) for the runs of `name`."""
    return {"iae": (f"{name}_iae", "IAE"), "itae": (f"{name}_itae", "ITAE")}


def run(
    *,
    scenario: Scenario,
    out: Path,
    options: RunOptions = DEFAULT_OPTIONS,
    controllers=None,
    name: str = DEFAULT_NAME,
) -> dict[str, dict]:
    """Simulates `scenario` as it is with each of `controllers` (default: the
    scenario's own `controller`) as runs <name>_<controller>, and writes their
    figures and tables into `out`; each run is saved as soon as it ends."""
    if not re.fullmatch(r"[\w.-]+", name):
        raise ValueError(
            f"name={name!r} is not a file name of letters, digits, '_', '.' and '-'"
        )
    controllers = Controllers(
        (scenario.controller.name,) if controllers is None else controllers
    )
    own = scenario.controller
    if own != Scenario().controller and own.name not in controllers:
        # WithController would drop the scenario's own controller settings.
        raise ScenarioError(
            f"the scenario sets the controller {own.name!r} ({own}), which "
            f"--controller {' '.join(controllers)} would replace; add {own.name} to "
            "--controller or leave the scenario's controller out"
        )
    runs = {f"{name}_{controller}": controller for controller in controllers}
    return RunStudy(
        out,
        f"run_{name}",
        {
            run_name: scenario.WithController(controller)
            for run_name, controller in runs.items()
        },
        functools.partial(
            comparison.WriteFigures,
            controllers=runs,
            figures=Figures(name),
            velocity_desired="v_d",
        ),
        functools.partial(
            comparison.WriteTables, controllers=runs, tables=Tables(name)
        ),
        options=options,
    )


def _AddArguments(parser) -> None:
    parser.add_argument(
        "--controller",
        dest="controllers",
        nargs="+",
        choices=CONTROLLER_NAMES,
        default=None,
        metavar="NAME",
        help="the controllers to simulate the scenario with, one run each: "
        f"{', '.join(CONTROLLER_NAMES)} (default: the scenario's own controller)",
    )
    parser.add_argument(
        "--name",
        default=None,
        help="the runs' name, <NAME>_<controller> (default: the --config file's "
        f"stem, else the --scenario name, else {DEFAULT_NAME!r})",
    )


def _RunArguments(arguments) -> dict:
    name = arguments.name
    if name is None:
        name = (
            arguments.config.stem
            if arguments.config is not None
            else arguments.scenario or DEFAULT_NAME
        )
    return dict(controllers=arguments.controllers, name=name)


EPILOG = (
    "The scenario is --config FILE, then --scenario NAME, then each --set, over "
    "the defaults (the paper's), simulated as written: its q0, v0, reference and "
    "disturbance are kept; --controller replaces only its controller."
)


def main(argv=None):
    return RunFromCommandLine(
        run,
        __doc__,
        argv,
        add_arguments=_AddArguments,
        run_arguments=_RunArguments,
        epilog=EPILOG,
    )
