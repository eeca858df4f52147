"""Checks that the project installs like a library (make wheel-check).

Builds the wheel from the source tree and checks its contents (every package and
subpackage of diagrams, systems, models and studies, every file of theirs the
code reads at run time, the LICENSE), installs it with its dependencies into a
fresh virtual environment in a temporary folder outside the source tree, and
there, from a working directory outside the tree, imports every module of the
four packages (each must come from the fresh environment, not from the tree) and
runs the comparison study for 1 s, which must write its Table II.
"""

import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("diagrams", "systems", "models", "studies")
#: The installed environment's side of the check: walks the installed packages,
#: imports each module and reports where it came from.
_IMPORT_ALL = """
import importlib, json, pkgutil, sys
found = {}
for name in sys.argv[1:]:
    package = importlib.import_module(name)
    found[name] = package.__file__
    for info in pkgutil.walk_packages(package.__path__, prefix=name + "."):
        found[info.name] = importlib.import_module(info.name).__file__
print(json.dumps(found))
"""


class CheckError(Exception):
    pass


def _Run(command, **kwargs) -> subprocess.CompletedProcess:
    shown = [str(part) if "\n" not in str(part) else "'...'" for part in command]
    print("+", " ".join(shown), flush=True)
    start = time.perf_counter()
    result = subprocess.run(command, text=True, capture_output=True, **kwargs)
    print(f"  ({time.perf_counter() - start:.0f} s)", flush=True)
    if result.returncode != 0:
        raise CheckError(
            f"{command[0]} ... exited with {result.returncode}:\n"
            f"{result.stdout[-4000:]}\n{result.stderr[-4000:]}"
        )
    return result


def _SourceFiles() -> list[str]:
    """The files of the four packages in the source tree (relative, POSIX):
    git's list when the tree is a git checkout, else a walk without caches."""
    try:
        listed = subprocess.run(
            ["git", "ls-files", "--", *PACKAGES],
            cwd=ROOT,
            text=True,
            capture_output=True,
            check=True,
        ).stdout.split()
        if listed:
            return sorted(listed)
    except (OSError, subprocess.CalledProcessError):
        pass
    return sorted(
        path.relative_to(ROOT).as_posix()
        for package in PACKAGES
        for path in (ROOT / package).rglob("*")
        if path.is_file() and "__pycache__" not in path.parts
    )


def _ModuleName(relative: str) -> str:
    parts = relative[: -len(".py")].split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def CheckWheelContents(wheel: Path, source_files: list[str]) -> None:
    """Every source file of the four packages is in the wheel, nothing outside
    them but the metadata, and the metadata carries the license."""
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        info = [name for name in names if name.endswith(".dist-info/METADATA")]
        metadata = archive.read(info[0]).decode() if info else ""
    missing = [name for name in source_files if name not in names]
    if missing:
        raise CheckError(f"{wheel.name} lacks {missing}")
    strays = sorted(
        name
        for name in names
        if name.split("/")[0] not in PACKAGES
        and ".dist-info/" not in name
        and not name.endswith(".dist-info")
    )
    if strays:
        raise CheckError(f"{wheel.name} holds files outside {PACKAGES}: {strays}")
    if not any(name.endswith(".dist-info/licenses/LICENSE") for name in names):
        raise CheckError(f"{wheel.name} lacks the LICENSE (dist-info/licenses/)")
    if "License-Expression: BSD-3-Clause" not in metadata:
        raise CheckError(f"{wheel.name}'s METADATA names no BSD-3-Clause license")
    data = [name for name in source_files if not name.endswith(".py")]
    print(f"wheel: {len(source_files)} files of the packages ({len(data)} data)")


def CheckImports(python: Path, venv: Path, cwd: Path, modules: set[str]) -> None:
    """Every module of the source tree imports in the fresh environment, from
    the fresh environment."""
    found = json.loads(
        _Run([python, "-c", _IMPORT_ALL, *PACKAGES], cwd=cwd).stdout.splitlines()[-1]
    )
    missing = sorted(modules - set(found))
    if missing:
        raise CheckError(f"modules of the source tree not installed: {missing}")
    outside = {
        name: file
        for name, file in found.items()
        if not Path(file).resolve().is_relative_to(venv.resolve())
        or Path(file).resolve().is_relative_to(ROOT)
    }
    if outside:
        raise CheckError(f"modules imported from outside {venv}: {outside}")
    print(f"imports: {len(found)} modules, all from {venv}")


def CheckComparison(python: Path, cwd: Path, out: Path) -> None:
    """python -m studies.comparison --duration 1 writes Table II: a row per
    controller, finite non-negative integrals."""
    study = ["-m", "studies.comparison", "--duration", "1", "--quiet"]
    _Run([python, *study, "--out", out], cwd=cwd)
    table = out / "tables" / "table2_iae.csv"
    if not table.is_file():
        raise CheckError(f"python -m studies.comparison wrote no {table}")
    header, *rows = list(csv.reader(table.open()))
    if header[0] != "controller" or len(rows) != 3:
        raise CheckError(f"{table}: expected a header and 3 controllers: {rows}")
    for row in rows:
        values = [float(x) for x in row[1:]]
        if len(values) != len(header) - 1 or not all(
            math.isfinite(x) and x >= 0 for x in values
        ):
            raise CheckError(f"{table}: bad row {row}")
    print(f"comparison: {table} ({len(rows)} controllers)")


def run(*, python: Path, keep: bool) -> None:
    work = Path(tempfile.mkdtemp(prefix="wheel-check-")).resolve()
    if work.is_relative_to(ROOT):
        raise CheckError(f"the temporary folder {work} is inside {ROOT}")
    try:
        start = time.perf_counter()
        dist = work / "dist"
        _Run([python, "-m", "pip", "wheel", "--no-deps", "-w", dist, ROOT])
        (wheel,) = dist.glob("*.whl")
        source_files = _SourceFiles()
        CheckWheelContents(wheel, source_files)
        venv = work / "venv"
        _Run([python, "-m", "venv", venv])
        fresh = venv / "bin" / "python"
        _Run([fresh, "-m", "pip", "install", "--quiet", wheel])
        cwd = work / "cwd"
        cwd.mkdir()
        modules = {_ModuleName(f) for f in source_files if f.endswith(".py")}
        CheckImports(fresh, venv, cwd, modules)
        CheckComparison(fresh, cwd, work / "out")
        print(f"wheel check passed in {time.perf_counter() - start:.0f} s")
    finally:
        if keep:
            print(f"kept {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--python",
        type=Path,
        default=Path(sys.executable),
        help="the interpreter that builds the wheel and the fresh environment "
        "(default: this one)",
    )
    parser.add_argument("--keep", action="store_true", help="keep the temporary folder")
    arguments = parser.parse_args()
    # The fresh environment must not see the tree or the caller's environment.
    for variable in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME"):
        os.environ.pop(variable, None)
    os.environ["MPLBACKEND"] = "Agg"
    try:
        run(python=arguments.python, keep=arguments.keep)
    except CheckError as error:
        sys.exit(f"wheel check failed: {error}")


if __name__ == "__main__":
    main()
