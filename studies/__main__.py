"""Reproduces Section 4 of Yao (2022): the comparison (Figures 4-7, Tables II and
III), the fixed-time tests (Figures 8-10, settling times), the convergence study
that shows the figures are numerically converged, the sampled-data variant
of the robust controller, and beyond the paper the spatial benchmark (a 7-joint
arm on a satellite, free-flying and free-floating, python -m studies.spatial).
Everything goes into the output folder (default: output/)."""

import sys
import time

from studies import comparison, convergence, fixed_time, sampled_data, spatial
from studies.common import DEFAULT_OPTIONS, RunFromCommandLine, RunOptions


def run(*, scenario, out, options: RunOptions = DEFAULT_OPTIONS) -> dict[str, float]:
    """Runs the five studies; returns the wall time of each."""
    walls = {}
    for name, study in (("comparison", comparison), ("fixed_time", fixed_time),
                        ("sampled_data", sampled_data), ("spatial", spatial),
                        ("convergence", convergence)):  # fmt: skip
        start = time.perf_counter()
        study.run(scenario=scenario, out=out, options=options)
        walls[name] = time.perf_counter() - start
        print(f"{name}: {walls[name]:.1f} s wall", file=sys.stderr, flush=True)
    return walls


def main():
    RunFromCommandLine(run, __doc__)


if __name__ == "__main__":
    main()
