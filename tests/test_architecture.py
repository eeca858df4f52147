"""The code's shape, checked from its syntax trees: sizes (no class over 250
lines, no function over 70, no file over 700 outside tests/), the exact loop's
host at most 25 methods, no import circle (function-local imports included),
no package that imports one importing it back, and no assignment to another
object's private member outside tests/."""

import ast
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("systems", "diagrams", "studies", "models")
MAX_CLASS_LINES = 250
MAX_FUNCTION_LINES = 70
MAX_FILE_LINES = 700
MAX_LOOP_METHODS = 25


def _Files() -> list[Path]:
    return sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))


def _Trees() -> dict[Path, ast.Module]:
    return {path: ast.parse(path.read_text(), filename=str(path)) for path in _Files()}


TREES = _Trees()


def _Where(path: Path, node) -> str:
    return f"{path.relative_to(ROOT)}:{node.lineno} {getattr(node, 'name', '')}"


def _Lines(node) -> int:
    return node.end_lineno - node.lineno + 1


def test_no_file_is_over_700_lines():
    long = {
        str(path.relative_to(ROOT)): len(path.read_text().splitlines())
        for path in TREES
        if len(path.read_text().splitlines()) > MAX_FILE_LINES
    }
    assert not long, f"files over {MAX_FILE_LINES} lines: {long}"


def test_no_class_is_over_250_lines_and_no_function_over_70():
    long = []
    for path, tree in TREES.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef) and _Lines(node) > MAX_CLASS_LINES:
                long.append(f"{_Where(path, node)}: class of {_Lines(node)} lines")
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                if _Lines(node) > MAX_FUNCTION_LINES:
                    long.append(f"{_Where(path, node)}: {_Lines(node)} lines")
    assert not long, "\n".join(long)


def test_the_exact_loop_host_has_at_most_25_methods():
    (host,) = [
        node
        for path, tree in TREES.items()
        for node in ast.walk(tree)
        if isinstance(node, ast.ClassDef) and node.name == "EventDrivenRobustLoop"
    ]
    methods = [
        node.name
        for node in host.body
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
    ]
    assert len(methods) <= MAX_LOOP_METHODS, methods


def _ModuleName(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_ModuleName(path): path for path in TREES}


def _Imported(module: str, path: Path, tree: ast.Module) -> set[str]:
    """The project modules `module` imports anywhere in its file (also inside
    functions), each resolved to the longest module name that exists."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    found = set()
    for name in names:
        while name and name not in MODULES:
            name = name.rpartition(".")[0]
        if name and name != module:
            found.add(name)
    return found


GRAPH = {
    module: _Imported(module, MODULES[module], TREES[MODULES[module]])
    for module in MODULES
}


def _Circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan)."""
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def Visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in sorted(graph.get(node, ())):
            if other not in index:
                Visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                other = stack.pop()
                on_stack.discard(other)
                component.append(other)
                if other == node:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            Visit(node)
    return circles


def test_no_import_circle():
    assert not _Circles(GRAPH)


def _Folder(module: str) -> str:
    return ".".join(MODULES[module].relative_to(ROOT).parent.parts)


def test_no_folder_imports_one_that_imports_it_back():
    """A folder (package) depends on another or the other way round, never both:
    systems/event_driven/ may use systems/, not be used by it as well."""
    folders: dict[str, set[str]] = {}
    for module, imported in GRAPH.items():
        for other in imported:
            if _Folder(module) != _Folder(other):
                folders.setdefault(_Folder(module), set()).add(_Folder(other))
    assert not _Circles(folders)


def _PrivateAssignments(path: Path, tree: ast.Module) -> list[str]:
    found = []
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, ast.AugAssign | ast.AnnAssign):
            targets = [node.target]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id == "setattr"
            and len(node.args) >= 2
            and isinstance(node.args[1], ast.Constant)
            and str(node.args[1].value).startswith("_")
        ):
            found.append(f"{_Where(path, node)}: setattr({node.args[1].value!r})")
        for target in targets:
            for element in ast.walk(target):
                if (
                    isinstance(element, ast.Attribute)
                    and element.attr.startswith("_")
                    and not element.attr.startswith("__")
                    and not (
                        isinstance(element.value, ast.Name)
                        and element.value.id in ("self", "cls")
                    )
                ):
                    found.append(f"{_Where(path, node)}: {ast.unparse(element)}")
    return found


def test_no_assignment_to_another_objects_private_member():
    found = [
        line for path, tree in TREES.items() for line in _PrivateAssignments(path, tree)
    ]
    assert not found, "\n".join(found)


@pytest.mark.parametrize(
    "source, expected",
    [
        ("Loop._Solve = Solve\n", 1),
        ("loop._state = 1\n", 1),
        ("setattr(Loop, '_Solve', f)\n", 1),
        ("self._state = 1\n", 0),
        ("loop.state = 1\n", 0),
    ],
)
def test_the_private_assignment_check_finds_what_it_should(source, expected):
    assert len(_PrivateAssignments(ROOT / "x.py", ast.parse(source))) == expected


def test_the_circle_check_finds_a_circle():
    assert _Circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [
        ["a", "b", "c"]
    ]
    assert not _Circles({"a": {"b"}, "b": set()})


def _ReadingLists() -> tuple[list[str], list[str]]:
    """The architecture page's files to read for one default step (its
    numbered list) and the files it names as also called (the paragraph
    after it)."""
    page = (ROOT / "docs" / "architecture.md").read_text()
    section = page.split("## What one default step computes", 1)[1]
    section = section.split("\n#", 1)[0]
    reading = re.findall(r"^\d+\. `([^`]+)`", section, flags=re.M)
    (also,) = [line for line in section.splitlines() if line.startswith("Also called")]
    return reading, re.findall(r"`([\w/]+\.py)`", also)


def test_the_reading_list_of_one_default_step_is_at_most_eight_files():
    reading, also = _ReadingLists()
    assert 1 <= len(reading) <= 8, reading
    for path in reading + also:
        assert (ROOT / path).is_file(), path


def test_one_default_step_calls_only_the_files_the_page_names():
    """One step of MakeClosedLoop(Scenario()) past its start, traced: every
    project file it calls is in the page's reading list or its list of files
    also called, and every file of the reading list is called."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    from diagrams.closed_loop import MakeClosedLoop
    from diagrams.scenario import Scenario

    scenario = Scenario(duration=1.0)
    closed_loop = MakeClosedLoop(scenario)
    simulator = Simulator(closed_loop.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    simulator.get_mutable_context().SetAccuracy(scenario.simulator_config.accuracy)
    simulator.Initialize()
    simulator.AdvanceTo(0.5)
    called = set()

    def Profile(frame, event, argument):
        path = Path(frame.f_code.co_filename)
        if event == "call" and any(
            path.is_relative_to(ROOT / package) for package in PACKAGES
        ):
            called.add(path.relative_to(ROOT).as_posix())

    sys.setprofile(Profile)
    try:
        simulator.AdvanceTo(0.6)
    finally:
        sys.setprofile(None)
    reading, also = _ReadingLists()
    assert called <= set(reading) | set(also), called - set(reading) - set(also)
    assert set(reading) <= called, set(reading) - called
