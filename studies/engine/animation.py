"""A run's Meshcat animation: for a run file (<out>/runs/<name>-<key>.npz, as
the studies write them) one self-contained HTML page, <out>/animations/<name>.html,
that plays the run offline at real time with Meshcat's controls
(diagrams.visualization); nothing is simulated again. The studies write these
pages with --animate; python -m studies.animate also takes stills."""

import contextlib
import logging
import sys
import time
from pathlib import Path

from diagrams.scenario import LoadScenario
from diagrams.visualization import (
    DEFAULT_ANIMATION,
    AnimationParams,
    MeshcatStartError,
    RunHtml,
)
from studies.engine import run_store
from studies.engine.run_store import Warn, WriteAtomically

__all__ = [
    "ANIMATIONS",
    "AnimationPath",
    "AnimateRunFile",
    "AnimateRecords",
]

#: Where an animation goes, under the output folder.
ANIMATIONS = "animations"


@contextlib.contextmanager
def _QuietDrake():
    """Drake's log says where Meshcat listens and that the ghost's colours are
    replaced; neither matters for a page that plays offline."""
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def AnimationPath(out: Path, name: str) -> Path:
    return Path(out) / ANIMATIONS / f"{name}.html"


def AnimateRunFile(
    path: Path, *, out: Path, params: AnimationParams = DEFAULT_ANIMATION
) -> Path:
    """Writes the animation of the run file `path` to
    out/animations/<name>.html (atomically); returns its path. Raises
    MeshcatStartError if Meshcat cannot start, UnreadableRunError for a file
    that is no run."""
    meta, arrays = run_store.ReadRunFile(Path(path))
    scenario = LoadScenario(data=meta["scenario"])
    with _QuietDrake():
        html = RunHtml(scenario, arrays, params)
    target = AnimationPath(out, meta["name"])
    target.parent.mkdir(parents=True, exist_ok=True)
    return WriteAtomically(target, html.encode("utf-8"))


def AnimateRecords(
    out: Path,
    records: dict[str, dict],
    *,
    params: AnimationParams = DEFAULT_ANIMATION,
    progress: bool = True,
) -> dict[str, Path]:
    """The animations of the runs `records` describe (name -> record, as
    RunAndSave returns them), in out/animations; name -> page. A run whose
    animation fails (Meshcat cannot start) is skipped with a warning: the
    study goes on."""
    pages = {}
    for name, record in records.items():
        start = time.perf_counter()
        try:
            pages[name] = AnimateRunFile(
                Path(out) / record["run_file"], out=out, params=params
            )
        except MeshcatStartError as error:
            Warn(f"{name}: animation skipped ({error})")
            continue
        if progress:
            size = pages[name].stat().st_size / 1e6
            wall = time.perf_counter() - start
            print(
                f"{name}: animation {pages[name]} ({size:.1f} MB, {wall:.1f} s wall)",
                file=sys.stderr,
                flush=True,
            )
    return pages
