"""Every module of the four packages declares its public names: `__all__` lists
each top-level class, function and constant whose name does not start with `_`,
and only names the module has."""

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("diagrams", "systems", "models", "studies")
#: Modules whose __all__ is still to be written (or completed).
PENDING: set[str] = set()


def _Modules() -> list[tuple[str, Path]]:
    modules = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules.append((".".join(parts), path))
    return modules


def _DefinedNames(path: Path) -> list[str]:
    """The names a module's top level binds by def, class or assignment."""
    names = []
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.append(node.name)
        elif isinstance(node, ast.Assign | ast.AnnAssign | ast.AugAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                names += [n.id for n in ast.walk(target) if isinstance(n, ast.Name)]
    return names


MODULES = _Modules()


def test_the_walk_finds_every_package():
    names = {name for name, _ in MODULES}
    assert {"systems.event_driven", "systems.event_driven.robust_loop"} <= names
    assert set(PACKAGES) <= names
    assert PENDING <= names


@pytest.mark.parametrize("name,path", MODULES, ids=[name for name, _ in MODULES])
def test_module_declares_its_public_names(name, path):
    if name in PENDING:
        pytest.skip(f"{name}: __all__ still to be written")
    public = [n for n in dict.fromkeys(_DefinedNames(path)) if not n.startswith("_")]
    module = importlib.import_module(name)
    if not public and not hasattr(module, "__all__"):
        return  # a package of modules only
    assert hasattr(module, "__all__"), f"{name} has public names {public}, no __all__"
    declared = list(module.__all__)
    assert len(declared) == len(set(declared)), f"{name}: __all__ repeats a name"
    assert not [n for n in declared if n.startswith("_")], f"{name}: private name"
    assert not [n for n in declared if not hasattr(module, n)], (
        f"{name}.__all__ names what the module lacks"
    )
    assert not [n for n in public if n not in declared], (
        f"{name}.__all__ lacks {[n for n in public if n not in declared]}"
    )
