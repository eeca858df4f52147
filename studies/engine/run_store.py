"""Where the studies keep their runs, so that nothing stale, mixed or half-written
is ever reused.

- A run is one file, ``<out>/runs/<name>-<key>.npz``: the logged arrays and, in
  the array ``meta``, a JSON document with the run's record (metrics, integrator
  statistics, wall time), the scenario that made it (YAML), the content hashes of
  its model files and of the code that simulated it, and whether it is complete.
  `key` is a hash of all of those inputs, so a run made from other inputs (an
  edited SDF, another configuration, changed code) has another file and is never
  mistaken for this one; runs of different configurations live side by side.
- Every file is written atomically (a temporary file in the same folder, then
  ``os.replace``): a kill leaves either the old state or the new one, and the
  temporary files of a dead writer are removed by the next one.
- ``<out>/metrics.json`` is an index (name -> record of the run last made under
  that name). Its read-modify-write holds an exclusive lock (``fcntl``), so
  concurrent studies on one folder keep every entry; it can always be rebuilt from
  the run files, so an unreadable index is reported and rebuilt, never fatal.
- An unreadable run file (truncated, empty, foreign) counts as missing: it is
  reported by name and simulated again; the other runs are kept.
"""

import contextlib
import dataclasses
import fcntl
import hashlib
import io
import json
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from diagrams.scenario import DumpScenario, Scenario
from models import ResolveModelPath
from models.model_files import ModelFiles
from studies.engine.code_identity import SourceHash

__all__ = [
    "RUN_FORMAT",
    "Warn",
    "CodeHash",
    "ModelHashes",
    "RunIdentity",
    "Identify",
    "Jsonable",
    "WriteAtomically",
    "Locked",
    "PrepareOutputFolder",
    "RunPath",
    "SaveRun",
    "UnreadableRunError",
    "ReadRunFile",
    "FindRun",
    "LoadRun",
    "RebuildIndex",
    "LoadMetrics",
    "UpdateMetrics",
    "ReadRecordFile",
    "Dumps",
    "ReadJson",
]

#: Bumped when the layout of a run file changes (old files are then not reused).
RUN_FORMAT = 2


def Warn(message: str) -> None:
    """A warning the user must see, on stderr (whatever --quiet says)."""
    print(f"warning: {message}", file=sys.stderr, flush=True)


def _FileHash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


_code_hash = None


def CodeHash() -> str:
    """sha256 of the project's simulation code (systems/, diagrams/, models/ and
    the model files there) and the Drake version: a run made by other code is
    stale (studies.engine.code_identity.SourceHash, computed once)."""
    global _code_hash
    if _code_hash is None:
        _code_hash = SourceHash()
    return _code_hash


def ModelHashes(scenario: Scenario) -> dict[str, dict]:
    """{"plant_model" | "controller_model": {"path", "sha256", "files"}} of the
    scenario's models: "files" lists every file the parser reads for the model
    (the file, its includes and the meshes they name, as
    `models.model_files.ModelFiles` finds them), each with its sha256, and
    "sha256" hashes that list, so that an edited included file or mesh makes
    another run."""
    hashes = {}
    for role in ("plant_model", "controller_model"):
        path = Path(ResolveModelPath(getattr(scenario, role)))
        files = [
            {"path": str(file), "sha256": _FileHash(file)} for file in ModelFiles(path)
        ]
        # The contents in reading order, not the paths: a moved folder holds
        # the same model.
        combined = "\n".join(file["sha256"] for file in files)
        hashes[role] = {
            "path": str(path),
            "sha256": hashlib.sha256(combined.encode()).hexdigest(),
            "files": files,
        }
    return hashes


@dataclasses.dataclass(frozen=True)
class RunIdentity:
    """Everything that decides a run's result, and its hash."""

    name: str
    scenario_yaml: str
    model_hashes: dict
    code_hash: str
    options: dict

    @property
    def key(self) -> str:
        document = json.dumps(
            {
                "format": RUN_FORMAT,
                "name": self.name,
                "scenario": self.scenario_yaml,
                "models": {
                    role: value["sha256"] for role, value in self.model_hashes.items()
                },
                "code": self.code_hash,
                "options": self.options,
            },
            sort_keys=True,
        )
        return hashlib.sha256(document.encode()).hexdigest()[:16]

    def Describe(self) -> dict:
        """The identity as recorded with the run (the scenario is recorded beside
        it, as the record's "scenario")."""
        return {
            "name": self.name,
            "key": self.key,
            "models": self.model_hashes,
            "code_sha256": self.code_hash,
            "options": self.options,
            "format": RUN_FORMAT,
        }


def Identify(name: str, scenario: Scenario, **options) -> RunIdentity:
    """The identity of run `name` of `scenario`; `options` are study settings that
    change the result but are not part of the scenario (e.g. the detail phase)."""
    return RunIdentity(
        name=name,
        scenario_yaml=DumpScenario(scenario),
        model_hashes=ModelHashes(scenario),
        code_hash=CodeHash(),
        options=Jsonable(options),
    )


def Jsonable(value):
    """`value` with numpy scalars as Python numbers and non-finite floats as None
    (JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: Jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [Jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return Jsonable(value.item())
    return value


# Atomic writes.

_TEMPORARY_SUFFIX = ".tmp"


def _TemporaryPrefix(path: Path) -> str:
    return f".{path.name}."


def _RemoveStaleTemporaries(path: Path) -> None:
    """Removes the temporary files a killed writer of `path` left behind (their
    name carries the writer's pid; a live writer's are kept)."""
    prefix = _TemporaryPrefix(path)
    for stray in path.parent.glob(f"{prefix}*{_TEMPORARY_SUFFIX}"):
        pid = stray.name[len(prefix) :].split(".")[0]
        if pid.isdigit() and _IsAlive(int(pid)):
            continue
        with contextlib.suppress(FileNotFoundError):
            stray.unlink()


def _IsAlive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _Umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def WriteAtomically(path: Path, data: bytes) -> Path:
    """Writes `data` to `path` through a temporary file and a rename, with the
    permissions of an ordinary new file (0666 less the umask)."""
    path = Path(path)
    _RemoveStaleTemporaries(path)
    handle, temporary = tempfile.mkstemp(
        dir=path.parent,
        prefix=f"{_TemporaryPrefix(path)}{os.getpid()}.",
        suffix=_TEMPORARY_SUFFIX,
    )
    try:
        with os.fdopen(handle, "wb") as file:
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        os.chmod(temporary, 0o666 & ~_Umask())
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise
    return path


@contextlib.contextmanager
def Locked(folder: Path, name: str = ".lock"):
    """An exclusive lock on `folder` (blocks until other holders release it)."""
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / name, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


# Output folders.


def PrepareOutputFolder(out: Path) -> Path:
    """Creates `out` if needed and checks that files can be written there, before
    anything is simulated."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {str(out)!r} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=out, prefix=".write-check.")
        probe.close()
    except OSError as error:
        raise PermissionError(
            f"cannot write into the output folder {str(out)!r}: {error.strerror}"
        ) from error
    return out


# Runs.


def RunPath(out: Path, identity: RunIdentity) -> Path:
    return Path(out) / "runs" / f"{identity.name}-{identity.key}.npz"


def SaveRun(
    out: Path,
    identity: RunIdentity,
    arrays: dict[str, np.ndarray],
    record: dict,
    *,
    complete: bool = True,
) -> Path:
    """Writes the run file (arrays and meta) atomically; returns its path."""
    path = RunPath(out, identity)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        **identity.Describe(),
        "scenario": identity.scenario_yaml,
        "complete": complete,
        "record": Jsonable(record),
    }
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array(json.dumps(meta)), **arrays)
    return WriteAtomically(path, buffer.getvalue())


class UnreadableRunError(Exception):
    pass


def ReadRunFile(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of a run file; UnreadableRunError naming the file if it is
    truncated, empty or not a run file."""
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {key: data[key] for key in data.files if key != "meta"}
    except FileNotFoundError:
        raise
    except Exception as error:  # zipfile, numpy and json errors alike
        raise UnreadableRunError(
            f"{str(path)!r} is not a readable run file ({type(error).__name__}: "
            f"{error})"
        ) from error
    if not isinstance(meta, dict) or "record" not in meta or "key" not in meta:
        raise UnreadableRunError(f"{str(path)!r} has no run metadata")
    return meta, arrays


def FindRun(out: Path, identity: RunIdentity) -> tuple[dict, Path] | None:
    """The record and path of a complete run of `identity` in `out`, if there is a
    readable one; an unreadable or incomplete one is reported and ignored."""
    path = RunPath(out, identity)
    if not path.exists():
        return None
    try:
        meta, _ = ReadRunFile(path)
    except UnreadableRunError as error:
        Warn(f"{error}; simulating {identity.name} again")
        return None
    if meta.get("key") != identity.key or meta.get("format") != RUN_FORMAT:
        Warn(f"{str(path)!r} was made from other inputs; simulating again")
        return None
    if not meta.get("complete", False):
        Warn(
            f"{str(path)!r} holds an incomplete run ({meta['record'].get('stopped')}); "
            "simulating it again"
        )
        return None
    return meta["record"], path


def LoadRun(path: Path, *, key: str | None = None) -> dict[str, np.ndarray]:
    """The arrays of the run file at `path`; with `key`, checks that the file is
    that run (a figure must never be drawn from another run's trajectory)."""
    meta, arrays = ReadRunFile(Path(path))
    if key is not None and meta["key"] != key:
        raise UnreadableRunError(
            f"{str(path)!r} holds run {meta['key']}, expected {key}"
        )
    return arrays


# The metrics index.


def _ReadIndex(path: Path) -> dict | None:
    """The index at `path`: {} if absent, None if unreadable (reported)."""
    if not path.exists():
        return {}
    try:
        index = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        Warn(f"{str(path)!r} is unreadable ({error}); rebuilding it from the runs")
        return None
    if not isinstance(index, dict) or not all(
        isinstance(v, dict) for v in index.values()
    ):
        Warn(f"{str(path)!r} is not a metrics index; rebuilding it from the runs")
        return None
    return index


def RebuildIndex(folder: Path) -> dict:
    """The index of the complete runs in folder/runs (newest file per name)."""
    index, times = {}, {}
    for path in sorted((folder / "runs").glob("*.npz")):
        try:
            meta, _ = ReadRunFile(path)
        except UnreadableRunError as error:
            Warn(str(error))
            continue
        name, mtime = meta.get("name"), path.stat().st_mtime
        if meta.get("complete") and name and mtime >= times.get(name, -math.inf):
            index[name], times[name] = meta["record"], mtime
    for path in sorted((folder / "runs").glob("*.json")):
        record = ReadRecordFile(path)
        if record is not None:
            index[record["run"]["name"]] = record
    return index


def LoadMetrics(folder: Path) -> dict:
    """out/metrics.json (rebuilt from the runs if unreadable)."""
    index = _ReadIndex(Path(folder) / "metrics.json")
    return RebuildIndex(Path(folder)) if index is None else index


def UpdateMetrics(folder: Path, entries: dict[str, dict]) -> Path:
    """Merges `entries` into folder/metrics.json under the folder's lock and
    writes it atomically. Replacing an entry made from other inputs is reported
    (the replaced run's file stays in runs/)."""
    folder = Path(folder)
    path = folder / "metrics.json"
    with Locked(folder, ".metrics.lock"):
        index = LoadMetrics(folder)
        for name, entry in entries.items():
            old = index.get(name, {}).get("run", {}).get("key")
            new = entry.get("run", {}).get("key")
            if old is not None and new is not None and old != new:
                Warn(
                    f"{str(path)!r}: {name} was made from other inputs (run {old}); "
                    f"it now lists run {new} (both run files are kept)"
                )
        index.update(Jsonable(entries))
        WriteAtomically(
            path, (json.dumps(index, indent=2, sort_keys=True) + "\n").encode()
        )
    return path


# Records without arrays (the convergence study keeps metrics only, in the run
# engine's store: studies.engine.run_engine).


def ReadRecordFile(path: Path) -> dict | None:
    """The study record (with its identity, "run") that a run engine store file
    holds; None if the file is absent or its run failed, and, reported, if it is
    unreadable or holds no such record."""
    try:
        document = json.loads(Path(path).read_text())
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        Warn(f"{str(path)!r} is unreadable ({error}); left out of the index")
        return None
    record = document.get("record") if isinstance(document, dict) else None
    if isinstance(record, dict) and record.get("status") == "failed":
        return None
    result = record.get("result") if isinstance(record, dict) else None
    if not isinstance(result, dict) or not isinstance(result.get("run"), dict):
        Warn(f"{str(path)!r} is not a run record; left out of the index")
        return None
    return result


def Dumps(value) -> str:
    return json.dumps(Jsonable(value), indent=2, sort_keys=True)


def ReadJson(path: Path):
    """The JSON document at `path`, or None if it is absent or unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
