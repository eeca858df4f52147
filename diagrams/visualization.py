"""Meshcat replays of logged runs: one self-contained HTML page per run that
plays the robot's motion offline, at real time, with Meshcat's own controls.

A replay never simulates again. It builds a small diagram per model copy (the
run's plant model, zero gravity, a SceneGraph and a `MeshcatVisualizer`), sets
the plant's positions from the run's logs at a fixed frame rate and publishes
each frame into a Meshcat recording; `Meshcat.StaticHtml()` then carries the
scene, the animation and Meshcat's scripts in one file.

The page shows:

- the robot (prefix "robot"): base, links and captured target, from the logged
  reduced q and base pose (for an rpy base, the base's reorientation);
- the desired configuration as a translucent ghost (prefix "desired"): a second
  copy of the model at q_d, on the robot's base position (and, where q holds no
  base attitude, i.e. free-floating, on the robot's base attitude too);
- the end effector's path (the frame of the body END_EFFECTOR_BODY), actual and
  desired, as lines computed with the plant's kinematics.

Plant positions from the logs: the run logs the reduced q (`ReducedModel`
coordinates) and `base_pose`, the base joint's positions ([x, y, theta] for a
planar base, [roll, pitch, yaw, x, y, z] for an rpy base). The plant's q is
the base pose at the base joint's indices and the reduced q at the indices
`ReducedPositionIndices` gives (for a free-flying model these include the
base attitude, which then agrees with the base pose).
"""

import dataclasses
import math

import numpy as np
from pydrake.geometry import (
    IllustrationProperties,
    Meshcat,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    RoleAssign,
)
from pydrake.systems.framework import DiagramBuilder

from diagrams.scenario import Scenario
from models import ResolveModelPath
from systems.free_floating_dynamics import FreeFloatingReducedDynamics
from systems.free_flying_plant import AddFreeFlyingPlant
from systems.reduced_dynamics import ReducedDynamics
from systems.reduced_model import ReducedModel
from systems.reduced_model_factory import MakeReducedModel
from systems.rpy_reduced_dynamics import RpyReducedDynamics

__all__ = [
    "END_EFFECTOR_BODY",
    "TRACE_RGBA",
    "DESIRED_TRACE_RGBA",
    "TRACE_RADIUS",
    "AnimationParams",
    "DEFAULT_ANIMATION",
    "MeshcatStartError",
    "StartMeshcat",
    "ReducedPositionIndices",
    "PlantPositions",
    "FrameTimes",
    "Resample",
    "ModelCopy",
    "AddModelCopy",
    "EndEffectorPath",
    "DesiredPositions",
    "TubeMesh",
    "RecordRun",
    "RunHtml",
]

#: The body whose frame origin is the end effector (both models weld the
#: captured target to the arm's last link; its frame is the paper's E).
END_EFFECTOR_BODY = "target"
#: Colours of the end-effector paths (actual, desired).
TRACE_RGBA = Rgba(0.85, 0.1, 0.1, 1.0)
DESIRED_TRACE_RGBA = Rgba(0.1, 0.1, 0.1, 0.5)
#: Radius (m) of the tubes that draw the paths (WebGL draws lines one pixel
#: wide whatever their width, too thin to see).
TRACE_RADIUS = 0.012


@dataclasses.dataclass(frozen=True)
class AnimationParams:
    """How a run is replayed."""

    #: Frames per second of the recording (the logs are resampled to it).
    frame_rate: float = 30.0
    #: Opacity of the desired configuration's ghost, in (0, 1].
    ghost_alpha: float = 0.3
    #: Meshcat's server (the page itself needs none): port 0 picks a free
    #: ephemeral port, so a study never waits for or fights over a port.
    host: str = "localhost"
    port: int = 0

    def __post_init__(self):
        if not (math.isfinite(self.frame_rate) and 1.0 <= self.frame_rate <= 240.0):
            raise ValueError(
                f"frame_rate={self.frame_rate!r} must be a number of frames per "
                "second in [1, 240]"
            )
        if not (math.isfinite(self.ghost_alpha) and 0.0 < self.ghost_alpha <= 1.0):
            raise ValueError(
                f"ghost_alpha={self.ghost_alpha!r} must be an opacity in (0, 1]"
            )
        if not isinstance(self.port, int) or not (
            self.port == 0 or 1024 <= self.port <= 65535
        ):
            raise ValueError(
                f"port={self.port!r} must be 0 (any free port) or an integer in "
                "[1024, 65535]"
            )


#: Frames at 30 per second, a ghost of opacity 0.3, any free port.
DEFAULT_ANIMATION = AnimationParams()


class MeshcatStartError(RuntimeError):
    """Meshcat's server could not start (e.g. its port is in use)."""


def StartMeshcat(params: AnimationParams = DEFAULT_ANIMATION) -> Meshcat:
    """A Meshcat on params.host:params.port; a MeshcatStartError naming the
    port if it cannot start (Drake raises at once, it does not wait)."""
    try:
        return Meshcat(MeshcatParams(host=params.host, port=params.port))
    except RuntimeError as error:
        where = "any free port" if params.port == 0 else f"port {params.port}"
        raise MeshcatStartError(
            f"Meshcat could not start on {params.host}, {where}: {error}"
        ) from error


def ReducedPositionIndices(reduced: ReducedModel) -> np.ndarray:
    """Indices into the plant's q of the reduced q, in its order."""
    if isinstance(reduced, FreeFloatingReducedDynamics):
        return reduced.joint_position_indices()
    if isinstance(reduced, RpyReducedDynamics):
        # Same q order: roll, pitch, yaw, then the joints.
        return reduced.reduced_dynamics().reduced_position_indices()
    if isinstance(reduced, ReducedDynamics):
        return reduced.reduced_position_indices()
    raise TypeError(f"no position map for a {type(reduced).__name__}")


def PlantPositions(
    reduced: ReducedModel, q: np.ndarray, base_pose: np.ndarray
) -> np.ndarray:
    """The plant's positions (N, nq) at the reduced positions `q` (N, n) and
    base poses `base_pose` (N, number of base joint positions)."""
    q, base_pose = np.atleast_2d(q), np.atleast_2d(base_pose)
    plant = reduced.plant()
    base = reduced.base_position_indices()
    indices = ReducedPositionIndices(reduced)
    if q.shape[1] != len(indices) or base_pose.shape[1] != len(base):
        raise ValueError(
            f"q has {q.shape[1]} columns and base_pose {base_pose.shape[1]}; the "
            f"model expects {len(indices)} and {len(base)}"
        )
    positions = np.zeros((len(q), plant.num_positions()))
    positions[:, base] = base_pose
    positions[:, indices] = q
    return positions


def FrameTimes(t: np.ndarray, frame_rate: float) -> np.ndarray:
    """Frame times from t[0] to t[-1] at `frame_rate` (the last one included)."""
    count = int(math.floor((t[-1] - t[0]) * frame_rate + 1e-9)) + 1
    times = t[0] + np.arange(count) / frame_rate
    return times if times[-1] == t[-1] else np.append(times, t[-1])


def Resample(t: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """`values` (N, k) logged at `t` (N,), linearly interpolated at `times`."""
    values = np.asarray(values, dtype=float).reshape(len(t), -1)
    return np.column_stack([np.interp(times, t, column) for column in values.T])


@dataclasses.dataclass
class ModelCopy:
    """One copy of the model in Meshcat: its diagram, contexts and reduced
    model."""

    diagram: object
    context: object
    plant: object
    plant_context: object
    visualizer: MeshcatVisualizer
    reduced: ReducedModel

    def Publish(self, t: float, positions: np.ndarray) -> None:
        self.context.SetTime(t)
        self.plant.SetPositions(self.plant_context, positions)
        self.visualizer.ForcedPublish(
            self.visualizer.GetMyContextFromRoot(self.context)
        )


def _MakeTranslucent(scene_graph, source_id, alpha: float) -> None:
    """Scales the opacity of every illustration geometry of `source_id`."""
    inspector = scene_graph.model_inspector()
    for geometry in inspector.GetAllGeometryIds(Role.kIllustration):
        if inspector.GetOwningSourceName(geometry) != inspector.GetName(source_id):
            continue
        properties = IllustrationProperties(
            inspector.GetIllustrationProperties(geometry)
        )
        color = properties.GetPropertyOrDefault(
            "phong", "diffuse", Rgba(0.8, 0.8, 0.8, 1.0)
        )
        properties.UpdateProperty(
            "phong", "diffuse", Rgba(color.r(), color.g(), color.b(), color.a() * alpha)
        )
        scene_graph.AssignRole(source_id, geometry, properties, RoleAssign.kReplace)


def AddModelCopy(
    meshcat: Meshcat, scenario: Scenario, *, prefix: str, alpha: float
) -> ModelCopy:
    """A replay diagram of `scenario`'s plant model (zero gravity, no
    controller) drawn in `meshcat` under `prefix`, its illustration colours'
    opacity scaled by `alpha`."""
    builder = DiagramBuilder()
    handles = AddFreeFlyingPlant(
        builder,
        model_path=ResolveModelPath(scenario.plant_model),
        base_joint_type=scenario.base_joint,
        with_scene_graph=True,
    )
    plant, scene_graph = handles.plant, handles.scene_graph
    if alpha < 1.0:
        _MakeTranslucent(scene_graph, plant.get_source_id(), alpha)
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(prefix=prefix)
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return ModelCopy(
        diagram=diagram,
        context=context,
        plant=plant,
        plant_context=plant.GetMyContextFromRoot(context),
        visualizer=visualizer,
        reduced=MakeReducedModel(plant, mode=scenario.mode),
    )


def EndEffectorPath(copy: ModelCopy, positions: np.ndarray) -> np.ndarray:
    """(3, N) world positions of END_EFFECTOR_BODY's frame origin at each row
    of the plant positions `positions`."""
    body = copy.plant.GetBodyByName(END_EFFECTOR_BODY)
    context = copy.plant.CreateDefaultContext()
    path = np.empty((3, len(positions)))
    for i, row in enumerate(positions):
        copy.plant.SetPositions(context, row)
        path[:, i] = copy.plant.EvalBodyPoseInWorld(context, body).translation()
    return path


def DesiredPositions(
    reduced: ReducedModel, actual: np.ndarray, q_d: np.ndarray
) -> np.ndarray:
    """The ghost's plant positions: the actual ones with the reduced q replaced
    by q_d (the base translation, and the attitude where q has none, stay the
    robot's)."""
    desired = actual.copy()
    desired[:, ReducedPositionIndices(reduced)] = q_d
    return desired


def TubeMesh(
    points: np.ndarray, radius: float, *, sides: int = 6
) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (3, V), faces (3, F)) of a tube of `radius` along the polyline
    `points` (3, N), with points closer than radius / 2 to the last kept one
    dropped; empty arrays if fewer than two points remain."""
    kept = [points[:, 0]]
    for point in points.T[1:]:
        if np.linalg.norm(point - kept[-1]) >= radius / 2:
            kept.append(point)
    if len(kept) < 2:
        return np.zeros((3, 0)), np.zeros((3, 0), dtype=np.int32)
    path = np.array(kept)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    vertices = []
    for point, tangent in zip(path, tangents, strict=True):
        # Any normal will do: the tube is too thin for its twist to show.
        helper = np.eye(3)[np.argmin(np.abs(tangent))]
        normal = np.cross(tangent, helper)
        normal /= np.linalg.norm(normal)
        binormal = np.cross(tangent, normal)
        for k in range(sides):
            angle = 2 * math.pi * k / sides
            vertices.append(
                point + radius * (math.cos(angle) * normal + math.sin(angle) * binormal)
            )
    faces = []
    for i in range(len(path) - 1):
        for k in range(sides):
            a, b = i * sides + k, i * sides + (k + 1) % sides
            faces += [(a, b, b + sides), (a, b + sides, a + sides)]
    return np.array(vertices).T, np.array(faces, dtype=np.int32).T


def _SetTrace(meshcat: Meshcat, path: str, points: np.ndarray, rgba: Rgba) -> None:
    vertices, faces = TubeMesh(points, TRACE_RADIUS)
    if faces.shape[1]:
        meshcat.SetTriangleMesh(path, vertices, faces, rgba)


def _SetCamera(meshcat: Meshcat, points: np.ndarray, planar: bool) -> None:
    """Looks at the box around `points` (3, N) from a distance that holds it:
    from above for a planar model (its motion is in the x-y plane)."""
    low, high = points.min(axis=1), points.max(axis=1)
    center = (low + high) / 2
    distance = 1.1 * max(float(np.linalg.norm(high - low)), 1.0)
    if planar:
        offset = np.array([0.0, -0.35, 1.0])
    else:
        offset = np.array([1.0, -0.8, 0.6])
    offset *= distance / np.linalg.norm(offset)
    meshcat.SetCameraPose(center + offset, center)


def RecordRun(
    meshcat: Meshcat,
    scenario: Scenario,
    arrays: dict[str, np.ndarray],
    params: AnimationParams = DEFAULT_ANIMATION,
) -> int:
    """Records the run `arrays` (as a run file holds them: t, q, q_d,
    base_pose) of `scenario` into `meshcat` (robot, ghost, end-effector paths)
    and publishes the recording; returns the number of frames."""
    for key in ("t", "q", "q_d", "base_pose"):
        if key not in arrays:
            raise KeyError(f"the run has no {key!r} array; it cannot be replayed")
    t = np.asarray(arrays["t"], dtype=float)
    if len(t) < 2 or not np.all(np.diff(t) >= 0):
        raise ValueError(f"the run's t ({len(t)} samples) is not a time series")
    times = FrameTimes(t, params.frame_rate)
    robot = AddModelCopy(meshcat, scenario, prefix="robot", alpha=1.0)
    ghost = AddModelCopy(meshcat, scenario, prefix="desired", alpha=params.ghost_alpha)
    actual = PlantPositions(
        robot.reduced,
        Resample(t, arrays["q"], times),
        Resample(t, arrays["base_pose"], times),
    )
    desired = DesiredPositions(robot.reduced, actual, Resample(t, arrays["q_d"], times))
    # The first frame unrecorded: the page's scene before playback starts.
    robot.Publish(times[0], actual[0])
    ghost.Publish(times[0], desired[0])
    meshcat.StartRecording(
        frames_per_second=params.frame_rate, set_visualizations_while_recording=False
    )
    for i, frame_time in enumerate(times):
        robot.Publish(frame_time, actual[i])
        ghost.Publish(frame_time, desired[i])
    meshcat.StopRecording()
    meshcat.PublishRecording()
    trace = EndEffectorPath(robot, actual)
    _SetTrace(meshcat, "trace/actual", trace, TRACE_RGBA)
    _SetTrace(
        meshcat, "trace/desired", EndEffectorPath(robot, desired), DESIRED_TRACE_RGBA
    )
    base = actual[:, robot.reduced.base_position_indices()]
    translation = base[:, :2].T if scenario.base_joint == "planar" else base[:, 3:].T
    around = np.hstack(
        [trace, np.pad(translation, ((0, 3 - len(translation)), (0, 0)))]
    )
    _SetCamera(meshcat, around, planar=scenario.base_joint == "planar")
    return len(times)


def RunHtml(
    scenario: Scenario,
    arrays: dict[str, np.ndarray],
    params: AnimationParams = DEFAULT_ANIMATION,
) -> str:
    """The self-contained HTML page of the run `arrays` of `scenario` (its
    scripts inline: it plays without a network). Raises MeshcatStartError if
    Meshcat's server cannot start."""
    meshcat = StartMeshcat(params)
    RecordRun(meshcat, scenario, arrays, params)
    return meshcat.StaticHtml()
