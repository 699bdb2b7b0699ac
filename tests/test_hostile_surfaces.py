"""Hostile input on the surfaces added since the first pass: robot descriptions, numbers of every
public API, replays and result folders, checks that came too late, faults while writing, the
100-joint chain.

Every case has a hang guard (conftest's ``HANG_LIMIT_S``, minutes); what a case may cost is checked
by counts (frames, ``pin.Data`` constructions, cases run), never by seconds of wall time.
"""

from __future__ import annotations

import errno
import json
import logging
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import HANG_LIMIT_S

from mm_pin import InputError, MobileManipulator, ResultFileError, UrdfError
from mm_pin.control import DecouplingController
from mm_pin.simulate import simulate
from mm_pin.urdf import build_urdf

pytestmark = pytest.mark.usefixtures("hang_guard")  # every test fails past HANG_LIMIT_S (a hang)


@pytest.fixture(scope="module")
def paper() -> MobileManipulator:
    return MobileManipulator.paper()


def run_cli(*args: str) -> subprocess.CompletedProcess:
    """``mm-pin ARGS`` in a subprocess, with the hang guard."""
    return subprocess.run([sys.executable, "-m", "mm_pin", *args], capture_output=True, text=True,
                          timeout=HANG_LIMIT_S)


def one_error_line(stderr: str) -> str:
    """The single ``mm-pin: error:`` line of ``stderr`` (and nothing else on it, no traceback)."""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mm-pin: error: ") and "Traceback" not in stderr, stderr
    return lines[0]


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


PAPER_XML = build_urdf()


# ----------------------------------------------------------------------------- 1. accepted and wrong
def test_wheels_of_different_radii_are_refused_naming_both(tmp_path):
    """A right wheel of 0.09 m beside a left one of 0.075 m (only the right one was read once) is refused
    with both radii; ``wheel_radius=`` takes one for both."""
    path = write(tmp_path, "radii.urdf", PAPER_XML.replace('<cylinder radius="0.075"', '<cylinder radius="0.09"', 2))
    with pytest.raises(UrdfError, match=r"'wheel_right_joint' 0\.09 m, 'wheel_left_joint' 0\.075 m"):
        MobileManipulator.from_urdf(path)
    assert MobileManipulator.from_urdf(path, wheel_radius=0.08).r == 0.08


@pytest.mark.parametrize(("side", "which"), [("right", (0, 1)), ("left", (2, 3))])
def test_a_wheel_whose_radius_cannot_be_read_is_the_one_named(tmp_path, side, which):
    """One wheel drawn as a box (no radius to read), the other a cylinder: the error names the wheel
    whose radius is missing, and ``wheel_radius=`` takes one for both."""
    cylinder = '<cylinder radius="0.075" length="0.04"/>'
    parts = PAPER_XML.split(cylinder)
    assert len(parts) == 5  # the two wheels' visual and collision cylinders, right first
    xml = parts[0] + "".join(('<box size="0.15 0.04 0.15"/>' if i in which else cylinder) + part
                             for i, part in enumerate(parts[1:]))
    path = write(tmp_path, f"{side}_box.urdf", xml)
    with pytest.raises(UrdfError, match=rf"cannot read the radius of wheel 'wheel_{side}_joint': "):
        MobileManipulator.from_urdf(path)
    assert MobileManipulator.from_urdf(path, wheel_radius=0.075).r == 0.075


def test_a_wheel_with_position_limits_is_refused(tmp_path):
    """A "revolute" wheel limited to [-1, 1] rad (driven far past it by any run) is an error naming the
    joint and its range; a continuous wheel with effort and speed limits only loads."""
    limited = PAPER_XML.replace('name="wheel_right_joint" type="continuous"',
                                'name="wheel_right_joint" type="revolute"')
    limited = limited.replace('<axis xyz="0 1 0"/>',
                              '<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="5"/>', 1)
    with pytest.raises(UrdfError, match=r"wheel joint 'wheel_right_joint' is limited to \[-1, 1\] rad.*continuous"):
        MobileManipulator.from_urdf(write(tmp_path, "limited.urdf", limited))
    free = PAPER_XML.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><limit effort="10" velocity="5"/>', 1)
    assert MobileManipulator.from_urdf(write(tmp_path, "free.urdf", free)).r == 0.075


def test_a_joint_locked_outside_its_limits_names_it(tmp_path):
    """Locking a joint at 3 rad when its range is [-2.5, 2.5] is an error naming the joint, the value and
    the range; a value inside locks."""
    xml = PAPER_XML.replace("</robot>", '<link name="flag"><inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" '
                            'ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link><joint name="flag_joint" '
                            'type="revolute"><parent link="platform"/><child link="flag"/><axis xyz="0 0 1"/>'
                            '<limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint></robot>')
    path = write(tmp_path, "flag.urdf", xml)
    with pytest.raises(UrdfError, match=r"'flag_joint' cannot be locked at 3 rad: outside its limits \[-2\.5, 2\.5\]"):
        MobileManipulator.from_urdf(path, locked={"flag_joint": 3.0})
    assert MobileManipulator.from_urdf(path, locked={"flag_joint": 2.0}).locked == {"flag_joint": 2.0}


def test_a_default_lock_outside_the_range_takes_its_lower_limit_and_says_so(tmp_path, caplog):
    """A joint left to its default lock (0) whose range [0.2, 0.6] excludes 0 is locked at its lower
    limit, as mm-pin init writes it, in the model (its frame turned by 0.2 rad), with one warning naming
    it; one whose range holds 0 stays at 0 without a word."""
    def flag(lower: float, upper: float) -> str:
        return PAPER_XML.replace("</robot>", '<link name="flag"><inertial><mass value="0.1"/><inertia ixx="1e-4" '
                                 'ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link><joint name='
                                 '"flag_joint" type="revolute"><parent link="platform"/><child link="flag"/>'
                                 f'<axis xyz="0 0 1"/><limit lower="{lower}" upper="{upper}" effort="1" velocity="1"/>'
                                 '</joint></robot>')
    with caplog.at_level(logging.WARNING, logger="mm_pin"):
        robot = MobileManipulator.from_urdf(write(tmp_path, "flag.urdf", flag(0.2, 0.6)))
    assert robot.locked == {"flag_joint": 0.2}
    said = [r.getMessage() for r in caplog.records if "flag_joint" in r.getMessage()]
    assert len(said) == 1 and "0.2 rad, its lower limit" in said[0] and "[0.2, 0.6]" in said[0], said
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    platform, flag_frame = data.oMf[model.getFrameId("platform")], data.oMf[model.getFrameId("flag")]
    relative = platform.rotation.T @ flag_frame.rotation
    assert abs(math.atan2(relative[1, 0], relative[0, 0]) - 0.2) < 1e-12
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="mm_pin"):
        assert MobileManipulator.from_urdf(write(tmp_path, "zero.urdf", flag(-0.2, 0.6))).locked == {"flag_joint": 0.0}
    assert not [r for r in caplog.records if "flag_joint" in r.getMessage()]


def test_an_arm_joint_that_mimics_another_is_refused_naming_both(tmp_path):
    """``<mimic joint="arm_joint1">`` on arm_joint2 (the tag was dropped and the joint controlled as if
    free) is refused naming both joints; a mimic between two locked joints (a gripper's fingers) loads."""
    xml = PAPER_XML.replace('<joint name="arm_joint2" type="revolute">',
                            '<joint name="arm_joint2" type="revolute"><mimic joint="arm_joint1" multiplier="-1"/>')
    with pytest.raises(UrdfError, match=r"'arm_joint2' mimics 'arm_joint1'"):
        MobileManipulator.from_urdf(write(tmp_path, "mimic.urdf", xml))
    fingers = "".join(
        f'<link name="f{i}"><inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" '
        f'izz="1e-4"/></inertial></link><joint name="f{i}_joint" type="prismatic"><parent link="link2"/>'
        f'<child link="f{i}"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="1" velocity="1"/>'
        + ('<mimic joint="f1_joint"/>' if i == 2 else "") + "</joint>" for i in (1, 2))
    gripper = write(tmp_path, "gripper.urdf", PAPER_XML.replace("</robot>", fingers + "</robot>"))
    assert set(MobileManipulator.from_urdf(gripper).locked) == {"f1_joint", "f2_joint"}


@pytest.mark.parametrize(("attrs", "how"), [
    ("", "multiplier=1, offset=0"),  # URDF's defaults
    ('offset="0.5"', "multiplier=1, offset=0.5"),
    ('multiplier="-2"', "multiplier=-2, offset=0"),
    ('offset="0.25" multiplier="3"', "multiplier=3, offset=0.25"),
])
def test_a_refused_mimic_states_the_coupling_it_would_drop_with_urdfs_defaults(attrs: str, how: str) -> None:
    """The refusal of an arm joint's <mimic> states the coupling it would drop: the multiplier and the
    offset the tag gives, each one the tag leaves out at URDF's default (multiplier 1, offset 0), and
    names the joints the model controls among the two (here only arm_joint2: the source is no joint of
    the model's)."""
    from mm_pin.description import check_controlled_joints

    xml = PAPER_XML.replace('<joint name="arm_joint2" type="revolute">',
                            f'<joint name="arm_joint2" type="revolute"><mimic joint="gripper" {attrs}/>')
    with pytest.raises(UrdfError) as info:
        check_controlled_joints(xml, ("wheel_right_joint", "wheel_left_joint"), ("arm_joint1", "arm_joint2"))
    message = str(info.value)
    assert f"joint 'arm_joint2' mimics 'gripper' (<mimic {how}>)" in message, message
    assert "the model controls 'arm_joint2' on its own" in message, message


@pytest.mark.parametrize("value", [True, "100", b"100", np.bool_(True)])
def test_booleans_and_strings_are_not_numbers(paper, value):
    """``torque_limit=True`` (it became 1 N m), an observer gain of ``"100"``, and every other public
    number given a bool or a string: an InputError naming the parameter."""
    from mm_pin.imperfections import MeasurementNoise, with_payload, with_scaled_inertias
    from mm_pin.mujoco_plant import ContactSettings
    from mm_pin.observer import DiscreteMomentumObserver, MomentumObserver
    from mm_pin.scenario import Scenario, simulation_one

    ctrl = DecouplingController(paper)
    cases = [
        ("torque_limit", lambda: simulate(paper, ctrl, duration=0.1, torque_limit=value)),
        ("control_rate", lambda: simulate(paper, ctrl, duration=0.1, control_rate=value)),
        ("max_step", lambda: simulate(paper, ctrl, duration=0.1, max_step=value)),
        ("duration", lambda: simulate(paper, ctrl, duration=value)),
        ("observer gain", lambda: MomentumObserver(paper, value)),
        ("observer gain", lambda: DiscreteMomentumObserver(paper, value)),
        ("observer rate", lambda: DiscreteMomentumObserver(paper, 10.0, rate=value)),
        ("q_std", lambda: simulate(paper, ctrl, duration=0.1, control_rate=100, noise=MeasurementNoise(q_std=value))),
        ("payload mass", lambda: with_payload(paper, value)),
        ("inertia scale", lambda: with_scaled_inertias(paper, value)),
        ("kp", lambda: DecouplingController(paper, kp=value)),
        ("kp", lambda: simulation_one(paper, Scenario(kp=value), cases=("disturbed",))),
        ("observer gain", lambda: simulation_one(paper, Scenario(observer_gain=value), cases=("estimated",))),
    ]
    for field in ("friction", "timestep", "caster_radius", "wheel_width", "tolerance", "impratio", "settle"):
        cases.append((field, lambda field=field: ContactSettings(**{field: value})))
    for name, make in cases:
        with pytest.raises(InputError, match=name):
            make()


@pytest.mark.parametrize(("field", "value"), [("impratio", math.nan), ("impratio", -1.0), ("noslip_iterations", -1),
                                              ("noslip_iterations", 2.5), ("iterations", True), ("settle", math.nan),
                                              ("caster_offset", "0.2"), ("wheel_solref", ("0.002", 1.0))])
def test_contact_settings_of_the_wrong_type_or_nan(field, value):
    """A ContactSettings field of the wrong type, NaN or out of range is an InputError naming it, before
    MuJoCo sees it (MuJoCo printed its own warning on the terminal)."""
    from mm_pin.mujoco_plant import ContactSettings

    with pytest.raises(InputError, match=field):
        ContactSettings(**{field: value})


def test_a_link_with_two_parents_is_named(tmp_path):
    """A second joint onto link2 (reported as 'arm_joint2 not found') names the link and both joints."""
    xml = PAPER_XML.replace("</robot>", '<joint name="extra" type="fixed"><parent link="platform"/><child '
                            'link="link2"/></joint></robot>')
    with pytest.raises(UrdfError, match=r"link 'link2' has two parents: joints 'arm_joint2' and 'extra'"):
        MobileManipulator.from_urdf(write(tmp_path, "two_parents.urdf", xml))


@pytest.mark.parametrize(("joint", "expected"), [
    ('<parent link="platform"/>', r"joint 'extra' has no <child link=\.\.\.>"),
    ('<child link="spare"/>', r"joint 'extra' has no <parent link=\.\.\.>"),
    ('<parent link="nowhere"/><child link="spare"/>', r"joint 'extra' names the parent link 'nowhere', which"),
    ('<parent link="platform"/><child link="nowhere"/>', r"joint 'extra' names the child link 'nowhere', which"),
])
def test_a_joint_with_a_missing_or_unknown_end_is_named_with_that_end(tmp_path, joint, expected):
    """A joint without its parent or child link, or naming a link the description lacks, is an error naming
    the joint and which of its two ends is wrong."""
    xml = PAPER_XML.replace("</robot>", f'<link name="spare"/><joint name="extra" type="fixed">{joint}</joint></robot>')
    with pytest.raises(UrdfError, match=expected):
        MobileManipulator.from_urdf(write(tmp_path, "bad_end.urdf", xml))


def test_two_roots_are_one_clear_error_and_no_cxx_noise(tmp_path, capfd):
    """A description with a second, unconnected tree is one UrdfError naming both roots; urdfdom's C++
    lines do not reach the terminal."""
    xml = PAPER_XML.replace("</robot>", '<link name="lonely"/><link name="orphan"/><joint name="oj" type="fixed">'
                            '<parent link="lonely"/><child link="orphan"/></joint></robot>')
    with pytest.raises(UrdfError, match=r"2 root links.*'lonely'.*'platform'"):
        MobileManipulator.from_urdf(write(tmp_path, "two_roots.urdf", xml))
    captured = capfd.readouterr()
    assert "urdf_parser" not in captured.err and "Error:" not in captured.err, captured.err


# ----------------------------------------------------------------------------- 2. replay and results
@pytest.fixture(scope="module")
def short_run(paper, tmp_path_factory):
    """A 1.2 s disturbed run written by ``mm-pin simulate`` (its CSV and manifest.json)."""
    from mm_pin.cli import main

    out = tmp_path_factory.mktemp("run")
    assert main(["simulate", "--out", str(out), "--duration", "1.2", "--no-replay", "--no-figures", "--quiet"]) == 0
    return out


def test_swapped_joint_columns_are_found_by_the_recorded_outputs(short_run, tmp_path):
    """A result whose theta1 and theta2 columns were swapped (a valid file of another motion) is refused
    by the replay: the coordinates no longer give the recorded outputs y."""
    from mm_pin.replay import replay_file

    lines = (short_run / "simulation1_disturbed.csv").read_text().splitlines()
    header = lines[0].split(",")
    i, j = header.index("theta1"), header.index("theta2")
    header[i], header[j] = header[j], header[i]
    swapped = tmp_path / "swapped.csv"
    swapped.write_text("\n".join([",".join(header), *lines[1:]]) + "\n")
    meta = tmp_path / "swapped.json"
    meta.write_text((short_run / "simulation1_disturbed.json").read_text())
    with pytest.raises(ResultFileError, match=r"swapped.csv: its coordinates do not give its recorded outputs: at t=0 "
                                              r"s y[34] is"):
        replay_file(swapped, html=tmp_path / "r.html")
    assert not (tmp_path / "r.html").exists()
    assert replay_file(short_run / "simulation1_disturbed.csv", html=tmp_path / "ok.html").exists()


def test_an_edited_file_disagrees_with_the_manifest(short_run, tmp_path):
    """A result edited after the run (one digit of x0 changed at a row, too little for the output check)
    is refused by the replay because its size or hash differs from what manifest.json recorded."""
    import shutil

    from mm_pin.replay import replay_file

    folder = tmp_path / "copy"
    shutil.copytree(short_run, folder)
    csv = folder / "simulation1_undisturbed.csv"
    lines = csv.read_text().splitlines()
    cells = lines[5].split(",")
    cells[1] = cells[1][:-1] + ("1" if cells[1][-1] != "1" else "2")
    lines[5] = ",".join(cells)
    csv.write_text("\n".join(lines) + "\n")
    with pytest.raises(ResultFileError, match=r"simulation1_undisturbed.csv .*manifest.json"):
        replay_file(csv, html=tmp_path / "r.html")


def _long_table(rows: int, duration: float) -> dict:
    from mm_pin.results import COLUMNS

    t = np.linspace(0.0, duration, rows)
    table = {c: np.zeros(rows) for c in COLUMNS}
    table.update(t=t, x0=0.001 * t, theta1=0.7 + 0.1 * np.sin(t), theta2=-0.3 + 0.1 * np.cos(t), yd1=0.6 + 0.001 * t)
    return table


def test_a_long_replay_is_decimated_and_announced(paper, tmp_path, caplog):
    """A 300,000-row, 3000 s result (280 s and a 132 MB page at 30 frames per second) is recorded at most
    DEFAULT_MAX_FRAMES frames by default, said in one warning before the page is built; an explicit fps
    is kept, and announced when it exceeds the default budget."""
    from mm_pin.replay import write_replay_html
    from mm_pin.viewer import DEFAULT_MAX_FRAMES, sample_frames

    table = _long_table(300_000, 3000.0)
    with caplog.at_level(logging.WARNING, logger="mm_pin"):
        frames = sample_frames(table)
    assert len(frames.t) <= DEFAULT_MAX_FRAMES <= 5000
    assert frames.t[0] == 0.0 and frames.t[-1] == 3000.0
    assert len(caplog.records) == 1 and "3000 s" in caplog.text and "fps" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="mm_pin"):
        assert len(sample_frames(_long_table(601, 6.0)).t) == 181 and not caplog.records  # Simulation I: 30 fps
        explicit = sample_frames(table, fps=2.0)
    assert len(explicit.t) == 6001 and "6001 frames" in caplog.text
    page = write_replay_html(paper, table, tmp_path / "long.html")
    assert page.stat().st_size < 12e6  # about 2 kB a frame for the paper's robot


# ----------------------------------------------------------------------------- 3. found too late
def test_observer_sampling_bound_is_checked_before_any_case(paper, monkeypatch):
    """``K_O / rate >= 1`` (the default gain at 100 samples/s) is refused before the first case runs, by
    simulation_one (the command line: the next test)."""
    import mm_pin.simulate
    from mm_pin.observer import DEFAULT_OBSERVER_GAIN
    from mm_pin.scenario import simulation_one

    assert DEFAULT_OBSERVER_GAIN >= 100  # else 100 samples/s would be fine
    ran = []
    monkeypatch.setattr(mm_pin.simulate, "simulate", lambda *a, **k: ran.append(1) or pytest.fail("a case ran"))
    with pytest.raises(InputError, match=r"K_O / rate"):
        simulation_one(paper, control_rate=100.0)
    assert not ran


def test_cli_control_rate_names_the_observer_gain_that_works(tmp_path):
    """``--control-rate 100`` with the default observer gain fails at once, naming --observer-gain and a
    gain that satisfies the bound; that gain then runs."""
    import re

    proc = run_cli("simulate", "--control-rate", "100", "--duration", "1.2", "--out", str(tmp_path / "a"),
                   "--no-replay", "--no-figures", "--quiet")
    line = one_error_line(proc.stderr)
    assert proc.returncode == 2 and "--observer-gain" in line and "--control-rate 100" in line
    assert not (tmp_path / "a" / "simulation1_disturbed.csv").exists()
    gain = float(re.search(r"--observer-gain ([0-9.e+]+) works", line).group(1))
    assert 0 < gain / 100 < 1
    ok = run_cli("simulate", "--control-rate", "100", "--observer-gain", repr(gain), "--duration", "1.2",
                 "--out", str(tmp_path / "b"), "--no-replay", "--no-figures", "--quiet")
    assert ok.returncode in (0, 1) and "Traceback" not in ok.stderr and "K_O" not in ok.stderr


@pytest.mark.parametrize("taken", ["simulation1_estimated.csv", "summary.json", "replay.html", "fig2_motion.png"])
def test_an_output_name_taken_by_a_folder_is_found_before_the_run(tmp_path, capsys, monkeypatch, taken):
    """A folder where the run will write a file (the last CSV, the summary, the replay, a figure) is
    refused before any case runs, naming it."""
    from mm_pin.cli import main

    (tmp_path / taken).mkdir()
    monkeypatch.setattr("mm_pin.scenario.simulation_one", lambda *a, **k: pytest.fail("a case ran"))
    assert main(["simulate", "--out", str(tmp_path), "--quiet"]) == 2
    assert f"{taken}" in capsys.readouterr().err


def test_a_mujoco_timestep_that_makes_an_hours_run_is_announced(paper, caplog, monkeypatch):
    """A MuJoCo timestep of 0.1 us over 6 s and four cases (2.6e8 steps) is announced with its step count
    before the first step; the default timestep is not."""
    pytest.importorskip("mujoco")
    import mm_pin.mujoco_plant as mp

    estimate = mp.estimate_mujoco_steps(6.0, mp.ContactSettings(timestep=1e-7))
    assert estimate.steps == pytest.approx(6.5e7, rel=1e-6)  # (settle 0.5 s + 6 s) / 0.1 us
    with caplog.at_level(logging.WARNING, logger="mm_pin"):
        mp.announce_mujoco_run(mp.estimate_mujoco_steps(6.0), cases=4)
        assert not caplog.records
        class FirstCase(Exception):
            pass

        def first_case(*args, **kwargs):
            raise FirstCase

        monkeypatch.setattr(mp, "simulate_mujoco", first_case)
        with pytest.raises(FirstCase):  # stopped at the first case, after the announcement
            mp.simulation_one_mujoco(paper, settings=mp.ContactSettings(timestep=1e-7), ideal=False)
    assert "2.6e+08 MuJoCo steps (4 cases) at a timestep of 1e-07 s" in caplog.text


# ----------------------------------------------------------------------------- 4. tracebacks and noise
def test_a_full_disk_while_saving_is_one_line_naming_the_file(paper, tmp_path, monkeypatch):
    """ENOSPC while a result, a replay or a URDF is written: an error of one line naming the file; the
    earlier file is untouched and no temporary file is left."""
    import os

    from mm_pin.errors import MmPinError
    from mm_pin.replay import write_replay_html
    from mm_pin.urdf import write_urdf

    res = simulate(paper, DecouplingController(paper), duration=0.1)
    target = tmp_path / "run.csv"
    res.save_csv(target)
    before = target.read_bytes()
    real_write = os.write

    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_text", lambda self, *a, **k: full(0, b""))
    monkeypatch.setattr(os, "write", full)
    for save, name in ((lambda: res.save_csv(target), "run.csv"),
                       (lambda: write_replay_html(paper, res.table(), tmp_path / "r.html"), "r.html"),
                       (lambda: write_urdf(tmp_path / "robot.urdf"), "robot.urdf")):
        with pytest.raises(MmPinError) as info:
            save()
        message = str(info.value)
        assert name in message and "No space left on device" in message and "\n" not in message
    monkeypatch.setattr(os, "write", real_write)
    assert target.read_bytes() == before and not list(tmp_path.glob(".*.tmp"))


def test_a_toml_nesting_bomb_is_one_line(tmp_path):
    """A scenario file of 100,000 nested arrays (RecursionError in the TOML parser) is one error line
    naming the file, exit 2."""
    bomb = write(tmp_path, "bomb.toml", "x = " + "[" * 100_000 + "]" * 100_000)
    proc = run_cli("simulate", "--scenario", str(bomb), "--out", str(tmp_path / "r"))
    assert proc.returncode == 2 and "bomb.toml" in one_error_line(proc.stderr)
    assert "nested too deeply" in proc.stderr


# ----------------------------------------------------------------------------- 5. the 100-joint chain
def chain_urdf(n: int) -> str:
    """The paper's robot with a chain of ``n`` revolute joints (1 cm links) after its arm."""
    parts, parent = [], "link2"
    for i in range(n):
        parts.append(f'<link name="c{i}"><inertial><mass value="0.1"/><origin xyz="0.01 0 0"/><inertia ixx="1e-4" '
                     f'ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link><joint name="cj{i}" '
                     f'type="revolute"><parent link="{parent}"/><child link="c{i}"/><origin xyz="0.01 0 0"/><axis '
                     'xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>')
        parent = f"c{i}"
    return PAPER_XML.replace("</robot>", "".join(parts) + "</robot>")


def test_a_100_joint_chain_loads_with_a_bounded_number_of_workspaces(tmp_path, monkeypatch):
    """Loading a robot whose arm is a 102-joint chain makes a bounded number of ``pin.Data`` (one per
    joint probe made it 26-48 s and 1.1 GB), and its mass-matrix projection holds O(nv^2) numbers, not
    nv^4 (1e8 for nv = 107)."""
    path = write(tmp_path, "chain.urdf", chain_urdf(100))
    made = {"n": 0}
    real = pin.Model.createData

    def counted(model):
        made["n"] += 1
        return real(model)

    monkeypatch.setattr(pin.Model, "createData", counted)
    arm = ["arm_joint1", "arm_joint2", *(f"cj{i}" for i in range(100))]
    robot = MobileManipulator.from_urdf(path, arm_joints=arm, end_frame="c99")
    assert robot.n_arm == 102 and made["n"] <= 12, made
    held = sum(np.asarray(v).size for v in vars(robot).values() if isinstance(v, np.ndarray))
    assert held < 50 * robot.model.nv ** 2, held
    # the projection still reads only the upper triangle of CRBA's M and gives S^T M S
    from mm_pin.dynamics import reduced_dynamics

    rng = np.random.default_rng(0)
    coords = np.concatenate((rng.uniform(-1, 1, 5), rng.uniform(-0.9, 0.9, 102)))
    q = robot.configuration_from_coordinates(coords)
    P = reduced_dynamics(robot, q, np.zeros(robot.nzeta)).P
    M = pin.crba(robot.model, robot.model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    assert np.allclose(P, robot.S.T @ M @ robot.S, rtol=0, atol=1e-12 * np.abs(M).max())
    assert json.dumps(robot.describe())  # the source is plain data
