"""A live meshcat viewer that listens on the loopback address only.

meshcat 0.3.2 starts its server as a subprocess whose ZMQ socket binds ``127.0.0.1`` but
whose HTTP/websocket server (tornado) listens on every interface. :class:`LoopbackMeshcatServer`
runs meshcat's own server class in a subprocess with that listening call pinned to
``127.0.0.1``; the process never outlives its owner. :func:`play_live` plays a result
through it in real time (times a speed factor).
"""

from __future__ import annotations

import atexit
import contextlib
import io
import math
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from .errors import InputError, MmPinError
from .replay import DEFAULT_FPS, _meshcat, _ReplayScene, sample_frames

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = ["LOOPBACK", "LoopbackMeshcatServer", "play_live"]

#: The only address the live viewer's sockets listen on.
LOOPBACK = "127.0.0.1"


def _serve_loopback(parent_pid: int) -> None:
    """Entry point of the server subprocess: meshcat's server, listening on :data:`LOOPBACK` only.

    meshcat's ``ZMQWebSocketBridge`` binds its ZMQ socket to its ``host`` but calls
    tornado's ``Application.listen(port)`` without an address, which listens on every
    interface; this subclass pins that call to ``127.0.0.1`` (and fixes the reply to
    meshcat's ``wait`` command). The process stops by itself when its parent dies.
    """
    import tornado.ioloop
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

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


class LoopbackMeshcatServer:
    """A meshcat server subprocess whose sockets listen on ``127.0.0.1`` only.

    Use it as a context manager: the process is terminated on exit (also on Ctrl-C and
    at interpreter exit), and it stops by itself if this process dies.

    Attributes:
        zmq_url: Where :class:`meshcat.Visualizer` sends commands (``tcp://127.0.0.1:...``).
        web_url: The viewer's URL (``http://127.0.0.1:.../static/``).
        process: The server's :class:`subprocess.Popen`.
    """

    def __init__(self, startup_timeout: float = 30.0) -> None:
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
        _meshcat()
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
        """A :class:`meshcat.Visualizer` connected to this server (closed by :meth:`stop`)."""
        mc = _meshcat()
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
            vis = mc.Visualizer(zmq_url=self.zmq_url)
        self._sockets.append(vis.window.zmq_socket)
        return vis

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
    fps: float = DEFAULT_FPS,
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
        table: A result table (see :func:`write_replay_html`).
        speed: Playback speed factor, > 0 (2 plays twice as fast as real time).
        once: Return after playing once instead of serving until interrupted.
        wait_for_browser: Start playing only once a browser has opened the URL.
        fps: Frames per second of the playback [1/s].
        force_scale: Arrow length per newton [m/N] (see :func:`write_replay_html`).
        out: Where the URL and progress messages go (standard output by default).

    Raises:
        InputError: bad ``speed``, ``fps`` or table.
        MmPinError: the server did not start or stopped unexpectedly.
    """
    if not (math.isfinite(speed) and speed > 0):
        raise InputError(f"speed must be finite and > 0, got {speed}")
    out = sys.stdout if out is None else out
    frames = sample_frames(table, fps)

    def say(text: str) -> None:
        print(text, file=out, flush=True)

    with LoopbackMeshcatServer() as server:
        try:
            vis = server.visualizer()
            scene = _ReplayScene(robot, frames, table, vis, force_scale)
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
                elif lag > 1.0 / fps and k < scene.size - 1:
                    continue  # behind real time: drop this frame
                scene.show(k)
            vis.set_animation(scene.animation(), play=False, repetitions=1)
            if once:
                return
            say("done; the animation controls are in the viewer's panel. Serving until Ctrl-C ...")
            while server.running():
                time.sleep(0.2)
            raise MmPinError("the meshcat server stopped unexpectedly")
        except KeyboardInterrupt:
            say("stopped")
