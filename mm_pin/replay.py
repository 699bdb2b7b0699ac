"""Replay a simulation result in meshcat: one self-contained HTML file, or a live viewer.

The robot is drawn from the URDF's visual geometry by
:class:`pinocchio.visualize.MeshcatVisualizer`; the replay adds the desired task line
``p_d(t) = (yd1, yd2)`` and the end point's actual path (both in the world frame), markers
for P0, the reference point P_r and the current desired point, and the disturbance
forces ``w = [Fv_x, Fv_y, Fr_x, Fr_y]`` as arrows on P0 and on the end point, shown only
while they act.

Two ways to watch:

* :func:`write_replay_html` records the motion into a :class:`meshcat.animation.Animation`
  (sub-sampled to ``fps`` frames per second) and writes one HTML file with meshcat's
  viewer inlined: no server and no network access, just open it. Append ``#t=2.5`` to the
  file's URL to open it paused at ``t = 2.5 s``.
* :func:`play_live` starts a meshcat server that listens on the loopback address
  ``127.0.0.1`` only, prints its URL, plays the result in real time (times a speed
  factor) and serves until interrupted. The server process never outlives the call.

meshcat 0.3.2's server binds its HTTP/websocket port on all interfaces; the live viewer
therefore runs meshcat's own server class in a subprocess whose listening call is pinned
to ``127.0.0.1`` (see :class:`LoopbackMeshcatServer`).

meshcat's orbit controls always turn about the viewer's origin, so the replay shifts the
whole scene to put the centre of the motion there, and draws its own world-aligned 0.5 m
ground grid and meshcat's axes at the world origin.
"""

from __future__ import annotations

import argparse
import base64
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import IO, TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .errors import InputError, MissingDependency, MmPinError
from .io import atomic_write_text
from .model import COORDINATE_NAMES, DISTURBANCE_NAMES
from .results import read_result

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = [
    "DEFAULT_FPS",
    "ReplayFrames",
    "sample_frames",
    "write_replay_html",
    "replay_file",
    "read_result",
    "add_cli",
]

#: Default frame rate of the replay [1/s].
DEFAULT_FPS = 30.0

_COORDS = COORDINATE_NAMES
_NEEDED = ("t", *_COORDS, "yd1", "yd2", *DISTURBANCE_NAMES)

# Scene layout: everything under one node that is shifted to centre the motion.
_ROOT = "mm_pin"
_GRID_STEP = 0.5  # ground grid spacing [m]
_FOV = math.radians(75.0)  # meshcat's default vertical field of view
_COLOURS = {
    "desired": 0xD62728,  # desired task line and point (red)
    "end_path": 0x7B3FC4,  # actual end-point path (purple)
    "p0": 0xF2D01B,  # P0 marker (yellow)
    "p_ref": 0x18B7CC,  # P_r marker (cyan)
    "force": 0xD81B9C,  # disturbance arrows (magenta)
    "grid": 0xA8ACB4,  # ground grid (grey)
}
_MARKER_RADIUS = 0.03  # [m]
_SHAFT_RADIUS = 0.012  # [m]
_HEAD_LENGTH = 0.08  # [m]
_HEAD_RADIUS = 0.03  # [m]
_ELEVATION = math.radians(45.0)  # the default camera's view from above the ground
_BODY_MARGIN = 0.35  # half the platform's footprint, kept in view around P0 [m]
_LONGEST_ARROW = 0.5  # shaft length of the largest force when force_scale is not given [m]
_MAX_LINE_POINTS = 1500


def _meshcat() -> ModuleType:
    """The ``meshcat`` package with the submodules used here, or an error with an install hint."""
    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports a module pyzmq has deprecated
            warnings.filterwarnings("ignore", "zmq.eventloop.ioloop is deprecated", DeprecationWarning)
            import meshcat
            import meshcat.animation
            import meshcat.geometry
            import meshcat.transformations  # noqa: F401
    except ImportError as exc:
        raise MissingDependency(
            f"the meshcat replay needs the 'meshcat' package ({exc}); install it with: pip install meshcat"
        ) from exc
    return meshcat


# ---------------------------------------------------------------------------- frames
@dataclass(frozen=True)
class ReplayFrames:
    """A result sub-sampled to the replay's frame rate.

    Attributes:
        t: Simulation time of each frame [s], shape ``(n,)``.
        frame: Animation frame number of each frame, ``(t - t[0]) * fps`` (the last one
            may be fractional).
        fps: Frames per second of replay time [1/s].
        coords: Paper coordinates ``[x0, y0, phi, theta_r, theta_l, theta1, theta2]``,
            shape ``(n, 7)`` [m, rad].
        desired: Desired task point ``p_d = (yd1, yd2)`` in the world frame, ``(n, 2)`` [m].
        w: Disturbance ``[Fv_x, Fv_y, Fr_x, Fr_y]`` in the world frame, ``(n, 4)`` [N].
    """

    t: np.ndarray
    frame: np.ndarray
    fps: float
    coords: np.ndarray
    desired: np.ndarray
    w: np.ndarray


def _columns(table: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The columns the replay needs, as equal-length finite float vectors, or :class:`InputError`."""
    missing = [c for c in _NEEDED if c not in table]
    if missing:
        raise InputError(f"the result table lacks the columns {missing} needed by the replay")
    cols = {c: np.asarray(table[c], dtype=float).reshape(-1) for c in _NEEDED}
    sizes = {v.size for v in cols.values()}
    if len(sizes) != 1:
        raise InputError(f"the result table's columns have different lengths {sorted(sizes)}")
    if cols["t"].size == 0:
        raise InputError("the result table has no rows")
    bad = [c for c, v in cols.items() if not np.all(np.isfinite(v))]
    if bad:
        raise InputError(f"the result table has NaN or infinite values in {bad}")
    if np.any(np.diff(cols["t"]) <= 0):
        raise InputError("the result table's column 't' is not strictly increasing")
    return cols


def sample_frames(table: Mapping[str, Any], fps: float = DEFAULT_FPS) -> ReplayFrames:
    """Sub-sample a result table to ``fps`` frames per second of simulation time.

    Coordinates and the desired point are interpolated linearly (angles are accumulated,
    so this is exact enough between samples); the disturbance is held from the latest
    sample at or before each frame time, so a force pulse starts and ends on the right
    frame instead of being blurred.

    Args:
        table: A result table (at least the columns ``t``, the coordinates, ``yd1``,
            ``yd2`` and ``w1..w4``).
        fps: Frames per second [1/s], > 0.

    Raises:
        InputError: a column is missing or not finite, or ``fps`` is not positive.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be finite and > 0, got {fps}")
    cols = _columns(table)
    t = cols["t"]
    duration = float(t[-1] - t[0])
    n = int(math.floor(duration * fps + 1e-9)) + 1
    times = t[0] + np.arange(n) / fps
    if times[-1] < t[-1] - 1e-9 / fps:
        times = np.append(times, t[-1])
    times = np.minimum(times, t[-1])
    coords = np.column_stack([np.interp(times, t, cols[c]) for c in _COORDS])
    desired = np.column_stack([np.interp(times, t, cols[c]) for c in ("yd1", "yd2")])
    held = np.clip(np.searchsorted(t, times, side="right") - 1, 0, t.size - 1)
    w = np.column_stack([cols[c][held] for c in ("w1", "w2", "w3", "w4")])
    return ReplayFrames(t=times, frame=(times - t[0]) * fps, fps=float(fps), coords=coords, desired=desired, w=w)


# ---------------------------------------------------------------------------- scene
def _translation(p: Sequence[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _rotation_z(angle: float, p: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    T = _translation(p)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _grid_segments(lo: np.ndarray, hi: np.ndarray, margin: float = 1.0) -> np.ndarray:
    """End points ``(2 m, 3)`` of a ground grid of :data:`_GRID_STEP` cells covering ``[lo, hi]`` plus ``margin``."""
    start = np.floor((lo - margin) / _GRID_STEP) * _GRID_STEP
    stop = np.ceil((hi + margin) / _GRID_STEP) * _GRID_STEP
    xs = np.arange(start[0], stop[0] + 0.5 * _GRID_STEP, _GRID_STEP)
    ys = np.arange(start[1], stop[1] + 0.5 * _GRID_STEP, _GRID_STEP)
    pieces = []
    for a, b in zip(xs[:-1], xs[1:], strict=True):  # cell edges along x, one per grid line y = const
        for y in ys:
            pieces += [(a, y, 0.0), (b, y, 0.0)]
    for a, b in zip(ys[:-1], ys[1:], strict=True):
        for x in xs:
            pieces += [(x, a, 0.0), (x, b, 0.0)]
    return np.array(pieces)


def _camera_distance(points: np.ndarray, direction: np.ndarray, aspect: float = 1.6, fill: float = 0.92) -> float:
    """Distance from the target (the origin) along ``direction`` at which all ``points`` are in view.

    The camera looks at the origin with meshcat's vertical field of view and a window of
    at least ``aspect`` (width / height); the points fill at most ``fill`` of it. A point
    ``p`` with coordinates ``(x, y)`` across the view and ``p . direction`` towards the
    camera is in view when ``|x| <= tan(fov_x / 2) (d - p . direction)`` (and the same for
    ``y``), which gives the smallest ``d`` in closed form.
    """
    forward = -direction
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_y = fill * math.tan(0.5 * _FOV)
    tan_x = aspect * tan_y
    need = points @ direction + np.maximum(np.abs(points @ right) / tan_x, np.abs(points @ up) / tan_y)
    return float(max(need.max(), 0.5))


def _set_property(node: Any, key: str, jstype: str, value: Any) -> None:
    """``set_property`` on a live node or on an animation frame (their signatures differ)."""
    if hasattr(node, "current_frame"):  # meshcat.animation.AnimationFrameVisualizer
        node.set_property(key, jstype, value)
    else:
        node.set_property(key, value)


class _ReplayScene:
    """The replay's scene on one meshcat visualizer, and the robot's pose at each frame."""

    def __init__(
        self,
        robot: MobileManipulator,
        frames: ReplayFrames,
        table: Mapping[str, Any],
        vis: Any,
        force_scale: float | None,
    ) -> None:
        mc = _meshcat()
        mg = mc.geometry
        from pinocchio.visualize import MeshcatVisualizer

        self.frames = frames
        model = robot.model
        # Mesh files of a user's URDF are looked up beside it (package:// and relative paths).
        package_dirs = [str(robot.urdf_path.resolve().parent)] if robot.urdf_path is not None else []
        try:
            visual_model = pin.buildGeomFromUrdfString(
                model, robot.urdf_xml, pin.GeometryType.VISUAL, package_dirs=package_dirs
            )
        except (RuntimeError, ValueError) as exc:
            raise MmPinError(f"cannot read the robot's visual geometry from its URDF: {exc}") from exc
        data = model.createData()

        # Kinematics of every frame: q, and P0, P_r, end point in the world frame.
        self.q = np.array([robot.configuration_from_coordinates(c) for c in frames.coords])
        points = np.empty((len(self.q), 3, 3))
        for k, q in enumerate(self.q):
            pin.framesForwardKinematics(model, data, q)
            for j, fid in enumerate((robot.frame_p0, robot.frame_ref, robot.frame_end)):
                points[k, j] = data.oMf[fid].translation
        # Overlays are drawn at the arm's height, above the deck, so that they stay visible.
        self.height = float(np.median(points[:, 2, 2]))
        self.p0 = np.column_stack((points[:, 0, :2], np.full(len(points), self.height)))
        self.p_ref = points[:, 1]
        self.end = points[:, 2]
        self.desired = np.column_stack((frames.desired, np.full(len(points), self.height)))

        # Lines from the full table (decimated), not only from the frames.
        cols = _columns(table)
        rows = np.unique(np.linspace(0, cols["t"].size - 1, min(cols["t"].size, _MAX_LINE_POINTS)).astype(int))
        end_line = np.empty((rows.size, 3))
        for i, row in enumerate(rows):
            q = robot.configuration_from_coordinates(np.array([cols[c][row] for c in _COORDS]))
            pin.framesForwardKinematics(model, data, q)
            end_line[i] = data.oMf[robot.frame_end].translation
        desired_line = np.column_stack((cols["yd1"][rows], cols["yd2"][rows], np.full(rows.size, self.height)))

        # Forces: one scale [m/N] for both arrows, so that their lengths compare.
        forces = frames.w.reshape(-1, 2, 2)
        magnitude = np.linalg.norm(forces, axis=2)
        largest = float(magnitude.max())
        if force_scale is None:
            force_scale = _LONGEST_ARROW / largest if largest > 0 else 0.0
        elif not (math.isfinite(force_scale) and force_scale >= 0):
            raise InputError(f"force_scale must be finite and >= 0 [m/N], got {force_scale}")
        self.force_visible = magnitude > 1e-9 * max(1.0, largest)
        self.force_length = np.maximum(force_scale * magnitude, 1e-3)
        self.force_angle = np.zeros_like(magnitude)
        for j in range(2):
            angle = 0.0
            for k in range(len(forces)):
                if self.force_visible[k, j]:
                    angle = math.atan2(forces[k, j, 1], forces[k, j, 0])
                self.force_angle[k, j] = angle

        # Centre the motion on the origin (meshcat's camera orbits the origin).
        xy = np.vstack((self.p0[:, :2], self.end[:, :2], self.desired[:, :2], desired_line[:, :2], end_line[:, :2]))
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        self.shift = -0.5 * (lo + hi)
        # What the camera must see: every drawn point, and the platform's footprint along its path.
        body = np.array([[dx, dy] for dx in (-_BODY_MARGIN, _BODY_MARGIN) for dy in (-_BODY_MARGIN, _BODY_MARGIN)])
        corners = (self.p0[:, None, :2] + body[None]).reshape(-1, 2)
        seen = np.vstack((xy, corners)) + self.shift
        self.seen = np.column_stack((seen, np.full(len(seen), self.height)))
        travel = self.p0[-1, :2] - self.p0[0, :2]
        self.heading = math.atan2(travel[1], travel[0]) if np.linalg.norm(travel) > 1e-6 else 0.0

        # The robot, through Pinocchio's visualizer.
        self.root = vis[_ROOT]
        self.root.set_transform(_translation((self.shift[0], self.shift[1], 0.0)))
        self.viz = MeshcatVisualizer(model, None, visual_model)
        self.viz.initViewer(viewer=self.root)
        self.viz.loadViewerModel(rootNodeName="robot")
        self._live = self.viz.viewer

        # Static overlays.
        def line(points: np.ndarray, colour: int) -> Any:
            geometry = mg.PointsGeometry(points.T.astype(np.float32))
            return mg.Line(geometry, mg.LineBasicMaterial(color=colour, linewidth=2))

        def ball(radius: float, colour: int) -> Any:
            return mg.Mesh(mg.Sphere(radius), mg.MeshLambertMaterial(color=colour))

        overlays = self.root["overlays"]
        # A world-aligned ground grid around the motion, in short segments, replaces meshcat's
        # 20 m grid (which sits at the shifted origin and whose long lines some software
        # renderers drop when they pass behind the camera).
        vis["/Grid"].set_property("visible", False)
        overlays["grid"].set_object(
            mg.LineSegments(
                mg.PointsGeometry(_grid_segments(lo, hi).T.astype(np.float32)),
                mg.LineBasicMaterial(color=_COLOURS["grid"]),
            )
        )
        overlays["desired_line"].set_object(line(desired_line, _COLOURS["desired"]))
        overlays["end_path"].set_object(line(end_line, _COLOURS["end_path"]))
        overlays["desired_point"].set_object(ball(0.8 * _MARKER_RADIUS, _COLOURS["desired"]))
        overlays["P0"].set_object(ball(_MARKER_RADIUS, _COLOURS["p0"]))
        overlays["P_r"].set_object(ball(_MARKER_RADIUS, _COLOURS["p_ref"]))
        material = mg.MeshLambertMaterial(color=_COLOURS["force"])
        # An arrow along its node's +x: a unit shaft scaled to the force's length, then a head.
        # (meshcat cylinders lie along y; each is turned onto x by its own node's transform.)
        onto_x = _rotation_z(-math.pi / 2)
        for name in ("force_P0", "force_end"):
            arrow = overlays[name]
            shaft = arrow["shaft"]
            shaft["mesh"].set_object(mg.Mesh(mg.Cylinder(1.0, _SHAFT_RADIUS), material))
            shaft["mesh"].set_transform(_translation((0.5, 0.0, 0.0)) @ onto_x)
            head = arrow["head"]
            cone = mg.Cylinder(_HEAD_LENGTH, radiusTop=0.0, radiusBottom=_HEAD_RADIUS)
            head["mesh"].set_object(mg.Mesh(cone, material))
            head["mesh"].set_transform(_translation((0.5 * _HEAD_LENGTH, 0.0, 0.0)) @ onto_x)
        self._set_view(vis)
        self.show(0)

    @property
    def size(self) -> int:
        """Number of frames."""
        return len(self.q)

    def show(self, k: int, node: Any | None = None) -> None:
        """Pose everything at frame ``k`` on ``node`` (the live scene root, or an animation frame of it)."""
        node = self.root if node is None else node
        self.viz.viewer = node
        try:
            self.viz.display(self.q[k])
        finally:
            self.viz.viewer = self._live
        overlays = node["overlays"]
        overlays["desired_point"].set_transform(_translation(self.desired[k]))
        overlays["P0"].set_transform(_translation(self.p0[k]))
        overlays["P_r"].set_transform(_translation(self.p_ref[k]))
        for j, (name, origin) in enumerate((("force_P0", self.p0[k]), ("force_end", self.end[k]))):
            arrow = overlays[name]
            length = float(self.force_length[k, j])
            arrow.set_transform(_rotation_z(float(self.force_angle[k, j]), origin))
            _set_property(arrow, "visible", "boolean", bool(self.force_visible[k, j]))
            _set_property(arrow["shaft"], "scale", "vector3", [length, 1.0, 1.0])
            _set_property(arrow["head"], "position", "vector3", [length, 0.0, 0.0])

    def animation(self) -> Any:
        """The whole motion as a :class:`meshcat.animation.Animation` at ``frames.fps``."""
        anim = _meshcat().animation.Animation(default_framerate=self.frames.fps)
        for k in range(self.size):
            self.show(k, anim.at_frame(self.root, float(self.frames.frame[k])))
        return anim

    def _set_view(self, vis: Any) -> None:
        """Light background; look at the motion's centre from its right-hand side, from above, framing it all."""
        side = self.heading - math.pi / 2
        direction = np.array([math.cos(_ELEVATION) * math.cos(side), math.cos(_ELEVATION) * math.sin(side),
                              math.sin(_ELEVATION)])  # fmt: skip
        dx, dy, dz = _camera_distance(self.seen, direction) * direction
        self.viz.setBackgroundColor(col_top=[0.97, 0.97, 0.98], col_bot=[0.80, 0.82, 0.86])
        # meshcat's world axes, moved back to the world origin.
        vis["/Axes"].set_transform(_translation((self.shift[0], self.shift[1], 0.003)))  # above the grid
        vis["/Cameras/default"].set_transform(np.eye(4))
        # The camera node is in three.js' y-up axes: world (x, y, z) is (x, z, -y) there.
        vis["/Cameras/default/rotated/<object>"].set_property("position", [dx, dz, -dy])


# ---------------------------------------------------------------------------- static HTML
class _SceneRecorder:
    """A stand-in for meshcat's ``ViewerWindow`` that keeps the scene in memory.

    ``meshcat.Visualizer(window=_SceneRecorder())`` accepts the usual commands; its
    ``static_html()`` then returns one HTML page with meshcat's viewer and the scene
    inlined, as meshcat's server would, without starting a server. Floats are packed in
    single precision (ample for drawing) to halve the file.
    """

    def __init__(self, title: str, time_offset: float) -> None:
        from meshcat.servers.tree import SceneTree

        self.title = title
        self.time_offset = time_offset
        self.tree = SceneTree()
        self.animation: bytes | None = None

    def send(self, command: Any) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data, force_float_precision="single")
        kind = data["type"]
        path = [p for p in data.get("path", "").split("/") if p]
        if kind == "set_animation":
            self.animation = packed
        elif kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            node = find_node(self.tree, path)
            if kind == "set_object":
                node.object = packed
                node.properties = []
            elif kind == "set_transform":
                node.transform = packed
            elif kind == "set_property":
                node.properties.append(packed)
            else:
                raise MmPinError(f"the static replay cannot record the meshcat command {kind!r}")

    def get_scene(self) -> str:
        from meshcat.servers.tree import walk

        packed: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                packed.append(node.object)
            packed.extend(node.properties)
            if node.transform is not None:
                packed.append(node.transform)
        if self.animation is not None:
            packed.append(self.animation)
        calls = "\n".join(f'mmPinCommand("{base64.b64encode(b).decode("ascii")}");' for b in packed)
        viewer_js = _viewer_js()
        return _HTML.format(
            title=_html_escape(self.title), viewer_js=viewer_js, calls=calls, time_offset=repr(float(self.time_offset))
        )


def _viewer_js() -> str:
    """meshcat's bundled viewer script (``viewer/dist/main.min.js``), safe to inline in a ``<script>``."""
    path = Path(str(_meshcat().__file__)).parent / "viewer" / "dist" / "main.min.js"
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MmPinError(f"cannot read meshcat's viewer script {path}: {exc.strerror}") from exc
    return text.replace("</script", "<\\/script")


def _html_escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


# The page: meshcat's viewer, the scene's commands decoded synchronously (so that the
# scene is complete when the last script runs), and an optional `#t=<seconds>` seek.
_HTML = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
function mmPinCommand(b64) {{
  var s = atob(b64), bytes = new Uint8Array(s.length);
  for (var i = 0; i < s.length; i++) {{ bytes[i] = s.charCodeAt(i); }}
  viewer.handle_command_bytearray(bytes);
}}
{calls}
</script>
<script>
(function () {{
  var m = /(?:^#|[#&])t=([-+0-9.eE]+)/.exec(window.location.hash);
  if (m && viewer.animator.actions.length > 0) {{
    var t = parseFloat(m[1]) - {time_offset};
    viewer.animator.play();  // activates the actions (also when the page does not autoplay)
    viewer.animator.pause();
    viewer.animator.seek(t);
    viewer.animator.display_progress(Math.max(0, Math.min(viewer.animator.duration, t)));
  }}
}})();
</script>
</body>
</html>
"""


def write_replay_html(
    robot: MobileManipulator,
    table: Mapping[str, Any],
    path: str | Path,
    *,
    fps: float = DEFAULT_FPS,
    force_scale: float | None = None,
    autoplay: bool = True,
    title: str = "mm_pin replay",
) -> Path:
    """Write the replay of ``table`` as one self-contained HTML file (atomically).

    The file holds meshcat's viewer and the recorded animation; it needs no server and
    no network access. meshcat's "Animations" panel has play, pause, reset, a time
    slider and a speed factor (``timeScale``). Opening ``file.html#t=2.5`` shows the
    replay paused at ``t = 2.5 s`` (simulation time).

    Args:
        robot: The robot the result belongs to (its URDF's visual geometry is drawn).
        table: A result table with the columns of :data:`mm_pin.results.COLUMNS` (at
            least ``t``, the coordinates, ``yd1``, ``yd2``, ``w1..w4``).
        path: The HTML file to write.
        fps: Frames per second of the recorded animation [1/s].
        force_scale: Arrow length per newton [m/N]; by default the largest force's
            arrow shaft is 0.5 m long.
        autoplay: Start playing when the page opens.
        title: The page's title.

    Returns:
        ``path``.

    Raises:
        InputError: the table lacks a needed column or holds NaN, or ``fps`` is not positive.
        MmPinError: meshcat is not installed.
    """
    mc = _meshcat()
    frames = sample_frames(table, fps)
    recorder = _SceneRecorder(title, time_offset=float(frames.t[0]))
    vis = mc.Visualizer(window=recorder)
    scene = _ReplayScene(robot, frames, table, vis, force_scale)
    vis.set_animation(scene.animation(), play=autoplay, repetitions=1)
    html = vis.static_html()
    return atomic_write_text(Path(path), html)


# ---------------------------------------------------------------------------- files and CLI
def _robot_for(metadata: dict) -> MobileManipulator:
    """The paper's robot, with the parameters stored in the result's metadata if there are any."""
    import dataclasses

    from .model import MobileManipulator
    from .params import PaperParams

    params = metadata.get("params")
    names = {f.name for f in dataclasses.fields(PaperParams)}
    if isinstance(params, dict) and params and set(params) <= names:
        return MobileManipulator.paper(PaperParams(**params))
    return MobileManipulator.paper()


def replay_file(
    path_in: str | Path,
    html: str | Path | None = None,
    live: bool = False,
    speed: float = 1.0,
    *,
    once: bool = False,
    wait_for_browser: bool = True,
    fps: float = DEFAULT_FPS,
    robot: MobileManipulator | None = None,
    out: IO[str] | None = None,
) -> Path | None:
    """Replay a result file: write it as HTML (``html``), play it live (``live``), or both.

    Args:
        path_in: A result CSV, or NPZ (by its ``.npz`` suffix).
        html: The HTML file to write, if any.
        live: Play it in a live viewer (see :func:`play_live`).
        speed: Live playback speed factor.
        once: Live: return after playing once.
        wait_for_browser: Live: wait for a browser before playing.
        fps: Frames per second [1/s].
        robot: The robot; by default the paper's, with the parameters stored in the
            file's metadata under ``"params"`` if present.
        out: Where messages go (standard output by default).

    Returns:
        The HTML path if one was written, else ``None``.

    Raises:
        ResultFileError: the result file is missing, truncated or has wrong columns.
        InputError: neither ``html`` nor ``live`` was asked for, or a bad argument.
    """
    if html is None and not live:
        raise InputError("nothing to do: give an HTML file to write, or live=True")
    table, metadata = read_result(path_in)
    if robot is None:
        robot = _robot_for(metadata)
    written = None
    if html is not None:
        written = write_replay_html(robot, table, html, fps=fps, title=f"mm_pin replay: {Path(path_in).name}")
    if live:
        from .viewer import play_live

        play_live(robot, table, speed=speed, once=once, wait_for_browser=wait_for_browser, fps=fps, out=out)
    return written


def _cmd_replay(args: argparse.Namespace) -> int:
    from .model import MobileManipulator

    if not args.live and (args.speed is not None or args.once or args.no_wait):
        raise InputError("--speed, --once and --no-wait apply to --live only")
    robot = MobileManipulator.from_urdf(args.urdf) if args.urdf else None
    written = replay_file(
        args.result,
        html=args.html,
        live=args.live,
        speed=1.0 if args.speed is None else args.speed,
        once=args.once,
        wait_for_browser=not args.no_wait,
        fps=args.fps,
        robot=robot,
    )
    if written is not None:
        size = written.stat().st_size
        print(f"wrote {written} ({size / 1e6:.2f} MB); open it in a browser (no server needed)")
    return 0


def add_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``mm-pin replay RESULT (--html OUT.html | --live [--speed S] [--once])``.

    Args:
        subparsers: The object returned by ``ArgumentParser.add_subparsers()``.

    Returns:
        The ``replay`` sub-parser (its handler is in ``func``; it returns an exit code).
    """
    from .viewer import LOOPBACK

    p = subparsers.add_parser(
        "replay",
        help="replay a result in meshcat: a self-contained HTML file or a live viewer",
        description="Replay a simulation result (CSV or NPZ) in meshcat. --html writes one self-contained "
        "HTML file (append #t=SECONDS to its URL to open it paused there); --live serves a viewer on "
        f"{LOOPBACK} only and plays the result in real time.",
    )
    p.add_argument("result", help="the result file (.csv or .npz)")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--html", metavar="OUT.html", help="write the replay to this HTML file")
    mode.add_argument("--live", action="store_true", help=f"play it in a live viewer on {LOOPBACK}")
    p.add_argument("--speed", type=float, default=None, help="live playback speed factor (default 1)")
    p.add_argument("--once", action="store_true", help="live: exit after playing once instead of serving on")
    p.add_argument("--no-wait", action="store_true", help="live: play at once, without waiting for a browser")
    p.add_argument("--fps", type=float, default=DEFAULT_FPS, help=f"frames per second (default {DEFAULT_FPS:g})")
    p.add_argument("--urdf", help="the robot's URDF, if not the paper's robot")
    p.set_defaults(func=_cmd_replay)
    return p
