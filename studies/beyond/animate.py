"""Meshcat animations of runs already computed: for each run file
(<out>/runs/<name>-<key>.npz, as the studies write them) one self-contained
HTML page, <out>/animations/<name>.html, that plays the run offline at real
time with Meshcat's controls: the robot (base, links, captured target), the
desired configuration as a translucent ghost and the end effector's path
(diagrams.visualization). Nothing is simulated again: the page replays the
logged trajectory of the run file's own scenario.

The studies write the same pages with --animate. With --still SECONDS, a PNG
screenshot of each page at that playback time is written beside it, taken
with headless Chromium (CHROMIUM).
"""

import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from diagrams.visualization import DEFAULT_ANIMATION, AnimationParams
from studies.engine.animation import AnimateRunFile
from studies.engine.command_line import (
    AddQuietAndDebugArguments,
    CommandLineErrors,
    StudyParser,
)
from studies.engine.run_store import PrepareOutputFolder, WriteAtomically

__all__ = [
    "CHROMIUM",
    "SCREENSHOT_TIMEOUT",
    "SeekingHtml",
    "ChromiumCommand",
    "Screenshot",
    "DefaultOut",
    "run",
    "main",
]

#: The browser that takes the stills (Debian's chromium package).
CHROMIUM = Path("/usr/bin/chromium")
#: Wall seconds a screenshot may take before it counts as failed.
SCREENSHOT_TIMEOUT = 120.0


def SeekingHtml(html: str, seconds: float) -> str:
    """`html` (a Meshcat page) with a script that, once the page's recording
    is loaded, pauses playback at `seconds` (and sets the page's title to
    "seeked")."""
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"seconds={seconds!r} must be a playback time >= 0 s")
    script = f"""
<script>
  (function seekWhenLoaded() {{
    const animator = viewer.animator;
    if (!animator || animator.actions.length === 0) {{
      setTimeout(seekWhenLoaded, 50);
      return;
    }}
    animator.pause();
    animator.seek({seconds!r});
    animator.display_progress({seconds!r});
    document.title = "seeked";
  }})();
</script>
"""
    closing = html.rfind("</body>")
    if closing < 0:
        raise ValueError("not a Meshcat page: no </body>")
    return html[:closing] + script + html[closing:]


def ChromiumCommand(
    page: Path, png: Path, *, size: tuple[int, int] = (960, 720)
) -> list[str]:
    """Headless Chromium taking a screenshot of `page`: software WebGL
    (SwiftShader), virtual time so the page's timers run without waiting."""
    return [
        str(CHROMIUM),
        "--headless=new",
        "--no-sandbox",  # needed as root; the page is our own file
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--disable-gpu-sandbox",
        "--hide-scrollbars",
        "--mute-audio",
        "--no-first-run",
        f"--window-size={size[0]},{size[1]}",
        "--virtual-time-budget=5000",
        f"--screenshot={png}",
        page.resolve().as_uri(),
    ]


def Screenshot(
    html_path: Path,
    png: Path,
    *,
    seconds: float,
    size: tuple[int, int] = (960, 720),
) -> Path:
    """A PNG screenshot of the Meshcat page `html_path` at playback time
    `seconds`, written atomically to `png`. Needs CHROMIUM (FileNotFoundError
    otherwise); a browser that fails or hangs is a RuntimeError."""
    if not CHROMIUM.exists():
        raise FileNotFoundError(
            f"no browser at {CHROMIUM} for the screenshot (apt-get install chromium)"
        )
    html = Path(html_path).read_text(encoding="utf-8")
    with tempfile.TemporaryDirectory(prefix="animation-still.") as folder:
        page = Path(folder) / "page.html"
        page.write_text(SeekingHtml(html, seconds), encoding="utf-8")
        shot = Path(folder) / "shot.png"
        # Chromium's profile goes into the temporary folder too.
        environment = {**os.environ, "HOME": folder}
        try:
            result = subprocess.run(
                ChromiumCommand(page, shot, size=size),
                capture_output=True,
                text=True,
                timeout=SCREENSHOT_TIMEOUT,
                env=environment,
                stdin=subprocess.DEVNULL,
            )
        except subprocess.TimeoutExpired:
            raise RuntimeError(
                f"{CHROMIUM} took more than {SCREENSHOT_TIMEOUT:g} s on {html_path}"
            ) from None
        if result.returncode != 0 or not shot.exists():
            tail = "\n".join(result.stderr.strip().splitlines()[-5:])
            raise RuntimeError(
                f"{CHROMIUM} exited with {result.returncode} and no screenshot of "
                f"{html_path}:\n{tail}"
            )
        Path(png).parent.mkdir(parents=True, exist_ok=True)
        return WriteAtomically(Path(png), shot.read_bytes())


def DefaultOut(path: Path) -> Path:
    """The output folder that holds the run file `path` (its runs/ folder's
    parent), else the folder the file is in."""
    path = Path(path).resolve()
    return path.parent.parent if path.parent.name == "runs" else path.parent


def run(
    *,
    run_files: list[Path],
    out: Path | None = None,
    params: AnimationParams = DEFAULT_ANIMATION,
    still: float | None = None,
    progress: bool = True,
) -> dict[str, Path]:
    """Writes the animation of each run file (and, with `still`, its
    screenshot at that playback time, <name>.png beside it); name -> page."""
    pages = {}
    for path in run_files:
        folder = PrepareOutputFolder(DefaultOut(path) if out is None else out)
        page = AnimateRunFile(path, out=folder, params=params)
        pages[page.stem] = page
        if progress:
            size = page.stat().st_size / 1e6
            print(f"{page} ({size:.1f} MB)", file=sys.stderr, flush=True)
        if still is not None:
            png = Screenshot(page, page.with_suffix(".png"), seconds=still)
            if progress:
                print(f"{png} (t = {still:g} s)", file=sys.stderr, flush=True)
    return pages


def main(argv=None):
    parser = StudyParser(__doc__)
    parser.add_argument(
        "run_files", nargs="+", type=Path, metavar="RUN.npz", help="run files"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: the one holding the run file's runs/)",
    )
    parser.add_argument(
        "--frame-rate",
        type=float,
        default=AnimationParams.frame_rate,
        metavar="FPS",
        help=f"frames per second of the recording (default "
        f"{AnimationParams.frame_rate:g})",
    )
    parser.add_argument(
        "--port",
        type=int,
        default=AnimationParams.port,
        help="Meshcat's server port while the page is made (default 0: any free port)",
    )
    parser.add_argument(
        "--still",
        type=float,
        default=None,
        metavar="SECONDS",
        help="also write <name>.png, a screenshot at this playback time "
        "(default: no screenshot)",
    )
    AddQuietAndDebugArguments(parser, progress="progress")
    arguments = parser.parse_args(argv)
    with CommandLineErrors(debug=arguments.debug):
        params = AnimationParams(frame_rate=arguments.frame_rate, port=arguments.port)
        return run(
            run_files=arguments.run_files,
            out=arguments.out,
            params=params,
            still=arguments.still,
            progress=not arguments.quiet,
        )
