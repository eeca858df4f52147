"""Checks a scenario's integration against brute force: reruns its first seconds
with the raw right-hand side (the printed equations, sgn evaluated directly:
`RobustFixedTimeController` for the controller robust or robust_continuous) at
fixed steps, and reports the largest deviation of q and v from the scenario's
own integration.

A fixed-step integration of the discontinuous observer is only first-order
accurate (its error halves with the step), so the brute force runs at steps h,
2h and 4h: Richardson extrapolation of the first two (2 x(h) - x(2h)) is the
reference, and the same extrapolation from 2h and 4h estimates the reference's
own error, below which a deviation means nothing.

Writes verify.json into the output folder (one entry per scenario checked).
"""

import sys
import time
from pathlib import Path

from studies.engine.command_line import (
    DEFAULT_OUT,
    AddQuietAndDebugArguments,
    AddScenarioArguments,
    CommandLineErrors,
    ScenarioLabel,
    StudyParser,
)
from studies.engine.run_store import PrepareOutputFolder
from studies.engine.scenarios import LoadStudyScenario
from studies.engine.verification import (
    SECONDS,
    STEP,
    Describe,
    RecordVerification,
    VerifyScenario,
)

__all__ = ["main"]


def main(argv=None):
    parser = StudyParser(__doc__)
    AddScenarioArguments(parser)
    parser.add_argument(
        "--seconds",
        type=float,
        default=SECONDS,
        metavar="SECONDS",
        help="simulated seconds checked, from the start",
    )
    parser.add_argument(
        "--step", type=float, default=STEP, metavar="SECONDS",
        help="the brute force's finest fixed step h (it also runs 2h and 4h)",
    )  # fmt: skip
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
        help="output folder: the result is added to DIR/verify.json",
    )  # fmt: skip
    AddQuietAndDebugArguments(parser, progress="each phase and the wall time left")
    arguments = parser.parse_args(argv)
    with CommandLineErrors(debug=arguments.debug):
        scenario = LoadStudyScenario(
            arguments.config,
            None,
            scenario=arguments.scenario,
            overrides=arguments.overrides,
        )
        out = PrepareOutputFolder(arguments.out)
        start = time.perf_counter()
        result = VerifyScenario(
            scenario,
            seconds=arguments.seconds,
            step=arguments.step,
            progress=not arguments.quiet,
        )
        RecordVerification(out, ScenarioLabel(arguments), result)
    if not arguments.quiet:
        print(
            f"verify: {time.perf_counter() - start:.1f} s wall",
            file=sys.stderr,
            flush=True,
        )
    print(Describe(result))
    return result
