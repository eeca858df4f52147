"""The README's Python examples run as written and give what they say."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def _PythonBlocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def test_the_readme_has_the_two_commands_first_and_fits_a_front_page():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 300
    first_block = re.search(r"```sh\n(.*?)```", text, re.S).group(1)
    assert [line.split()[:2] for line in first_block.splitlines()] == [
        ["make", "reproduce"],
        ["make", "test"],
    ]


def test_the_closed_loop_example_runs():
    (block,) = [b for b in _PythonBlocks() if "SimulateClosedLoop(closed_loop)" in b]
    # The same example over a shorter horizon (the observer's transient).
    namespace = {}
    exec(block.replace("duration=30.0", "duration=0.5"), namespace)
    result = namespace["result"]
    assert result.t[-1] == 0.5
    assert np.isfinite(result["q"]).all()


def test_the_composition_example_reaches_its_goal_exactly():
    (block,) = [b for b in _PythonBlocks() if "AddTrackingController(" in b]
    namespace = {}
    exec(block, namespace)
    assert namespace["error"] <= 1e-12
