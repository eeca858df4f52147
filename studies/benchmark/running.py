"""The benchmark's run: the yardstick, then the sections of
BENCHMARK_SECTIONS (or one of them), every time also in yardsticks, the report
printed, and benchmark.json and the report written."""

import contextlib
import dataclasses
import io
import json
import subprocess
import sys
from pathlib import Path

from diagrams.scenario import Scenario
from studies.benchmark.sections import (
    BENCHMARK_SECTIONS,
    SECTIONS,
    BenchmarkSettings,
    Print,
)
from studies.benchmark.yardstick import Measure
from studies.engine.run_store import Jsonable, WriteAtomically

__all__ = ["InYardsticks", "MeasureYardstick", "run"]


def InYardsticks(summary, unit: float | None):
    """Adds, next to every wall time in `summary` (keys "wall_seconds",
    "*simulation*seconds" and "*wall*seconds"), the
    same time in yardsticks (key with "yardsticks" for "seconds"; None without a
    yardstick). The yardstick's own record is left alone."""
    if isinstance(summary, dict):
        for key in list(summary):
            value = summary[key]
            if key == "yardstick":
                continue
            if (
                isinstance(key, str)
                and key.endswith("seconds")
                and ("wall" in key or "simulation" in key)
            ):
                if isinstance(value, int | float):
                    summary[key.removesuffix("seconds") + "yardsticks"] = (
                        None if unit is None else value / unit
                    )
            else:
                InYardsticks(value, unit)
    elif isinstance(summary, list):
        for item in summary:
            InYardsticks(item, unit)
    return summary


def MeasureYardstick(*, steps: int | None, kind: str, say) -> dict | None:
    """`yardstick.Measure` (min of 3), or None if it cannot run here (said)."""
    say("yardstick: a fixed workload, the raw closed loop of case 1 (min of 3)")
    try:
        return Measure(steps=steps, kind=kind)
    except (OSError, RuntimeError, subprocess.CalledProcessError) as error:
        say(f"  no yardstick ({error}); times are reported in seconds only")
        return None


def _MeasureAgain(ruler: dict) -> None:
    """The yardstick measured again after the sections: how much the machine's
    load moved during the run (the unit stays the first measurement)."""
    again = Measure(steps=ruler["steps"], kind=ruler["kind"])
    ruler["after_sections_wall_seconds"] = again["wall_seconds"]
    ruler["drift_after_sections"] = again["wall_seconds"] / ruler["wall_seconds"]


def run(
    *,
    scenario: Scenario | None = None,
    out: Path,
    only: str | None = None,
    progress: bool = True,
    yardstick_steps: int | None = None,
    yardstick_kind: str = "auto",
    **settings,
) -> dict:
    """Runs the benchmark's SECTIONS (or only the section `only`), prints the
    report and writes benchmark.json and the report (report.txt) into `out`.
    `settings` are those of BenchmarkSettings (short_horizon, full_horizon:
    the horizon of the Section 4 runs, of the cost-against-n runs and of the
    floor's, profile_horizon: that of the profiled runs, default full_horizon,
    ...). The yardstick is measured first, whatever the sections: `yardstick_steps`
    (default yardstick.STEPS) RK4 steps, `yardstick_kind` "auto" (compiled if
    a C compiler is available, else pure Python), "c" or "python"."""

    def say(message):
        if progress:
            print(message, file=sys.stderr, flush=True)

    if only is not None and only not in SECTIONS:
        raise ValueError(f"only={only!r} is not one of {SECTIONS}")
    base = Scenario() if scenario is None else scenario
    config = base.simulator_config
    summary = {
        "default": {"scheme": config.integration_scheme, "accuracy": config.accuracy}
    }
    chosen = BenchmarkSettings(base=base, say=say, **settings)
    ruler = MeasureYardstick(steps=yardstick_steps, kind=yardstick_kind, say=say)
    summary["yardstick"] = ruler
    chosen = dataclasses.replace(chosen, ruler=ruler)
    for section in BENCHMARK_SECTIONS:
        if only is None or only == section.name:
            summary.update(section.run(chosen))
    if ruler is not None:
        _MeasureAgain(ruler)
    InYardsticks(summary, None if ruler is None else ruler["wall_seconds"])
    out.mkdir(parents=True, exist_ok=True)
    WriteAtomically(
        out / "benchmark.json", json.dumps(Jsonable(summary), indent=2).encode()
    )
    report = io.StringIO()
    with contextlib.redirect_stdout(report):
        Print(summary)
    # The report as printed, also for the docs' generated region (studies.docs).
    WriteAtomically(out / "report.txt", report.getvalue().encode())
    print(report.getvalue(), end="")
    return summary
