"""The meshcat replay: self-contained HTML, strict result reading, a loopback-only live viewer."""

from __future__ import annotations

import base64
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from conftest import HANG_LIMIT_S

from mm_pin import InputError, MobileManipulator, PaperParams, ResultFileError, UrdfError
from mm_pin.replay import replay_file, sample_frames, write_replay_html
from mm_pin.results import COLUMNS, metadata_path, write_csv, write_npz
from mm_pin.viewer import LOOPBACK, LoopbackMeshcatServer

PULSE = (1.0, 2.0)  # the synthetic force acts for 1 < t < 2 [s]
FORCE = 100.0  # [N], every component of w while it acts


def synthetic_result(duration: float = 4.0, rate: float = 100.0, l1: float = 0.4) -> dict[str, np.ndarray]:
    """A smooth kinematic motion in the result format (not a simulation).

    The platform drives straight at 0.5 m/s along the heading 0.6 rad (so the wheels spin
    together, ``theta = s / r``), both arm joints swing, the task point moves along the
    line of Simulation I, and ``w = 100 N`` (each component) for ``1 < t < 2``.
    """
    r = 0.075  # wheel radius of Table I [m]
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    s = 0.5 * t  # distance driven [m]
    cols = {c: np.zeros_like(t) for c in COLUMNS}
    cols["t"] = t
    cols["phi"] = np.full_like(t, 0.6)
    cols["x0"], cols["y0"] = s * np.cos(0.6), -0.15 + s * np.sin(0.6)
    cols["theta_r"] = cols["theta_l"] = s / r
    cols["dtheta_r"] = cols["dtheta_l"] = np.full_like(t, 0.5 / r)
    cols["theta1"] = 0.8 + 0.6 * np.sin(1.2 * t)
    cols["theta2"] = -0.3 - 0.8 * np.sin(0.9 * t)
    cols["yd1"], cols["yd2"] = 0.6 + t / 2, t / 2
    # the outputs of eq. (8) for Table I (l2 = 0.4, arm base (0.01, -0.01); l1 = 0.4 unless given), in closed
    # form: a result's recorded y are those of its coordinates, which the replay checks
    lx, ly = math.hypot(l1, 0.4) + 0.01, -0.01
    c, s_ = np.cos(cols["phi"]), np.sin(cols["phi"])
    cols["y1"], cols["y2"] = cols["x0"] + c * lx - s_ * ly, cols["y0"] + s_ * lx + c * ly
    a1, a12 = cols["theta1"], cols["theta1"] + cols["theta2"]
    cols["y3"], cols["y4"] = 0.01 + l1 * np.cos(a1) + 0.4 * np.cos(a12), -0.01 + l1 * np.sin(a1) + 0.4 * np.sin(a12)
    acting = (t > PULSE[0]) & (t < PULSE[1])
    for name in ("w1", "w2", "w3", "w4"):
        cols[name] = np.where(acting, FORCE, 0.0)
    return cols


@pytest.fixture(scope="module")
def table() -> dict[str, np.ndarray]:
    """The synthetic result of :func:`synthetic_result`."""
    return synthetic_result()


@pytest.fixture(scope="module")
def html_file(robot, table, tmp_path_factory) -> Path:
    """The synthetic result written as a replay HTML file."""
    return write_replay_html(robot, table, tmp_path_factory.mktemp("replay") / "replay.html")


PAGE_FPS = 5.0  # [1/s]: the frame rate of ``page``, low enough to build it in each test that reads it


@pytest.fixture()
def page(robot, table, tmp_path) -> Path:
    """The synthetic result written as a replay HTML file at :data:`PAGE_FPS`, by the test that reads it."""
    return write_replay_html(robot, table, tmp_path / "replay.html", fps=PAGE_FPS)


def _commands(html: str) -> list[dict]:
    """The meshcat commands embedded in a replay page, decoded."""
    import umsgpack

    return [umsgpack.unpackb(base64.b64decode(b)) for b in re.findall(r'mmPinCommand\("([A-Za-z0-9+/=]+)"\)', html)]


def _tracks(html: str) -> dict[tuple[str, str], list[dict]]:
    """``{(node path, property): keys}`` of the page's animation."""
    [anim] = [c for c in _commands(html) if c["type"] == "set_animation"]
    return {(a["path"], track["name"]): track["keys"] for a in anim["animations"] for track in a["clip"]["tracks"]}


class _ResourceFinder(HTMLParser):
    """Collects every attribute of the page that could make a browser fetch something."""

    def __init__(self) -> None:
        super().__init__()
        self.links: list[tuple[str, str, str]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if name in ("src", "href", "srcset", "data", "action", "poster") or tag in ("link", "base"):
                self.links.append((tag, name, value or ""))


# ---------------------------------------------------------------------------- HTML
def test_html_needs_nothing_from_the_network(html_file):
    """The page has no src/href attributes at all, and its only absolute URLs are XML namespace names."""
    text = html_file.read_text(encoding="utf-8")
    finder = _ResourceFinder()
    finder.feed(text)
    assert finder.links == []
    assert text.count("<script>") == 3 and "<script src" not in text
    # Absolute URLs: XML namespace names (identifiers, never fetched) and the template of
    # the websocket URL used by meshcat's viewer.connect(), which the page never calls.
    urls = set(re.findall(r"(?:https?|wss?)://[^\s\"'`<>()\\]+", text))
    assert urls <= {"http://www.w3.org/1999/xhtml", "ws://${location.host}"}, urls
    own_scripts = text.split("</script>")[-3:]
    assert not any("connect(" in script for script in own_scripts)
    assert 0.5e6 < html_file.stat().st_size < 2e6  # meshcat's viewer (0.85 MB) and a 4 s replay


def test_html_holds_the_animation_of_the_robot(html_file, table):
    """The animation has one key per frame (30 fps), the platform moves as (x0, y0) does and the wheels spin."""
    tracks = _tracks(html_file.read_text(encoding="utf-8"))
    robot_path = "/meshcat/mm_pin/robot/visuals/"
    for name in ("platform_0", "wheel_right_0", "wheel_left_0", "wheel_right_1", "link1_0", "link2_0"):
        assert len(tracks[(robot_path + name, ".position")]) == 4 * 30 + 1
        assert len(tracks[(robot_path + name, ".quaternion")]) == 4 * 30 + 1
    position = np.array([k["value"] for k in tracks[(robot_path + "platform_0", ".position")]])
    travelled = np.array([table["x0"][-1] - table["x0"][0], table["y0"][-1] - table["y0"][0]])
    np.testing.assert_allclose(position[-1, :2] - position[0, :2], travelled, atol=1e-5)
    np.testing.assert_allclose(np.diff(position[:, 2]), 0.0, atol=1e-6)  # the platform stays on the ground
    spoke = np.array([k["value"] for k in tracks[(robot_path + "wheel_right_1", ".quaternion")]])
    assert np.ptp(spoke, axis=0).max() > 0.5  # the spoke turns (26 rad of wheel angle in 4 s)
    link2 = np.array([k["value"] for k in tracks[(robot_path + "link2_0", ".quaternion")]])
    assert np.ptp(link2, axis=0).max() > 0.1


def test_force_arrows_show_only_while_the_force_acts(html_file):
    """Each arrow's visibility track is on exactly for the frames with 1 < t < 2."""
    tracks = _tracks(html_file.read_text(encoding="utf-8"))
    for name in ("force_P0", "force_end"):
        keys = tracks[(f"/meshcat/mm_pin/overlays/{name}", ".visible")]
        t = np.array([k["time"] for k in keys]) / 30.0
        visible = np.array([k["value"] for k in keys])
        away_from_edges = np.min(np.abs(t[:, None] - np.array(PULSE)[None, :]), axis=1) > 0.02
        inside = (t > PULSE[0]) & (t < PULSE[1])
        np.testing.assert_array_equal(visible[away_from_edges], inside[away_from_edges])
        assert 28 <= visible.sum() <= 30


def test_lines_and_markers_are_drawn(html_file, table):
    """The desired line runs along (yd1, yd2) and the markers for P0, P_r and p_d are animated."""
    commands = _commands(html_file.read_text(encoding="utf-8"))
    objects = {c["path"]: c for c in commands if c["type"] == "set_object"}
    overlays = "/meshcat/mm_pin/overlays/"
    for name in ("desired_line", "end_path", "P0", "P_r", "desired_point", "grid"):
        assert overlays + name in objects
    line = objects[overlays + "desired_line"]["object"]
    [geometry] = line["geometries"]
    points = np.frombuffer(geometry["data"]["attributes"]["position"]["array"].data, dtype=np.float32).reshape(-1, 3)
    shift = points[0, :2] - [table["yd1"][0], table["yd2"][0]]
    np.testing.assert_allclose(points[-1, :2] - shift, [table["yd1"][-1], table["yd2"][-1]], atol=1e-5)
    tracks = _tracks(html_file.read_text(encoding="utf-8"))
    for name in ("P0", "P_r", "desired_point"):
        assert len(tracks[(overlays + name, ".position")]) == 4 * 30 + 1


def test_sample_frames_interpolates_coordinates_and_holds_forces(table):
    """Frames are 1/fps apart up to the last sample; coordinates interpolate, the force pulse keeps its edges."""
    frames = sample_frames(table, fps=7.0)
    assert frames.t[0] == table["t"][0] and frames.t[-1] == table["t"][-1]
    assert np.all(np.diff(frames.t)[:-1] == pytest.approx(1 / 7.0))
    np.testing.assert_allclose(frames.coords[:, 0], np.interp(frames.t, table["t"], table["x0"]))
    assert set(np.unique(frames.w)) <= {0.0, FORCE}
    with pytest.raises(InputError, match="fps"):
        sample_frames(table, fps=0.0)
    with pytest.raises(InputError, match="lacks the columns"):
        sample_frames({k: v for k, v in table.items() if k != "theta2"})


# ---------------------------------------------------------------------------- result files
@pytest.fixture()
def result_csv(table, tmp_path) -> Path:
    """The synthetic result as a CSV file."""
    return write_csv(tmp_path / "result.csv", table, {"case": "synthetic"})


def test_replay_file_writes_html_from_csv_and_npz(result_csv, table, tmp_path):
    """``replay_file`` reads CSV and NPZ results and writes the HTML."""
    out = replay_file(result_csv, html=tmp_path / "a.html")
    assert out == tmp_path / "a.html" and "set_animation" in str(_commands(out.read_text(encoding="utf-8")))
    npz = write_npz(tmp_path / "result.npz", table)
    assert replay_file(npz, html=tmp_path / "b.html").stat().st_size > 0.5e6


def test_robot_from_a_urdf_file(tmp_path):
    """A robot loaded from a URDF file (``--urdf``) is drawn from that file's visual geometry."""
    from mm_pin import PaperParams
    from mm_pin.urdf import write_urdf

    urdf = write_urdf(tmp_path / "robot.urdf", PaperParams(l1=0.6))
    result_csv = write_csv(tmp_path / "result.csv", synthetic_result(l1=0.6), {"case": "synthetic"})
    args = _parser().parse_args(["replay", str(result_csv), "--html", str(tmp_path / "u.html"), "--urdf", str(urdf)])
    assert args.func(args) == 0
    commands = _commands((tmp_path / "u.html").read_text(encoding="utf-8"))
    [link1] = [c for c in commands if c["type"] == "set_object" and c["path"].endswith("/visuals/link1_0")]
    assert link1["object"]["geometries"][0]["height"] == pytest.approx(0.6)  # the cylinder of the 0.6 m link


def test_missing_file_is_a_result_file_error(tmp_path):
    """A missing result file gives ResultFileError naming it, and writes no HTML."""
    with pytest.raises(ResultFileError, match="cannot read result file .*nothere.csv"):
        replay_file(tmp_path / "nothere.csv", html=tmp_path / "out.html")
    assert not (tmp_path / "out.html").exists()


def test_truncated_csv_is_a_result_file_error(result_csv, tmp_path):
    """A CSV cut in the middle of a row gives ResultFileError saying so."""
    text = result_csv.read_text()
    rows = text.splitlines(keepends=True)
    cut = len("".join(rows[:-10])) + len(rows[-10]) // 2  # half-way through the tenth row from the end
    result_csv.write_text(text[:cut])
    with pytest.raises(ResultFileError, match="truncated"):
        replay_file(result_csv, html=tmp_path / "out.html")
    assert not (tmp_path / "out.html").exists()


def test_truncated_npz_is_a_result_file_error(table, tmp_path):
    """An NPZ cut in half gives ResultFileError, not zipfile's error."""
    path = write_npz(tmp_path / "result.npz", table)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ResultFileError, match="result.npz"):
        replay_file(path, html=tmp_path / "out.html")


def test_wrong_columns_are_a_result_file_error(result_csv, tmp_path):
    """A CSV whose header lacks a column gives ResultFileError listing the missing one."""
    text = result_csv.read_text().replace(",theta1,", ",angle1,", 1)
    result_csv.write_text(text)
    with pytest.raises(ResultFileError, match=r"missing columns \['theta1'\]"):
        replay_file(result_csv, html=tmp_path / "out.html")


def test_cli_usage_errors(result_csv, tmp_path):
    """The replay subcommand rejects live-only options with --html, needs a mode, and one robot option at most."""
    parser = _parser()
    args = parser.parse_args(["replay", str(result_csv), "--html", str(tmp_path / "x.html"), "--once"])
    with pytest.raises(InputError, match="--live only"):
        args.func(args)
    with pytest.raises(SystemExit):
        parser.parse_args(["replay", str(result_csv)])
    with pytest.raises(InputError, match="nothing to do"):
        replay_file(result_csv)
    args = parser.parse_args(["replay", str(result_csv), "--html", "x.html", "--robot", "tiago", "--urdf", "r.urdf"])
    with pytest.raises(InputError, match="either --robot or --urdf"):
        args.func(args)
    with pytest.raises(SystemExit):
        parser.parse_args(["replay", str(result_csv), "--html", "x.html", "--robot", "no-such-robot"])
    args = parser.parse_args(["replay", str(tmp_path / "missing.csv"), "--html", str(tmp_path / "x.html")])
    with pytest.raises(ResultFileError):
        args.func(args)


def _parser():
    from mm_pin.cli import build_parser

    return build_parser()


# ---------------------------------------------------------------------------- live viewer
LINUX_PROC = Path("/proc/net/tcp").exists()
needs_proc = pytest.mark.skipif(not LINUX_PROC, reason="reads listening sockets from Linux's /proc")

# The CLI, as `mm-pin replay ...` would run it (with Python's default Ctrl-C handling even
# when the test runner was started with SIGINT ignored).
_CLI = (
    "import signal, sys\n"
    "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
    "from mm_pin.cli import main\n"
    "sys.exit(main(sys.argv[1:]))\n"
)


def _hex_address(text: str) -> str:
    """An address of /proc/net/tcp{,6} ("0100007F" or 32 hex digits) in the usual notation."""
    import ipaddress

    raw = bytes.fromhex(text)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))  # host-order 32-bit words
    return str(ipaddress.ip_address(words))


def listening_sockets(pid: int) -> list[tuple[str, int]]:
    """``(address, port)`` of every TCP socket that process ``pid`` has in the LISTEN state."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state == "0A" and inode in inodes:  # 0A = TCP_LISTEN
                address, port = local.split(":")
                found.append((_hex_address(address), int(port, 16)))
    return found


def _is_loopback(address: str) -> bool:
    import ipaddress

    ip = ipaddress.ip_address(address)
    if ip.version == 6 and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return ip.is_loopback


def _gone(pid: int, timeout: float = HANG_LIMIT_S) -> bool:
    """Whether process ``pid`` has ended (or is a zombie) within ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return True
        if state in ("Z", "X"):
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)


class _Output:
    """The standard output of a running process, line by line (read by a thread, so never blocking)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        import queue
        import threading

        assert proc.stdout is not None
        self.proc = proc
        self.text = ""
        self._lines: queue.Queue[str] = queue.Queue()
        stdout = proc.stdout

        def read() -> None:
            for line in stdout:
                self._lines.put(line)
            self._lines.put("")

        threading.Thread(target=read, daemon=True).start()

    def until(self, marker: str, timeout: float) -> str:
        """Everything read so far once a line contains ``marker``; AssertionError after ``timeout`` s."""
        import queue

        deadline = time.monotonic() + timeout
        while marker not in self.text:
            try:
                line = self._lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no {marker!r} within {timeout} s; output so far: {self.text!r}") from None
            if not line:
                raise AssertionError(f"exited ({self.proc.wait()}) before {marker!r}: {self.text!r}")
            self.text += line
        return self.text


def _number(pattern: str, text: str) -> int:
    """The integer that ``pattern``'s group matches in ``text``."""
    match = re.search(pattern, text)
    assert match is not None, (pattern, text)
    return int(match.group(1))


def _server_pid(output: str) -> int:
    return _number(r"server pid (\d+)", output)


@needs_proc
def test_loopback_server_listens_on_loopback_only_and_stops():
    """Both of the server's listening sockets (ZMQ, HTTP/websocket) are on 127.0.0.1; the process ends on exit."""
    with LoopbackMeshcatServer(startup_timeout=HANG_LIMIT_S) as server:
        pid = server.pid
        sockets = listening_sockets(pid)
        assert len(sockets) >= 2, sockets
        assert all(_is_loopback(address) for address, _ in sockets), sockets
        ports = {port for _, port in sockets}
        assert _number(r":(\d+)/", server.web_url) in ports
        assert int(server.zmq_url.rsplit(":", 1)[1]) in ports
        assert server.web_url.startswith(f"http://{LOOPBACK}:")
    assert _gone(pid)


@needs_proc
def test_server_stops_when_its_owner_is_killed(tmp_path):
    """If the process that started the server is killed outright, the server ends by itself."""
    code = (
        "import time\n"
        "from mm_pin.viewer import LoopbackMeshcatServer\n"
        f"server = LoopbackMeshcatServer(startup_timeout={HANG_LIMIT_S}).start()\n"
        "print('server pid', server.pid, flush=True)\n"
        "time.sleep(3600)\n"
    )
    owner = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pid = None
    try:
        pid = _server_pid(_Output(owner).until("server pid", timeout=HANG_LIMIT_S))
        assert not _gone(pid, timeout=0.2)
        owner.kill()
        owner.wait(timeout=HANG_LIMIT_S)
        assert _gone(pid)
    finally:
        owner.kill()
        owner.wait(timeout=HANG_LIMIT_S)
        if pid is not None and not _gone(pid, timeout=0):
            os.kill(pid, signal.SIGKILL)


@needs_proc
def test_live_once_plays_and_exits(result_csv):
    """``replay --live --once --no-wait`` prints a loopback URL, plays, exits 0 and leaves no server behind."""
    proc = subprocess.run(
        [sys.executable, "-c", _CLI, "replay", str(result_csv), "--live", "--once", "--no-wait", "--speed", "8"],
        capture_output=True,
        text=True,
        timeout=HANG_LIMIT_S,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"http://{LOOPBACK}:" in proc.stdout and "playing 4 s" in proc.stdout
    assert _gone(_server_pid(proc.stdout))


@needs_proc
@pytest.mark.parametrize(
    ("options", "marker"),
    [(["--no-wait"], "Serving until Ctrl-C"), ([], "waiting for a browser")],
    ids=["after-playing", "waiting-for-a-browser"],
)
def test_live_serves_on_loopback_until_interrupted(result_csv, options, marker):
    """``replay --live`` serves on 127.0.0.1 only; Ctrl-C (while serving or waiting) ends it and its server,
    exit 130 like every command."""
    cmd = [sys.executable, "-c", _CLI, "replay", str(result_csv), "--live", "--speed", "8", *options]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pid = None
    try:
        output = _Output(proc).until(marker, timeout=HANG_LIMIT_S)
        pid = _server_pid(output)
        sockets = listening_sockets(pid)
        assert len(sockets) >= 2 and all(_is_loopback(address) for address, _ in sockets), sockets
        assert listening_sockets(proc.pid) == []  # the command itself listens on nothing
        time.sleep(0.5)
        assert proc.poll() is None  # still serving
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=HANG_LIMIT_S) == 130, proc.stderr.read() if proc.stderr else ""
        assert _gone(pid)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=HANG_LIMIT_S)
        if pid is not None and not _gone(pid, timeout=0):
            os.kill(pid, signal.SIGKILL)


def test_live_rejects_a_bad_speed(robot, table):
    """A speed that is not a positive number is an InputError before any server starts."""
    from mm_pin.viewer import play_live

    for speed in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="speed"):
            play_live(robot, table, speed=speed, once=True, wait_for_browser=False)


def _wheel_separation(html: Path) -> float:
    """Distance between the two wheels' centres in the replay's first frame [m]."""
    tracks = _tracks(html.read_text(encoding="utf-8"))
    visuals = "/meshcat/mm_pin/robot/visuals/"
    right, left = (tracks[(visuals + f"wheel_{side}_0", ".position")][0]["value"] for side in ("right", "left"))
    return float(np.linalg.norm(np.subtract(right, left)))


def test_paper_robot_from_the_result_metadata(table, tmp_path):
    """A result whose metadata stores the parameters is replayed with that robot (here a wider track)."""
    wide = write_csv(tmp_path / "wide.csv", table, {"params": PaperParams(b=0.3).as_dict()})
    plain = write_csv(tmp_path / "plain.csv", table)
    assert _wheel_separation(replay_file(wide, html=tmp_path / "wide.html", fps=5.0)) == pytest.approx(0.6, abs=1e-5)
    separation = _wheel_separation(replay_file(plain, html=tmp_path / "plain.html", fps=5.0))
    assert separation == pytest.approx(2 * MobileManipulator.paper().b, abs=1e-5)
    named = replay_file(wide, html=tmp_path / "named.html", fps=5.0, robot="paper")  # as ``--robot paper``
    assert _wheel_separation(named) == pytest.approx(0.6, abs=1e-5)


# ---------------------------------------------------------------------------- any robot
PRESET_DURATION = 1.5  # [s]: the presets' push acts for 1 < t < 2, so it is on for the last frames
PRESET_FPS = 10.0


def _preset_replay(name: str, folder: Path) -> dict:
    """A short simulation of preset ``name`` saved as CSV, and ``mm-pin replay CSV --html`` of it."""
    import dataclasses

    from mm_pin.cli import main
    from mm_pin.scenario import scenario_for, simulation_one

    robot = MobileManipulator.from_name(name)
    scenario = dataclasses.replace(scenario_for(robot), duration=PRESET_DURATION)
    result = simulation_one(robot, scenario, cases=("disturbed",))["disturbed"]
    csv = result.save_csv(folder / f"{name}.csv")
    html = folder / f"{name}.html"
    code = main(["replay", str(csv), "--html", str(html), "--fps", str(PRESET_FPS)])
    return {"robot": robot, "table": result.table(), "csv": csv, "html": html, "code": code}


@pytest.fixture(scope="module")
def tiago_replay(tmp_path_factory) -> dict:
    """TIAGo (a spatial, redundant arm with STL meshes): its result and its replay."""
    return _preset_replay("tiago", tmp_path_factory.mktemp("tiago"))


@pytest.fixture(scope="module")
def panda_replay(tmp_path_factory) -> dict:
    """The Panda on the paper's platform (a composed model with Collada meshes): its result and its replay."""
    return _preset_replay("panda-on-platform", tmp_path_factory.mktemp("panda"))


def _robot_objects(html: str) -> dict[str, dict]:
    """``{geometry name: set_object command}`` of the robot's visuals in a replay page."""
    prefix = "/meshcat/mm_pin/robot/visuals/"
    return {c["path"][len(prefix):]: c for c in _commands(html) if c["type"] == "set_object"
            and c["path"].startswith(prefix)}


def _mesh_bytes(command: dict) -> bytes | None:
    """The mesh file's content a set_object command carries (STL, OBJ or Collada), or ``None`` for a primitive."""
    obj = command["object"]
    inner = obj.get("object", {})
    if inner.get("type") == "_meshfile_object":  # a Collada file, as text
        return inner["data"].encode("utf-8")
    [geometry] = obj["geometries"]
    if geometry["type"] == "_meshfile":
        return bytes(getattr(geometry["data"], "data", geometry["data"]))
    return None


@pytest.mark.parametrize("replay", ["tiago_replay", "panda_replay"], ids=["tiago", "panda-on-platform"])
def test_preset_result_replays_with_its_robot_and_meshes(replay, request):
    """``mm-pin replay`` of a preset's result draws every visual geometry object of that robot, meshes inlined."""
    case = request.getfixturevalue(replay)
    assert case["code"] == 0
    html = case["html"].read_text(encoding="utf-8")
    visual_model = case["robot"].visual_model()
    objects = _robot_objects(html)
    assert sorted(objects) == sorted(g.name for g in visual_model.geometryObjects)
    meshes = 0
    for geometry in visual_model.geometryObjects:
        carried = _mesh_bytes(objects[geometry.name])
        if geometry.meshPath.lower().endswith((".stl", ".dae", ".obj")):
            file = Path(geometry.meshPath)
            expected = file.read_text().encode("utf-8") if file.suffix.lower() == ".dae" else file.read_bytes()
            assert carried == expected, geometry.name
            meshes += 1
        else:
            assert carried is None, geometry.name
    assert meshes >= 10  # TIAGo: 24 STL meshes; the Panda: 11 Collada meshes
    tracks = _tracks(html)
    arm = case["robot"].names.coordinates[-1]  # the last arm joint's coordinate column
    assert np.ptp(case["table"][arm]) > 1e-3  # it moves, so the replay has something to show
    frames = int(PRESET_DURATION * PRESET_FPS) + 1
    for name in objects:
        assert len(tracks[("/meshcat/mm_pin/robot/visuals/" + name, ".quaternion")]) == frames


def _rotate(quaternion_xyzw: list[float], v: np.ndarray) -> np.ndarray:
    """``v`` rotated by a three.js quaternion ``[x, y, z, w]``."""
    u, w = np.array(quaternion_xyzw[:3]), quaternion_xyzw[3]
    return v + 2.0 * w * np.cross(u, v) + 2.0 * np.cross(u, np.cross(u, v))


def test_end_force_arrow_points_along_the_3d_force(tiago_replay):
    """Inside the push, the end-point arrow's +x is the 3-D force's direction, and the P0 arrow stays horizontal."""
    tracks = _tracks(tiago_replay["html"].read_text(encoding="utf-8"))
    frames = sample_frames(tiago_replay["table"], PRESET_FPS, tiago_replay["robot"].names)
    overlays = "/meshcat/mm_pin/overlays/"
    inside = [k for k, t in enumerate(frames.t) if 1.0 < t < 2.0]
    assert inside, frames.t
    shaft = {}
    for k in inside:
        force_p0, force_end = frames.w[k, :2], frames.w[k, 2:]
        assert force_end.shape == (3,) and abs(force_end[2]) > 1.0  # a force with a vertical part
        end = _rotate(tracks[(overlays + "force_end", ".quaternion")][k]["value"], np.array([1.0, 0.0, 0.0]))
        np.testing.assert_allclose(end, force_end / np.linalg.norm(force_end), atol=1e-6)
        p0 = _rotate(tracks[(overlays + "force_P0", ".quaternion")][k]["value"], np.array([1.0, 0.0, 0.0]))
        np.testing.assert_allclose(p0, np.append(force_p0 / np.linalg.norm(force_p0), 0.0), atol=1e-6)
        assert tracks[(overlays + "force_end", ".visible")][k]["value"] is True
        for name in ("force_P0", "force_end"):
            shaft[name] = tracks[(overlays + name + "/shaft", ".scale")][k]["value"][0]
        # One scale for both arrows: their lengths compare as the forces' 3-D magnitudes do.
        ratio = np.linalg.norm(force_end) / np.linalg.norm(force_p0)
        assert shaft["force_end"] / shaft["force_P0"] == pytest.approx(ratio, rel=1e-5)


def test_sample_frames_reads_the_robots_own_columns(tiago_replay):
    """With TIAGo's names, frames hold its 13 coordinates, the 5-component force and the desired height yd5."""
    table, names = tiago_replay["table"], tiago_replay["robot"].names
    frames = sample_frames(table, 7.0, names)
    assert frames.coords.shape[1] == len(names.coordinates) == 13 and frames.n_end == 3
    column = names.coordinates.index("arm_4_joint")
    np.testing.assert_allclose(frames.coords[:, column], np.interp(frames.t, table["t"], table["arm_4_joint"]))
    assert frames.desired_height is not None
    np.testing.assert_allclose(frames.desired_height, np.interp(frames.t, table["t"], table["yd5"]))
    with pytest.raises(InputError, match=r"lacks the columns \['theta1', 'theta2'\]"):
        sample_frames(table, 7.0)  # the paper's names by default
    with pytest.raises(InputError, match="lacks the columns"):
        write_replay_html(MobileManipulator.paper(), table, tiago_replay["html"].with_name("wrong.html"))


def test_robot_option_overrides_the_recorded_robot(tiago_replay, tmp_path, capsys):
    """Without the robot in its metadata a TIAGo result is a one-line error; ``--robot tiago`` replays it."""
    from mm_pin.cli import main

    csv = tmp_path / "anonymous.csv"
    csv.write_bytes(tiago_replay["csv"].read_bytes())
    meta = json.loads(metadata_path(tiago_replay["csv"]).read_text(encoding="utf-8"))
    meta.pop("robot")
    metadata_path(csv).write_text(json.dumps(meta), encoding="utf-8")
    html = tmp_path / "anonymous.html"
    assert main(["replay", str(csv), "--html", str(html), "--fps", "2"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "lacks the columns" in err and not html.exists()
    assert main(["replay", str(csv), "--html", str(html), "--fps", "2", "--robot", "tiago"]) == 0
    objects = _robot_objects(html.read_text(encoding="utf-8"))
    assert len(objects) == tiago_replay["robot"].visual_model().ngeoms


def _paper_urdf_with_deck_mesh(folder: Path, mesh: str) -> Path:
    """The paper's URDF (Table I) whose platform is drawn by the visual mesh file ``mesh``."""
    from mm_pin.urdf import build_urdf

    xml = build_urdf(PaperParams())
    deck = re.search(r"<visual>.*?<geometry>(<box [^>]*/>)</geometry>", xml, re.S)
    assert deck is not None
    start, stop = deck.span(1)
    path = folder / "robot.urdf"
    path.write_text(xml[:start] + f'<mesh filename="{mesh}"/>' + xml[stop:], encoding="utf-8")
    return path


def test_missing_mesh_is_a_placeholder_and_one_warning(result_csv, table, tmp_path, capsys, caplog):
    """A visual mesh file that does not exist is drawn as the link's collision box, and one warning names
    it; ``mm-pin replay`` writes the page and prints that warning. Without placeholders (the API's
    default) it is a UrdfError naming the file."""
    import logging

    from mm_pin.cli import main

    urdf = _paper_urdf_with_deck_mesh(tmp_path, "meshes/no_such_deck.stl")
    robot = MobileManipulator.from_urdf(urdf)  # the dynamics need no mesh
    with pytest.raises(UrdfError, match="no_such_deck.stl"):
        robot.visual_model()
    html = tmp_path / "out.html"
    with caplog.at_level(logging.WARNING, logger="mm_pin"):
        write_replay_html(robot, table, html)
    warnings = [r.getMessage() for r in caplog.records if "not found" in r.getMessage()]
    assert len(warnings) == 1 and "meshes/no_such_deck.stl" in warnings[0] and html.is_file()
    assert any(g.name.startswith("platform") and "Box" in type(g.geometry).__name__
               for g in robot.visual_model(placeholders=True).geometryObjects)
    capsys.readouterr()  # the warnings above, if an earlier command installed the stderr handler
    assert main(["replay", str(result_csv), "--html", str(tmp_path / "cli.html"), "--urdf", str(urdf)]) == 0
    err = capsys.readouterr().err
    assert err.count("mm-pin: warning: 1 mesh file not found") == 1 and "no_such_deck.stl" in err


COLLADA_WITH_TEXTURE = """<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_images><image id="skin"><init_from>skin.png</init_from></image></library_images>
  <library_geometries><geometry id="tri"><mesh>
    <source id="pos"><float_array id="pos-array" count="9">0 0 0 0.2 0 0 0 0.2 0</float_array>
      <technique_common><accessor source="#pos-array" count="3" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="vtx"><input semantic="POSITION" source="#pos"/></vertices>
    <triangles count="1"><input semantic="VERTEX" source="#vtx" offset="0"/><p>0 1 2</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="scene"><node id="n"><instance_geometry url="#tri"/></node>
  </visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
"""


def test_mesh_that_cannot_be_drawn_is_a_urdf_error(table, tmp_path):
    """A Collada mesh whose texture image is missing (Pinocchio reads it, meshcat cannot): UrdfError naming both."""
    (tmp_path / "deck.dae").write_text(COLLADA_WITH_TEXTURE, encoding="utf-8")
    robot = MobileManipulator.from_urdf(_paper_urdf_with_deck_mesh(tmp_path, "deck.dae"))
    [deck] = [g for g in robot.visual_model().geometryObjects if g.name == "platform_0"]
    assert deck.meshPath.endswith("deck.dae")  # Pinocchio loads the mesh itself
    with pytest.raises(UrdfError, match=r"platform_0 \(mesh .*deck\.dae\).*skin\.png"):
        write_replay_html(robot, table, tmp_path / "out.html")
    assert not (tmp_path / "out.html").exists()


def test_ground_grid_stays_small_for_a_3_km_path():
    """A 3 km path gets at most 100 grid lines per axis (wider spacing, still on round multiples); 3 m keeps 0.5 m."""
    import tracemalloc

    from mm_pin.viewer import _grid_segments

    def lines(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.unique(points[:, 0]), np.unique(points[:, 1])

    xs, ys = lines(_grid_segments(np.array([0.0, -0.15]), np.array([3.0, 2.0])))
    assert np.allclose(np.diff(xs), 0.5) and np.allclose(np.diff(ys), 0.5)
    assert xs[0] <= -1.0 and xs[-1] >= 4.0 and ys[0] <= -1.15 and ys[-1] >= 3.0

    tracemalloc.start()
    points = _grid_segments(np.array([-20.0, 5.0]), np.array([2980.0, 1505.0]))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    xs, ys = lines(points)
    assert len(xs) <= 100 and len(ys) <= 100
    assert points.shape[0] <= 4 * 99 * 100 and peak < 5e6  # [bytes]; 0.5 m cells would need 144 million points
    step = float(np.diff(xs)[0])
    assert step in (50.0, 100.0) and np.allclose(np.diff(xs), step) and np.allclose(np.diff(ys), step)
    np.testing.assert_allclose(np.round(xs / step) * step, xs)  # lines on multiples of the spacing
    assert xs[0] <= -21.0 and xs[-1] >= 2981.0 and ys[0] <= 4.0 and ys[-1] >= 1506.0
    np.testing.assert_array_equal(points[:, 2], 0.0)


def test_viewer_does_not_import_replay():
    """``mm_pin.viewer`` imports nothing from ``mm_pin.replay`` (at module or function level): no import cycle."""
    import ast

    import mm_pin.viewer

    tree = ast.parse(Path(mm_pin.viewer.__file__).read_text(encoding="utf-8"))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            imported.add(("." * node.level) + (node.module or ""))
            imported.update(("." * node.level) + alias.name for alias in node.names if not node.module)
        elif isinstance(node, ast.Import):
            imported.update(alias.name for alias in node.names)
    assert ".model" in imported  # the walk sees the module's own imports
    assert not {".replay", "mm_pin.replay"} & imported, imported
    code = "import sys, mm_pin.viewer; sys.exit('mm_pin.replay' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], timeout=HANG_LIMIT_S).returncode == 0


def test_simulate_keeps_its_summary_when_the_replay_fails(tmp_path, capsys):
    """``mm-pin simulate`` with a robot whose mesh cannot be read (an empty file) writes the data and
    summary.json and prints the summary table before the replay fails, then says why and exits 1."""
    import json

    from mm_pin.cli import main

    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "no_such_deck.stl").write_bytes(b"")
    urdf = _paper_urdf_with_deck_mesh(tmp_path, "meshes/no_such_deck.stl")
    out = tmp_path / "run"
    code = main(["simulate", "--urdf", str(urdf), "--out", str(out), "--duration", "1.2", "--no-figures", "--quiet"])
    assert code == 1
    captured = capsys.readouterr()
    assert "decoupling residual" in captured.out
    assert "the replay failed" in captured.err and "no_such_deck.stl" in captured.err
    assert json.loads((out / "summary.json").read_text())["max_decoupling_residual_m"] < 1e-8
    assert (out / "simulation1_disturbed.csv").is_file() and not (out / "replay.html").exists()


def test_a_joint_at_its_limit_is_marked(tiago_replay, html_file):
    """TIAGo under the closed-form law drives its wheels past their effort limit from the start: the
    replay has a limit marker on each wheel joint, visible exactly on the frames where its recorded
    torque (interpolated to the frame) is at 0.999 of the limit or more; the paper's robot, whose
    Simulation I stays far inside its URDF limits, has none."""
    from mm_pin.limits import limits_of

    robot, table = tiago_replay["robot"], tiago_replay["table"]
    tracks = _tracks(tiago_replay["html"].read_text(encoding="utf-8"))
    effort = limits_of(robot).effort
    for k, joint in enumerate(robot.wheel_joints):
        keys = tracks[(f"/meshcat/mm_pin/overlays/limit_{joint}", ".visible")]
        t = np.array([key["time"] for key in keys]) / PRESET_FPS
        visible = np.array([key["value"] for key in keys])
        tau = np.abs(np.interp(t, table["t"], table[robot.names.inputs[k]]))
        clear = np.abs(tau / effort[k] - 0.999) > 0.01  # frames not on the edge of the marker's rule
        np.testing.assert_array_equal(visible[clear], (tau >= 0.999 * effort[k])[clear])
        assert visible.any()
    paper = [path for path, _ in _tracks(html_file.read_text(encoding="utf-8")) if "/overlays/limit_" in path]
    assert paper == []


def test_a_missing_visual_mesh_is_drawn_as_the_collision_shape_where_the_collision_is(tmp_path):
    """A link whose visual mesh is missing is drawn with its collision geometry, a mesh whose file exists
    included, at the collision's origin; a link with no usable collision shape gets a box."""
    import xml.etree.ElementTree as ET

    from ros_tree import box_stl

    from mm_pin.description import resolve_meshes

    (tmp_path / "base_collision.stl").write_text(box_stl(0.5, 0.4, 0.3))
    xml = """<robot name="r">
      <link name="base"><visual><origin xyz="0 0 0.5"/><geometry><mesh filename="gone.dae"/></geometry></visual>
        <collision><origin xyz="0.1 0 0.2" rpy="0 0 0.3"/>
          <geometry><mesh filename="base_collision.stl" scale="2 2 2"/></geometry></collision></link>
      <link name="arm"><visual><geometry><mesh filename="gone_too.dae"/></geometry></visual>
        <collision><origin xyz="0 0 0.05"/>
          <geometry><cylinder radius="0.02" length="0.3"/></geometry></collision></link>
      <link name="hand"><visual><geometry><mesh filename="gone_as_well.dae"/></geometry></visual>
        <collision><geometry><mesh filename="also_missing.stl"/></geometry></collision></link>
    </robot>"""
    out, missing = resolve_meshes(xml, [str(tmp_path)], placeholders=True)
    assert missing == ["gone.dae", "gone_too.dae", "gone_as_well.dae"]
    links = {link.get("name"): link.find("visual") for link in ET.fromstring(out).iter("link")}
    base = links["base"]
    assert base.find("geometry/mesh").get("filename") == str((tmp_path / "base_collision.stl").resolve())
    assert base.find("geometry/mesh").get("scale") == "2 2 2"
    assert [o.attrib for o in base.findall("origin")] == [{"xyz": "0.1 0 0.2", "rpy": "0 0 0.3"}]
    assert links["arm"].find("geometry/cylinder") is not None
    assert links["arm"].find("origin").get("xyz") == "0 0 0.05"
    assert links["hand"].find("geometry/box") is not None  # its collision mesh is missing too


# ---------------------------------------------------------------------------- page, scene and frames
class _TitleReader(HTMLParser):
    """The text of a page's ``<title>``, as a browser shows it (character references decoded)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.title: str | None = None
        self._inside = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self._inside = tag == "title"
        if self._inside:
            self.title = ""

    def handle_endtag(self, tag: str) -> None:
        self._inside = False

    def handle_data(self, data: str) -> None:
        if self._inside:
            self.title = (self.title or "") + data


def _animation_options(html: str) -> dict:
    [anim] = [c for c in _commands(html) if c["type"] == "set_animation"]
    return anim["options"]


def test_the_page_title_shows_the_given_title_verbatim(robot, table, tmp_path):
    """A title with HTML's special characters (& < > ", and text that looks like a character
    reference) is shown exactly as given, not read as markup."""
    title = 'R&D <b>run</b> "a" &lt;not a tag&gt; &amp; x > y'
    page = write_replay_html(robot, table, tmp_path / "titled.html", fps=2.0, title=title)
    reader = _TitleReader()
    reader.feed(page.read_text(encoding="utf-8"))
    assert reader.title == title


def test_the_page_plays_on_opening_unless_autoplay_is_off(robot, table, tmp_path):
    """By default the replay page starts playing when it opens (once); ``autoplay=False`` opens it paused."""
    playing = write_replay_html(robot, table, tmp_path / "playing.html", fps=2.0)
    assert _animation_options(playing.read_text(encoding="utf-8")) == {"play": True, "repetitions": 1}
    paused = write_replay_html(robot, table, tmp_path / "paused.html", fps=2.0, autoplay=False)
    assert _animation_options(paused.read_text(encoding="utf-8"))["play"] is False


def test_a_deleted_scene_node_leaves_the_page_with_everything_under_it():
    """Deleting a node of the recorded scene, at any depth, removes it and every node below it from the
    page, and nothing else; deleting the root clears the scene."""
    from mm_pin.replay import _SceneRecorder
    from mm_pin.viewer import meshcat_module

    mc = meshcat_module()  # (imports meshcat with its deprecation warning filtered)
    mg = mc.geometry
    recorder = _SceneRecorder("scene", 0.0)
    vis = mc.Visualizer(window=recorder)
    for path in (("a", "b", "c"), ("a", "b", "d", "e"), ("a", "f"), ("g",)):
        node = vis
        for part in path:
            node = node[part]
        node.set_object(mg.Box([0.1, 0.2, 0.3]))
        node.set_transform(np.eye(4))
    vis["a"]["b"].delete()
    commands = _commands(recorder.get_scene())
    assert {(c["type"], c["path"]) for c in commands} == {
        (kind, path) for kind in ("set_object", "set_transform") for path in ("/meshcat/a/f", "/meshcat/g")}
    vis["a"]["f"].delete()
    assert {c["path"] for c in _commands(recorder.get_scene())} == {"/meshcat/g"}
    vis.delete()
    assert _commands(recorder.get_scene()) == []


def test_sample_frames_ends_on_the_last_sample(table):
    """Whatever the frame rate, the last frame is at the result's final time, after all the others."""
    for fps in (3.3, 7.0, 0.7):
        frames = sample_frames(table, fps=fps)
        assert frames.t[0] == table["t"][0] and frames.t[-1] == table["t"][-1], fps
        assert np.all(np.diff(frames.t) > 0) and np.all(np.diff(frames.t) <= 1 / fps + 1e-9), fps
        np.testing.assert_allclose(frames.coords[-1, 0], table["x0"][-1])


def _scene(robot, table, fps: float, force_scale: float | None):
    """The replay scene of ``table`` at ``fps`` on an in-memory visualizer (no server)."""
    from mm_pin.replay import _SceneRecorder
    from mm_pin.viewer import ReplayScene, meshcat_module

    vis = meshcat_module().Visualizer(window=_SceneRecorder("scene", 0.0))
    return ReplayScene(robot, sample_frames(table, fps, robot.names), table, vis, force_scale)


def test_the_default_arrows_grow_with_the_robot(robot, table):
    """Without a force scale, the largest force's arrow is 0.35 of the robot's bounding-box diagonal:
    about 0.4 m for the paper's robot (a diagonal of 1.0 to 1.3 m), longer for a robot with a longer arm."""
    paper = _scene(robot, table, 2.0, None)
    assert 0.35 * 1.0 < paper.force_length.max() < 0.35 * 1.3
    long_arm = _scene(MobileManipulator.paper(PaperParams(l1=1.2, l2=1.2)), table, 2.0, None)
    assert long_arm.force_length.max() > paper.force_length.max() + 0.2


def test_the_view_frames_every_arrow_up_to_its_heads_tip(robot, table):
    """The points the camera frames reach the tip of every shown arrow, head included (here arrows of
    nearly 3 m, longer than the rest of the scene)."""
    from mm_pin.viewer import _HEAD_LENGTH

    scene = _scene(robot, table, 4.0, 0.02)
    origins = np.stack((scene.p0, scene.end), axis=1)
    shown = 0
    for k, j in zip(*np.nonzero(scene.force_visible), strict=True):
        along = scene.force_rotation[k, j][:, 0]
        tip = origins[k, j] + scene.shift + along * (scene.force_length[k, j] + _HEAD_LENGTH)
        assert np.max(scene.seen @ along) >= tip @ along - 1e-9, (k, j)
        shown += 1
    assert shown >= 4 and scene.force_length.max() > 2.5


def test_each_arrow_head_sits_at_the_end_of_its_shaft(page):
    """On every frame, an arrow's head is placed where its shaft (scaled to the force) ends."""
    tracks = _tracks(page.read_text(encoding="utf-8"))
    for name in ("force_P0", "force_end"):
        node = f"/meshcat/mm_pin/overlays/{name}"
        shaft = np.array([key["value"] for key in tracks[(node + "/shaft", ".scale")]])
        head = np.array([key["value"] for key in tracks[(node + "/head", ".position")]])
        assert len(shaft) == len(head) == int(4 * PAGE_FPS) + 1
        np.testing.assert_allclose(head[:, 0], shaft[:, 0], rtol=1e-6)
        np.testing.assert_array_equal(head[:, 1:], 0.0)
        assert shaft[:, 0].max() > 0.3  # the force's arrow, not the hidden stub


def test_a_drawing_failure_is_one_line_naming_the_object_its_mesh_and_why():
    """pinocchio's multi-line warning about a geometry it cannot draw becomes one line: the object,
    its mesh file, and the reason with its words separated by single spaces."""
    from mm_pin.viewer import _drawing_failure

    warning = ("Error while loading geometry object: platform_0\nError message:\n  cannot read the texture\n"
               "     skin.png   of the mesh\n")
    assert _drawing_failure(warning, {"platform_0": "/robot/deck.dae"}) == (
        "platform_0 (mesh /robot/deck.dae): cannot read the texture skin.png of the mesh")
    assert _drawing_failure(warning, {}) == "platform_0: cannot read the texture skin.png of the mesh"
    assert _drawing_failure("some other warning", {}) is None


def test_only_a_finite_torque_column_of_the_tables_length_marks_a_limit(robot, table):
    """A joint is marked at its effort limit from the table's torque column (1000 N m for the arm's
    joints), also given as an (n, 1) column; a column of another length, or holding infinite values, is not
    read (no marker, no error)."""
    from mm_pin.viewer import _limit_flags

    frames = sample_frames(table, 2.0)
    assert _limit_flags(robot, frames, table)[0] == []  # the synthetic motion: inside every limit
    over = dict(table, tau1=np.full_like(table["t"], 1500.0))
    joints, flags = _limit_flags(robot, frames, over)
    assert joints == ["arm_joint1"] and flags.shape == (len(frames.t), 1) and flags.all()
    stacked = dict(over, tau1=over["tau1"].reshape(-1, 1), t=table["t"].reshape(-1, 1))  # (n, 1) columns
    assert _limit_flags(robot, frames, stacked)[0] == ["arm_joint1"]
    bad = dict(table, tau1=np.full(7, 1500.0), tau2=np.where(table["t"] > 1.0, np.inf, 0.0))
    joints, flags = _limit_flags(robot, frames, bad)
    assert joints == [] and flags.shape == (len(frames.t), 0)


def test_the_live_viewer_writes_its_messages_to_the_given_stream(robot, table, monkeypatch, capsys):
    """``play_live(out=...)`` writes the viewer's URL and its progress to ``out``, nothing to standard
    output (here with a stand-in for the server, so no process starts)."""
    import io

    from mm_pin import viewer
    from mm_pin.replay import _SceneRecorder

    class StandInServer:
        pid = 4321
        web_url = f"http://{LOOPBACK}:7000/static/"

        def __init__(self, *args, **kwargs) -> None:
            self.visualizers = 0

        def __enter__(self):
            return self

        def __exit__(self, *exc) -> None:
            pass

        def visualizer(self):
            self.visualizers += 1
            return viewer.meshcat_module().Visualizer(window=_SceneRecorder("live", 0.0))

        def running(self) -> bool:
            return False

    monkeypatch.setattr(viewer, "LoopbackMeshcatServer", StandInServer)
    capsys.readouterr()
    out = io.StringIO()
    viewer.play_live(robot, table, speed=1000.0, once=True, wait_for_browser=False, fps=2.0, out=out)
    text = out.getvalue()
    assert StandInServer.web_url in text and "server pid 4321" in text and "playing 4 s" in text
    assert capsys.readouterr().out == ""


def test_a_server_that_dies_at_start_up_is_an_error_quoting_its_last_error_line(tmp_path, monkeypatch):
    """A meshcat server process that exits before reporting its URLs is an MmPinError quoting the last
    line of its error output (UTF-8), and nothing is left running."""
    from mm_pin import MmPinError, viewer

    fake_python = tmp_path / "python"
    fake_python.write_text("#!/bin/sh\necho 'starting' >&2\necho 'fatal: port déjà pris' >&2\nexit 3\n",
                           encoding="utf-8")
    fake_python.chmod(0o755)
    monkeypatch.setattr(viewer.sys, "executable", str(fake_python))
    server = LoopbackMeshcatServer(startup_timeout=HANG_LIMIT_S)
    with pytest.raises(MmPinError, match=r"exited at start-up: fatal: port déjà pris$"):
        server.start()
    assert not server.running()


def test_package_dir_finds_the_meshes_of_a_replayed_urdf(result_csv, tmp_path, capsys, monkeypatch):
    """``replay --urdf F --package-dir D``: a ``package://`` mesh of the URDF, in a package found only in D
    (not beside the URDF), is looked up there and drawn (a mesh, no missing-mesh warning), not replaced by a
    placeholder box."""
    from ros_tree import PACKAGE_XML, box_stl

    from mm_pin.cli import main

    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)

    package = tmp_path / "packages" / "deck_pkg"
    (package / "meshes").mkdir(parents=True)
    (package / "package.xml").write_text(PACKAGE_XML.format(name="deck_pkg"), encoding="utf-8")
    (package / "meshes" / "deck.stl").write_text(box_stl(0.5, 0.34, 0.1), encoding="utf-8")
    (tmp_path / "robot").mkdir()
    urdf = _paper_urdf_with_deck_mesh(tmp_path / "robot", "package://deck_pkg/meshes/deck.stl")
    html = tmp_path / "deck.html"
    capsys.readouterr()
    code = main(["replay", str(result_csv), "--html", str(html), "--urdf", str(urdf),
                 "--package-dir", str(tmp_path / "packages")])
    err = capsys.readouterr().err
    assert code == 0 and "not found" not in err, err
    [deck] = [c for c in _commands(html.read_text(encoding="utf-8"))
              if c["type"] == "set_object" and c["path"].endswith("/visuals/platform_0")]
    assert deck["object"]["geometries"][0]["type"] != "BoxGeometry"


def test_the_live_speed_option_reaches_the_player_as_a_number(result_csv, monkeypatch):
    """``replay --live --speed 2.5`` plays at the factor 2.5 (a number); a speed that is not a number is a
    usage error of the command line."""
    from mm_pin import replay

    played = []
    monkeypatch.setattr(replay, "play_live", lambda robot, table, **options: played.append(options))
    parser = _parser()
    args = parser.parse_args(["replay", str(result_csv), "--live", "--speed", "2.5", "--once", "--no-wait"])
    assert args.func(args) == 0
    [options] = played
    assert options["speed"] == 2.5 and isinstance(options["speed"], float)
    assert options["once"] is True and options["wait_for_browser"] is False
    with pytest.raises(SystemExit):
        parser.parse_args(["replay", str(result_csv), "--live", "--speed", "fast"])


def test_the_fps_help_names_the_duration_above_which_the_rate_is_lowered(capsys):
    """``replay --help`` says the frame rate is lowered for a result longer than some duration: below
    that duration the default rate holds, above it the rate is lowered."""
    from mm_pin.cli import main
    from mm_pin.viewer import DEFAULT_FPS, replay_rate

    with pytest.raises(SystemExit):
        main(["replay", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    match = re.search(r"lowered for a result longer than ([0-9.]+) s", text)
    assert match is not None, text
    limit = float(match.group(1))
    assert replay_rate(0.99 * limit, None) == DEFAULT_FPS
    assert replay_rate(1.01 * limit, None) < DEFAULT_FPS


def test_the_pages_time_seek_counts_from_the_results_first_time(robot, table, tmp_path):
    """``page.html#t=T`` seeks the simulation time T: for a result starting at t = 2 s, the page subtracts
    2 s (the first frame's time) to get the animation's time, so ``#t=2`` opens on the first frame."""
    late = dict(table, t=table["t"] + 2.0)
    page = write_replay_html(robot, late, tmp_path / "late.html", fps=2.0).read_text(encoding="utf-8")
    match = re.search(r"var t = parseFloat\(m\[1\]\) - ([^;]+);", page)
    assert match is not None
    assert float(match.group(1)) == pytest.approx(2.0, abs=1e-9)


def test_the_page_packs_the_scenes_numbers_in_single_precision(page):
    """Every number of the recorded scene is stored in single precision (it halves the page): packing a
    decoded command again in single precision gives the same bytes, in double precision longer ones."""
    import umsgpack

    packed = [base64.b64decode(b) for b in
              re.findall(r'mmPinCommand\("([A-Za-z0-9+/=]+)"\)', page.read_text(encoding="utf-8"))]
    assert len(packed) > 20
    longer = 0
    for raw in packed:
        command = umsgpack.unpackb(raw)
        assert umsgpack.packb(command, force_float_precision="single") == raw, command.get("path")
        longer += len(umsgpack.packb(command, force_float_precision="double")) > len(raw)
    assert longer > len(packed) // 2


def test_the_p0_mast_stands_under_the_p0_marker_on_every_frame(page):
    """The mast from the floor to P0's marker follows P0: on every frame it stands at P0's x and y."""
    tracks = _tracks(page.read_text(encoding="utf-8"))
    overlays = "/meshcat/mm_pin/overlays/"
    mast = np.array([key["value"] for key in tracks[(overlays + "P0_mast", ".position")]])
    marker = np.array([key["value"] for key in tracks[(overlays + "P0", ".position")]])
    assert len(mast) == len(marker) == int(4 * PAGE_FPS) + 1
    assert np.ptp(marker[:, 0]) > 1.0 and np.ptp(marker[:, 1]) > 0.5  # P0 moves in x and y, differently
    np.testing.assert_allclose(mast[:, :2], marker[:, :2], atol=1e-6)
    np.testing.assert_allclose(mast[:, 2], 0.0, atol=1e-6)


def test_each_arrow_heads_cone_is_turned_onto_the_arrows_axis(page):
    """The cone of an arrow's head (meshcat draws a cone along y) is on the node that turns it onto the
    arrow's +x and puts it half its length along x: the head points along its force."""
    from mm_pin.viewer import _HEAD_LENGTH

    commands = _commands(page.read_text(encoding="utf-8"))
    for name in ("force_P0", "force_end"):
        head = f"/meshcat/mm_pin/overlays/{name}/head/"
        [cone] = [c for c in commands if c["type"] == "set_object" and c["path"].startswith(head)]
        [placed] = [c for c in commands if c["type"] == "set_transform" and c["path"] == cone["path"]]
        matrix = np.array(placed["matrix"], dtype=float).reshape(4, 4).T  # meshcat sends column-major
        np.testing.assert_allclose(matrix[:3, :3] @ [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], atol=1e-6)
        np.testing.assert_allclose(matrix[:3, 3], [0.5 * _HEAD_LENGTH, 0.0, 0.0], atol=1e-6)


def test_an_arrow_is_shown_only_for_a_force_above_one_billionth_of_the_largest_and_of_a_newton():
    """A force is drawn when its magnitude is more than 1e-9 of the largest force of the run, or of 1 N when
    every force is smaller (rounding left in a result, not a push, draws nothing): a 1e-9 N force beside
    a 0.5 N one is hidden and a 2e-9 N one shown; beside a 1e6 N push, 1e-4 N (1e-10 of it) is hidden and
    1e-2 N shown; a run whose only force is 1e-12 N shows no arrow. Each arrow is judged on its own."""
    robot = MobileManipulator.paper()
    t = np.linspace(0.0, 1.0, 3)
    for small, large, shown in ((1e-9, 0.5, False), (2e-9, 0.5, True), (1e-4, 1e6, False), (1e-2, 1e6, True),
                                (1e-12, 0.0, False)):
        scene = _scene(robot, _small_table(t, w2=small, w3=large), 2.0, None)
        assert scene.force_visible[:, 0].tolist() == [shown] * len(scene.frames.t), (small, large)
        assert scene.force_visible[:, 1].tolist() == [large > 0] * len(scene.frames.t), (small, large)


def test_a_zero_force_scale_is_allowed_and_leaves_only_stubs(robot, table):
    """``force_scale=0`` (documented as >= 0) is accepted: every arrow shrinks to its 1 mm stub; a
    negative scale is refused, naming the option."""
    scene = _scene(robot, table, 2.0, 0.0)
    assert scene.force_visible.any() and np.all(scene.force_length <= 1e-3 + 1e-12)
    with pytest.raises(InputError, match="force_scale"):
        _scene(robot, table, 2.0, -0.1)


def test_the_scene_is_centred_on_the_middle_of_the_motion(robot, table):
    """meshcat's camera orbits the origin: the scene is shifted so that the middle of the drawn motion
    (here far from the origin, 5 m along x) lands on it, in x and in y separately."""
    far = dict(table, x0=table["x0"] + 5.0, yd1=table["yd1"] + 5.0)
    scene = _scene(robot, far, 2.0, None)
    xy = np.vstack((scene.p0[:, :2], scene.end[:, :2], scene.desired[:, :2]))
    middle = 0.5 * (xy.min(axis=0) + xy.max(axis=0))
    assert middle[0] > 5.0
    np.testing.assert_allclose(middle + scene.shift[:2], 0.0, atol=0.1)


def test_only_loopback_host_names_are_answered():
    """The live viewer answers a Host header naming the loopback (any case, with or without a port) and
    refuses any other name, including a loopback name followed by more than one port."""
    from mm_pin.viewer import is_loopback_host

    for host in ("127.0.0.1", "127.0.0.1:7000", "LOCALHOST:7000", "localhost", "[::1]:7000", "[::1]"):
        assert is_loopback_host(host), host
    for host in ("localhost:7000:7000", "127.0.0.1:80:80", "example.com:7000", "127.0.0.1.example.com", "::1"):
        assert not is_loopback_host(host), host


class _StandInServer:
    """A stand-in for the live viewer's server: an in-memory visualizer, no process."""

    pid = 4321
    web_url = f"http://{LOOPBACK}:7000/static/"

    def __init__(self, *args, **kwargs) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        pass

    def visualizer(self):
        from mm_pin import viewer
        from mm_pin.replay import _SceneRecorder

        return viewer.meshcat_module().Visualizer(window=_SceneRecorder("live", 0.0))

    def running(self) -> bool:
        return False


class _Clock:
    """A stand-in for ``time``: the clock moves only when asked (``sleep``, or ``advance``)."""

    def __init__(self) -> None:
        self.now = 100.0
        self.slept = 0.0

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds >= 0
        self.slept += seconds
        self.now += seconds


def _live_frames_shown(robot, table, monkeypatch, *, fps: float, speed: float, draw_time: float) -> tuple[list, _Clock]:
    """Play ``table`` live on the stand-in server with a stand-in clock where drawing one frame takes
    ``draw_time`` seconds; return the indices of the frames drawn live, and the clock."""
    import io

    from mm_pin import viewer

    clock = _Clock()
    shown: list[int] = []
    show = viewer.ReplayScene.show

    def timed_show(self, k, node=None):
        if node is None:
            shown.append(k)
            clock.now += draw_time
        return show(self, k, node)

    monkeypatch.setattr(viewer, "LoopbackMeshcatServer", _StandInServer)
    monkeypatch.setattr(viewer, "time", clock)
    monkeypatch.setattr(viewer.ReplayScene, "show", timed_show)
    viewer.play_live(robot, table, speed=speed, once=True, wait_for_browser=False, fps=fps, out=io.StringIO())
    return shown, clock


def test_live_playback_waits_for_each_frames_time_at_the_given_speed(robot, table, monkeypatch):
    """With a fast viewer, every frame is drawn in turn and the playback of 4 s at speed 2 lasts 2 s
    (waiting between frames)."""
    shown, clock = _live_frames_shown(robot, table, monkeypatch, fps=5.0, speed=2.0, draw_time=0.0)
    # frame 0 is drawn once when the scene is built, then every frame of the playback
    assert shown[1:] == list(range(4 * 5 + 1))
    assert 1.9 < clock.slept <= 2.0 + 1e-9


def test_live_playback_drops_frames_to_keep_up_with_a_slow_viewer(robot, table, monkeypatch):
    """A viewer that takes 0.25 s per frame cannot draw 10 frames a second: frames that are late by more
    than a frame's time are skipped, so 4 s of motion still play in about 4 s and end on the last frame."""
    shown, clock = _live_frames_shown(robot, table, monkeypatch, fps=10.0, speed=1.0, draw_time=0.25)
    playback = shown[1:]
    assert playback[0] == 0 and playback[-1] == 4 * 10
    assert len(playback) < 0.5 * (4 * 10 + 1)
    assert clock.now - 100.0 <= 4.0 + 1.0  # drawing every frame would take 41 x 0.25 = 10.25 s


def test_the_live_viewer_says_it_waits_for_a_browser_before_waiting(robot, table, monkeypatch):
    """With ``wait_for_browser``, the user is told, before the wait begins, that it waits for a browser to
    open the URL; the motion plays only after the browser came."""
    import io

    from mm_pin import viewer
    from mm_pin.replay import _SceneRecorder

    out = io.StringIO()
    said_before_wait = []

    class WaitingRecorder(_SceneRecorder):
        def wait(self) -> str:
            said_before_wait.append(out.getvalue())
            return "ok"

    class Server(_StandInServer):
        def visualizer(self):
            return viewer.meshcat_module().Visualizer(window=WaitingRecorder("live", 0.0))

    monkeypatch.setattr(viewer, "LoopbackMeshcatServer", Server)
    viewer.play_live(robot, table, speed=1000.0, once=True, wait_for_browser=True, fps=2.0, out=out)
    [before] = said_before_wait
    assert "waiting for a browser" in before and "playing" not in before
    assert "playing 4 s" in out.getvalue()


# ---------------------------------------------------------------------------- frames and rate, small inputs
def _small_table(t, **columns) -> dict[str, np.ndarray]:
    """A result table of the paper's robot with the times ``t``: every column the replay reads is zero
    unless given."""
    from mm_pin.model import PAPER_NAMES

    t = np.asarray(t, dtype=float)
    table = {c: np.zeros_like(t) for c in ("t", *PAPER_NAMES.coordinates, "yd1", "yd2", *PAPER_NAMES.disturbance)}
    table["t"] = t
    table.update({c: np.asarray(v, dtype=float) * np.ones_like(t) for c, v in columns.items()})
    return table


def test_frames_interpolate_coordinates_and_desired_point_and_count_from_the_first_time():
    """On irregular samples starting at t = 2 s, each frame's coordinates and desired point are the
    linear interpolation of the samples at the frame's time, frame numbers count frames from the
    first sample's time, and the frame rate is the one asked for."""
    t = np.array([2.0, 2.3, 2.4, 3.1, 4.0])
    table = _small_table(t, x0=[0.0, 1.0, 3.0, 2.0, 5.0], theta2=[1.0, -1.0, 0.0, 4.0, 2.0],
                         yd1=[5.0, 4.0, 3.0, 2.0, 1.0], yd2=[0.0, 0.5, 2.0, 1.0, 0.0])
    frames = sample_frames(table, fps=5.0)
    np.testing.assert_allclose(frames.t, 2.0 + np.arange(11) / 5.0, atol=1e-12)
    np.testing.assert_allclose(frames.frame, np.arange(11), atol=1e-9)
    assert frames.fps == 5.0 and frames.desired_height is None and frames.n_end == 2
    for k, column in enumerate(("x0", "y0", "phi", "theta_r", "theta_l", "theta1", "theta2")):
        np.testing.assert_allclose(frames.coords[:, k], np.interp(frames.t, t, table[column]), atol=1e-12)
    for k, column in enumerate(("yd1", "yd2")):
        np.testing.assert_allclose(frames.desired[:, k], np.interp(frames.t, t, table[column]), atol=1e-12)


def test_frames_hold_the_disturbance_of_the_latest_sample_at_or_before_them():
    """The disturbance of a frame is the one of the latest sample at or before its time, not
    interpolated: a frame on a sample's time takes that sample's value, the first frame the first
    sample's, the last frame the last sample's, each component from its own column."""
    t = np.array([0.0, 0.5, 1.0, 1.2, 2.0])
    w1 = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    table = _small_table(t, w1=w1, w2=10 * w1, w3=100 * w1, w4=1000 * w1)
    frames = sample_frames(table, fps=2.0)  # frames at 0, 0.5, 1.0, 1.5, 2.0: three on samples
    np.testing.assert_array_equal(frames.t, [0.0, 0.5, 1.0, 1.5, 2.0])
    held = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    np.testing.assert_array_equal(frames.w, held[:, None] * [1.0, 10.0, 100.0, 1000.0])


def test_frames_of_a_spatial_arm_carry_the_interpolated_desired_height():
    """For a robot whose disturbance has three end-point components, the frames carry ``yd5``
    interpolated to their times, and the force on the end point in 3-D."""
    from mm_pin.model import RobotNames

    names = RobotNames(coordinates=("x0", "y0", "phi", "theta_r", "theta_l", "q1"), zeta=("a", "b", "c"),
                       inputs=("ta", "tb", "tc"), outputs=("y1", "y2", "y3", "y4", "y5"),
                       disturbance=("w1", "w2", "w3", "w4", "w5"))
    t = np.array([0.0, 1.0, 2.0])
    table = {"t": t, **{c: np.zeros(3) for c in names.coordinates}, "yd1": np.zeros(3), "yd2": np.zeros(3),
             "yd5": np.array([0.2, 0.6, 0.4]), **{c: np.arange(3.0) + k for k, c in enumerate(names.disturbance)}}
    frames = sample_frames(table, fps=2.0, names=names)
    assert frames.n_end == 3 and frames.w.shape == (5, 5)
    np.testing.assert_allclose(frames.desired_height, [0.2, 0.4, 0.6, 0.5, 0.4], atol=1e-12)
    with pytest.raises(InputError, match=r"lacks the columns \['yd5'\]"):
        sample_frames({k: v for k, v in table.items() if k != "yd5"}, fps=2.0, names=names)


def test_a_disturbance_of_neither_four_nor_five_components_is_refused():
    """Only 2 + 2 (planar arm) or 2 + 3 (spatial arm) disturbance components can be drawn."""
    from mm_pin.model import PAPER_NAMES, RobotNames

    table = _small_table([0.0, 1.0])
    for disturbance in (("w1", "w2", "w3"), ("w1", "w2", "w3", "w4", "w5", "w6")):
        names = RobotNames(**{**PAPER_NAMES.__dict__, "disturbance": disturbance})
        table.update({c: np.zeros(2) for c in disturbance})
        with pytest.raises(InputError, match="2 \\+ 2 or 2 \\+ 3 components"):
            sample_frames(table, fps=2.0, names=names)


def test_a_table_the_replay_cannot_read_is_refused():
    """Columns of different lengths, no rows, a NaN or an infinite value, or times that do not strictly
    increase (a repeated time included) are each an InputError saying so; the same table without the
    fault is read."""
    good = _small_table([0.0, 0.5, 1.0], x0=[0.0, 0.1, 0.2])
    assert len(sample_frames(good, fps=2.0).t) == 3
    cases = {
        "different lengths": dict(good, x0=np.zeros(4)),
        "no rows": {c: np.zeros(0) for c in good},
        "NaN or infinite values in \\['theta1'\\]": dict(good, theta1=[0.0, np.nan, 0.0]),
        "NaN or infinite values in \\['w3'\\]": dict(good, w3=[0.0, 0.0, np.inf]),
        "not strictly increasing": dict(good, t=np.array([0.0, 0.5, 0.5])),
    }
    for message, table in cases.items():
        with pytest.raises(InputError, match=message):
            sample_frames(table, fps=2.0)
    with pytest.raises(InputError, match="not strictly increasing"):
        sample_frames(dict(good, t=np.array([0.0, 1.0, 0.5])), fps=2.0)


def test_a_one_row_table_is_one_frame():
    """A result of a single row (no duration) replays as one frame at its time, at any valid rate."""
    table = _small_table([3.0], x0=[1.5])
    for fps in (None, 30.0, 1e-3):
        frames = sample_frames(table, fps=fps)
        np.testing.assert_array_equal(frames.t, [3.0])
        np.testing.assert_array_equal(frames.frame, [0.0])
        assert frames.coords[0, 0] == 1.5


def test_only_a_finite_positive_number_is_a_frame_rate():
    """``fps`` must be a number (not a bool or a string), finite and > 0; a valid one is returned as a
    float, also for an integer or a numpy number."""
    from mm_pin.viewer import replay_rate

    for fps in (0.0, -1.0, -np.inf, np.inf, np.nan, True, np.bool_(True), "30", [30.0]):
        with pytest.raises(InputError, match="fps must be a finite number > 0"):
            replay_rate(0.0, fps)
    for fps in (12, np.int64(12), np.float32(12.0), 12.0):
        rate = replay_rate(4.0, fps)
        assert rate == 12.0 and type(rate) is float


def test_the_default_rate_keeps_at_most_the_default_frame_budget_and_uses_it_all(caplog):
    """Without ``fps``: 30 frames a second as long as that makes at most DEFAULT_MAX_FRAMES frames (no
    warning); a longer result gets the rate that makes exactly DEFAULT_MAX_FRAMES frames, first to
    last sample, and one warning."""
    import logging

    from mm_pin.viewer import DEFAULT_FPS, DEFAULT_MAX_FRAMES, replay_rate

    longest = (DEFAULT_MAX_FRAMES - 1) / DEFAULT_FPS  # [s]: the longest replay at the full rate
    with caplog.at_level(logging.WARNING, logger="mm_pin"):
        assert replay_rate(longest, None) == DEFAULT_FPS
        frames = sample_frames(_small_table([0.0, longest]))
    assert len(frames.t) == DEFAULT_MAX_FRAMES and not caplog.records
    for duration in (longest + 0.02, 2 * longest, 1000.0):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="mm_pin"):
            frames = sample_frames(_small_table([0.0, duration]))
        assert frames.fps < DEFAULT_FPS and len(frames.t) == DEFAULT_MAX_FRAMES, duration
        assert frames.t[-1] == duration and len(caplog.records) == 1, duration


def test_an_explicit_rate_is_announced_exactly_when_it_exceeds_the_default_budget(caplog):
    """A given ``fps`` is kept; it is announced (one warning) when it makes more than DEFAULT_MAX_FRAMES
    frames, not when it makes exactly that many."""
    import logging

    from mm_pin.viewer import DEFAULT_MAX_FRAMES, replay_rate

    with caplog.at_level(logging.WARNING, logger="mm_pin"):
        assert replay_rate(DEFAULT_MAX_FRAMES - 1.0, 1.0) == 1.0  # DEFAULT_MAX_FRAMES frames
    assert not caplog.records
    with caplog.at_level(logging.WARNING, logger="mm_pin"):
        assert replay_rate(float(DEFAULT_MAX_FRAMES), 1.0) == 1.0  # one more
    assert len(caplog.records) == 1 and f"{DEFAULT_MAX_FRAMES + 1} frames" in caplog.text


def test_an_explicit_rate_may_make_at_most_max_frames_frames():
    """The first and the last sample are both frames: ``duration * fps = MAX_FRAMES - 1`` makes exactly
    MAX_FRAMES frames and is accepted; ``duration * fps = MAX_FRAMES`` would make one more and is refused."""
    from mm_pin.viewer import MAX_FRAMES, replay_rate

    frames = sample_frames(_small_table([0.0, MAX_FRAMES - 1.0]), fps=1.0)
    assert len(frames.t) == MAX_FRAMES
    with pytest.raises(InputError, match=f"frames; the replay takes at most {MAX_FRAMES}"):
        replay_rate(float(MAX_FRAMES), 1.0)


# ---------------------------------------------------------------------------- the scene, small inputs
def _scene_page(robot, table, fps: float, force_scale: float | None = None):
    """The replay scene of ``table`` at ``fps`` recorded on an in-memory visualizer, with its animation:
    the scene, and the page the recorder makes of it."""
    from mm_pin.replay import _SceneRecorder
    from mm_pin.viewer import ReplayScene, meshcat_module

    recorder = _SceneRecorder("scene", 0.0)
    vis = meshcat_module().Visualizer(window=recorder)
    scene = ReplayScene(robot, sample_frames(table, fps, robot.names), table, vis, force_scale)
    vis.set_animation(scene.animation(), play=False, repetitions=1)
    return scene, recorder.get_scene()


def _static(html: str) -> dict[tuple[str, str], dict]:
    """``{(command type, path or path + property): command}`` of a page's scene (not its animation)."""
    return {(c["type"], c["path"] + (("." + c["property"]) if c["type"] == "set_property" else "")): c
            for c in _commands(html) if c["type"] != "set_animation"}


def _track(tracks: dict, path: str, prop: str) -> tuple[np.ndarray, np.ndarray]:
    """The key frame numbers and values of one animation track."""
    keys = tracks[(path, prop)]
    return np.array([k["time"] for k in keys]), np.array([k["value"] for k in keys])


def _matrix(command: dict) -> np.ndarray:
    """The 4 x 4 transform of a set_transform command (meshcat sends it column-major)."""
    return np.array(command["matrix"], dtype=float).reshape(4, 4).T


def _line_points(command: dict) -> np.ndarray:
    """The points ``(n, 3)`` of a Line or LineSegments set_object command."""
    [geometry] = command["object"]["geometries"]
    return np.frombuffer(geometry["data"]["attributes"]["position"]["array"].data, dtype=np.float32).reshape(-1, 3)


def _colour(command: dict) -> int:
    [material] = command["object"]["materials"]
    return int(material["color"])


OVERLAYS = "/meshcat/mm_pin/overlays/"


def test_each_marker_follows_its_point_on_every_frame(robot):
    """On every frame (keys at the frames' numbers): P0's marker is at (x0, y0), P_r's at the recorded
    outputs (y1, y2) of eq. (8), the desired point's at (yd1, yd2); for a planar arm P0's marker and the
    desired point are at the arm's height, the median height of the end point."""
    table = synthetic_result(duration=2.0, rate=20.0)
    scene, html = _scene_page(robot, table, 5.0)
    frames, tracks = scene.frames, _tracks(html)
    assert len(frames.t) == 11
    marker = {}
    for name in ("P0", "P_r", "desired_point"):
        times, marker[name] = _track(tracks, OVERLAYS + name, ".position")
        np.testing.assert_allclose(times, frames.frame, atol=1e-6)
    at = {c: np.interp(frames.t, table["t"], table[c]) for c in ("x0", "y0", "y1", "y2", "yd1", "yd2")}
    np.testing.assert_allclose(marker["P0"][:, :2], np.column_stack((at["x0"], at["y0"])), atol=1e-5)
    np.testing.assert_allclose(marker["P_r"][:, :2], np.column_stack((at["y1"], at["y2"])), atol=1e-5)
    np.testing.assert_allclose(marker["desired_point"][:, :2], np.column_stack((at["yd1"], at["yd2"])), atol=1e-5)
    height = np.median(scene.end[:, 2])
    assert height > 0.05  # the arm is above the floor
    np.testing.assert_allclose(marker["P0"][:, 2], height, atol=1e-6)
    np.testing.assert_allclose(marker["desired_point"][:, 2], height, atol=1e-6)
    np.testing.assert_allclose(marker["P_r"], scene.p_ref, atol=1e-5)


def test_the_lines_run_through_the_tables_rows_decimated_to_a_bounded_count(robot):
    """The desired line passes through (yd1, yd2) of every row at the arm's height, and the end point's
    path starts and ends where the end point is on the first and the last frame; a table of 4001 rows
    is drawn with at most 1500 points per line, its first and last rows included."""
    table = synthetic_result(duration=2.0, rate=20.0)
    scene, html = _scene_page(robot, table, 5.0)
    static = _static(html)
    desired = _line_points(static[("set_object", OVERLAYS + "desired_line")])
    expected = np.column_stack((table["yd1"], table["yd2"], np.full(len(table["t"]), scene.height)))
    np.testing.assert_allclose(desired, expected, atol=1e-5)
    path = _line_points(static[("set_object", OVERLAYS + "end_path")])
    assert len(path) == len(table["t"])
    np.testing.assert_allclose(path[[0, -1]], scene.end[[0, -1]], atol=1e-5)
    assert np.ptp(path[:, 0]) > 0.5  # the end point travels

    long = synthetic_result(duration=4.0, rate=1000.0)
    _, html = _scene_page(robot, long, 1.0)
    static = _static(html)
    for name in ("desired_line", "end_path"):
        points = _line_points(static[("set_object", OVERLAYS + name)])
        assert 1000 < len(points) <= 1500, name
    desired = _line_points(static[("set_object", OVERLAYS + "desired_line")])
    np.testing.assert_allclose(desired[[0, -1], :2], [[long["yd1"][0], long["yd2"][0]],
                                                      [long["yd1"][-1], long["yd2"][-1]]], atol=1e-5)


def test_overlay_colours_tell_their_meanings_apart(robot):
    """The desired line and the desired point share a colour, P0's marker and its mast another, every
    part of both arrows a third; the end point's path, P_r, the grid and the limit markers each have
    their own, and no two of these meanings share one."""
    table = dict(synthetic_result(duration=2.0, rate=20.0), tau1=np.full(41, 2000.0))  # arm_joint1 at its limit
    _, html = _scene_page(robot, table, 5.0)
    static = _static(html)
    colour = {name: _colour(static[("set_object", OVERLAYS + name)])
              for name in ("desired_line", "desired_point", "P0", "P0_mast/mesh", "P_r", "end_path", "grid",
                           "limit_arm_joint1", "force_P0/shaft/mesh", "force_P0/head/mesh", "force_end/shaft/mesh",
                           "force_end/head/mesh")}
    assert colour["desired_line"] == colour["desired_point"]
    assert colour["P0"] == colour["P0_mast/mesh"]
    assert len({colour[n] for n in colour if n.startswith("force")}) == 1
    meanings = ("desired_line", "P0", "P_r", "end_path", "grid", "limit_arm_joint1", "force_P0/shaft/mesh")
    assert len({colour[n] for n in meanings}) == len(meanings), colour


def test_visibility_tracks_are_boolean_tracks_of_booleans(robot):
    """Every animated ``.visible`` track (a limit marker's and both force arrows') is declared to the
    browser as a ``boolean`` track and carries only booleans: three.js builds a stepwise
    BooleanKeyframeTrack from that type, so a missing or other type would make the page blend or drop them."""
    table = dict(synthetic_result(duration=2.0, rate=20.0), tau1=np.full(41, 2000.0))  # arm_joint1 at its limit
    _, html = _scene_page(robot, table, 5.0)
    [anim] = [c for c in _commands(html) if c["type"] == "set_animation"]
    visible = {a["path"]: track for a in anim["animations"] for track in a["clip"]["tracks"]
               if track["name"] == ".visible"}
    for name in ("limit_arm_joint1", "force_P0", "force_end"):
        track = visible[OVERLAYS + name]
        assert track["type"] == "boolean", (name, track["type"])
        assert track["keys"] and all(type(key["value"]) is bool for key in track["keys"]), name
    assert any(key["value"] for key in visible[OVERLAYS + "limit_arm_joint1"]["keys"])


def _force_table() -> dict[str, np.ndarray]:
    """Two seconds of the paper's robot driving along x: on P0 a force (60, 80) N for 0.5 <= t < 1.0 and a
    tenth of a micronewton later; on the end point (0, -50) N from t = 1.5 on."""
    t = np.linspace(0.0, 2.0, 81)
    w1 = np.where((t >= 0.5) & (t < 1.0), 60.0, 0.0) + np.where(t >= 1.25, 1e-8, 0.0)
    w2 = np.where((t >= 0.5) & (t < 1.0), 80.0, 0.0)
    w4 = np.where(t >= 1.5, -50.0, 0.0)
    return _small_table(t, x0=0.4 * t, theta1=0.5, theta2=0.3, w1=w1, w2=w2, w4=w4)


def test_an_arrow_is_the_force_times_the_scale_from_its_point_along_the_force_while_it_acts(robot):
    """With a force scale, each arrow is drawn (visible) on exactly the frames whose held force is not
    negligible, from its point (P0, the end point), its shaft ``scale * |F|`` long along F and its head
    at the shaft's end; a hidden arrow shrinks to a 1 mm stub and keeps the direction it last had (at
    first +x). A force of 1e-8 N beside forces of 100 N is not drawn."""
    table = _force_table()
    scene, html = _scene_page(robot, table, 4.0, force_scale=0.01)
    frames, tracks = scene.frames, _tracks(html)
    t = frames.t
    acting = {"force_P0": (t >= 0.5) & (t < 1.0), "force_end": t >= 1.5}
    force = {"force_P0": np.array([60.0, 80.0, 0.0]), "force_end": np.array([0.0, -50.0, 0.0])}
    origin = {"force_P0": scene.p0, "force_end": scene.end}
    for name in ("force_P0", "force_end"):
        node = OVERLAYS + name
        _, visible = _track(tracks, node, ".visible")
        np.testing.assert_array_equal(visible, acting[name])
        _, scale = _track(tracks, node + "/shaft", ".scale")
        _, head = _track(tracks, node + "/head", ".position")
        length = np.where(acting[name], 0.01 * np.linalg.norm(force[name]), 1e-3)
        np.testing.assert_allclose(scale, np.column_stack((length, np.ones((len(t), 2)))), rtol=1e-6)
        np.testing.assert_allclose(head, np.column_stack((length, np.zeros((len(t), 2)))), rtol=1e-6)
        _, position = _track(tracks, node, ".position")
        np.testing.assert_allclose(position, origin[name], atol=1e-5)
        _, quaternion = _track(tracks, node, ".quaternion")
        along = np.array([_rotate(q, np.array([1.0, 0.0, 0.0])) for q in quaternion])
        first = int(np.argmax(acting[name]))
        np.testing.assert_allclose(along[:first], [[1.0, 0.0, 0.0]] * first, atol=1e-6)
        np.testing.assert_allclose(along[first:], [force[name] / np.linalg.norm(force[name])] * (len(t) - first),
                                   atol=1e-6)
    assert np.ptp(scene.p0[:, 0]) > 0.5  # the arrows' origins move


def test_without_any_force_the_arrows_stay_hidden_stubs(robot):
    """A result without any disturbance (every w zero) replays with the default scale: both arrows are
    hidden 1 mm stubs on every frame."""
    table = _small_table(np.linspace(0.0, 1.0, 11), x0=np.linspace(0.0, 0.5, 11))
    scene, html = _scene_page(robot, table, 4.0)
    assert not scene.force_visible.any() and np.all(scene.force_length == 1e-3)
    for name in ("force_P0", "force_end"):
        _, visible = _track(_tracks(html), OVERLAYS + name, ".visible")
        assert not visible.any()


def test_the_shaft_the_head_and_the_mast_have_their_places_and_shapes(robot):
    """An arrow's unit shaft runs from its node's origin to x = 1 (so that scaling it by a length ends it
    there), its head is a cone whose point is at +x, ``_HEAD_LENGTH`` long; P0's mast is upright from the
    floor to P0's marker. Every placement of the scene is a rotation (no mirror) and a translation."""
    from mm_pin.viewer import _HEAD_LENGTH

    table = synthetic_result(duration=2.0, rate=20.0)
    scene, html = _scene_page(robot, table, 5.0)
    static = _static(html)
    for name in ("force_P0", "force_end"):
        shaft = static[("set_object", OVERLAYS + name + "/shaft/mesh")]["object"]["geometries"][0]
        placed = _matrix(static[("set_transform", OVERLAYS + name + "/shaft/mesh")])
        ends = [placed @ [0.0, y * 0.5 * shaft["height"], 0.0, 1.0] for y in (-1.0, 1.0)]  # a cylinder along y
        np.testing.assert_allclose(ends, [[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]], atol=1e-6)
        cone = static[("set_object", OVERLAYS + name + "/head/mesh")]["object"]["geometries"][0]
        assert cone["radiusTop"] == 0.0 < cone["radiusBottom"] and cone["height"] == pytest.approx(_HEAD_LENGTH)
        placed = _matrix(static[("set_transform", OVERLAYS + name + "/head/mesh")])
        tip = placed @ [0.0, 0.5 * cone["height"], 0.0, 1.0]  # radiusTop is at +y
        np.testing.assert_allclose(tip, [_HEAD_LENGTH, 0.0, 0.0, 1.0], atol=1e-6)
    mast = static[("set_object", OVERLAYS + "P0_mast/mesh")]["object"]["geometries"][0]
    placed = _matrix(static[("set_transform", OVERLAYS + "P0_mast/mesh")])
    ends = [placed @ [0.0, y * 0.5 * mast["height"], 0.0, 1.0] for y in (-1.0, 1.0)]
    np.testing.assert_allclose(ends, [[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, scene.p0[0, 2], 1.0]], atol=1e-6)
    transforms = [_matrix(c) for (kind, _), c in static.items() if kind == "set_transform"]
    assert len(transforms) > 10
    for matrix in transforms:
        np.testing.assert_allclose(matrix[:3, :3] @ matrix[:3, :3].T, np.eye(3), atol=1e-6)
        assert np.linalg.det(matrix[:3, :3]) == pytest.approx(1.0, abs=1e-6)
        np.testing.assert_array_equal(matrix[3], [0.0, 0.0, 0.0, 1.0])


def test_the_camera_looks_down_at_45_degrees_from_the_right_of_the_travel(robot):
    """The scene root is shifted by the scene's shift, meshcat's axes are put back on the world origin
    just above the ground and its own grid hidden; the camera (three.js' y-up axes) looks at the origin
    from 45 degrees above the ground, from the right-hand side of P0's travel, far enough to see it all."""
    from mm_pin.viewer import _camera_distance

    for heading in (0.6, 2.5):
        table = synthetic_result(duration=2.0, rate=20.0)
        s = 0.5 * table["t"]
        table.update(phi=np.full_like(s, heading), x0=s * np.cos(heading), y0=s * np.sin(heading))
        scene, html = _scene_page(robot, table, 5.0)
        static = _static(html)
        np.testing.assert_allclose(_matrix(static[("set_transform", "/meshcat/mm_pin")])[:3, 3], scene.shift,
                                   atol=1e-6)
        axes = _matrix(static[("set_transform", "/Axes")])[:3, 3] - scene.shift
        np.testing.assert_allclose(axes[:2], 0.0, atol=1e-6)
        assert 0.0 < axes[2] < 0.01
        assert static[("set_property", "/Grid.visible")]["value"] is False
        x, z, minus_y = static[("set_property", "/Cameras/default/rotated/<object>.position")]["value"]
        camera = np.array([x, -minus_y, z])
        distance = np.linalg.norm(camera)
        assert math.degrees(math.asin(camera[2] / distance)) == pytest.approx(45.0, abs=1e-4)
        side = math.atan2(camera[1], camera[0]) - (heading - math.pi / 2)
        assert math.remainder(side, 2 * math.pi) == pytest.approx(0.0, abs=1e-5), heading
        assert distance == pytest.approx(_camera_distance(scene.seen, camera / distance), rel=1e-5)


def test_the_camera_distance_shows_every_point_and_no_more_than_needed():
    """At the distance found, every point is inside the view (the vertical field of view, filled to
    ``fill``, and ``aspect`` times wider), one point is on its edge, and a camera nearer by 1 % loses one;
    a scene of one point at the target gets the 0.5 m floor."""
    from mm_pin.viewer import _FOV, _camera_distance

    rng = np.random.default_rng(3)
    for _ in range(20):
        points = rng.normal(size=(30, 3)) * rng.uniform(0.1, 5.0, size=3)
        azimuth, elevation = rng.uniform(-math.pi, math.pi), rng.uniform(0.2, 1.3)
        direction = np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                              math.sin(elevation)])

        def worst(d: float, points: np.ndarray = points, direction: np.ndarray = direction) -> float:
            """The largest share of the view's half-width or half-height a point takes, from distance d."""
            eye = d * direction
            forward = -direction
            right = np.cross(forward, [0.0, 0.0, 1.0])
            right /= np.linalg.norm(right)
            up = np.cross(right, forward)
            rel = points - eye
            depth = rel @ forward
            if np.any(depth <= 0):
                return math.inf
            tan_y = 0.92 * math.tan(0.5 * _FOV)
            return float(max(np.max(np.abs(rel @ right) / depth / (1.6 * tan_y)),
                             np.max(np.abs(rel @ up) / depth / tan_y)))

        d = _camera_distance(points, direction)
        assert worst(d) == pytest.approx(1.0, abs=1e-9)
        assert worst(0.99 * d) > 1.0
    assert _camera_distance(np.zeros((1, 3)), np.array([0.0, -0.6, 0.8])) == 0.5


def _paper_with_a_limited_wheel(folder: Path) -> MobileManipulator:
    """The paper's robot whose right wheel has an effort limit of 5 N m and a speed limit of 10 rad/s."""
    from mm_pin.urdf import build_urdf

    xml = build_urdf(PaperParams())
    joint = xml.index('<joint name="wheel_right_joint"')
    end = xml.index("</joint>", joint)
    path = folder / "limited.urdf"
    path.write_text(xml[:end] + '<limit effort="5" velocity="10"/>' + xml[end:], encoding="utf-8")
    return MobileManipulator.from_urdf(path)


def test_a_limit_marker_sits_on_its_joint_and_shows_on_exactly_the_frames_at_the_limit(tmp_path):
    """A wheel over its speed limit and an arm joint over its torque limit each get a marker, drawn over
    the robot (no depth test), that sits on the joint's origin on every frame and is visible exactly on
    the frames where the joint is at its limit; a joint that never is gets none."""
    import pinocchio as pin

    robot = _paper_with_a_limited_wheel(tmp_path)
    t = np.linspace(0.0, 2.0, 41)
    table = _small_table(t, x0=0.4 * t, phi=0.3 * t, theta1=0.8 * t, theta2=-0.5 * t,
                         **{c: 0.0 for c in (*robot.names.zeta, *robot.names.inputs)})
    table["dtheta_r"] = np.where(t >= 1.0, 12.0, 1.0)
    table[robot.names.inputs[2]] = np.where(t < 0.5, -1500.0, 0.0)  # arm_joint1's torque
    scene, html = _scene_page(robot, table, 4.0)
    assert scene.limit_joints == ["wheel_right_joint", "arm_joint1"]
    tracks, static = _tracks(html), _static(html)
    frames = scene.frames
    expected = {"wheel_right_joint": frames.t >= 1.0, "arm_joint1": frames.t < 0.5}
    data = robot.model.createData()
    for name, at_limit in expected.items():
        node = OVERLAYS + f"limit_{name}"
        [material] = static[("set_object", node)]["object"]["materials"]
        assert material["depthTest"] is False and material["transparent"] is True
        _, visible = _track(tracks, node, ".visible")
        np.testing.assert_array_equal(visible, at_limit)
        _, position = _track(tracks, node, ".position")
        joint = robot.model.getJointId(name)
        for k, q in enumerate(scene.q):
            pin.forwardKinematics(robot.model, data, q)
            np.testing.assert_allclose(position[k], data.oMi[joint].translation, atol=1e-5, err_msg=f"{name} {k}")
    assert np.ptp(position[:, 0]) > 0.3  # the joints move
    assert not [path for path, _ in tracks if path.endswith(("limit_arm_joint2", "limit_wheel_left_joint"))]


def test_a_joint_is_at_its_limit_within_a_thousandth_of_its_range_or_speed_or_torque(robot):
    """A coordinate within 0.001 of its range from either end (or beyond it) is at its limit, 0.002 from
    it is not; a speed or a torque of magnitude 0.999 of its limit or more is (either sign), 0.99 of it is
    not; a table without speeds still has its torques read; a joint without a limit (the paper's wheels)
    is never marked, and each frame reads the values interpolated to its time."""
    from mm_pin.limits import limits_of
    from mm_pin.viewer import LIMIT_SHARE, _limit_flags

    lower, upper = limits_of(robot).lower[2], limits_of(robot).upper[2]
    span = upper - lower
    t = np.arange(6.0)
    theta1 = [lower + 0.0005 * span, lower + 0.002 * span, 0.0, upper - 0.002 * span, upper - 0.0005 * span,
              upper + 0.1]
    table = _small_table(t, theta1=theta1, dtheta_r=1e9, tau_l=-1e9,
                         dtheta2=[0.0, LIMIT_SHARE * 100.0, -LIMIT_SHARE * 100.0, 0.99 * 100.0, -0.99 * 100.0, 0.0],
                         dtheta1=0.0, dtheta_l=0.0, tau_r=0.0, tau1=0.0, tau2=0.0)
    frames = sample_frames(table, fps=1.0)
    joints, flags = _limit_flags(robot, frames, table)
    assert joints == ["arm_joint1", "arm_joint2"]
    np.testing.assert_array_equal(flags[:, 0], [True, False, False, False, True, True])
    np.testing.assert_array_equal(flags[:, 1], [False, True, True, False, False, False])

    no_speeds = {c: v for c, v in table.items() if not c.startswith("dtheta")}
    no_speeds.update(tau2=[0.0, 0.0, 0.0, -1000.0, 0.0, 0.0], theta1=np.zeros(6))
    joints, flags = _limit_flags(robot, sample_frames(no_speeds, fps=1.0), no_speeds)
    assert joints == ["arm_joint2"]
    np.testing.assert_array_equal(flags[:, 0], [False, False, False, True, False, False])

    halves = sample_frames(no_speeds, fps=2.0)  # frames half-way between samples: the interpolated torque
    joints, flags = _limit_flags(robot, halves, dict(no_speeds, tau2=[0.0, 0.0, 0.0, 2000.0, 2000.0, 0.0]))
    np.testing.assert_array_equal(flags[:, 0], np.abs(np.interp(halves.t, t, [0, 0, 0, 2000, 2000, 0])) >= 999.0)
    assert flags[:, 0].sum() == 5  # 2.5 s (1000 N m) to 4.5 s (1000 N m)


def test_the_ground_grid_is_whole_cells_on_round_lines_around_the_motion_and_its_margin():
    """The grid's segments are each one cell long, along x or along y, on lines at multiples of the
    spacing, each cell edge once; they cover the motion's box plus the margin and end within one cell
    beyond it; the spacing is the finest of 0.5, 1, 2, 5, 10 ... m giving at most 100 lines."""
    from mm_pin.viewer import _grid_segments, _grid_step

    for lo, hi, margin in (((0.3, -2.2), (4.1, 0.7), 1.0), ((-130.0, 7.0), (-20.0, 8.0), 2.5), ((5.0, 5.0),
                                                                                                (5.0, 5.0), 1.0)):
        lo, hi = np.array(lo), np.array(hi)
        points = _grid_segments(lo, hi, margin)
        step = _grid_step(float(np.max(hi - lo + 2 * margin)))
        segments = points.reshape(-1, 2, 3)
        delta = segments[:, 1] - segments[:, 0]
        np.testing.assert_array_equal(points[:, 2], 0.0)
        along_x = (np.abs(delta[:, 0] - step) < 1e-9) & (delta[:, 1] == 0)
        along_y = (np.abs(delta[:, 1] - step) < 1e-9) & (delta[:, 0] == 0)
        assert np.all(along_x ^ along_y)
        np.testing.assert_allclose(np.round(points[:, :2] / step) * step, points[:, :2], atol=1e-9)
        assert len(np.unique(np.round(segments[:, :, :2] / step).astype(int).reshape(-1, 4), axis=0)) == len(segments)
        xs, ys = np.unique(points[:, 0]), np.unique(points[:, 1])
        for axis, values in ((0, xs), (1, ys)):
            assert lo[axis] - margin - step < values[0] <= lo[axis] - margin + 1e-9
            assert hi[axis] + margin - 1e-9 <= values[-1] < hi[axis] + margin + step
        assert along_x.sum() == (len(xs) - 1) * len(ys) and along_y.sum() == (len(ys) - 1) * len(xs)
    series = [m * 10.0**e for e in range(-1, 6) for m in (1.0, 2.0, 5.0) if m * 10.0**e >= 0.5]
    for span in (0.0, 10.0, 48.9, 49.1, 98.0, 98.1, 250.0, 4e4):
        step = _grid_step(span)
        assert step in series and span / step + 2 <= 100, span
        finer = [s for s in series if s < step]
        assert not finer or span / finer[-1] + 2 > 100, span


# ---------------------------------------------------------------------------- the live viewer, stand-ins
def _serve_with_fake_python(tmp_path, monkeypatch, script: str) -> list:
    """The live viewer's server started as ``script`` (:func:`_fake_python`), with ``atexit`` replaced by a
    list of the functions registered, which is returned."""
    import types

    from mm_pin import viewer

    monkeypatch.setattr(viewer.sys, "executable", str(_fake_python(tmp_path, script)))
    registered: list = []
    monkeypatch.setattr(viewer, "atexit", types.SimpleNamespace(register=registered.append,
                                                                unregister=registered.remove))
    return registered


def _fake_python(folder: Path, script: str) -> Path:
    """An executable standing in for the Python that starts the meshcat server (``sh`` running ``script``;
    its arguments: ``-u -c CODE OWNER_PID``)."""
    path = folder / "python"
    path.write_text("#!/bin/sh\n" + script, encoding="utf-8")
    path.chmod(0o755)
    return path


def test_the_server_reports_its_urls_runs_in_a_session_of_its_own_and_knows_its_owner(tmp_path, monkeypatch):
    """The server process is started with its owner's pid (to stop when orphaned), this package first on
    its PYTHONPATH (before the one set, nothing more when none was), in a session of its own (Ctrl-C at the terminal
    reaches its owner only); the URLs it prints are read whole (an '=' in a URL kept), the process is
    registered to stop at exit, and stopping ends it and unregisters that."""
    import mm_pin

    script = (f'echo "$4" > {tmp_path}/owner\necho "$PYTHONPATH" > {tmp_path}/path\n'
              'echo "zmq_url=tcp://127.0.0.1:6001"\necho "web_url=http://127.0.0.1:7001/static/?a=b"\nexec sleep 600\n')
    registered = _serve_with_fake_python(tmp_path, monkeypatch, script)
    package = str(Path(mm_pin.__file__).resolve().parent.parent)
    for python_path, expected in ((None, package), ("/elsewhere", f"{package}{os.pathsep}/elsewhere")):
        if python_path is None:
            monkeypatch.delenv("PYTHONPATH", raising=False)
        else:
            monkeypatch.setenv("PYTHONPATH", python_path)
        server = LoopbackMeshcatServer(startup_timeout=HANG_LIMIT_S)
        with server:
            pid = server.pid
            assert server.running() and registered == [server.stop]
            assert server.zmq_url == "tcp://127.0.0.1:6001"
            assert server.web_url == "http://127.0.0.1:7001/static/?a=b"
            assert os.getsid(pid) == pid != os.getsid(0)
            assert (tmp_path / "owner").read_text().strip() == str(os.getpid())
            assert (tmp_path / "path").read_text().strip() == expected
        assert not server.running() and registered == [] and _gone(pid)


@pytest.mark.skipif(not Path("/proc/self/fd/0").exists(), reason="reads the child's stdin from /proc")
def test_the_server_does_not_share_its_owners_stdin(tmp_path, monkeypatch):
    """The server process reads nothing from its owner's standard input: its stdin is /dev/null even when
    the owner's is a pipe (here fd 0 is swapped for one), so it never takes a line typed at the owner's
    prompt nor holds the owner's pipe open."""
    script = (f'readlink /proc/self/fd/0 > {tmp_path}/stdin\n'
              'echo "zmq_url=tcp://127.0.0.1:6001"\necho "web_url=http://127.0.0.1:7001/static/"\nexec sleep 600\n')
    _serve_with_fake_python(tmp_path, monkeypatch, script)
    read, write = os.pipe()
    saved = os.dup(0)
    try:
        os.dup2(read, 0)
        with LoopbackMeshcatServer(startup_timeout=HANG_LIMIT_S):
            pass
    finally:
        os.dup2(saved, 0)
        for fd in (saved, read, write):
            os.close(fd)
    assert (tmp_path / "stdin").read_text().strip() == os.devnull


def test_a_server_that_does_not_start_in_time_is_an_error_and_is_stopped(tmp_path, monkeypatch):
    """A server that reports its ZMQ URL but never its web URL is an MmPinError once the start-up time
    is over, and its process is ended; one that exits silently is an error saying it left no output."""
    from mm_pin import MmPinError, viewer

    script = 'echo "zmq_url=tcp://127.0.0.1:6001"\nexec sleep 600\n'
    monkeypatch.setattr(viewer.sys, "executable", str(_fake_python(tmp_path, script)))
    started, popen = [], viewer.subprocess.Popen  # the process itself: its pid is known however slow the shell

    def record(*args, **kwargs):
        started.append(popen(*args, **kwargs))
        return started[-1]

    monkeypatch.setattr(viewer.subprocess, "Popen", record)
    server = LoopbackMeshcatServer(startup_timeout=0.5)
    with pytest.raises(MmPinError, match=r"did not start within 0.5 s"):
        server.start()
    assert not server.running() and len(started) == 1 and _gone(started[0].pid)
    _fake_python(tmp_path, "exit 4\n")
    with pytest.raises(MmPinError, match=r"exited at start-up: \(no error output\)$"):
        LoopbackMeshcatServer(startup_timeout=HANG_LIMIT_S).start()


def test_a_server_not_started_has_no_pid_and_stops_as_a_no_op():
    """Before it starts, the server is not running, asking its pid is an MmPinError, and stop() (twice)
    does nothing."""
    from mm_pin import MmPinError

    server = LoopbackMeshcatServer()
    assert not server.running()
    with pytest.raises(MmPinError, match="not running"):
        _ = server.pid
    server.stop()
    server.stop()
    assert server.process is None


def test_stopping_kills_a_server_that_ignores_termination():
    """A server process still alive a while after it was asked to terminate is killed, then reaped."""
    import io

    class Stubborn:
        def __init__(self) -> None:
            self.calls: list = []
            self.stdout = io.BytesIO()

        def poll(self):
            return None

        def terminate(self) -> None:
            self.calls.append("terminate")

        def kill(self) -> None:
            self.calls.append("kill")

        def wait(self, timeout=None):
            self.calls.append(("wait", timeout))
            if "kill" not in self.calls:
                raise subprocess.TimeoutExpired("server", timeout)
            return -9

    server = LoopbackMeshcatServer()
    server.process = process = Stubborn()
    server.stop()
    terminate, (_, bounded), kill, reap = process.calls
    assert (terminate, kill, reap) == ("terminate", "kill", ("wait", None)) and 0 < bounded < math.inf
    assert process.stdout.closed and server.process is None


def test_a_visualizer_talks_to_the_servers_zmq_url_quietly_and_is_closed_on_stop(capsys):
    """``visualizer()`` gives a meshcat Visualizer whose commands go to the server's ZMQ URL and are answered
    there (here a plain ZMQ reply socket stands in for the server process), that knows the server's web URL
    without asking for it and prints nothing; stopping the server closes its socket at once, once."""
    import threading
    import types

    import zmq

    context = zmq.Context.instance()
    reply = context.socket(zmq.REP)
    port = reply.bind_to_random_port(f"tcp://{LOOPBACK}")
    try:
        server = LoopbackMeshcatServer()
        server.zmq_url, server.web_url = f"tcp://{LOOPBACK}:{port}", "http://127.0.0.1:7000/static/"
        server.process = types.SimpleNamespace(poll=lambda: None, pid=1)  # runs
        capsys.readouterr()
        vis = server.visualizer()
        assert vis.url() == server.web_url and capsys.readouterr().out == ""
        got: list = []

        def answer() -> None:  # the server's side: one command, one reply
            if reply.poll(HANG_LIMIT_S * 1000):
                got.append(reply.recv_multipart()[:2])
                reply.send(b"ok")

        serving = threading.Thread(target=answer)
        serving.start()
        vis["robot"].delete()  # meshcat sends the command and waits for the reply
        serving.join()
        assert got == [[b"delete", b"/meshcat/robot"]]
        [sock] = server._sockets
        server.process = None
        server.stop()
        server.stop()
        assert sock.closed and server._sockets == []
    finally:
        reply.close(linger=0)


class _RecordingServer(_StandInServer):
    """The stand-in server, keeping the recorder its visualizer draws on, and whether it was left;
    ``running()`` is true for its first ``polls`` calls."""

    polls = 0

    def __init__(self, *args, **kwargs) -> None:
        self.recorder = None
        self.left = False
        self.asked = 0
        _RecordingServer.last = self

    def visualizer(self):
        from mm_pin import viewer
        from mm_pin.replay import _SceneRecorder

        self.recorder = _SceneRecorder("live", 0.0)
        return viewer.meshcat_module().Visualizer(window=self.recorder)

    def running(self) -> bool:
        self.asked += 1
        return self.asked <= self.polls

    def stopped_error(self):
        from mm_pin import MmPinError

        return MmPinError("the meshcat server stopped unexpectedly (exit code 3): the stand-in's last line")

    def __exit__(self, *exc) -> None:
        self.left = True


def test_live_playback_leaves_the_animation_paused_at_the_given_rate_and_force_scale(robot, monkeypatch):
    """After playing, the live viewer holds the whole motion as an animation that does not start by
    itself and plays once, at the rate asked for, with the arrows of the force scale asked for."""
    import io

    from mm_pin import viewer

    monkeypatch.setattr(viewer, "LoopbackMeshcatServer", _RecordingServer)
    monkeypatch.setattr(viewer, "time", _Clock())
    viewer.play_live(robot, _force_table(), once=True, wait_for_browser=False, fps=4.0, force_scale=0.01,
                     out=io.StringIO())
    html = _RecordingServer.last.recorder.get_scene()
    assert _animation_options(html) == {"play": False, "repetitions": 1}
    _, scale = _track(_tracks(html), OVERLAYS + "force_P0/shaft", ".scale")
    assert len(scale) == 2 * 4 + 1 and scale[:, 0].max() == pytest.approx(0.01 * 100.0, rel=1e-6)


def test_the_live_viewer_serves_until_its_server_stops_which_is_an_error(robot, monkeypatch):
    """Without ``once``, the viewer says it is done and serves, polling its server, as long as the server
    runs; a server that stops is the server's own MmPinError (its exit code and last line of error output),
    and the server is left (stopped) on the way out."""
    import io

    from mm_pin import MmPinError, viewer

    clock = _Clock()
    monkeypatch.setattr(viewer, "LoopbackMeshcatServer", type("Server", (_RecordingServer,), {"polls": 3}))
    monkeypatch.setattr(viewer, "time", clock)
    out = io.StringIO()
    with pytest.raises(MmPinError, match=r"^the meshcat server stopped unexpectedly \(exit code 3\): the stand-in's"):
        viewer.play_live(robot, _force_table(), wait_for_browser=False, fps=4.0, out=out)
    server = _RecordingServer.last
    assert server.asked == 4 and server.left and "Serving until Ctrl-C" in out.getvalue()
    assert clock.slept > 2.0 + 3 * 0.1  # the playback's 2 s, then three polls of the running server


def test_ctrl_c_while_serving_says_stopped_and_is_raised(robot, monkeypatch):
    """Ctrl-C while the live viewer serves is passed on (the command line exits 130) once it has said
    "stopped", and the server is left."""
    import io

    from mm_pin import viewer

    class Interrupted(_Clock):
        def sleep(self, seconds: float) -> None:
            if _RecordingServer.last.asked:
                raise KeyboardInterrupt
            super().sleep(seconds)

    monkeypatch.setattr(viewer, "LoopbackMeshcatServer", type("Server", (_RecordingServer,), {"polls": 10}))
    monkeypatch.setattr(viewer, "time", Interrupted())
    out = io.StringIO()
    with pytest.raises(KeyboardInterrupt):
        viewer.play_live(robot, _force_table(), wait_for_browser=False, fps=4.0, out=out)
    assert out.getvalue().splitlines()[-1] == "stopped" and _RecordingServer.last.left


def test_a_speed_that_is_not_finite_and_positive_starts_no_server(robot, monkeypatch):
    """0, a negative speed, NaN and infinity are refused before a server is started."""
    from mm_pin import viewer

    def no_server(*args, **kwargs):
        raise AssertionError("a server was started")

    monkeypatch.setattr(viewer, "LoopbackMeshcatServer", no_server)
    for speed in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(InputError, match="speed must be finite and > 0"):
            viewer.play_live(robot, _force_table(), speed=speed, once=True, wait_for_browser=False)


# ---------------------------------------------------------------------------- files, command line, recorder
def test_replay_file_writes_the_page_at_the_rate_asked_named_after_the_result_and_plays_it_live(
        result_csv, tmp_path, monkeypatch):
    """``replay_file(html=..., live=True, fps=2)`` writes a page of 2 frames a second titled after the
    result file, then plays live with the speed, rate, waiting and output asked for; it returns the page,
    or nothing when only played live."""
    from mm_pin import replay

    played = []
    monkeypatch.setattr(replay, "play_live", lambda robot, table, **options: played.append(options))
    out = object()
    page = replay_file(result_csv, html=tmp_path / "r.html", live=True, speed=3.0, once=True,
                       wait_for_browser=False, fps=2.0, out=out)
    assert page == tmp_path / "r.html"
    html = page.read_text(encoding="utf-8")
    reader = _TitleReader()
    reader.feed(html)
    assert reader.title == "mm_pin replay: result.csv"
    assert len(_tracks(html)[(OVERLAYS + "P0", ".position")]) == 4 * 2 + 1
    assert played == [{"speed": 3.0, "once": True, "wait_for_browser": False, "fps": 2.0, "out": out}]
    assert replay_file(result_csv, live=True) is None and len(played) == 2


def test_a_robot_given_to_replay_file_replaces_the_recorded_one(result_csv, tmp_path):
    """A robot passed to ``replay_file`` is the one drawn (here a wider track than the recorded one)."""
    wide = MobileManipulator.paper(PaperParams(b=0.3))
    page = replay_file(result_csv, html=tmp_path / "wide.html", fps=2.0, robot=wide)
    assert _wheel_separation(page) == pytest.approx(0.6, abs=1e-5)


def test_only_a_complete_set_of_known_parameters_in_the_metadata_is_used():
    """A result's stored parameters are used when they are a non-empty mapping of PaperParams' fields;
    anything else (unknown fields, an empty mapping, no mapping) is not."""
    from mm_pin.replay import _stored_params

    assert _stored_params({"params": {"b": 0.3, "l1": 0.5}}) == PaperParams(b=0.3, l1=0.5)
    for metadata in ({"params": {"b": 0.3, "colour": 1}}, {"params": {}}, {"params": [["b", 0.3]]}, {}):
        assert _stored_params(metadata) is None, metadata


def test_live_only_options_and_urdf_only_options_are_refused_alone(result_csv, tmp_path):
    """Each of --speed, --once and --no-wait without --live, and each of --xacro-arg and --package-dir
    without --urdf, is an InputError naming what it applies to."""
    parser = _parser()
    page = str(tmp_path / "x.html")
    for option in (["--speed", "2"], ["--once"], ["--no-wait"]):
        args = parser.parse_args(["replay", str(result_csv), "--html", page, *option])
        with pytest.raises(InputError, match="apply to --live only"):
            args.func(args)
    for option in (["--xacro-arg", "a:=1"], ["--package-dir", str(tmp_path)]):
        args = parser.parse_args(["replay", str(result_csv), "--html", page, *option])
        with pytest.raises(InputError, match="apply to --urdf only"):
            args.func(args)
    assert not (tmp_path / "x.html").exists()


def test_the_replay_command_hands_its_options_to_the_urdf_loader_and_the_replay(result_csv, tmp_path, monkeypatch,
                                                                               capsys):
    """``replay --urdf F --xacro-arg a:=1 --package-dir D --live --no-wait --fps 3`` loads F with the xacro
    arguments {a: 1} and the package folder D and replays with that robot, at speed 1 by default, without
    waiting; the HTML mode says where it wrote the page."""
    from mm_pin import replay
    from mm_pin.model import MobileManipulator as Model

    loaded, replayed = [], []
    robot = Model.paper()
    monkeypatch.setattr(Model, "from_urdf", classmethod(lambda cls, path, **kw: loaded.append((path, kw)) or robot))
    monkeypatch.setattr(replay, "replay_file", lambda path, **kw: replayed.append((path, kw)))
    args = _parser().parse_args(["replay", str(result_csv), "--live", "--no-wait", "--fps", "3", "--urdf", "r.urdf",
                                 "--xacro-arg", "a:=1", "--package-dir", str(tmp_path)])
    assert args.func(args) == 0
    assert loaded == [("r.urdf", {"xacro_args": {"a": "1"}, "package_dirs": [str(tmp_path)]})]
    [(path, options)] = replayed
    assert path == str(result_csv) and options["robot"] is robot and options["html"] is None
    assert options["live"] is True and options["speed"] == 1.0 and options["wait_for_browser"] is False
    assert options["once"] is False and options["fps"] == 3.0
    monkeypatch.undo()
    capsys.readouterr()
    args = _parser().parse_args(["replay", str(result_csv), "--html", str(tmp_path / "p.html"), "--fps", "2"])
    assert args.func(args) == 0
    assert f"wrote {tmp_path / 'p.html'} (" in capsys.readouterr().out


def test_the_recorded_page_gives_each_object_before_its_properties_and_the_animation_last(robot):
    """Replayed in the page's order, each node's object comes before its properties and its placement,
    and the animation after the whole scene; a node given a new object loses the properties of the old
    one, and a command the page cannot replay is an error."""
    from mm_pin import MmPinError
    from mm_pin.replay import _SceneRecorder
    from mm_pin.viewer import meshcat_module

    _, html = _scene_page(robot, synthetic_result(duration=1.0, rate=20.0), 2.0)
    commands = _commands(html)
    assert commands[-1]["type"] == "set_animation" and sum(c["type"] == "set_animation" for c in commands) == 1
    first = {}
    for k, c in enumerate(commands):
        first.setdefault((c["path"], c["type"]), k)
    for (path, kind), k in first.items():
        if kind in ("set_property", "set_transform") and (path, "set_object") in first:
            assert first[(path, "set_object")] < k, (path, kind)
    mc = meshcat_module()
    recorder = _SceneRecorder("scene", 0.0)
    vis = mc.Visualizer(window=recorder)
    vis["a"].set_object(mc.geometry.Box([0.1, 0.1, 0.1]))
    vis["a"].set_property("visible", False)
    vis["a"].set_object(mc.geometry.Sphere(0.1))
    assert [c["type"] for c in _commands(recorder.get_scene())] == ["set_object"]
    with pytest.raises(MmPinError, match="cannot record the meshcat command 'capture_image'"):
        recorder.send(type("Command", (), {"lower": lambda self: {"type": "capture_image"}})())


def test_a_spatial_arms_desired_point_is_at_its_own_height_and_p0_above_the_robot():
    """For a spatial arm (the UR5 on the paper's platform), the desired point and the desired line are
    at the height the table gives (``yd5`` above P0), P0's marker floats 0.15 m above the top of the whole
    robot's visual geometry, and the
    end point's arrow points along the 3-D force, vertical part included."""
    from mm_pin.viewer import _ABOVE_ROBOT, _geometry_corners

    robot = MobileManipulator.from_name("ur5-on-platform")
    names = robot.names
    t = np.linspace(0.0, 1.0, 11)
    table = {"t": t, **{c: np.zeros_like(t) for c in names.coordinates}, "x0": 0.3 * t, "yd1": 0.5 + 0.2 * t,
             "yd2": 0.1 * t, "yd5": 0.4 + 0.3 * t, **{c: np.zeros_like(t) for c in names.disturbance}}
    table.update({names.disturbance[2]: np.full_like(t, 30.0), names.disturbance[4]: np.full_like(t, -40.0)})
    scene, html = _scene_page(robot, table, 5.0, force_scale=0.01)
    tracks, static = _tracks(html), _static(html)
    _, desired = _track(tracks, OVERLAYS + "desired_point", ".position")
    np.testing.assert_allclose(desired[:, 2], np.interp(scene.frames.t, t, table["yd5"]) + robot.p0_height, atol=1e-5)
    line = _line_points(static[("set_object", OVERLAYS + "desired_line")])
    np.testing.assert_allclose(line[:, 2], table["yd5"] + robot.p0_height, atol=1e-5)
    _, p0 = _track(tracks, OVERLAYS + "P0", ".position")
    robot_top = max(float(np.max(scene.end[:, 2])), float(np.max(scene.p_ref[:, 2])))
    assert np.all(p0[:, 2] > robot_top + 0.1) and np.ptp(p0[:, 2]) < 1e-6
    # the arm does not move: the top of the robot's visual geometry is the same on every frame
    top = float(_geometry_corners(robot.model, robot.visual_model(placeholders=True), scene.q)[:, 2].max())
    np.testing.assert_allclose(p0[:, 2], top + _ABOVE_ROBOT, atol=1e-5)
    _, quaternion = _track(tracks, OVERLAYS + "force_end", ".quaternion")
    along = np.array([_rotate(q, np.array([1.0, 0.0, 0.0])) for q in quaternion])
    np.testing.assert_allclose(along, [[0.6, 0.0, -0.8]] * len(along), atol=1e-6)
    _, scale = _track(tracks, OVERLAYS + "force_end/shaft", ".scale")
    np.testing.assert_allclose(scale[:, 0], 0.01 * 50.0, rtol=1e-6)


def test_the_desired_height_is_drawn_above_p0_where_p0_is_not_the_root_frames_origin(tmp_path):
    """TIAGo described from a root link 0.25 m above the floor (P0 at -0.25 m in its root frame): the
    desired point and line are drawn at ``yd5`` above P0, so 0.25 m lower than ``yd5`` above the root."""
    from conftest import lifted_tiago

    robot = lifted_tiago(tmp_path)
    assert robot.p0_height == pytest.approx(-0.25, abs=1e-12)
    names = robot.names
    t = np.linspace(0.0, 1.0, 6)
    table = {"t": t, **{c: np.zeros_like(t) for c in (*names.coordinates, *names.disturbance)},
             "yd1": 0.5 + 0.2 * t, "yd2": 0.1 * t, "yd5": 0.6 + 0.3 * t}
    table.update({c: np.full_like(t, v) for c, v in zip(names.coordinates, robot.home, strict=True)})
    scene, html = _scene_page(robot, table, 5.0)
    _, desired = _track(_tracks(html), OVERLAYS + "desired_point", ".position")
    np.testing.assert_allclose(desired[:, 2], np.interp(scene.frames.t, t, table["yd5"]) - 0.25, atol=1e-5)
    line = _line_points(_static(html)[("set_object", OVERLAYS + "desired_line")])
    np.testing.assert_allclose(line[:, 2], table["yd5"] - 0.25, atol=1e-5)


def test_the_animations_keys_are_at_the_frames_numbers_a_fractional_last_one_included(robot):
    """A result of 2.1 s at 4 frames a second ends on a frame between two whole frame numbers: every
    track's keys are at the frames' own numbers, 0, 1, ... 8 and 8.4, not at their indices."""
    table = _small_table(np.linspace(0.0, 2.1, 22), x0=np.linspace(0.0, 0.5, 22))
    scene, html = _scene_page(robot, table, 4.0)
    np.testing.assert_allclose(scene.frames.frame, [*range(9), 8.4], atol=1e-9)
    tracks = _tracks(html)
    assert len(tracks) > 20
    for (path, prop), keys in tracks.items():
        np.testing.assert_allclose([key["time"] for key in keys], scene.frames.frame, atol=1e-6, err_msg=path + prop)


def test_a_coordinate_exactly_a_thousandth_of_its_range_from_an_end_is_at_its_limit(tmp_path):
    """"Within 1 - LIMIT_SHARE of its range from an end" includes that distance itself (an arm joint
    whose range is [0, 1000] rad, at exactly (1 - LIMIT_SHARE) * 1000 from its lower end), and
    not a bit more."""
    from mm_pin.urdf import build_urdf
    from mm_pin.viewer import LIMIT_SHARE, _limit_flags

    xml = build_urdf(PaperParams())
    joint = xml.index('<joint name="arm_joint1"')
    start = xml.index("<limit ", joint)
    stop = xml.index("/>", start) + 2
    path = tmp_path / "wide_range.urdf"
    path.write_text(xml[:start] + '<limit lower="0" upper="1000" effort="1000" velocity="100"/>' + xml[stop:],
                    encoding="utf-8")
    robot = MobileManipulator.from_urdf(path)
    edge = (1.0 - LIMIT_SHARE) * (1000.0 - 0.0)
    table = _small_table([0.0, 1.0, 2.0], theta1=[edge, np.nextafter(edge, 2.0), 500.0])
    joints, flags = _limit_flags(robot, sample_frames(table, fps=1.0), table)
    assert joints == ["arm_joint1"]
    np.testing.assert_array_equal(flags[:, 0], [True, False, False])


def test_a_live_speed_of_zero_on_the_command_line_is_refused(result_csv, monkeypatch):
    """``replay --live --speed 0`` reaches the player as 0, which refuses it (not as the default speed),
    before any server starts."""
    from mm_pin import viewer

    def no_server(*args, **kwargs):
        raise AssertionError("a server was started")

    monkeypatch.setattr(viewer, "LoopbackMeshcatServer", no_server)
    args = _parser().parse_args(["replay", str(result_csv), "--live", "--speed", "0", "--once", "--no-wait"])
    with pytest.raises(InputError, match="speed must be finite and > 0, got 0"):
        args.func(args)


def test_an_unbounded_or_empty_geometry_is_left_out_of_the_scenes_extent(robot):
    """A plane, a half space or an empty mesh in the visual model (coal gives their sides at the largest
    double) adds nothing to the corners the scene and its camera are framed by; the robot's own boxes
    are all kept, within a metre of it."""
    import coal
    import pinocchio as pin

    from mm_pin.viewer import _geometry_corners

    visuals = robot.visual_model()
    q = robot.configuration_from_coordinates(robot.home)[None]
    own = _geometry_corners(robot.model, visuals, q)
    assert own.shape == (8 * len(visuals.geometryObjects), 3) and np.abs(own).max() < 1.0
    for odd in (coal.Plane(0.0, 0.0, 1.0, 0.0), coal.Halfspace(0.0, 0.0, 1.0, 0.0), coal.BVHModelOBBRSS()):
        more = visuals.copy()
        more.addGeometryObject(pin.GeometryObject("odd", 0, pin.SE3.Identity(), odd))
        assert np.array_equal(_geometry_corners(robot.model, more, q), own), type(odd).__name__


@pytest.mark.parametrize("direction", [(3.0, 4.0, 0.0), (0.0, 0.0, 2.0), (0.0, 0.0, -0.5), (1e-12, 0.0, 1.0),
                                       (-1.0, 2.0, 2.0)])
def test_an_arrow_is_turned_onto_its_direction_by_a_proper_rotation_also_when_vertical(direction):
    """The turn that draws a force arrow maps +x onto the force's direction and is a rotation
    (orthonormal, determinant +1) for every direction, a vertical push (Fr_z alone) included; its y axis
    stays horizontal."""
    from mm_pin.viewer import _rotation_onto

    d = np.asarray(direction, dtype=float)
    R = _rotation_onto(d)
    assert np.all(np.isfinite(R))
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(R[:, 0], d / np.linalg.norm(d), atol=1e-12) and abs(R[2, 1]) < 1e-12


# ---------------------------------------------------------------------------- recorder, page file, checks on reading
def test_a_delete_of_the_whole_scene_clears_the_recording():
    """A delete command without a path (the whole scene) leaves an empty scene: the page then holds no
    object, transform or property recorded before it."""
    from types import SimpleNamespace

    from mm_pin.replay import _SceneRecorder
    from mm_pin.viewer import meshcat_module

    mc = meshcat_module()
    recorder = _SceneRecorder("scene", 0.0)
    vis = mc.Visualizer(window=recorder)
    vis["a"]["b"].set_object(mc.geometry.Box([0.1, 0.2, 0.3]))
    vis["a"].set_transform(np.eye(4))
    assert len(_commands(recorder.get_scene())) == 2
    recorder.send(SimpleNamespace(lower=lambda: {"type": "delete", "path": ""}))
    assert _commands(recorder.get_scene()) == []


def test_the_inlined_viewer_script_cannot_close_its_script_element(tmp_path, monkeypatch):
    """meshcat's viewer script is inlined with every ``</script`` escaped (``<\\/script``), so that a string
    holding it cannot end the page's ``<script>`` element early; a viewer script that cannot be read is an
    MmPinError naming it."""
    from types import SimpleNamespace

    import mm_pin.replay as replay
    from mm_pin.errors import MmPinError

    package = tmp_path / "meshcat"
    (package / "viewer" / "dist").mkdir(parents=True)
    fake = SimpleNamespace(__file__=str(package / "__init__.py"))
    monkeypatch.setattr(replay, "meshcat_module", lambda: fake)
    with pytest.raises(MmPinError, match="main.min.js"):
        replay._viewer_js()
    (package / "viewer" / "dist" / "main.min.js").write_text('var a = "</script>", b = 1 </script', encoding="utf-8")
    js = replay._viewer_js()
    assert "</script" not in js and js == 'var a = "<\\/script>", b = 1 <\\/script'


def test_a_page_written_with_a_force_scale_draws_its_arrows_at_that_scale(robot, tmp_path):
    """``write_replay_html(force_scale=s)`` draws an acting force F as a shaft ``s |F|`` long (here the
    100 N force on P0 at 0.01 m/N is 1 m, not the default's fraction of the robot's size)."""
    page = write_replay_html(robot, _force_table(), tmp_path / "scaled.html", fps=4.0, force_scale=0.01)
    _, scale = _track(_tracks(page.read_text(encoding="utf-8")), OVERLAYS + "force_P0/shaft", ".scale")
    assert scale[:, 0].max() == pytest.approx(1.0, rel=1e-6)


def test_a_page_path_that_is_a_folder_or_under_a_file_is_refused_before_the_table_is_read(robot, tmp_path):
    """A folder as the page's path is refused first (whatever the table), and a path under a file is an
    InputError naming that file; nothing is written in either case."""
    with pytest.raises(InputError, match="it is a folder"):
        write_replay_html(robot, {}, tmp_path)
    blocker = tmp_path / "a_file"
    blocker.write_text("x", encoding="utf-8")
    with pytest.raises(InputError, match=f"{re.escape(str(blocker))} is a file, not a folder"):
        write_replay_html(robot, _small_table([0.0, 0.5]), blocker / "replay.html", fps=2.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_replay_file_refuses_a_result_whose_coordinates_do_not_give_its_outputs(table, tmp_path):
    """A result whose two arm columns were swapped (its coordinates no longer give its recorded outputs y)
    is refused with ResultFileError, and no page is written."""
    swapped = dict(table, theta1=table["theta2"], theta2=table["theta1"])
    path = write_csv(tmp_path / "swapped.csv", swapped, {"case": "synthetic"})
    with pytest.raises(ResultFileError):
        replay_file(path, html=tmp_path / "out.html", fps=2.0)
    assert not (tmp_path / "out.html").exists()


def test_replay_file_refuses_a_result_its_folders_manifest_disagrees_with(result_csv, tmp_path):
    """A result file listed in its folder's manifest.json with another SHA-256 (edited after the run) is
    refused with ResultFileError naming the manifest, and no page is written."""
    entry = {"name": result_csv.name, "bytes": result_csv.stat().st_size, "sha256": "0" * 64}
    (result_csv.parent / "manifest.json").write_text(json.dumps({"files": [entry]}), encoding="utf-8")
    with pytest.raises(ResultFileError, match="manifest.json"):
        replay_file(result_csv, html=tmp_path / "out.html", fps=2.0)
    assert not (tmp_path / "out.html").exists()


# ---------------------------------------------------------------------------- drawing failures, frames that do not fit
def test_a_geometry_meshcat_cannot_draw_is_a_urdf_error_naming_it_and_its_mesh():
    """pinocchio's warning that a geometry object is not supported by meshcat becomes one line naming the
    object (and its mesh file, when it has one); inside the drawing guard it is a UrdfError, not a warning."""
    import warnings

    import pinocchio as pin

    from mm_pin.viewer import _drawing_failure, _drawing_failures_raise

    text = "The geometry object named deck_0 is not supported by Pinocchio/MeshCat for vizualization."
    assert _drawing_failure(text, {"deck_0": "/robot/deck.obj"}) == (
        "deck_0 (mesh /robot/deck.obj): its geometry cannot be drawn in meshcat")
    assert _drawing_failure(text, {}) == "deck_0: its geometry cannot be drawn in meshcat"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(UrdfError, match=r"cannot draw the robot's visual geometry: deck_0: its geometry"), \
                _drawing_failures_raise(pin.GeometryModel()):
            warnings.warn(text, UserWarning, stacklevel=1)
    assert caught == []


def test_the_drawing_guard_passes_other_warnings_on_unchanged():
    """A warning raised while the robot is drawn that is not a drawing failure is passed on, with its
    category and text, and raises nothing."""
    import warnings

    import pinocchio as pin

    from mm_pin.viewer import _drawing_failures_raise

    with pytest.warns(DeprecationWarning, match="^an unrelated notice$"), _drawing_failures_raise(pin.GeometryModel()):
        warnings.warn("an unrelated notice", DeprecationWarning, stacklevel=1)


def test_frames_with_another_robots_disturbance_are_refused(robot):
    """A scene is refused (InputError) when its frames have the robot's coordinates but not its number of
    disturbance components (here a spatial arm's five for the paper's planar four), or not its coordinates."""
    import dataclasses

    from mm_pin.replay import _SceneRecorder
    from mm_pin.viewer import ReplayScene, meshcat_module

    table = _small_table([0.0, 0.5, 1.0])
    frames = sample_frames(table, 2.0)
    vis = meshcat_module().Visualizer(window=_SceneRecorder("scene", 0.0))
    five = dataclasses.replace(frames, w=np.zeros((len(frames.t), 5)))
    with pytest.raises(InputError, match="5 disturbance components; the robot has 7 and 4"):
        ReplayScene(robot, five, table, vis, None)
    fewer = dataclasses.replace(frames, coords=frames.coords[:, :-1])
    with pytest.raises(InputError, match="6 coordinates and 4 disturbance components"):
        ReplayScene(robot, fewer, table, vis, None)


def test_a_ground_grid_that_no_spacing_can_cover_is_refused():
    """The grid's spacing is the finest of 0.5, 1, 2, 5, 10 ... m with at most 100 lines (0.5 m up to a
    49 m span, then 1 m); a span no spacing covers (infinite) is an InputError, not an endless search."""
    from mm_pin.viewer import _grid_step

    assert [_grid_step(s) for s in (0.0, 49.0, 49.5, 98.0, 98.5, 9.8e5)] == [0.5, 0.5, 1.0, 1.0, 2.0, 1e4]
    with pytest.raises(InputError, match="cannot cover a span of inf m"):
        _grid_step(math.inf)


def test_the_extent_of_a_scaled_turned_mesh_is_its_scaled_box_turned_and_moved_into_place(robot):
    """The corners the scene is framed by are the corners of each object's local box, scaled by its mesh
    scale, then turned by its placement's rotation and moved by its translation (here an asymmetric
    tetrahedron, box [0, 1] x [0, 2] x [0, 3] scaled by (2, 1, 0.5), under a general rotation)."""
    import coal
    import pinocchio as pin

    from mm_pin.viewer import _geometry_corners

    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(4, 4)
    mesh.addVertices(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]]))
    mesh.addTriangles(np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]))
    mesh.endModel()
    rotation = pin.rpy.rpyToMatrix(0.3, -0.4, 1.1)
    placement = pin.SE3(rotation, np.array([0.5, -1.0, 2.0]))
    visuals = pin.GeometryModel()
    tetra = pin.GeometryObject("tetra", 0, placement, mesh)
    tetra.meshScale = np.array([2.0, 1.0, 0.5])
    visuals.addGeometryObject(tetra)
    q = robot.configuration_from_coordinates(robot.home)[None]
    got = _geometry_corners(robot.model, visuals, q)
    local = np.array([[x, y, z] for x in (0.0, 2.0) for y in (0.0, 2.0) for z in (0.0, 1.5)])
    want = local @ rotation.T + placement.translation
    np.testing.assert_allclose(np.array(sorted(map(tuple, got))), np.array(sorted(map(tuple, want))), atol=1e-9)


def test_the_default_arrow_length_is_a_share_of_the_robots_size_on_the_first_frame(robot):
    """Without a force scale, the largest force's shaft is 0.35 of the diagonal of the robot's bounding box
    on the first frame (here the arm stretched out), not on a later one (the arm folded, a smaller box)."""
    from mm_pin.viewer import _ARROW_FRACTION, _geometry_corners

    t = np.linspace(0.0, 1.0, 6)
    table = _small_table(t, theta2=2.8 * t, w1=40.0, w3=-30.0)
    scene = _scene(robot, table, 5.0, None)
    visuals = robot.visual_model(placeholders=True)
    first, last = (float(np.linalg.norm(np.ptp(_geometry_corners(robot.model, visuals, scene.q[[k]]), axis=0)))
                   for k in (0, -1))
    assert first > 1.1 * last  # the box shrinks as the arm folds
    assert scene.force_length.max() == pytest.approx(_ARROW_FRACTION * first, rel=1e-9)


def test_a_spatial_arms_p0_marker_floats_above_the_robots_highest_pose(robot):
    """For a spatial arm whose pose rises during the replay, P0's marker is 0.15 m above the top of the
    robot's visual geometry over the frames (six here, all of them looked at), not over the first one."""
    from mm_pin.viewer import _ABOVE_ROBOT, _geometry_corners

    ur5 = MobileManipulator.from_name("ur5-on-platform")
    names = ur5.names
    t = np.linspace(0.0, 1.0, 6)
    table = {"t": t, **{c: np.zeros_like(t) for c in (*names.coordinates, "yd1", "yd2", *names.disturbance)},
             "yd5": np.full_like(t, 0.4), names.coordinates[6]: -1.4 * t}
    scene = _scene(ur5, table, 5.0, 0.01)
    visuals = ur5.visual_model(placeholders=True)
    tops = [float(_geometry_corners(ur5.model, visuals, scene.q[[k]])[:, 2].max()) for k in range(scene.size)]
    assert scene.size == 6 and tops[-1] > tops[0] + 0.05  # the arm rises
    np.testing.assert_allclose(scene.p0[:, 2], max(tops) + _ABOVE_ROBOT, rtol=1e-12)


def test_the_pages_animation_plays_each_frame_at_its_simulated_time(robot):
    """Every clip of the page's animation runs at the frames' rate, so that a key (at its frame's number)
    plays at its frame's time from the first one: ``key / fps = t_k - t_0`` on every track, for rates other
    than meshcat's default of 30."""
    table = synthetic_result(duration=2.0, rate=20.0)
    for fps in (5.0, 8.0):
        scene, html = _scene_page(robot, table, fps)
        frames = scene.frames
        [anim] = [c for c in _commands(html) if c["type"] == "set_animation"]
        assert len(anim["animations"]) > 5
        for entry in anim["animations"]:
            clip = entry["clip"]
            assert clip["fps"] == fps, entry["path"]
            for track in clip["tracks"]:
                times = np.array([k["time"] for k in track["keys"]]) / clip["fps"]
                np.testing.assert_allclose(times, frames.t - frames.t[0], atol=1e-6)
