"""The hashes of the code a run depends on, light enough for every worker to
compute them for the records it returns (studies.engine.workers): the project's
simulation code with the Drake version (studies.engine.run_store.CodeHash gives
the same), and a task function's module with every project module it imports."""

import ast
import hashlib
import importlib.metadata
import importlib.util
import os
from pathlib import Path

__all__ = ["CODE_PACKAGES", "DrakeVersion", "SourceHash", "ModuleFiles", "ModuleHash"]

_PROJECT = Path(__file__).resolve().parents[2]
#: The packages whose code decides what a simulation computes.
CODE_PACKAGES = ("systems", "diagrams", "models")


def DrakeVersion() -> str:
    try:
        return importlib.metadata.version("drake")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def SourceHash() -> str:
    """sha256 of the project's simulation code (systems/, diagrams/, models/ and
    the model files there) and the Drake version."""
    digest = hashlib.sha256(DrakeVersion().encode())
    for package in CODE_PACKAGES:
        for path in sorted((_PROJECT / package).rglob("*")):
            if path.suffix in (".py", ".sdf", ".urdf") and path.is_file():
                digest.update(str(path.relative_to(_PROJECT)).encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()


def _ModuleFile(module: str) -> Path | None:
    """The source file of `module`, None for one without (or not found)."""
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None
    origin = None if spec is None else spec.origin
    return Path(origin) if origin and os.path.isfile(origin) else None


def _ImportedStudyModules(path: Path, package: str, roots: set[str]) -> set[str]:
    """The modules (and packages) under `roots` that the file `path` of
    `package` imports, at its top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_bytes(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names = [base] + [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        found.update(name for name in names if name.split(".")[0] in roots)
    return found


def ModuleFiles(function: str) -> dict[str, Path]:
    """{module: source file} of the task function's module and of every module
    of studies (or of the task's own top-level package) it imports, directly or
    through others (studies/ is not part of SourceHash, and task functions live
    there); ValueError if the module cannot be found."""
    module = function.partition(":")[0]
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError) as error:
        raise ValueError(
            f"function {function!r}: cannot find {module}: {error}"
        ) from error
    if spec is None:
        raise ValueError(f"function {function!r}: there is no module {module}")
    files, pending, roots = {}, [module], {"studies", module.split(".")[0]}
    while pending:
        name = pending.pop()
        path = None if name in files else _ModuleFile(name)
        if path is None:
            files.setdefault(name, None)
            continue
        files[name] = path
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        pending.extend(_ImportedStudyModules(path, package, roots) - set(files))
    return {name: path for name, path in sorted(files.items()) if path is not None}


def ModuleHash(function: str) -> str:
    """sha256 of the sources ModuleFiles(function) lists."""
    digest = hashlib.sha256()
    for name, path in ModuleFiles(function).items():
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()
