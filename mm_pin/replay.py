"""Replay a simulation result in meshcat: one self-contained HTML file, or a live viewer.

The scene (the robot drawn from its visual geometry, meshes included, the desired task
line and the end point's path, markers for P0, P_r and the desired point, the disturbance
forces as arrows while they act) is :class:`mm_pin.viewer.ReplayScene`. Two ways to watch:

* :func:`write_replay_html` records the motion into a :class:`meshcat.animation.Animation`
  (sub-sampled to ``fps`` frames per second) and writes one HTML file with meshcat's
  viewer inlined: no server and no network access, just open it. Append ``#t=2.5`` to the
  file's URL to open it paused at ``t = 2.5 s``.
* :func:`mm_pin.viewer.play_live` starts a meshcat server that listens on the loopback
  address ``127.0.0.1`` only, prints its URL, plays the result in real time (times a speed
  factor) and serves until interrupted.

:func:`replay_file` replays a saved result with the robot it was computed with (rebuilt
from the result's metadata, see :meth:`mm_pin.MobileManipulator.from_metadata`), and
:func:`add_cli` registers ``mm-pin replay``. This module uses :mod:`mm_pin.viewer`, never
the other way round.
"""

from __future__ import annotations

import argparse
import base64
import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from .errors import InputError, MmPinError, cannot_write
from .io import atomic_write_text
from .results import check_manifest, check_recorded_outputs, read_result
from .viewer import (
    DEFAULT_FPS,
    DEFAULT_MAX_FRAMES,
    LOOPBACK,
    ReplayFrames,
    ReplayScene,
    meshcat_module,
    play_live,
    sample_frames,
)

if TYPE_CHECKING:
    from .model import MobileManipulator
    from .params import PaperParams

__all__ = [
    "DEFAULT_FPS",
    "ReplayFrames",
    "sample_frames",
    "write_replay_html",
    "replay_file",
    "read_result",
    "add_cli",
]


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
    path = Path(str(meshcat_module().__file__)).parent / "viewer" / "dist" / "main.min.js"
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
    fps: float | None = None,
    force_scale: float | None = None,
    autoplay: bool = True,
    title: str = "mm_pin replay",
) -> Path:
    """Write the replay of ``table`` as one self-contained HTML file (atomically).

    The file holds meshcat's viewer, the robot's meshes and the recorded animation; it
    needs no server and no network access. meshcat's "Animations" panel has play, pause,
    reset, a time slider and a speed factor (``timeScale``). Opening ``file.html#t=2.5``
    shows the replay paused at ``t = 2.5 s`` (simulation time).

    Args:
        robot: The robot the result belongs to (its :meth:`visual_model` is drawn).
        table: A result table with the robot's columns (:meth:`SimulationResult.table`;
            at least ``t``, the coordinates, ``yd1``, ``yd2``, the disturbance and, for a
            spatial arm, ``yd5``).
        path: The HTML file to write.
        fps: Frames per second of the recorded animation [1/s]; by default 30, lowered for a
            result longer than 100 s to keep at most 3000 frames, with a warning
            (:func:`mm_pin.viewer.replay_rate`).
        force_scale: Arrow length per newton [m/N]; by default the largest force's
            arrow shaft is 0.35 times the diagonal of the robot's bounding box (0.5 m when it
            has no geometry), so that the arrows scale with the robot.
        autoplay: Start playing when the page opens.
        title: The page's title.

    Returns:
        ``path``.

    Raises:
        InputError: the table lacks a needed column or holds NaN, ``fps`` is not positive, or
            ``path`` is a folder or cannot be written.
        UrdfError: a mesh of the robot cannot be found, read or drawn (nothing is written).
        MissingDependency: meshcat is not installed.
    """
    path = Path(path)
    if path.is_dir():
        raise cannot_write("the replay", path, IsADirectoryError(21, "Is a directory"))
    mc = meshcat_module()
    frames = sample_frames(table, fps, robot.names)
    recorder = _SceneRecorder(title, time_offset=float(frames.t[0]))
    vis = mc.Visualizer(window=recorder)
    scene = ReplayScene(robot, frames, table, vis, force_scale)
    vis.set_animation(scene.animation(), play=autoplay, repetitions=1)
    html = vis.static_html()
    try:
        return atomic_write_text(path, html)
    except OSError as exc:
        raise cannot_write("the replay", path, exc) from exc


# ---------------------------------------------------------------------------- files and CLI
def _stored_params(metadata: Mapping[str, Any]) -> PaperParams | None:
    """The paper's parameters stored in a result's metadata (``"params"``), if valid."""
    from .params import PaperParams

    params = metadata.get("params")
    fields = {f.name for f in dataclasses.fields(PaperParams)}
    if isinstance(params, dict) and params and set(params) <= fields:
        return PaperParams(**params)
    return None


def replay_file(
    path_in: str | Path,
    html: str | Path | None = None,
    live: bool = False,
    speed: float = 1.0,
    *,
    once: bool = False,
    wait_for_browser: bool = True,
    fps: float | None = None,
    robot: MobileManipulator | str | None = None,
    out: IO[str] | None = None,
) -> Path | None:
    """Replay a result file: write it as HTML (``html``), play it live (``live``), or both.

    Args:
        path_in: A result CSV, or NPZ (by its ``.npz`` suffix).
        html: The HTML file to write, if any.
        live: Play it in a live viewer (see :func:`mm_pin.viewer.play_live`).
        speed: Live playback speed factor.
        once: Live: return after playing once.
        wait_for_browser: Live: wait for a browser before playing.
        fps: Frames per second [1/s] (default: see :func:`write_replay_html`).
        robot: The robot, or the name of a preset (:func:`mm_pin.robots.preset_names`;
            the paper's platform gets the parameters stored in the file). By default the
            robot recorded in the file's metadata (:meth:`MobileManipulator.from_metadata`):
            a preset, an arm on the paper's platform, a URDF, or the paper's robot with
            the stored parameters.
        out: Where messages go (standard output by default).

    Returns:
        The HTML path if one was written, else ``None``.

    Raises:
        ResultFileError: the result file is missing, truncated or has wrong columns, or its
            metadata describes the robot badly; it differs from what its folder's
            ``manifest.json`` recorded; or its coordinates do not give its recorded outputs ``y``
            (:func:`mm_pin.results.check_recorded_outputs`: a swapped or edited column).
        InputError: neither ``html`` nor ``live`` was asked for, or a bad argument.
        UrdfError: the robot or one of its meshes cannot be loaded.
        NameNotFound: an unknown robot name.
    """
    from .model import MobileManipulator

    if html is None and not live:
        raise InputError("nothing to do: give an HTML file to write, or live=True")
    check_manifest(path_in)
    table, metadata = read_result(path_in)
    if robot is None:
        robot = MobileManipulator.from_metadata(metadata)
    elif isinstance(robot, str):
        robot = MobileManipulator.from_name(robot, _stored_params(metadata))
    check_recorded_outputs(robot, table, str(path_in))  # a swapped column would replay another motion
    written = None
    if html is not None:
        title = f"mm_pin replay: {Path(path_in).name}"
        written = write_replay_html(robot, table, html, fps=fps, title=title)
    if live:
        play_live(robot, table, speed=speed, once=once, wait_for_browser=wait_for_browser, fps=fps, out=out)
    return written


def _cmd_replay(args: argparse.Namespace) -> int:
    from .model import MobileManipulator

    if not args.live and (args.speed is not None or args.once or args.no_wait):
        raise InputError("--speed, --once and --no-wait apply to --live only")
    if args.urdf and args.robot:
        raise InputError("give either --robot or --urdf, not both")
    if not args.urdf and (args.xacro_arg or args.package_dir):
        raise InputError("--xacro-arg and --package-dir apply to --urdf only")
    from .options import xacro_args

    robot: MobileManipulator | str | None = (
        MobileManipulator.from_urdf(args.urdf, xacro_args=xacro_args(args.xacro_arg) or None,
                                    package_dirs=args.package_dir or None) if args.urdf else args.robot)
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
    """Register ``mm-pin replay RESULT (--html OUT.html | --live [--speed S] [--once]) [--robot NAME | --urdf F]``.

    Args:
        subparsers: The object returned by ``ArgumentParser.add_subparsers()``.

    Returns:
        The ``replay`` sub-parser (its handler is in ``func``; it returns an exit code).
    """
    from .robots import preset_names

    p = subparsers.add_parser(
        "replay",
        help="replay a result in meshcat: a self-contained HTML file or a live viewer",
        description="Replay a simulation result (CSV or NPZ) in meshcat, with the robot recorded in its "
        "metadata. --html writes one self-contained HTML file (append #t=SECONDS to its URL to open it "
        f"paused there); --live serves a viewer on {LOOPBACK} only and plays the result in real time.",
    )
    p.add_argument("result", help="the result file (.csv or .npz)")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--html", metavar="OUT.html", help="write the replay to this HTML file")
    mode.add_argument("--live", action="store_true", help=f"play it in a live viewer on {LOOPBACK}")
    p.add_argument("--speed", type=float, default=None, help="live playback speed factor (default 1)")
    p.add_argument("--once", action="store_true", help="live: exit after playing once instead of serving on")
    p.add_argument("--no-wait", action="store_true", help="live: play at once, without waiting for a browser")
    p.add_argument("--fps", type=float, default=None,
                   help=f"frames per second (default {DEFAULT_FPS:g}, lowered for a result longer than "
                        f"{DEFAULT_MAX_FRAMES / DEFAULT_FPS:g} s to keep at most {DEFAULT_MAX_FRAMES} frames)")
    p.add_argument("--robot", choices=preset_names(), metavar="NAME",
                   help=f"replay with this preset robot: {', '.join(preset_names())} (default: the robot "
                   "recorded in the result's metadata)")
    p.add_argument("--urdf", help="replay with the robot of this URDF (paper joint names), not the recorded one")
    p.add_argument("--xacro-arg", action="append", default=[], metavar="NAME:=VALUE",
                   help="with a .xacro --urdf: a xacro argument (repeatable)")
    p.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                   help="with --urdf: a folder searched recursively for ROS packages (repeatable)")
    p.set_defaults(func=_cmd_replay)
    return p
