"""Refuses to run with another folder's module standing in for one of the
project's packages: the names models, systems, diagrams and studies are
generic, and Python imports a ``models.py`` or ``models/`` of the working
folder (or of any earlier ``sys.path`` entry) before the project's, which then
fails with a circular import or runs someone else's code.

The ``__init__`` of studies, diagrams and systems runs this check before it
imports anything; diagrams and systems run this file by its path (next to
theirs), so that the check never imports a name it is checking.
"""

import importlib.util
from pathlib import Path

__all__ = ["PROJECT_PACKAGES", "CheckProjectPackages"]

#: The project's top-level packages, which must all come from one folder.
PROJECT_PACKAGES = ("models", "systems", "diagrams", "studies")

# The name under which the __init__ files run this file (runpy.run_path).
_CHECK = "__project_package_check__"


def _Found(name: str) -> Path | None:
    """The file or folder that `import name` would load (nothing is run)."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    if spec.origin not in (None, "namespace"):
        return Path(spec.origin)
    locations = list(spec.submodule_search_locations or [])
    return Path(locations[0]) if locations else None


def CheckProjectPackages(root: Path) -> None:
    """Raises ImportError, naming the path that shadows it, unless every one of
    PROJECT_PACKAGES is imported from the project folder `root`."""
    for name in PROJECT_PACKAGES:
        expected = root / name / "__init__.py"
        found = _Found(name)
        if found is not None and found.resolve() == expected.resolve():
            continue
        if found is None:
            raise ImportError(
                f"the project's package {name!r} cannot be found (expected "
                f"{str(expected)!r}); reinstall the project"
            )
        raise ImportError(
            f"{str(found)!r} shadows the project's package {name!r} "
            f"({str(expected)!r}): Python imports it first (it is in the working "
            "folder or earlier on sys.path); run from another folder, or rename "
            "that file"
        )


if __name__ == _CHECK:
    CheckProjectPackages(Path(__file__).resolve().parents[1])
