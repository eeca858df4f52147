"""The region of attraction of the bounded robust law with a constant level A
(docs/region_of_attraction.md): computes, for the torque limits L (default
case 1's lowest Monte Carlo limits, [40, 30, 15] N m), the largest level that
keeps the law unscaled for a velocity bound, the design level whose region
contains case 1's initial error, and the region of initial errors; then
simulates the planar benchmark from errors inside it (fixed level A) and from
case 1's error scaled (fixed level, adaptive level, (30) without limits),
measuring the settling time against what the argument gives. Writes
OUT/region_of_attraction/summary.md, summary.json and figures/ (about 75 s on
one core; the runs are kept and reused, so a rerun resumes).
"""

import dataclasses
from pathlib import Path

from studies.beyond.region_of_attraction.study import (
    DEFAULT_OUT,
    QUICK,
    RegionOptions,
    run,
)
from studies.engine.command_line import (
    AddQuietAndDebugArguments,
    CommandLineErrors,
    StudyParser,
    Workers,
)

__all__ = ["main"]


def main(argv=None):
    parser = StudyParser(__doc__)
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
        help="output folder (default output/): the study writes "
        "OUT/region_of_attraction",
    )  # fmt: skip
    parser.add_argument(
        "--limits", type=float, nargs=3, default=None, metavar="L",
        help="torque limits (N m) per coordinate (default: 40 30 15)",
    )  # fmt: skip
    parser.add_argument(
        "--quick", action="store_true",
        help="a coarse grid and one short run per controller (seconds) "
        "(default: the full study)",
    )  # fmt: skip
    parser.add_argument(
        "--workers", type=Workers, default=1,
        help="worker processes (default: 1)",
    )  # fmt: skip
    AddQuietAndDebugArguments(parser, progress="progress")
    arguments = parser.parse_args(argv)
    options = QUICK if arguments.quick else RegionOptions()
    if arguments.limits is not None:
        options = dataclasses.replace(options, limits=tuple(arguments.limits))
    with CommandLineErrors(
        debug=arguments.debug,
        interrupted="interrupted; the runs that ended are kept (a rerun resumes)",
    ):
        summary = run(
            out=arguments.out,
            options=options,
            workers=arguments.workers,
            progress=not arguments.quiet,
        )
        region = summary["region"]
        print(
            f"level A = {region['level']:.6f} rad/s^2, vbar = {region['vbar']:.5f} "
            f"rad/s (largest {region['vbar_max']:.5f}), case 1's scale inside "
            f"{region['case1_scale']:.4f}"
        )
        print(f"wrote {arguments.out / 'region_of_attraction' / 'summary.md'}")
    return summary
