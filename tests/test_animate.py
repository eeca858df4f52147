"""Meshcat animations of logged runs (diagrams.visualization, studies.animate):
the plant positions rebuilt from the logs, the end-effector path against the
planar model's closed form, the page's self-containment, a busy port, and the
page rendered in headless Chromium at two playback times."""

import base64
import dataclasses
import math
import re
import struct

import matplotlib.image
import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams

from diagrams.scenario import Scenario
from diagrams.visualization import (
    AddModelCopy,
    AnimationParams,
    DesiredPositions,
    EndEffectorPath,
    FrameTimes,
    MeshcatStartError,
    PlantPositions,
    Resample,
    RunHtml,
    StartMeshcat,
    TubeMesh,
)
from models import ResolveModelPath
from models.parameters import ACTUAL_PARAMETERS
from studies.beyond import animate
from studies.engine import animation, run_store
from studies.engine.common import Identify, RunAndSave
from studies.engine.simulation import RunOptions
from systems.reduced_model_factory import LoadReducedModel

DURATION = 2.0


def SyntheticRun(scenario: Scenario, *, samples: int = 41) -> dict[str, np.ndarray]:
    """A planar run's arrays that move every coordinate (no simulation): q
    from q0 to 0 linearly, the base drifting in x and y, q_d = 0."""
    t = np.linspace(0.0, DURATION, samples)
    s = (t / DURATION)[:, None]
    q = np.array(scenario.q0)[None, :] * (1.0 - s)
    base_pose = np.column_stack([-1.0 + 0.2 * s[:, 0], 0.1 * s[:, 0], q[:, 0]])
    return {"t": t, "q": q, "q_d": np.zeros_like(q), "base_pose": base_pose}


@pytest.fixture(scope="module")
def planar_scenario():
    return dataclasses.replace(Scenario(), q0=[0.4, -0.6, 0.8], duration=DURATION)


@pytest.fixture(scope="module")
def page(tmp_path_factory, planar_scenario):
    """A planar run's page, written as studies.animate writes it."""
    folder = tmp_path_factory.mktemp("animation")
    path = folder / "run.html"
    path.write_text(RunHtml(planar_scenario, SyntheticRun(planar_scenario)))
    return path


@pytest.mark.parametrize(
    "model, mode, base_joint, base_size",
    [
        ("planar_free_flyer_actual.sdf", "free_flying", "planar", 3),
        ("spatial_free_flyer_actual.sdf", "free_flying", "rpy", 6),
        ("spatial_free_flyer_actual.sdf", "free_floating", "rpy", 6),
    ],
)
def test_plant_positions_map_back_to_the_logged_coordinates(
    model, mode, base_joint, base_size
):
    reduced = LoadReducedModel(
        ResolveModelPath(model), mode=mode, base_joint=base_joint
    )
    rng = np.random.default_rng(7)
    n = reduced.num_reduced()
    q = rng.uniform(-0.5, 0.5, (4, n))
    base_pose = rng.uniform(-0.5, 0.5, (4, base_size))
    if mode == "free_flying":
        # The logged base pose holds the same attitude as q.
        attitude = [2] if base_joint == "planar" else [0, 1, 2]
        base_pose[:, attitude] = q[:, : len(attitude)]
    positions = PlantPositions(reduced, q, base_pose)
    nv = reduced.plant().num_velocities()
    for row, q_row, pose in zip(positions, q, base_pose, strict=True):
        x = np.concatenate([row, np.zeros(nv)])
        q_back, _ = reduced.ReducedStateFromPlantState(x)
        np.testing.assert_allclose(q_back, q_row, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(row[reduced.base_position_indices()], pose)


def test_plant_positions_refuse_arrays_of_another_model():
    reduced = LoadReducedModel(ResolveModelPath("planar_free_flyer_actual.sdf"))
    with pytest.raises(ValueError, match="expects 3 and 3"):
        PlantPositions(reduced, np.zeros((2, 7)), np.zeros((2, 3)))


def test_end_effector_path_is_the_planar_closed_form(planar_scenario):
    meshcat = StartMeshcat()
    copy = AddModelCopy(meshcat, planar_scenario, prefix="robot", alpha=1.0)
    arrays = SyntheticRun(planar_scenario, samples=5)
    positions = PlantPositions(copy.reduced, arrays["q"], arrays["base_pose"])
    path = EndEffectorPath(copy, positions)
    # models/parameters.py: E = r0 + b0 e(phi0) + (a1 + b1) e(phi1) + (a2 + b2) e(phi2)
    p = ACTUAL_PARAMETERS
    phi = np.cumsum(arrays["q"], axis=1)
    lengths = [p.b0, p.a1 + p.b1, p.a2 + p.b2]
    expected = arrays["base_pose"][:, :2].copy()
    for k, length in enumerate(lengths):
        expected += length * np.column_stack([np.cos(phi[:, k]), np.sin(phi[:, k])])
    np.testing.assert_allclose(path[:2].T, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(path[2], 0.0)
    # The ghost keeps the robot's base and takes the desired coordinates.
    desired = DesiredPositions(copy.reduced, positions, arrays["q_d"])
    np.testing.assert_array_equal(desired[:, :2], positions[:, :2])
    np.testing.assert_array_equal(desired[:, 2:], 0.0)


def test_frames_resample_the_logs_at_the_frame_rate():
    t = np.array([0.0, 0.3, 0.35, 1.0, 1.01])
    times = FrameTimes(t, 30.0)
    np.testing.assert_allclose(np.diff(times[:-1]), 1 / 30, rtol=0, atol=1e-12)
    assert times[0] == 0.0 and times[-1] == 1.01 and len(times) == 32
    values = np.column_stack([2.0 * t + 1.0, -t])
    np.testing.assert_allclose(
        Resample(t, values, times), np.column_stack([2 * times + 1, -times]), atol=1e-12
    )


def test_trace_tube_surrounds_its_path():
    x = np.linspace(0.0, 1.0, 11)
    points = np.vstack([x, np.zeros_like(x), np.full_like(x, 2.0)])
    # A repeated point (the arm at rest) is dropped, not a zero-length piece.
    points = np.hstack([points, points[:, -1:]])
    vertices, faces = TubeMesh(points, 0.01, sides=6)
    assert vertices.shape == (3, 11 * 6) and faces.shape == (3, 2 * 6 * 10)
    np.testing.assert_allclose(
        np.hypot(vertices[1], vertices[2] - 2.0), 0.01, rtol=1e-12
    )
    np.testing.assert_allclose(np.sort(np.unique(vertices[0])), x, atol=1e-15)
    assert faces.min() == 0 and faces.max() == vertices.shape[1] - 1
    assert TubeMesh(points[:, :1], 0.01)[1].shape == (3, 0)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("frame_rate", 0.0, "frame_rate=0.0"),
        ("frame_rate", math.nan, "frame_rate=nan"),
        ("ghost_alpha", 0.0, r"ghost_alpha=0.0 must be an opacity in \(0, 1\]"),
        ("port", 80, r"port=80 must be 0"),
    ],
)
def test_animation_params_name_the_bad_value(field, value, message):
    with pytest.raises(ValueError, match=message):
        AnimationParams(**{field: value})


def _Commands(html: str) -> bytes:
    """The page's Meshcat commands (msgpack, base64 data URIs), concatenated."""
    uris = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return b"".join(base64.b64decode(uri) for uri in uris)


def test_page_is_self_contained_and_holds_robot_ghost_trace_and_animation(page):
    html = page.read_text()
    # No script is loaded from anywhere: the page plays offline.
    assert re.search(r"<script[^>]*\bsrc\s*=", html) is None
    assert "new MeshCat.Viewer" in html
    commands = _Commands(html)
    paths = (b"/drake/robot/", b"/drake/desired/", b"/drake/trace/actual",
             b"/drake/trace/desired")  # fmt: skip
    for path in paths:
        assert path in commands, path
    assert b"set_animation" in commands
    # The ghost's four geometries are translucent (0.3 of the SDF's opaque
    # colours); the robot's four and the actual path are opaque.
    opacity = b"\xa7opacity\xcb"
    assert commands.count(opacity + struct.pack(">d", 0.3)) == 4
    assert commands.count(opacity + struct.pack(">d", 1.0)) == 5


def test_a_busy_port_is_an_error_naming_it(tmp_path, capsys):
    busy = Meshcat(MeshcatParams(port=0))
    port = busy.port()
    with pytest.raises(MeshcatStartError, match=f"port {port}"):
        StartMeshcat(AnimationParams(port=port))
    # In a study the animation is skipped with a warning; nothing else fails.
    scenario = dataclasses.replace(Scenario(), duration=DURATION)
    identity = Identify("synthetic", scenario)
    run_store.SaveRun(tmp_path, identity, SyntheticRun(scenario), {})
    record = {
        "run_file": str(run_store.RunPath(tmp_path, identity).relative_to(tmp_path))
    }
    pages = animation.AnimateRecords(
        tmp_path, {"synthetic": record}, params=AnimationParams(port=port)
    )
    assert pages == {}
    message = "synthetic: animation skipped (Meshcat could not start on localhost"
    assert f"{message}, port {port}:" in capsys.readouterr().err


def test_a_study_run_with_animate_writes_its_page(tmp_path):
    scenario = dataclasses.replace(Scenario(), duration=0.05)
    RunAndSave(
        tmp_path, "short", scenario, options=RunOptions(progress=False, animate=True)
    )
    html = (tmp_path / "animations" / "short.html").read_text()
    assert b"/drake/robot/" in _Commands(html)


def _RobotPixels(png) -> np.ndarray:
    """Where the screenshot shows a saturated colour (the links, the target:
    Meshcat's background and grid are grey)."""
    image = matplotlib.image.imread(png)[..., :3]
    return (image.max(axis=2) - image.min(axis=2)) > 0.25


@pytest.mark.skipif(
    not animate.CHROMIUM.exists(),
    reason=f"no headless browser at {animate.CHROMIUM} (apt-get install chromium)",
)
def test_page_renders_and_moves_in_headless_chromium(page, tmp_path):
    start = _RobotPixels(animate.Screenshot(page, tmp_path / "start.png", seconds=0.0))
    end = _RobotPixels(animate.Screenshot(page, tmp_path / "end.png", seconds=DURATION))
    # The robot is drawn (a link alone covers thousands of pixels at 960 x 720)...
    assert start.sum() > 2000 and end.sum() > 2000, (start.sum(), end.sum())
    # ... and has moved between the two playback times.
    assert np.logical_xor(start, end).sum() > 1000
