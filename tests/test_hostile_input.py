"""Hostile-but-fair input: no hang, no traceback, a clear error or a clean status that names the cause.

Every case has a hang guard (``signal.alarm`` after conftest's ``HANG_LIMIT_S``, minutes): a
regression that hangs fails instead of blocking the suite. What a case may cost is checked by
counts (solver steps, samples), not by seconds of wall time, which a loaded machine stretches.
"""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import sys

import numpy as np
import pytest
from conftest import HANG_LIMIT_S

from mm_pin import InputError, MobileManipulator, PaperParams
from mm_pin.control import DecouplingController
from mm_pin.disturbance import FunctionDisturbance, Pulse, Sinusoid, Step, Sum
from mm_pin.simulate import simulate
from mm_pin.trajectory import Circle

pytestmark = pytest.mark.usefixtures("hang_guard")  # every test fails past HANG_LIMIT_S (a hang)


@pytest.fixture(scope="module")
def paper() -> MobileManipulator:
    """The paper's robot."""
    return MobileManipulator.paper()


def test_absurd_start_ends_with_a_status(paper):
    """A start a billion metres from the task stops within seconds with ``solver_failed`` saying
    the motion is far too fast, instead of shrinking its steps for hours."""
    res = simulate(paper, DecouplingController(paper), initial_coordinates=(1e9, 0, 0, 0, 0, 0.7, -0.3), duration=0.2)
    assert res.status == "solver_failed" and "far too fast" in res.message and len(res.t) >= 1


def test_singular_start_ends_with_a_status(paper):
    """A start at theta2 = 0 ends at t = 0 with status 'singular'."""
    res = simulate(paper, DecouplingController(paper), initial_coordinates=(0, 0, 0, 0, 0, 0.5, 0.0), duration=1.0)
    assert res.status == "singular" and res.stop_time == 0.0


def test_nan_disturbance_mid_run_keeps_what_was_computed(paper):
    """A disturbance that returns NaN at t = 0.3 s ends the run there with a status naming it, and
    the samples before it are kept."""
    push = FunctionDisturbance(lambda t: [0.0] * 4 if t < 0.3 else [math.nan] * 4, name="broken sensor")
    res = simulate(paper, DecouplingController(paper), disturbance=push, duration=0.5)
    assert res.status == "solver_failed" and "broken sensor" in res.message and "NaN" in res.message
    assert 25 <= len(res.t) <= 31 and np.all(np.isfinite(res.coords))


def test_nan_trajectory_mid_run_ends_with_a_status(paper):
    """A task that returns NaN after t = 0.3 s ends the run with a status naming the trajectory."""
    def task(t):
        return ((0.6 + t / 2, t / 2) if t < 0.3 else (math.nan, 0.0)), (0.5, 0.5), (0.0, 0.0)

    res = simulate(paper, DecouplingController(paper, task), duration=0.5)
    assert res.status == "solver_failed" and "trajectory" in res.message and "NaN" in res.message


def test_plain_functions_are_accepted(paper):
    """A plain function returning lists works as a trajectory, and one returning a list as a
    disturbance (wrapped and checked)."""
    ctrl = DecouplingController(paper, lambda t: ([0.6 + t / 2, t / 2], [0.5, 0.5], [0.0, 0.0]))
    res = simulate(paper, ctrl, disturbance=lambda t: [0.0, 0.0, 10.0, 0.0], duration=0.2)
    assert res.completed and np.allclose(res.w[:, 2], 10.0)


def test_numpy_scalars_are_parameters():
    """``np.float32(94)`` and ``np.int64(4)`` are accepted as Table I values (stored as floats)."""
    p = PaperParams(mc=np.float32(94.0), m1=np.int64(4))
    assert p.mc == 94.0 and isinstance(p.mc, float) and p.m1 == 4.0
    from mm_pin import ParameterError

    with pytest.raises(ParameterError, match="mc=.* must be a real number"):
        PaperParams(mc=np.bool_(True))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"method": "OdeSolver"}, "unknown integration method 'OdeSolver'"),
        ({"method": 3}, "unknown integration method 3"),
        ({"max_step": 0.0}, r"max_step must be a number > 0 \[s\]"),
        ({"max_step": "big"}, r"max_step must be a number > 0 \[s\] \(inf for no limit\)"),
        ({"disturbance": 5.0}, "disturbance must be a Disturbance or a function"),
    ],
)
def test_bad_simulation_options(paper, kwargs, message):
    """A solver base class, a zero step, a number as disturbance: InputErrors naming them (a step with its unit)."""
    with pytest.raises(InputError, match=message):
        simulate(paper, DecouplingController(paper), duration=0.1, **kwargs)


def test_none_robot_or_controller(paper):
    """``simulate(None, ...)`` and ``simulate(robot, None)`` name what is missing."""
    with pytest.raises(InputError, match="robot must be a MobileManipulator"):
        simulate(None, DecouplingController(paper), duration=0.1)
    with pytest.raises(InputError, match="controller must be a DecouplingController"):
        simulate(paper, None, duration=0.1)


def test_cli_binary_urdf_and_huge_force(tmp_path):
    """Through the CLI: a binary URDF exits 2 with one line and no traceback; a 1e30 N push is refused
    up front (exit 2, naming MAX_FORCE); a push at MAX_FORCE ends in bounded time with a summary.json
    that is valid JSON."""
    bad = tmp_path / "binary.urdf"
    bad.write_bytes(bytes([0xFF, 0xFE, 0x00]) + b"<robot>")
    proc = subprocess.run([sys.executable, "-m", "mm_pin", "model", "--urdf", str(bad)], capture_output=True,
                          text=True, timeout=HANG_LIMIT_S)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and proc.stderr.count(chr(10)) == 1
    common = ["--duration", "1.3", "--no-replay", "--no-figures", "--quiet"]
    assert_refused(run_cli("simulate", "--out", str(tmp_path / "r"), "--force", "1e30", *common),
                   "1e+30 N", "MAX_FORCE = 1e+06 N")
    proc = run_cli("simulate", "--out", str(tmp_path / "r"), "--force", "1e6", *common)
    assert proc.returncode in (0, 1) and "Traceback" not in proc.stderr
    summary = (tmp_path / "r" / "summary.json").read_text()

    def strict(constant):
        raise ValueError(f"{constant} is not JSON")

    json.loads(summary, parse_constant=strict)  # valid JSON whatever the numbers: no bare NaN
    for case in ("disturbed", "estimated"):
        json.loads((tmp_path / "r" / f"simulation1_{case}.json").read_text(), parse_constant=strict)


def test_forces_beyond_max_force_are_refused(paper):
    """A 1e300 N Pulse, Step, Sinusoid offset or plain function (which "completed" with 1e299 N m
    torques) is an InputError naming MAX_FORCE; mid-run, a function's huge value ends the run with a
    status naming it; a push of 1e6 N is simulated and decoupled."""
    from mm_pin.disturbance import MAX_FORCE

    assert MAX_FORCE == 1e6
    for make in (lambda: Pulse((1e300,) * 4), lambda: Step((0, 0, 0, -2e6)), lambda: Sinusoid(offset=(1e7, 0, 0, 0))):
        with pytest.raises(InputError, match="beyond MAX_FORCE = 1e\\+06 N"):
            make()
    push = FunctionDisturbance(lambda t: [0.0] * 4 if t < 0.1 else [1e300] * 4, name="runaway")
    res = simulate(paper, DecouplingController(paper), disturbance=push, duration=0.2)
    assert res.status == "solver_failed" and "runaway" in res.message and "MAX_FORCE" in res.message
    big = simulate(paper, DecouplingController(paper), disturbance=Pulse((1e6,) * 4, 0.1, 0.2), duration=0.3)
    calm = simulate(paper, DecouplingController(paper), duration=0.3)
    assert big.completed and big.decoupling_residual(calm) < 1e-9 and np.max(np.abs(big.tau)) > 1e4


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Pulse(start="1"), "pulse start must be a finite number"),
        (lambda: Step(start=None), "step start must be a finite number"),
        (lambda: Sinusoid(frequency="x"), "frequency must be a finite"),
        (lambda: FunctionDisturbance(lambda t: 0, breakpoints=["a"]), "breakpoint must be a finite number"),
        (lambda: FunctionDisturbance(lambda t: 0, breakpoints=5), "breakpoints must be a sequence"),
        (lambda: FunctionDisturbance(lambda t: 0, size="4"), "got size='4'"),
        (lambda: Pulse() + 3, "added to another disturbance only"),
        (lambda: Sum(()), "Sum needs one or more disturbances"),
    ],
)
def test_bad_disturbance_arguments(make, message):
    """Strings, None and numbers where a disturbance wants times, breakpoints, sizes or parts: InputErrors
    naming them (TypeErrors, ValueErrors and IndexErrors before)."""
    with pytest.raises(InputError, match=message):
        make()


def test_non_finite_numbers_are_written_as_null(tmp_path):
    """Metadata and summaries holding NaN or infinity are written as strict JSON, with null there."""
    from mm_pin.io import json_text
    from mm_pin.results import COLUMNS, read_csv, write_csv

    text = json_text({"a": math.nan, "b": [1.0, math.inf], "c": np.float64("nan"), "d": np.arange(2)})
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": None, "d": [0, 1]}
    table = {c: np.array([0.0, 1.0]) if c == "t" else np.zeros(2) for c in COLUMNS}
    write_csv(tmp_path / "r.csv", table, {"stop_time": math.nan})
    _, meta = read_csv(tmp_path / "r.csv")
    assert meta == {"stop_time": None}


def test_memory_bombs_are_refused_up_front(paper, tmp_path):
    """A million-second run and a replay at a billion frames per second are refused before anything
    is allocated, saying what they would cost."""
    with pytest.raises(InputError, match=r"GB of results .* raise dt"):
        simulate(paper, DecouplingController(paper), duration=1e6)
    from mm_pin.viewer import sample_frames

    table = {"t": np.array([0.0, 2.0]), **{c: np.zeros(2) for c in paper.names.coordinates},
             "yd1": np.zeros(2), "yd2": np.zeros(2), **{c: np.zeros(2) for c in paper.names.disturbance}}
    with pytest.raises(InputError, match="frames; the replay takes at most"):
        sample_frames(table, fps=1e9)


def test_out_that_cannot_hold_results_is_refused_before_running(tmp_path, capsys, monkeypatch):
    """``--out`` naming a file, or a folder that cannot be written (the failure injected: tests run
    as root here, who may write anywhere), exits 2 before any case runs."""
    import tempfile

    from mm_pin.cli import main

    a_file = tmp_path / "results.txt"
    a_file.write_text("not a folder")
    assert main(["simulate", "--out", str(a_file), "--quiet"]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "TemporaryFile", refuse)
    monkeypatch.setattr("mm_pin.scenario.simulation_one", lambda *a, **k: pytest.fail("a case ran"))
    assert main(["simulate", "--out", str(tmp_path / "r"), "--quiet"]) == 2
    assert "cannot write to the output folder" in capsys.readouterr().err


def test_result_csv_with_a_bom_or_binary_content(tmp_path):
    """A result CSV saved with a UTF-8 BOM loads; a binary file is a ResultFileError, not a traceback."""
    from mm_pin import ResultFileError
    from mm_pin.results import COLUMNS, read_csv, write_csv

    table = {c: np.array([0.0, 1.0]) if c == "t" else np.zeros(2) for c in COLUMNS}
    path = write_csv(tmp_path / "r.csv", table)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    loaded, _ = read_csv(path)
    assert np.array_equal(loaded["t"], [0.0, 1.0])
    path.write_bytes(bytes(range(256)))
    with pytest.raises(ResultFileError, match="not UTF-8"):
        read_csv(path)


def test_not_a_configuration_and_overflowing_dynamics(paper):
    """``outputs`` with a planar ``(cos, sin) = (5, 5)`` names the joint; ``forward_dynamics`` at
    ``zeta = 1e200`` says its result is not finite instead of returning NaN."""
    q = paper.configuration(0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.5)
    bad = q.copy()
    bad[2:4] = 5.0
    with pytest.raises(InputError, match="'root_joint' has .cos, sin. = .5, 5. of norm 7.07"):
        paper.outputs(bad, np.zeros(4))
    with pytest.raises(InputError, match="accelerations are not finite"):
        paper.forward_dynamics(q, np.full(4, 1e200), np.zeros(4), np.zeros(4))


def test_a_push_outside_the_run_is_flagged(tmp_path, capsys):
    """A disturbance window after the run's end gives a warning in summary.json and on stderr
    instead of a silently perfect decoupling residual."""
    from mm_pin.cli import main

    assert main(["simulate", "--out", str(tmp_path), "--duration", "1.0", "--window", "7", "8", "--no-replay",
                 "--no-figures", "--quiet"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert any("never acts within the run" in w for w in summary["warnings"])
    assert "warning: the disturbance never acts" in capsys.readouterr().err


def test_results_folder_never_mixes_two_runs(tmp_path):
    """A second ``mm-pin simulate`` into the same folder removes the first run's files that it does not
    write again (a stale replay, stale figures), keeps other files, and its manifest lists exactly what
    is there, with sizes and SHA-256."""
    import hashlib

    from mm_pin.cli import main

    assert main(["simulate", "--out", str(tmp_path), "--duration", "1.2", "--no-replay", "--quiet"]) == 0
    (tmp_path / "replay.html").write_text("a replay of an earlier run")
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["simulate", "--out", str(tmp_path), "--duration", "1.2", "--no-replay", "--no-figures",
                 "--quiet"]) == 0
    assert not (tmp_path / "replay.html").exists() and not list(tmp_path.glob("fig*.png"))
    assert (tmp_path / "notes.txt").read_text() == "mine"
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["complete"] and manifest["cases"]["disturbed"] == "completed"
    listed = {f["name"]: f for f in manifest["files"]}
    on_disk = {p.name for p in tmp_path.iterdir()} - {"manifest.json", "notes.txt"}
    assert set(listed) == on_disk
    for name, entry in listed.items():
        data = (tmp_path / name).read_bytes()
        assert entry["bytes"] == len(data) and entry["sha256"] == hashlib.sha256(data).hexdigest()


def test_live_viewer_answers_loopback_host_names_only():
    """The live viewer refuses a request whose Host header names another site (DNS rebinding) with
    403, and serves the same request addressed to 127.0.0.1 or localhost."""
    import http.client
    import urllib.parse

    from mm_pin.viewer import LoopbackMeshcatServer, is_loopback_host

    assert is_loopback_host("127.0.0.1:7000") and is_loopback_host("localhost") and is_loopback_host("[::1]:80")
    assert not is_loopback_host("evil.example:7000") and not is_loopback_host("127.0.0.1.evil.example")
    with LoopbackMeshcatServer(startup_timeout=HANG_LIMIT_S) as server:
        url = urllib.parse.urlsplit(server.web_url)

        def status(host: str) -> int:
            conn = http.client.HTTPConnection(url.hostname, url.port, timeout=HANG_LIMIT_S)
            try:
                conn.request("GET", url.path, headers={"Host": host})
                return conn.getresponse().status
            finally:
                conn.close()

        assert status(f"evil.example:{url.port}") == 403
        assert status(f"127.0.0.1:{url.port}") == 200 and status(f"localhost:{url.port}") == 200


def test_a_live_viewer_whose_server_dies_says_so_instead_of_waiting_for_its_reply():
    """A meshcat server killed while the viewer talks to it (the OOM killer, a user's ``kill -9``) ends the
    next command with an error saying that the server stopped, and so does one waiting for its reply when
    the server dies (here the wait for a browser), instead of waiting forever."""
    import os
    import threading

    from mm_pin import MmPinError
    from mm_pin.viewer import LoopbackMeshcatServer

    with LoopbackMeshcatServer(startup_timeout=HANG_LIMIT_S) as server:
        vis = server.visualizer()
        vis["probe"].delete()  # answered
        os.kill(server.pid, signal.SIGKILL)
        server.process.wait(timeout=HANG_LIMIT_S)
        with pytest.raises(MmPinError, match=r"^the meshcat server stopped unexpectedly \(exit code -9\)"):
            vis["probe"].delete()
    with LoopbackMeshcatServer(startup_timeout=HANG_LIMIT_S) as server:  # dies while a command waits
        vis = server.visualizer()
        killer = threading.Timer(0.5, os.kill, (server.pid, signal.SIGKILL))
        killer.start()
        try:
            with pytest.raises(MmPinError, match=r"^the meshcat server stopped unexpectedly \(exit code -9\)"):
                vis.wait()  # for a browser, which never comes
        finally:
            killer.join()


def run_cli(*args: str) -> subprocess.CompletedProcess:
    """``mm-pin ARGS`` in a subprocess, with the hang guard."""
    return subprocess.run([sys.executable, "-m", "mm_pin", *args], capture_output=True, text=True,
                          timeout=HANG_LIMIT_S)


def assert_refused(proc: subprocess.CompletedProcess, *culprits: str) -> None:
    """Exit 2, one ``mm-pin: error:`` line naming every culprit, no traceback."""
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mm-pin: error: "), proc.stderr
    for culprit in culprits:
        assert culprit in lines[0], (culprit, lines[0])


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"mc": 1e300}, r"mc=1e\+300 is invalid: must be at most 1e\+06 kg"),
        ({"l1": 1e300}, r"l1=1e\+300 is invalid: must be at most 1000 m"),  # was an OverflowError
        ({"r": 1e-300}, r"r=1e-300 is invalid: must be at least 0.0001 m"),  # was a 'singular Phi' at t=0
        ({"xb": -5e3}, r"xb=-5000.0 is invalid: must be in magnitude at most 1000 m"),
        ({"Ic": 1e13}, r"Ic=.* must be at most 1e\+12 kg m\^2"),
        ({"m2": 10**400}, r"m2=1000.* must be finite"),  # an int beyond the floats: was an OverflowError
    ],
)
def test_absurd_parameters_name_the_field(changes, message):
    """Values no mobile manipulator has are ParameterErrors naming the field, the value and the range."""
    from mm_pin import ParameterError
    from mm_pin.params import PARAMETER_RANGES

    with pytest.raises(ParameterError, match=message) as info:
        PaperParams(**changes)
    assert info.value.field == next(iter(changes))
    assert PARAMETER_RANGES["mass"][:2] == (1e-4, 1e6)


def test_sane_extremes_are_parameters():
    """The ends of the ranges are accepted, and a 100 t platform builds a robot."""
    PaperParams(l1=1e-4, l2=1e3, m1=1e-4, mc=1e6, xb=-1e3)
    robot = MobileManipulator.paper(PaperParams(mc=1e5, Ic=5e3))
    assert robot.total_mass() == pytest.approx(1e5 + 18.0)


def test_a_short_link_is_drawn_thinner_with_the_rods_inertia(tmp_path):
    """A 2 cm link (its 15 mm drawn radius used to break the triangle inequality) builds a robot:
    drawn at half its length, with the uniform rod's m l^2 / 12 exactly; Table I links keep 15 mm."""
    import xml.etree.ElementTree as ET

    from mm_pin.urdf import build_urdf, rod_radius

    assert rod_radius(0.4) == 0.015 and rod_radius(0.02) == 0.01
    xml = build_urdf(PaperParams(l1=0.02))
    link1 = next(link for link in ET.fromstring(xml).iter("link") if link.get("name") == "link1")
    assert link1.find("visual/geometry/cylinder").get("radius") == "0.01"
    assert float(link1.find("inertial/inertia").get("izz")) == 4.0 * 0.02**2 / 12.0
    robot = MobileManipulator.paper(PaperParams(l1=0.02))
    assert robot.reduced_dynamics(robot.configuration_from_coordinates(robot.home), np.zeros(4)).P.shape == (4, 4)
    assert_ok = run_cli("urdf", "--out", str(tmp_path / "short.urdf"), "--param", "l1=0.02")
    assert assert_ok.returncode == 0 and (tmp_path / "short.urdf").read_text() == xml


def test_cli_output_file_that_is_a_folder(tmp_path):
    """``mm-pin urdf --out FOLDER`` and ``replay --html FOLDER`` (tracebacks before), and a path through
    a file, exit 2 naming the path."""
    assert_refused(run_cli("urdf", "--out", str(tmp_path)), str(tmp_path), "it is a folder")
    a_file = tmp_path / "notes.txt"
    a_file.write_text("x")
    assert_refused(run_cli("urdf", "--out", str(a_file / "r.urdf")), f"{a_file} is a file, not a folder")
    from mm_pin.replay import write_replay_html

    with pytest.raises(InputError, match="cannot write the replay to .*: it is a folder"):
        write_replay_html(MobileManipulator.paper(), {}, tmp_path)


def test_mass_matrix_failures_name_the_quantities_to_blame(paper):
    """Masses and inertias too far apart for floating point (P used to fail later as "not positive
    definite (dposv info=2)") are a UrdfError naming the rows of P and the parameters in them; an
    absurd payload or inertia scale names the change; a 100 kg payload is fine."""
    from mm_pin import UrdfError
    from mm_pin.model import P_CONDITION_LIMIT

    assert P_CONDITION_LIMIT == 1e12
    tiny = PaperParams(l1=1e-4, l2=1e-4, m1=1e-4, m2=1e-4)
    with pytest.raises(UrdfError, match=r"condition number \S+ .*LIMIT.*dtheta2 from m2=0.0001, l2=0") as info:
        MobileManipulator.paper(tiny)
    # the condition number it names: 9.59e12 here; the rounding of a condition number near 1e13 is
    # about cond * eps = 2e-3 of it, so its third digit is not asserted
    cond = float(re.search(r"condition number (\S+) ", str(info.value)).group(1))
    assert P_CONDITION_LIMIT < cond and abs(cond - 9.59e12) < 0.05e12
    with pytest.raises(UrdfError, match=r"mass of 1e\+300 kg \(after payload_mass=1e\+300"):
        paper.with_payload(1e300)
    with pytest.raises(UrdfError, match=r"total mass is 1.12e-298 kg \(after inertia_scale=1e-300"):
        paper.with_scaled_inertias(1e-300)
    assert paper.with_payload(100.0).total_mass() == pytest.approx(212.0)
    assert_refused(run_cli("model", "--param", "mc=1e300"), "mc=1e+300", "at most 1e+06 kg")


def test_a_motion_that_blows_up_says_so(paper):
    """A sampled loop with a delay that diverges near the singular arm used to end with "P is not
    positive definite"; the status now says the motion blew up and which entry ran away."""
    import dataclasses

    from mm_pin.scenario import SIMULATION_I, simulation_one

    run = simulation_one(paper, dataclasses.replace(SIMULATION_I, duration=1.3), cases=("uncompensated",),
                         control_rate=1000.0, delay=5)["uncompensated"]
    assert run.status == "solver_failed" and "the motion blew up: dtheta" in run.message
    assert "beyond 1e+06" in run.message and 1.0 < run.stop_time < 1.3


@pytest.mark.parametrize(("mesh", "why"), [("/nonexistent/deck.stl", "the file does not exist"),
                                           ("empty.stl", "File is empty"), ("garbage.obj", "it holds no mesh"),
                                           ("package://nopkg/deck.stl", "the file is not found")])
def test_a_mesh_that_cannot_be_loaded_is_one_line(paper, tmp_path, mesh, why):
    """A missing, empty or garbage mesh (the loader's six lines of C++ source location before) is one
    UrdfError line naming the file, its link and why; through the CLI too."""
    import re

    from mm_pin import UrdfError
    from mm_pin.urdf import build_urdf

    (tmp_path / "empty.stl").write_bytes(b"")
    (tmp_path / "garbage.obj").write_bytes(bytes(range(256)) * 4)
    xml = build_urdf(PaperParams())
    box = re.search(r'<box size="[^"]*"/>', xml).group(0)
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(xml.replace(box, f'<mesh filename="{mesh}"/>', 1))
    robot = MobileManipulator.from_urdf(urdf)
    with pytest.raises(UrdfError) as info:
        robot.visual_model()
    text = str(info.value)
    assert "\n" not in text and "assimp.cpp" not in text and "in function" not in text
    assert f"{mesh.rsplit('/', 1)[-1]} of link 'platform': {why}" in text
    if mesh == "empty.stl":
        result = tmp_path / "r.csv"
        simulate(paper, DecouplingController(paper), duration=0.2).save_csv(result)
        assert_refused(run_cli("replay", str(result), "--html", str(tmp_path / "r.html"), "--urdf", str(urdf)),
                       "empty.stl of link 'platform': File is empty")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"duration": "6"}, "duration must be finite and > 0, got '6'"),  # a TypeError before
        ({"rtol": 1e300}, r"rtol=1e\+300 is outside the solvers' useful range"),  # "P not positive definite" before
        ({"atol": 1e300}, r"atol=1e\+300 is outside"),
        ({"rtol": 1e-300}, r"rtol=1e-300 is outside .* from 2.2e-14"),  # scipy's UserWarning before
        ({"control_rate": 1e-300}, "gives no control sample after t=0"),  # an IndexError before
        ({"control_rate": 100.0, "delay": 10**9}, "the controller would never see a measurement"),  # "completed"
        ({"duration": 1e300, "dt": 1e-300}, r"is 1e\+300 samples"),  # an OverflowError before
    ],
)
def test_bad_run_options_are_refused(paper, kwargs, message):
    """Options that used to end in a traceback, a misleading status or a silently meaningless run."""
    options = {"duration": 1.0, **kwargs}
    with pytest.raises(InputError, match=message):
        simulate(paper, DecouplingController(paper), **options)


@pytest.mark.parametrize(("gains", "culprit"),
                         [({"kv": 1e12}, r"kv=1e\+12 1/s"), ({"kp": 1e300}, r"kp=1e\+300 1/s\^2")])
def test_absurd_gains_are_refused_before_running(paper, gains, culprit):
    """A gain that would make the explicit solver take more than MAX_SOLVER_STEPS steps (kv = 1e12 ran for
    hours; kp = 1e300 failed with "step size less than spacing between numbers") is refused, naming it."""
    with pytest.raises(InputError, match=culprit + r" makes the closed loop's fastest rate .* MAX_SOLVER_STEPS"):
        simulate(paper, DecouplingController(paper, **gains), duration=6.0)


def test_large_runs_are_announced_up_front(paper, caplog, monkeypatch):
    """A run estimated above 100 MB or a minute says so before it starts (samples, MB, minutes); a small
    one says nothing; the estimate of Simulation I is within a factor of 10 of its real cost, both
    counted in evaluations of the dynamics: the estimate is a number of them (each solver step also
    priced for the law and the solver's own work) times the time of one, so it is at least the
    evaluations the run makes, and less than 10 times as many. (Its seconds against the run's wall
    time would depend on how loaded the machine is.)"""
    import logging
    import types

    import mm_pin.simulate
    from mm_pin.simulate import NOTICE_BYTES, NOTICE_SECONDS, estimate_cost
    from mm_pin.workspace import Workspace

    assert (NOTICE_BYTES, NOTICE_SECONDS) == (100e6, 60.0)
    controller = DecouplingController(paper)
    big = estimate_cost(paper, controller, 3000.0, 0.01)
    assert big.samples == 300001 and 130e6 < big.bytes < 135e6 and "3e+05 samples, 132 MB of results" in big.describe()
    calls = {"n": 0}

    def counted(real):
        def evaluate(*args, **kwargs):
            calls["n"] += 1
            return real(*args, **kwargs)
        return evaluate

    with monkeypatch.context() as patch:  # every evaluation of the dynamics the run makes, counted
        patch.setattr(Workspace, "evaluate", counted(Workspace.evaluate))
        with caplog.at_level(logging.WARNING, logger="mm_pin"):
            res = simulate(paper, controller, duration=6.0, backend="reference")
        spent = calls["n"]
    assert res.completed and not caplog.records
    with monkeypatch.context() as patch:  # a clock that ticks once per evaluation: the estimate in evaluations
        patch.setattr(mm_pin.simulate, "time", types.SimpleNamespace(perf_counter=lambda: float(calls["n"])))
        patch.setattr(Workspace, "evaluate", counted(Workspace.evaluate))
        estimated = estimate_cost(paper, controller, 6.0, 0.01).seconds
    assert spent > res.nfev and spent <= estimated < 10 * spent, (estimated, spent)  # 7.5e3 and 1.6e3


def test_cli_announces_a_large_run(tmp_path):
    """``mm-pin simulate --duration 3000`` (132 MB per case) prints its estimate on stderr before the
    first case runs; Ctrl-C then stops it."""
    # (Ctrl-C reset to its default in the child: an ignored SIGINT is inherited, and the process running the test
    # may have it ignored)
    proc = subprocess.Popen([sys.executable, "-m", "mm_pin", "simulate", "--out", str(tmp_path), "--duration", "3000",
                             "--no-replay", "--no-figures", "--quiet"], stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        line = proc.stderr.readline()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=HANG_LIMIT_S)
    assert line.startswith("mm-pin: warning: a large run: 3e+05 samples, 132 MB of results, about ")
    assert proc.returncode == 130


def test_urdf_only_flags_without_urdf_are_refused(tmp_path):
    """``--reference-point``, ``--lock``, ``--end-frame`` without ``--urdf`` used to be ignored silently
    (a NaN reference point "completed"); a reference point a million km away is refused too."""
    assert_refused(run_cli("model", "--reference-point", "nan", "0"), "--reference-point describes a --urdf")
    assert_refused(run_cli("model", "--robot", "tiago", "--lock", "a=1", "--end-frame", "x"), "--end-frame, --lock")
    from mm_pin.urdf import write_urdf

    urdf = write_urdf(tmp_path / "r.urdf")
    assert_refused(run_cli("model", "--urdf", str(urdf), "--reference-point", "1e9", "0"),
                   "reference_point=(1e+09, 0) m lies more than 1000 m from P0")


def test_sweep_inputs_that_used_to_be_tracebacks(tmp_path):
    """A binary spec (UnicodeDecodeError), ``--out`` naming a file (FileExistsError), an address
    without a port (a 10 s hang and a traceback at exit): exit 2 with one line each."""
    spec = tmp_path / "ok.toml"
    spec.write_text("[grid]\nkp = [10, 20]\n[base]\nduration = 0.2\n")
    binary = tmp_path / "bin.toml"
    binary.write_bytes(bytes(range(128, 256)))
    a_file = tmp_path / "notes.txt"
    a_file.write_text("x")
    assert_refused(run_cli("sweep", str(binary)), "bin.toml is not UTF-8 text")
    assert_refused(run_cli("sweep", str(spec), "--out", str(a_file), "--quiet"), "notes.txt is a file, not a folder")
    proc = run_cli("sweep", str(spec), "--out", str(tmp_path / "s"), "--scheduler", "notaurl")
    assert_refused(proc, "scheduler must be an address like tcp://HOST:PORT, got 'notaurl'")
    (tmp_path / "j" / "journal.jsonl").mkdir(parents=True)
    assert_refused(run_cli("sweep", str(spec), "--out", str(tmp_path / "j"), "--quiet"), "journal.jsonl is a folder")


def test_a_start_too_fast_for_floating_point_ends_at_once(paper):
    """``initial_zeta = 1e300`` used to hang inside scipy's first step (its step size became NaN); the
    run now stops at t = 0 saying the motion blew up and where."""
    res = simulate(paper, DecouplingController(paper), initial_zeta=[1e300] * 4, duration=0.1)
    assert res.status == "solver_failed" and "not finite at t=0 s: the motion blew up (dtheta_r=1e+300)" in res.message


@pytest.mark.parametrize(
    ("make", "error", "message"),
    [
        (lambda: MobileManipulator.paper("x"), InputError, "params must be a PaperParams, got 'x'"),  # AttributeError
        (lambda: MobileManipulator.from_name(5), KeyError, "robot '5' not found; available: 'paper'"),
        (lambda: MobileManipulator.from_urdf(None), Exception, "path must be the name of a URDF"),  # TypeError
        (lambda: Circle(radius="x"), InputError, "radius must be finite"),
        (lambda: MobileManipulator.paper().set_home(["0"] * 7), InputError, "home must be a numeric vector .* strings"),
    ],
)
def test_wrong_types_through_the_api(make, error, message):
    """Wrong types where the API wants parameters, names, paths, radii and numbers: MmPinErrors naming them
    (numeric strings in a vector are refused, as they are for parameters)."""
    from mm_pin import MmPinError

    with pytest.raises(MmPinError, match=message) as info:
        make()
    assert isinstance(info.value, error)


def test_a_task_point_given_as_another_numeric_sequence_is_planar():
    """A line's start or a circle's centre given as a numeric sequence that is not a tuple, list or array
    (``array.array``, ``range``) is read as a 2-D point, and a lone number is refused as not one: the size
    rule falls back to the planar task."""
    import array

    from mm_pin.trajectory import Line

    assert Line(array.array("d", (0.6, 0.0)), (0.5, 0.5)).start == (0.6, 0.0)
    assert Circle(centre=range(2)).centre == (0.0, 1.0)
    with pytest.raises(InputError, match=r"start must have shape \(2,\)"):
        Line(0.6, (0.5, 0.5))


def test_absurd_noise_and_task_speed_are_named(tmp_path):
    """Noise of 1e300 (it used to end as 'Phi singular, theta2=1.3e300') and a task line at 1e300 m/s are refused."""
    from mm_pin.imperfections import MAX_NOISE_STD, MeasurementNoise
    from mm_pin.trajectory import MAX_TASK_SPEED, Line

    with pytest.raises(InputError, match="q_std=1e[+]300 is beyond MAX_NOISE_STD"):
        MeasurementNoise(q_std=1e300).start(7, 4)
    MeasurementNoise(q_std=MAX_NOISE_STD).start(7, 4)  # the bound itself is accepted
    with pytest.raises(InputError, match="beyond MAX_TASK_SPEED"):
        Line((0.0, 0.0), (1e300, 0.0))
    assert Line((0.0, 0.0), (MAX_TASK_SPEED, 0.0)).velocity == (MAX_TASK_SPEED, 0.0)
    proc = subprocess.run([sys.executable, "-m", "mm_pin", "simulate", "--noise-zeta", "1e300", "--control-rate",
                           "100", "--out", str(tmp_path / "o"), "--quiet"], capture_output=True, text=True,
                          timeout=HANG_LIMIT_S)
    assert proc.returncode == 2 and "zeta_std=1e+300 is beyond MAX_NOISE_STD" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_full_disk_leaves_an_unfinished_folder_that_says_so(tmp_path, capsys, monkeypatch):
    """A write that fails with ENOSPC partway (injected at the third file) ends the command with exit 1
    and one line naming the failure and the files that are complete; no manifest.json is written, so
    the folder is marked unfinished, and the complete files load; no temporary file is left behind."""
    import errno
    import os

    from mm_pin.cli import main
    from mm_pin.simulate import SimulationResult

    real_replace = os.replace
    calls = {"n": 0}

    def replace(src, dst):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    code = main(["simulate", "--out", str(tmp_path), "--duration", "1.2", "--no-replay", "--no-figures", "--quiet"])
    err = capsys.readouterr().err
    assert code == 1
    assert "No space left on device" in err and "no manifest.json" in err and "Traceback" not in err
    assert "simulation1_disturbed.csv" in err
    assert not (tmp_path / "manifest.json").exists()
    assert not list(tmp_path.glob(".*.tmp"))
    assert SimulationResult.load(tmp_path / "simulation1_disturbed.csv").status == "completed"


def test_wheel_description_mistakes_are_named(tmp_path):
    """A wheel joint that exists but is fixed is reported as fixed (not 'not found'); a text wheel
    radius, in the file or as an argument, is named as such."""
    from mm_pin import UrdfError
    from mm_pin.urdf import build_urdf

    xml = build_urdf(PaperParams())
    fixed = tmp_path / "fixed.urdf"
    fixed.write_text(xml.replace('name="wheel_left_joint" type="continuous"', 'name="wheel_left_joint" type="fixed"'))
    with pytest.raises(UrdfError, match="'wheel_left_joint' exists but is fixed"):
        MobileManipulator.from_urdf(fixed)
    good = tmp_path / "good.urdf"
    good.write_text(xml)
    with pytest.raises(UrdfError, match="wheel_radius must be a finite number > 0 .m., got 'abc'"):
        MobileManipulator.from_urdf(good, wheel_radius="abc")
    text = tmp_path / "text_radius.urdf"
    text.write_text(xml.replace('<cylinder radius="0.075"', '<cylinder radius="big"', 1))
    with pytest.raises(UrdfError, match="radius"):
        MobileManipulator.from_urdf(text)


@pytest.mark.parametrize(("old", "new", "message"), [
    ('<cylinder radius="0.075"', '<cylinder radius="big"', "link 'wheel_right': <cylinder radius='big'>"),
    ('<axis xyz="0 1 0"/>', '<axis xyz="0 1"/>', "<axis xyz='0 1'> must be 3 finite numbers"),
    ('<origin xyz="0 -0.171 0.075"', '<origin xyz="0 nan 0.075"', "joint 'wheel_right_joint': <origin xyz='0 nan"),
    ('<box size="', '<box size="1e999 ', "must be 3 finite numbers"),
    ('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', "joint 'arm_joint1': <axis xyz='0 0 0'> is zero: a moving joint "
                                                   "turns about, or slides along, a direction"),
])
def test_text_or_missing_numbers_in_a_urdf_are_one_line(tmp_path, capfd, old, new, message):
    """A number urdfdom cannot read (text, too few, NaN, overflow), or a moving joint's axis of length 0, is a
    UrdfError naming the link or joint and the attribute, before Pinocchio's parser prints C++ errors or drops
    the element silently (a zero axis was taken for a spatial arm's and refused as such)."""
    from mm_pin import UrdfError
    from mm_pin.urdf import build_urdf

    xml = build_urdf(PaperParams())
    assert old in xml
    path = tmp_path / "bad.urdf"
    path.write_text(xml.replace(old, new, 1))
    with pytest.raises(UrdfError) as info:
        MobileManipulator.from_urdf(path)
    assert message in str(info.value)
    assert "Error:" not in capfd.readouterr().err  # nothing from the C++ parser reached the terminal


class _Chattering(DecouplingController):
    """The closed-form law plus a small switching torque on the first arm joint, ``-2 N m sign(zeta_3 -
    0.05)``: the joint's rate slides on 0.05 rad/s, and its torque switches at every crossing."""

    def step(self, t, coords, zeta, w, rd, out, check=True, estimate=None):  # type: ignore[no-untyped-def]
        ctrl = super().step(t, coords, zeta, w, rd, out, check=check, estimate=estimate)
        tau = np.array(ctrl.tau)
        tau[2] -= 2.0 * np.sign(zeta[2] - 0.05)
        return ctrl._replace(tau=tau)


def test_a_chattering_control_ends_with_a_status(paper):
    """A control that switches back and forth (a sliding mode) makes the adaptive solver take steps of
    about 2.5e-10 s, above the 1e-12-of-the-run collapse it was stopped at before: the run then crawled
    for hours. It now stops with ``solver_failed`` after COLLAPSED_STEPS such steps, and says where."""
    from mm_pin.simulate import COLLAPSED_STEPS

    res = simulate(paper, _Chattering(paper), duration=2.0)
    assert res.status == "solver_failed" and "shorter than" in res.message and "switches" in res.message
    assert res.nfev < 40 * (COLLAPSED_STEPS + 2000)  # DOP853's 12 evaluations per step, and the run up to it
    assert 0.0 < res.stop_time < 1.0 and len(res.t) >= 1  # the samples up to the stop are kept


class _Stiff(DecouplingController):
    """The closed-form law plus a steep but smooth feedback on the first arm joint's rate,
    ``-2 N m tanh((zeta_3 - 0.05) / 1e-7)``: a mode so fast that the explicit solver can follow it only
    with steps of a fraction of a microsecond (stiff, not switching: no step is near the collapse guard)."""

    def step(self, t, coords, zeta, w, rd, out, check=True, estimate=None):  # type: ignore[no-untyped-def]
        ctrl = super().step(t, coords, zeta, w, rd, out, check=check, estimate=estimate)
        tau = np.array(ctrl.tau)
        tau[2] -= 2.0 * np.tanh((zeta[2] - 0.05) / 1e-7)
        return ctrl._replace(tau=tau)


def test_a_crawling_run_ends_with_a_status(paper):
    """A run whose solver steps stay under a microsecond (here a stiff control) would need millions of
    steps: it stops with ``solver_failed`` once its last CRAWLING_STEPS steps were that short on average,
    says where, and keeps its samples."""
    from mm_pin.simulate import COLLAPSED_STEPS, CRAWLING_STEPS

    res = simulate(paper, _Stiff(paper), duration=2.0)
    assert res.status == "solver_failed" and "shorter than" in res.message and "switches" in res.message
    assert f"in its last {CRAWLING_STEPS} steps" in res.message and f"took {COLLAPSED_STEPS} steps" not in res.message
    assert res.nfev < 13 * (CRAWLING_STEPS + 3000)  # DOP853's 12 evaluations per step, and the run up to it
    assert 0.0 < res.stop_time < 1.0 and len(res.t) >= 1
