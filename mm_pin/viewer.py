"""The replay's meshcat scene, and a live viewer that listens on the loopback address only.

A result table is sub-sampled to a frame rate (:func:`sample_frames`) and drawn on a
:class:`meshcat.Visualizer` by :class:`ReplayScene`: the robot from its visual geometry
(:meth:`mm_pin.MobileManipulator.visual_model`, meshes included) through
:class:`pinocchio.visualize.MeshcatVisualizer`, the desired task line ``p_d(t)`` and the end
point's actual path (world frame), markers for P0, the reference point P_r and the current
desired point, and the disturbance ``w = [Fv_x, Fv_y, Fr_x, Fr_y(, Fr_z)]`` as arrows on P0
(horizontal) and on the end point (in 3-D for a spatial arm), shown only while they act.
:mod:`mm_pin.replay` records that scene into one HTML file; :func:`play_live` plays it here.

meshcat 0.3.2 starts its server as a subprocess whose ZMQ socket binds ``127.0.0.1`` but
whose HTTP/websocket server (tornado) listens on every interface. :class:`LoopbackMeshcatServer`
runs meshcat's own server class in a subprocess with that listening call pinned to
``127.0.0.1``; the process never outlives its owner. :func:`play_live` plays a result
through it in real time (times a speed factor).

meshcat's orbit controls always turn about the viewer's origin, so the scene is shifted to
put the centre of the motion there, with its own world-aligned ground grid (0.5 m cells,
wider for long paths) and meshcat's axes at the world origin.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import os
import queue
import re
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import IO, TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .errors import InputError, MissingDependency, MmPinError, UrdfError
from .model import PAPER_NAMES, RobotNames

_log = logging.getLogger("mm_pin")

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = [
    "DEFAULT_FPS",
    "ReplayFrames",
    "sample_frames",
    "ReplayScene",
    "meshcat_module",
    "LOOPBACK",
    "LOOPBACK_NAMES",
    "is_loopback_host",
    "LoopbackMeshcatServer",
    "play_live",
]

#: Default frame rate of the replay [1/s].
DEFAULT_FPS = 30.0

#: The only address the live viewer's sockets listen on.
LOOPBACK = "127.0.0.1"

# Scene layout: everything under one node that is shifted to centre the motion.
_ROOT = "mm_pin"
_GRID_STEP = 0.5  # finest ground grid spacing [m]
_MAX_GRID_LINES = 100  # grid lines per axis at most; longer paths get a wider spacing
_FOV = math.radians(75.0)  # meshcat's default vertical field of view
_COLOURS = {
    "desired": 0xD62728,  # desired task line and point (red)
    "end_path": 0x7B3FC4,  # actual end-point path (purple)
    "p0": 0xF2D01B,  # P0 marker (yellow)
    "p_ref": 0x18B7CC,  # P_r marker (cyan)
    "force": 0xD81B9C,  # disturbance arrows (magenta)
    "grid": 0xA8ACB4,  # ground grid (grey)
    "limit": 0xFF3B1F,  # a joint at one of its limits (orange-red)
}
#: A joint counts as at its limit in the replay when its speed or torque reaches this share of the
#: limit, or its coordinate comes this share of its range from an end (or goes beyond).
LIMIT_SHARE = 0.999
_MARKER_RADIUS = 0.03  # [m]
_SHAFT_RADIUS = 0.012  # [m]
_MAST_RADIUS = 0.005  # [m]
_HEAD_LENGTH = 0.08  # [m]
_HEAD_RADIUS = 0.03  # [m]
_ELEVATION = math.radians(45.0)  # the default camera's view from above the ground
_BODY_MARGIN = 0.35  # half the platform's footprint, kept in view around P0 [m]
_ABOVE_ROBOT = 0.15  # height of a spatial arm's P0 marker above the robot's top [m]
#: Shaft length of the largest force [m] when force_scale is not given and the robot has no geometry.
_LONGEST_ARROW = 0.5
#: Shaft length of the largest force, as a fraction of the diagonal of the robot's bounding box at the first
#: frame, when force_scale is not given: 0.39 m for the paper's robot (a 1.12 m diagonal), 0.59 m for TIAGo (1.69 m).
_ARROW_FRACTION = 0.35
_MAX_LINE_POINTS = 1500


def meshcat_module() -> ModuleType:
    """The ``meshcat`` package with the submodules used here, or an error with an install hint.

    Raises:
        MissingDependency: meshcat is not installed.
    """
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
        coords: The robot's coordinates ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]``,
            shape ``(n, 5 + n)`` [m, rad].
        desired: Desired task point ``p_d = (yd1, yd2)`` in the world frame, ``(n, 2)`` [m].
        w: Disturbance ``[Fv_x, Fv_y, Fr_x, Fr_y]`` (planar arm) or
            ``[Fv_x, Fv_y, Fr_x, Fr_y, Fr_z]`` (spatial arm) in the world frame,
            ``(n, 4)`` or ``(n, 5)`` [N].
        desired_height: For a spatial arm, the desired end point's height above P0
            (``yd5``), ``(n,)`` [m]; ``None`` for a planar arm.
    """

    t: np.ndarray
    frame: np.ndarray
    fps: float
    coords: np.ndarray
    desired: np.ndarray
    w: np.ndarray
    desired_height: np.ndarray | None = None

    @property
    def n_end(self) -> int:
        """Components of the end-point force: 2 (planar arm) or 3 (spatial arm)."""
        return int(self.w.shape[1]) - 2


def _needed(names: RobotNames) -> tuple[str, ...]:
    """The columns the replay reads for a robot with these names."""
    n_end = len(names.disturbance) - 2
    if n_end not in (2, 3):
        raise InputError(f"the disturbance must have 2 + 2 or 2 + 3 components, got {list(names.disturbance)}")
    height = ("yd5",) if n_end == 3 else ()
    return ("t", *names.coordinates, "yd1", "yd2", *height, *names.disturbance)


def _columns(table: Mapping[str, Any], names: RobotNames) -> dict[str, np.ndarray]:
    """The columns the replay needs, as equal-length finite float vectors, or :class:`InputError`."""
    needed = _needed(names)
    missing = [c for c in needed if c not in table]
    if missing:
        raise InputError(f"the result table lacks the columns {missing} needed by the replay "
                         f"(coordinates {list(names.coordinates)}, disturbance {list(names.disturbance)})")
    cols = {c: np.asarray(table[c], dtype=float).reshape(-1) for c in needed}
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


#: The most frames a replay records (memory and page size grow with them).
MAX_FRAMES = 100_000

#: The most frames a replay records when no ``fps`` is given: a longer result is recorded at a lower
#: rate, said in a warning of the ``mm_pin`` logger before the page is built. A frame costs about 2 kB
#: of page and a few milliseconds to build for the paper's robot (more for mesh robots): 3000 frames
#: are 100 s at 30 frames per second, a page of about 6 MB.
DEFAULT_MAX_FRAMES = 3000

#: A geometry's bounding box with a corner this far [m] from its frame is taken as unbounded (coal gives a
#: plane, a half space or an empty mesh sides at the largest double); it is left out of the scene's extent.
UNBOUNDED_EXTENT = 1e6


def replay_rate(duration: float, fps: float | None) -> float:
    """The frames per second [1/s] a replay of ``duration`` [s] records: ``fps`` as given (checked,
    at most :data:`MAX_FRAMES` frames, announced above :data:`DEFAULT_MAX_FRAMES`), or by default
    :data:`DEFAULT_FPS` lowered so that the replay has at most :data:`DEFAULT_MAX_FRAMES` frames
    (announced).

    Raises:
        InputError: ``fps`` is not a finite number > 0, or would make more than :data:`MAX_FRAMES`.
    """
    if fps is None:
        if duration * DEFAULT_FPS + 1 <= DEFAULT_MAX_FRAMES:
            return DEFAULT_FPS
        rate = (DEFAULT_MAX_FRAMES - 1) / duration
        _log.warning("the replay of %g s is recorded at %.3g frames per second, not %g: at most %d frames "
                     "(DEFAULT_MAX_FRAMES) keep the page small and quick to build; give fps= (--fps) for more",
                     duration, rate, DEFAULT_FPS, DEFAULT_MAX_FRAMES)
        return rate
    if isinstance(fps, (bool, np.bool_)) or not isinstance(fps, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be a finite number > 0, got {fps!r}")
    if duration * fps > MAX_FRAMES - 1:  # the frames are duration * fps + 1, the first and the last included
        raise InputError(f"{duration:g} s at fps={fps:g} would be {duration * fps + 1:.3g} frames; the replay takes "
                         f"at most {MAX_FRAMES} (lower --fps)")
    frames = int(math.floor(duration * fps + 1e-9)) + 1
    if frames > DEFAULT_MAX_FRAMES:
        _log.warning("the replay of %g s at fps=%g records %d frames (more than DEFAULT_MAX_FRAMES = %d): the page "
                     "grows by about 2 kB a frame for the paper's robot (more with meshes) and takes minutes to "
                     "build", duration, fps, frames, DEFAULT_MAX_FRAMES)
    return float(fps)


def sample_frames(table: Mapping[str, Any], fps: float | None = None,
                  names: RobotNames | None = None) -> ReplayFrames:
    """Sub-sample a result table to ``fps`` frames per second of simulation time.

    Coordinates and the desired point are interpolated linearly (angles are accumulated,
    so this is exact enough between samples); the disturbance is held from the latest
    sample at or before each frame time, so a force pulse starts and ends on the right
    frame instead of being blurred.

    Args:
        table: A result table (at least the columns ``t``, the coordinates, ``yd1``,
            ``yd2``, the disturbance and, for a spatial arm, ``yd5``).
        fps: Frames per second [1/s], > 0; by default :data:`DEFAULT_FPS`, lowered for a long
            result to keep at most :data:`DEFAULT_MAX_FRAMES` frames (:func:`replay_rate`).
        names: The names of the robot's coordinates and disturbance
            (:attr:`mm_pin.MobileManipulator.names`); default the paper's robot's
            (``x0 ... theta2``, ``w1..w4``).

    Raises:
        InputError: a column is missing or not finite, or ``fps`` is not positive.
    """
    names = PAPER_NAMES if names is None else names
    cols = _columns(table, names)
    t = cols["t"]
    duration = float(t[-1] - t[0])
    fps = replay_rate(duration, fps)
    n = int(math.floor(duration * fps + 1e-9)) + 1
    times = t[0] + np.arange(n) / fps
    if times[-1] < t[-1] - 1e-9 / fps:
        times = np.append(times, t[-1])
    times = np.minimum(times, t[-1])
    coords = np.column_stack([np.interp(times, t, cols[c]) for c in names.coordinates])
    desired = np.column_stack([np.interp(times, t, cols[c]) for c in ("yd1", "yd2")])
    height = np.interp(times, t, cols["yd5"]) if "yd5" in cols else None
    held = np.clip(np.searchsorted(t, times, side="right") - 1, 0, t.size - 1)
    w = np.column_stack([cols[c][held] for c in names.disturbance])
    return ReplayFrames(t=times, frame=(times - t[0]) * fps, fps=float(fps), coords=coords, desired=desired, w=w,
                        desired_height=height)


# ---------------------------------------------------------------------------- scene
def _pose(rotation: np.ndarray, p: ArrayLike = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The homogeneous transform ``[rotation, p; 0, 1]`` (4, 4)."""
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = p
    return T


def _translation(p: ArrayLike) -> np.ndarray:
    return _pose(np.eye(3), p)


def _rotation_z(angle: float, p: ArrayLike = (0.0, 0.0, 0.0)) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return _pose(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), p)


def _rotation_onto(direction: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) that maps +x onto ``direction`` (3,), non-zero.

    Its y axis is horizontal, so a horizontal direction gives a turn about z alone.
    """
    x = direction / np.linalg.norm(direction)
    y = np.cross((0.0, 0.0, 1.0), x)
    norm = np.linalg.norm(y)
    y = y / norm if norm > 1e-9 else np.array([0.0, 1.0, 0.0])  # a vertical direction
    return np.column_stack((x, y, np.cross(x, y)))


def _grid_step(span: float) -> float:
    """The finest spacing of the series 0.5, 1, 2, 5, 10, 20, 50 ... m with at most
    :data:`_MAX_GRID_LINES` lines over ``span`` [m]."""
    for exponent in range(-1, 308):  # 10.0 ** 309 overflows; 5e307 m steps cover any finite span
        for mantissa in (1.0, 2.0, 5.0):
            step = mantissa * 10.0**exponent
            if step >= _GRID_STEP - 1e-12 and span / step + 2 <= _MAX_GRID_LINES:
                return step
    raise InputError(f"the ground grid cannot cover a span of {span:g} m")


def _grid_segments(lo: np.ndarray, hi: np.ndarray, margin: float = 1.0) -> np.ndarray:
    """End points ``(2 m, 3)`` of a world-aligned ground grid covering ``[lo, hi]`` plus ``margin`` [m].

    The lines lie on multiples of the spacing (:func:`_grid_step` of the longer side), and
    each line is cut into cell-long segments. At most :data:`_MAX_GRID_LINES` lines per
    axis, so at most ``4 (N - 1) N`` points whatever the distance travelled.
    """
    lo, hi = np.asarray(lo, dtype=float) - margin, np.asarray(hi, dtype=float) + margin
    step = _grid_step(float(np.max(hi - lo)))
    xs, ys = (np.arange(math.floor(a / step), math.ceil(b / step) + 1) * step for a, b in zip(lo, hi, strict=True))

    def segments(along: np.ndarray, across: np.ndarray) -> np.ndarray:
        """Cell edges along the first axis, one row of them per line at ``across``."""
        a, c = np.meshgrid(along[:-1], across)
        b = np.broadcast_to(along[1:], a.shape)
        start = np.column_stack((a.ravel(), c.ravel()))
        stop = np.column_stack((b.ravel(), c.ravel()))
        return np.stack((start, stop), axis=1).reshape(-1, 2)

    along_x = segments(xs, ys)
    along_y = segments(ys, xs)[:, ::-1]
    points = np.vstack((along_x, along_y))
    return np.column_stack((points, np.zeros(len(points))))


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


def _drawing_failure(text: str, mesh_paths: Mapping[str, str]) -> str | None:
    """One line naming the geometry object and its mesh file, if ``text`` is pinocchio's
    warning that it could not draw that object; else ``None``."""
    loading = re.match(r"Error while loading geometry object: (.*?)\s*Error message:\s*(.*)", text, re.S)
    unsupported = re.match(r"The geometry object named (.*?) is not supported", text)
    if loading:
        name, why = loading.group(1).strip(), " ".join(loading.group(2).split())
    elif unsupported:
        name, why = unsupported.group(1).strip(), "its geometry cannot be drawn in meshcat"
    else:
        return None
    path = mesh_paths.get(name)
    return f"{name} (mesh {path}): {why}" if path else f"{name}: {why}"


@contextlib.contextmanager
def _drawing_failures_raise(visual_model: pin.GeometryModel) -> Iterator[None]:
    """Turn pinocchio's warnings about a geometry object it could not draw into :class:`UrdfError`.

    Other warnings are passed on unchanged.
    """
    mesh_paths = {g.name: g.meshPath for g in visual_model.geometryObjects if g.meshPath}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    failures = []
    for w in caught:
        failure = _drawing_failure(str(w.message), mesh_paths)
        if failure is not None:
            failures.append(failure)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if failures:
        raise UrdfError(f"cannot draw the robot's visual geometry: {'; '.join(failures)}")


def _geometry_corners(model: pin.Model, visual_model: pin.GeometryModel, configurations: np.ndarray) -> np.ndarray:
    """The corners ``(m, 3)`` [m] of every geometry object's local bounding box, in the world
    frame, at each configuration (objects without a bounded box are left out: a plane, a half space, an
    empty mesh, whose sides coal puts at the largest double)."""
    boxes = []
    for g in visual_model.geometryObjects:
        try:
            g.geometry.computeLocalAABB()
            lo, hi = np.asarray(g.geometry.aabb_local.min_), np.asarray(g.geometry.aabb_local.max_)
        except (AttributeError, RuntimeError):
            lo = hi = np.full(3, np.nan)
        scale = np.asarray(g.meshScale, dtype=float)
        corners = np.array([[(hi if (i >> a) & 1 else lo)[a] for a in range(3)] for i in range(8)]) * scale
        bounded = np.all(lo <= hi) and np.all(np.abs(corners) < UNBOUNDED_EXTENT)
        boxes.append(corners if bounded else np.empty((0, 3)))
    data = model.createData()
    geometry_data = pin.GeometryData(visual_model)
    out = []
    for q in configurations:
        pin.updateGeometryPlacements(model, data, visual_model, geometry_data, q)
        for k, corners in enumerate(boxes):
            placement = geometry_data.oMg[k]
            out.append(corners @ placement.rotation.T + placement.translation)
    return np.vstack(out) if out else np.empty((0, 3))


def _limit_flags(robot: MobileManipulator, frames: ReplayFrames, table: Mapping[str, Any]
                 ) -> tuple[list[str], np.ndarray]:
    """The joints that reach one of their description's limits somewhere in the replay, and per frame
    which of them is at it (``(n_frames, n_joints)`` booleans): a coordinate within ``1 - LIMIT_SHARE``
    of its range from an end, a speed or a torque of ``LIMIT_SHARE`` of its limit or more. Speeds and
    torques are read from the table where it has them (a table without them marks positions only)."""
    from .limits import limits_of

    limits = limits_of(robot)
    n = len(frames.t)
    flags = np.zeros((n, robot.nzeta), dtype=bool)
    span = limits.upper - limits.lower
    with np.errstate(invalid="ignore"):
        margin = np.minimum(frames.coords[:, 3:] - limits.lower, limits.upper - frames.coords[:, 3:])
        flags |= np.isfinite(span) & (margin <= (1.0 - LIMIT_SHARE) * np.where(np.isfinite(span), span, 0.0))
    t = np.asarray(table["t"], dtype=float).reshape(-1)
    for names, bound in ((robot.names.zeta, limits.velocity), (robot.names.inputs, limits.effort)):
        if not all(c in table for c in names):
            continue
        for k, col in enumerate(names):
            values = np.asarray(table[col], dtype=float).reshape(-1)
            if np.isfinite(bound[k]) and values.size == t.size and np.all(np.isfinite(values)):
                flags[:, k] |= np.abs(np.interp(frames.t, t, values)) >= LIMIT_SHARE * bound[k]
    used = np.flatnonzero(flags.any(axis=0))
    return [limits.joints[k] for k in used], flags[:, used]


def _frame_forces(w: np.ndarray) -> np.ndarray:
    """The disturbance ``(n, 4 or 5)`` as the two forces ``(n, 2, 3)``: on P0 (horizontal), on the end point."""
    forces = np.zeros((len(w), 2, 3))
    forces[:, 0, :2] = w[:, :2]
    forces[:, 1, : w.shape[1] - 2] = w[:, 2:]
    return forces


class ReplayScene:
    """The replay's scene on one meshcat visualizer, and the robot's pose at each frame.

    Args:
        robot: The robot the result belongs to (its :meth:`visual_model` is drawn).
        frames: The frames to show (:func:`sample_frames` with ``robot.names``).
        table: The result table the frames come from (its lines are drawn from all rows).
        vis: The :class:`meshcat.Visualizer` to draw on.
        force_scale: Arrow length per newton [m/N]; by default the largest force's
            arrow shaft is 0.35 times the diagonal of the robot's bounding box (0.5 m when it
            has no geometry), so that the arrows scale with the robot.

    Raises:
        InputError: the frames do not fit the robot, or a bad ``force_scale``.
        UrdfError: a mesh of the robot's visual geometry cannot be found, read or drawn.
        MissingDependency: meshcat is not installed.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        frames: ReplayFrames,
        table: Mapping[str, Any],
        vis: Any,
        force_scale: float | None,
    ) -> None:
        mc = meshcat_module()
        mg = mc.geometry
        from pinocchio.visualize import MeshcatVisualizer

        names = robot.names
        if frames.coords.shape[1] != robot.n_coordinates or frames.w.shape[1] != robot.n_disturbance:
            raise InputError(f"the frames have {frames.coords.shape[1]} coordinates and {frames.w.shape[1]} "
                             f"disturbance components; the robot has {robot.n_coordinates} and {robot.n_disturbance}")
        visual_model = robot.visual_model(placeholders=True)  # a missing mesh: a placeholder and one warning
        self.frames = frames
        model = robot.model
        data = model.createData()

        # Kinematics of every frame: q, and P0, P_r, end point in the world frame.
        self.q = np.array([robot.configuration_from_coordinates(c) for c in frames.coords])
        points = np.empty((len(self.q), 3, 3))
        for k, q in enumerate(self.q):
            pin.framesForwardKinematics(model, data, q)
            for j, fid in enumerate((robot.frame_p0, robot.frame_ref, robot.frame_end)):
                points[k, j] = data.oMf[fid].translation
        # The robot's extent: its visual geometry's boxes at a few frames.
        sampled = np.unique(np.linspace(0, len(self.q) - 1, 8).astype(int))
        extent = _geometry_corners(model, visual_model, self.q[sampled])
        top = float(extent[:, 2].max()) if len(extent) else float(points[:, :, 2].max())
        # Overlays are drawn at the arm's height, above the deck, so that they stay visible; for
        # a spatial arm, the desired point at its own height, and P0's marker and force above
        # the robot (at the arm's height they would be inside a tall robot's body).
        self.height = float(np.median(points[:, 2, 2]))
        n = len(points)
        spatial = frames.desired_height is not None
        self.p0 = np.column_stack((points[:, 0, :2], np.full(n, top + _ABOVE_ROBOT if spatial else self.height)))
        self.p_ref = points[:, 1]
        self.end = points[:, 2]
        height = frames.desired_height
        z_desired = np.full(n, self.height) if height is None else height + robot.p0_height
        self.desired = np.column_stack((frames.desired, z_desired))

        # Lines from the full table (decimated), not only from the frames.
        cols = _columns(table, names)
        rows = np.unique(np.linspace(0, cols["t"].size - 1, min(cols["t"].size, _MAX_LINE_POINTS)).astype(int))
        end_line = np.empty((rows.size, 3))
        for i, row in enumerate(rows):
            q = robot.configuration_from_coordinates(np.array([cols[c][row] for c in names.coordinates]))
            pin.framesForwardKinematics(model, data, q)
            end_line[i] = data.oMf[robot.frame_end].translation
        line_z = cols["yd5"][rows] + robot.p0_height if "yd5" in cols else np.full(rows.size, self.height)
        desired_line = np.column_stack((cols["yd1"][rows], cols["yd2"][rows], line_z))

        # Forces: one scale [m/N] for both arrows, so that their lengths compare.
        forces = _frame_forces(frames.w)
        magnitude = np.linalg.norm(forces, axis=2)
        largest = float(magnitude.max())
        if force_scale is None:  # the longest arrow a fixed fraction of the robot's size, so it never hides it
            body = _geometry_corners(model, visual_model, self.q[:1])
            size = float(np.linalg.norm(np.ptp(body, axis=0))) if len(body) else 0.0
            longest = _ARROW_FRACTION * size if size > 0 else _LONGEST_ARROW
            self.longest_arrow = longest
            force_scale = longest / largest if largest > 0 else 0.0
        elif not (math.isfinite(force_scale) and force_scale >= 0):
            raise InputError(f"force_scale must be finite and >= 0 [m/N], got {force_scale}")
        self.force_visible = magnitude > 1e-9 * max(1.0, largest)
        self.force_length = np.maximum(force_scale * magnitude, 1e-3)
        # Each arrow's +x along its force; an arrow keeps its last direction while hidden.
        self.force_rotation = np.empty((n, 2, 3, 3))
        for j in range(2):
            rotation = np.eye(3)
            for k in range(n):
                if self.force_visible[k, j]:
                    rotation = _rotation_onto(forces[k, j])
                self.force_rotation[k, j] = rotation

        # What the camera must see: every drawn point, the arrows' tips, the robot, and the
        # platform's footprint along its path.
        xy = np.vstack((self.p0[:, :2], self.end[:, :2], self.desired[:, :2], desired_line[:, :2], end_line[:, :2]))
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        body = np.array([[dx, dy] for dx in (-_BODY_MARGIN, _BODY_MARGIN) for dy in (-_BODY_MARGIN, _BODY_MARGIN)])
        corners = (self.p0[:, None, :2] + body[None]).reshape(-1, 2)
        footprint = np.column_stack((corners, np.full(len(corners), self.height)))
        origins = np.stack((self.p0, self.end), axis=1)  # (n, 2, 3)
        tips = origins + self.force_rotation[..., 0] * (self.force_length + _HEAD_LENGTH)[..., None]
        seen = np.vstack((self.p0, self.end, self.desired, desired_line, end_line, footprint, extent,
                          tips[self.force_visible]))
        # Centre the motion on the origin (meshcat's camera orbits the origin): its middle in
        # x and y, and half-way up what is drawn.
        self.shift = -0.5 * np.array([lo[0] + hi[0], lo[1] + hi[1], seen[:, 2].min() + seen[:, 2].max()])
        self.seen = seen + self.shift
        travel = self.p0[-1, :2] - self.p0[0, :2]
        self.heading = math.atan2(travel[1], travel[0]) if np.linalg.norm(travel) > 1e-6 else 0.0

        # The robot, through Pinocchio's visualizer.
        self.root = vis[_ROOT]
        self.root.set_transform(_translation(self.shift))
        self.viz = MeshcatVisualizer(model, None, visual_model)
        self.viz.initViewer(viewer=self.root)
        with _drawing_failures_raise(visual_model):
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
        # A mast from P0 on the floor up to its marker (an upright cylinder: meshcat's lie along y).
        mast_height = float(self.p0[0, 2])
        overlays["P0_mast"]["mesh"].set_object(
            mg.Mesh(mg.Cylinder(mast_height, _MAST_RADIUS), mg.MeshLambertMaterial(color=_COLOURS["p0"]))
        )
        upright = _pose(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]), (0.0, 0.0, 0.5 * mast_height))
        overlays["P0_mast"]["mesh"].set_transform(upright)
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
        # A marker on every joint at one of its URDF limits (position, speed, torque), frame by frame.
        self.limit_joints, self.at_limit = _limit_flags(robot, frames, table)
        # Drawn over the robot (no depth test, in the transparent pass): a joint sits inside its links.
        on_top = mg.MeshLambertMaterial(color=_COLOURS["limit"], transparent=True, opacity=0.9, depthTest=False)
        for name in self.limit_joints:
            overlays[f"limit_{name}"].set_object(mg.Mesh(mg.Sphere(1.3 * _MARKER_RADIUS), on_top))
        self._joint_ids = [robot.joint_ids[robot.wheel_joints.index(j)] if j in robot.wheel_joints
                           else robot.joint_ids[2 + robot.arm_joints.index(j)] for j in self.limit_joints]
        self._data = data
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
        overlays["P0_mast"].set_transform(_translation((self.p0[k, 0], self.p0[k, 1], 0.0)))
        overlays["P_r"].set_transform(_translation(self.p_ref[k]))
        if self.limit_joints:
            pin.forwardKinematics(self.viz.model, self._data, self.q[k])
            for j, (name, jid) in enumerate(zip(self.limit_joints, self._joint_ids, strict=True)):
                marker = overlays[f"limit_{name}"]
                marker.set_transform(_translation(self._data.oMi[jid].translation))
                _set_property(marker, "visible", "boolean", bool(self.at_limit[k, j]))
        for j, (name, origin) in enumerate((("force_P0", self.p0[k]), ("force_end", self.end[k]))):
            arrow = overlays[name]
            length = float(self.force_length[k, j])
            arrow.set_transform(_pose(self.force_rotation[k, j], origin))
            _set_property(arrow, "visible", "boolean", bool(self.force_visible[k, j]))
            _set_property(arrow["shaft"], "scale", "vector3", [length, 1.0, 1.0])
            _set_property(arrow["head"], "position", "vector3", [length, 0.0, 0.0])

    def animation(self) -> Any:
        """The whole motion as a :class:`meshcat.animation.Animation` at ``frames.fps``."""
        anim = meshcat_module().animation.Animation(default_framerate=self.frames.fps)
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
        vis["/Axes"].set_transform(_translation(self.shift + (0.0, 0.0, 0.003)))  # above the grid
        vis["/Cameras/default"].set_transform(np.eye(4))
        # The camera node is in three.js' y-up axes: world (x, y, z) is (x, z, -y) there.
        vis["/Cameras/default/rotated/<object>"].set_property("position", [dx, dz, -dy])


# ---------------------------------------------------------------------------- live server
#: The host names the live viewer answers (with any port).
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


def is_loopback_host(host: str) -> bool:
    """Whether an HTTP ``Host`` header (``name`` or ``name:port``) names this machine's loopback."""
    host = host.strip().lower()
    name = host.split("]")[0] + "]" if host.startswith("[") else host.rsplit(":", 1)[0]
    return name in LOOPBACK_NAMES


def _serve_loopback(parent_pid: int) -> None:
    """Entry point of the server subprocess: meshcat's server, listening on :data:`LOOPBACK` only.

    meshcat's ``ZMQWebSocketBridge`` binds its ZMQ socket to its ``host`` but calls
    tornado's ``Application.listen(port)`` without an address, which listens on every
    interface; this subclass pins that call to ``127.0.0.1`` (and fixes the reply to
    meshcat's ``wait`` command). The process stops by itself when its parent dies.
    """
    import tornado.ioloop
    import tornado.web
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    # Only loopback host names are answered: a page of another site that resolves its own name to
    # 127.0.0.1 (DNS rebinding) sends its own name as Host and is refused.
    prepare = tornado.web.RequestHandler.prepare

    def loopback_only(handler: Any) -> Any:
        if not is_loopback_host(handler.request.host):
            raise tornado.web.HTTPError(403, "this viewer answers loopback host names only")
        return prepare(handler)

    # this process serves the viewer and nothing else
    tornado.web.RequestHandler.prepare = loopback_only  # type: ignore[method-assign,assignment]

    class LoopbackBridge(ZMQWebSocketBridge):  # type: ignore[misc]
        def wait_for_websockets(self) -> None:
            # meshcat answers "wait" on the raw ZMQ socket from a timer callback, outside its
            # stream's handler; with pyzmq 27 and tornado 6 the stream then delivers no more
            # requests and every later command hangs. Answering through the stream does not.
            if self.websocket_pool:
                self.zmq_stream.send(b"ok")
            else:
                self.ioloop.call_later(0.1, self.wait_for_websockets)

        def make_app(self) -> Any:
            app = super().make_app()
            listen = app.listen

            def listen_on_loopback(port: int, address: str = "", **kwargs: Any) -> Any:
                return listen(port, address=LOOPBACK, **kwargs)

            app.listen = listen_on_loopback
            return app

    bridge = LoopbackBridge(host=LOOPBACK)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    # Nothing more goes to the parent's pipe, which is no longer read.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)

    def stop_if_orphaned() -> None:
        if os.getppid() != parent_pid:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(stop_if_orphaned, 250).start()
    bridge.run()


#: How often a command waiting for the server's reply checks that the server still runs [ms]: a reply
#: may take long (a large mesh, a loaded machine) and is awaited as long as the server lives.
REPLY_POLL_MS = 200


class _ServerSocket:
    """meshcat's request socket to a :class:`LoopbackMeshcatServer`, which waits for a reply only while
    the server runs: a command to a server that has ended raises :class:`MmPinError` at once, and one
    whose server ends while it waits raises within :data:`REPLY_POLL_MS`. (meshcat's own socket waits
    forever, and after the server's death may even reach another meshcat server that took its port.)"""

    def __init__(self, sock: Any, server: LoopbackMeshcatServer) -> None:
        self._sock = sock
        self._server = server

    def _check(self) -> None:
        if not self._server.running():
            raise self._server.stopped_error()

    def send(self, *args: Any, **kwargs: Any) -> Any:
        self._check()
        return self._sock.send(*args, **kwargs)

    def send_multipart(self, *args: Any, **kwargs: Any) -> Any:
        self._check()
        return self._sock.send_multipart(*args, **kwargs)

    def recv(self, *args: Any, **kwargs: Any) -> Any:
        while not self._sock.poll(REPLY_POLL_MS):
            self._check()
        return self._sock.recv(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sock, name)


class LoopbackMeshcatServer:
    """A meshcat server subprocess whose sockets listen on ``127.0.0.1`` only.

    Use it as a context manager: the process is terminated on exit (also on Ctrl-C and
    at interpreter exit), and it stops by itself if this process dies.

    Attributes:
        zmq_url: Where :class:`meshcat.Visualizer` sends commands (``tcp://127.0.0.1:...``).
        web_url: The viewer's URL (``http://127.0.0.1:.../static/``).
        process: The server's :class:`subprocess.Popen`.

    Args:
        startup_timeout: How long the server may take to start [s]: minutes, since a loaded
            machine starts a Python process many times slower than a quiet one, and the wait only
            has to tell a server that will never start from a slow one.
    """

    def __init__(self, startup_timeout: float = 180.0) -> None:
        self.startup_timeout = float(startup_timeout)
        self.process: subprocess.Popen[bytes] | None = None
        self.zmq_url = ""
        self.web_url = ""
        self._stderr: IO[bytes] | None = None
        self._sockets: list[Any] = []

    @property
    def pid(self) -> int:
        """The server process's id."""
        if self.process is None:
            raise MmPinError("the meshcat server is not running")
        return int(self.process.pid)

    def running(self) -> bool:
        """Whether the server process is alive."""
        return self.process is not None and self.process.poll() is None

    def start(self) -> LoopbackMeshcatServer:
        """Start the server and wait until it reports its URLs.

        Raises:
            MmPinError: the server did not start within ``startup_timeout`` seconds.
        """
        meshcat_module()
        code = f"import sys; from {__name__} import _serve_loopback; _serve_loopback(int(sys.argv[1]))"
        env = dict(os.environ)
        package_parent = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (package_parent, env.get("PYTHONPATH", "")) if p)
        self._stderr = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-c", code, str(os.getpid())],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            env=env,
            start_new_session=True,  # Ctrl-C reaches this process only; it stops the server
        )
        atexit.register(self.stop)
        lines: queue.Queue[str] = queue.Queue()
        stdout = self.process.stdout
        assert stdout is not None

        def read() -> None:
            for raw in iter(stdout.readline, b""):
                lines.put(raw.decode("utf-8", "replace").strip())
                if raw.startswith(b"web_url="):
                    break
            lines.put("")

        threading.Thread(target=read, daemon=True).start()
        deadline = time.monotonic() + self.startup_timeout
        urls: dict[str, str] = {}
        try:
            while "web_url" not in urls:
                try:
                    line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
                except queue.Empty:
                    raise MmPinError(f"the meshcat server did not start within {self.startup_timeout:g} s") from None
                if not line:
                    raise MmPinError(f"the meshcat server exited at start-up: {self._error_output()}")
                key, _, value = line.partition("=")
                urls[key] = value
        except BaseException:
            self.stop()
            raise
        self.zmq_url, self.web_url = urls["zmq_url"], urls["web_url"]
        return self

    def _error_output(self) -> str:
        if self.process is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout=2.0)
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        text = self._stderr.read().decode("utf-8", "replace").strip()
        return text.splitlines()[-1] if text else "(no error output)"

    def visualizer(self) -> Any:
        """A :class:`meshcat.Visualizer` connected to this server (closed by :meth:`stop`).

        Its commands raise :class:`MmPinError` once the server has ended (killed, crashed) instead of
        waiting for a reply forever (see :class:`_ServerSocket`)."""
        meshcat_module()  # first: it imports meshcat without its deprecation warning
        import meshcat.visualizer
        import zmq

        # meshcat's own window asks the server for its URL on a socket that waits forever (and then opens a
        # second one): this window is given the URL known here and only the watched socket.
        window = meshcat.visualizer.ViewerWindow.__new__(meshcat.visualizer.ViewerWindow)
        window.server_proc, window.zmq_url, window.web_url = None, self.zmq_url, self.web_url
        sock = window.context.socket(zmq.REQ)
        sock.connect(self.zmq_url)
        self._sockets.append(sock)
        window.zmq_socket = _ServerSocket(sock, self)
        return meshcat.visualizer.Visualizer(window=window)

    def stopped_error(self) -> MmPinError:
        """The error for a server that ended while in use: its exit code and its last line of error output."""
        code = self.process.poll() if self.process is not None else None
        return MmPinError(f"the meshcat server stopped unexpectedly (exit code {code}): {self._error_output()}")

    def stop(self) -> None:
        """Close the visualizers' sockets and end the server process (idempotent)."""
        for sock in self._sockets:
            sock.close(linger=0)
        self._sockets.clear()
        proc, self.process = self.process, None
        if proc is not None:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        atexit.unregister(self.stop)

    def __enter__(self) -> LoopbackMeshcatServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def play_live(
    robot: MobileManipulator,
    table: Mapping[str, Any],
    *,
    speed: float = 1.0,
    once: bool = False,
    wait_for_browser: bool = True,
    fps: float | None = None,
    force_scale: float | None = None,
    out: IO[str] | None = None,
) -> None:
    """Play ``table`` in a live meshcat viewer on ``127.0.0.1``, in real time times ``speed``.

    Prints the viewer's URL, waits for a browser to connect (unless
    ``wait_for_browser`` is false), plays the motion once, then loads the same
    animation controls as the HTML replay and serves until Ctrl-C (or returns at once
    if ``once``). The server process ends when this function returns or raises.

    Args:
        robot: The robot the result belongs to.
        table: A result table with the robot's columns (see :func:`sample_frames`).
        speed: Playback speed factor, > 0 (2 plays twice as fast as real time).
        once: Return after playing once instead of serving until interrupted.
        wait_for_browser: Start playing only once a browser has opened the URL.
        fps: Frames per second of the playback [1/s] (default: see :func:`sample_frames`).
        force_scale: Arrow length per newton [m/N] (see :class:`ReplayScene`).
        out: Where the URL and progress messages go (standard output by default).

    Raises:
        InputError: bad ``speed``, ``fps`` or table.
        UrdfError: a mesh of the robot cannot be found or drawn.
        MmPinError: the server did not start or stopped unexpectedly.
        KeyboardInterrupt: Ctrl-C, once the server has stopped (``mm-pin`` then exits 130).
    """
    if not (math.isfinite(speed) and speed > 0):
        raise InputError(f"speed must be finite and > 0, got {speed}")
    out = sys.stdout if out is None else out
    frames = sample_frames(table, fps, robot.names)

    def say(text: str) -> None:
        print(text, file=out, flush=True)

    with LoopbackMeshcatServer() as server:
        try:
            vis = server.visualizer()
            scene = ReplayScene(robot, frames, table, vis, force_scale)
            say(f"meshcat viewer (listening on {LOOPBACK} only, server pid {server.pid}): {server.web_url}")
            if wait_for_browser:
                say("waiting for a browser to open that URL (Ctrl-C to stop) ...")
                vis.wait()
            duration = float(frames.t[-1] - frames.t[0])
            say(f"playing {duration:g} s of simulation at speed x{speed:g}")
            start = time.monotonic()
            for k in range(scene.size):
                due = start + (frames.t[k] - frames.t[0]) / speed
                lag = time.monotonic() - due
                if lag < 0:
                    time.sleep(-lag)
                elif lag > 1.0 / frames.fps and k < scene.size - 1:
                    continue  # behind real time: drop this frame
                scene.show(k)
            vis.set_animation(scene.animation(), play=False, repetitions=1)
            if once:
                return
            say("done; the animation controls are in the viewer's panel. Serving until Ctrl-C ...")
            while server.running():
                time.sleep(0.2)
            raise server.stopped_error()
        except KeyboardInterrupt:
            say("stopped")
            raise  # the server stops on the way out; the command line exits 130
