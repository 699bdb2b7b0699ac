"""The mm-pin command line."""

import json
import sys
from typing import Any

import numpy as np
import pytest

from mm_pin.cli import main
from mm_pin.errors import MmPinError
from mm_pin.results import COLUMNS
from mm_pin.scenario import simulation_one as _simulation_one  # the run itself, before a test replaces it


def test_model_summary(capsys):
    """``mm-pin model`` prints the dimensions, the mass and P."""
    assert main(["model"]) == 0
    out = capsys.readouterr().out
    assert "nq = 10, nv = 7" in out and "Total mass: 112 kg" in out and "P = S^T M S" in out


def test_simulate_writes_data_summary_and_figures(tmp_path, capsys):
    """``mm-pin simulate`` writes the three CSVs, summary.json and Figures 2-9."""
    code = main(["simulate", "--out", str(tmp_path), "--duration", "2.5", "--no-replay", "--quiet"])
    assert code == 0
    for case in ("disturbed", "undisturbed", "uncompensated"):
        header = (tmp_path / f"simulation1_{case}.csv").read_text().splitlines()[0]
        assert header == ",".join(COLUMNS)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["cases"]["disturbed"]["status"] == "completed"
    assert summary["cases"]["uncompensated"]["status"] == "singular"
    assert summary["max_decoupling_residual_m"] < 1e-8
    assert summary["uncompensated_max_deviation_m"] > 1e-2
    assert summary["peak_torque_change_Nm"]["tau2"] > 1.0
    names = [f"fig{k}_" for k in range(2, 10)]
    pngs = sorted(p.name for p in tmp_path.glob("fig*.png"))
    for prefix in names:
        match = [p for p in pngs if p.startswith(prefix)]
        assert match and (tmp_path / match[0]).read_bytes()[:4] == b"\x89PNG"
    assert "decoupling residual" in capsys.readouterr().out


def test_user_errors_exit_2(tmp_path, capsys):
    """Bad input gives exit code 2 and a one-line message, no traceback."""
    assert main(["model", "--urdf", str(tmp_path / "missing.urdf")]) == 2
    assert "cannot read URDF" in capsys.readouterr().err
    assert main(["simulate", "--out", str(tmp_path), "--force", "1", "2", "--quiet", "--no-replay"]) == 2
    with pytest.raises(SystemExit):
        main(["simulate", "--duration", "abc"])


def test_param_changes_the_robot(tmp_path, capsys):
    """``--param`` changes Table I for ``model`` and ``urdf``; a bad one exits 2."""
    assert main(["model", "--param", "mc=50", "--param", "d=0.02"]) == 0
    assert "Total mass: 68 kg" in capsys.readouterr().out
    assert main(["urdf", "--out", str(tmp_path / "r.urdf"), "--param", "b=0.3"]) == 0
    assert 'xyz="0 0.3 0.075"' in (tmp_path / "r.urdf").read_text()
    assert main(["model", "--param", "mass=3"]) == 2
    assert "NAME one of" in capsys.readouterr().err
    assert main(["model", "--param", "mc=-1"]) == 2
    assert "mc=-1.0 is invalid" in capsys.readouterr().err


def test_own_urdf_with_other_names(tmp_path, capsys):
    """``--urdf`` with ``--wheel-joints``/``--arm-joints``/``--end-frame`` loads a robot whose
    names differ from the generated ones; a wrong name is reported with the names that exist."""
    from mm_pin.urdf import build_urdf

    xml = build_urdf()
    for old, new in (("wheel_right_joint", "rw"), ("wheel_left_joint", "lw"), ("arm_joint1", "shoulder"),
                     ("arm_joint2", "elbow"), ('"end_point"', '"tool"')):
        xml = xml.replace(old, new)
    path = tmp_path / "own.urdf"
    path.write_text(xml)
    args = ["model", "--urdf", str(path), "--wheel-joints", "rw", "lw", "--arm-joints", "shoulder", "elbow"]
    assert main([*args, "--end-frame", "tool"]) == 0
    assert "Total mass: 112 kg" in capsys.readouterr().out
    assert main(args) == 2
    assert "frame 'end_point' not found" in capsys.readouterr().err


def test_robots_lists_every_preset(capsys):
    """``mm-pin robots`` lists the paper's robot, TIAGo and every arm on the platform."""
    from mm_pin.robots import preset_names

    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    for name in preset_names():
        assert name in out


def test_model_of_a_preset(capsys):
    """``mm-pin model --robot tiago`` reports the locked head, the 8 arm joints and nv = 13."""
    assert main(["model", "--robot", "tiago"]) == 0
    out = capsys.readouterr().out
    assert "nv = 13" in out and "head_1_joint = 0" in out and "torso_lift_joint (prismatic)" in out


def test_simulate_a_preset_writes_joint_named_columns(tmp_path, capsys):
    """``mm-pin simulate --robot panda-on-platform`` writes tables with the Panda's joint names and
    a summary whose decoupling residual is below 1e-8 m."""
    code = main(["simulate", "--robot", "panda-on-platform", "--out", str(tmp_path), "--duration", "1.5",
                 "--no-replay", "--no-figures", "--quiet"])
    assert code == 0
    header = (tmp_path / "simulation1_disturbed.csv").read_text().splitlines()[0].split(",")
    assert "panda_joint7" in header and "tau_panda_joint7" in header and "w5" in header
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["max_decoupling_residual_m"] < 1e-8
    from mm_pin.simulate import SimulationResult

    loaded = SimulationResult.load(tmp_path / "simulation1_disturbed.csv")
    assert loaded.coords.shape[1] == 12 and loaded.names.coordinates[-1] == "panda_joint7"


def test_bad_robot_options_exit_2(tmp_path, capsys):
    """An unknown preset, --param on TIAGo, --param with --urdf, a wrong --force size and a bad
    --lock each exit 2 with a message naming the problem."""
    with pytest.raises(SystemExit):
        main(["model", "--robot", "pr2"])
    assert "invalid choice" in capsys.readouterr().err
    assert main(["model", "--robot", "tiago", "--param", "mc=50"]) == 2
    assert "does not have it" in capsys.readouterr().err
    from mm_pin.urdf import DEFAULT_URDF

    assert main(["model", "--urdf", str(DEFAULT_URDF), "--param", "mc=50"]) == 2
    assert "cannot change a --urdf file" in capsys.readouterr().err
    assert main(["simulate", "--robot", "tiago", "--force", "1", "2", "3", "4", "--out", str(tmp_path),
                 "--quiet"]) == 2
    assert "5 numbers" in capsys.readouterr().err
    assert main(["model", "--urdf", str(DEFAULT_URDF), "--lock", "head"]) == 2
    assert "JOINT=VALUE" in capsys.readouterr().err


def test_observer_gain_option(tmp_path, capsys):
    """``--observer-gain`` sets the estimated case's gain (recorded in summary.json and the table);
    a non-positive or NaN gain exits 2 before anything runs."""
    code = main(["simulate", "--out", str(tmp_path), "--duration", "1.5", "--observer-gain", "300",
                 "--no-replay", "--no-figures", "--quiet"])
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["scenario"]["observer_gain"] == 300.0 and summary["cases"]["estimated"]["status"] == "completed"
    assert 0 < summary["estimated_max_deviation_m"] < summary["uncompensated_max_deviation_m"]
    assert "observer K_O = 300 1/s" in capsys.readouterr().out
    header = (tmp_path / "simulation1_estimated.csv").read_text().splitlines()[0].split(",")
    assert header[: len(COLUMNS)] == list(COLUMNS) and "r1" in header
    for bad in ("0", "-5", "nan"):
        assert main(["simulate", "--out", str(tmp_path / "x"), "--observer-gain", bad, "--quiet"]) == 2
        assert "--observer-gain must be" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_imperfection_options(tmp_path):
    """``--control-rate``, ``--delay``, ``--noise-zeta``, ``--torque-limit`` and ``--payload-mass``
    reach the runs (recorded in each case's metadata); delay or noise without a rate exits 2."""
    code = main(["simulate", "--out", str(tmp_path), "--duration", "1.2", "--control-rate", "500", "--delay", "1",
                 "--noise-zeta", "1e-3", "--torque-limit", "80", "--payload-mass", "0.5", "--no-replay",
                 "--no-figures", "--quiet"])
    assert code == 0
    meta = json.loads((tmp_path / "simulation1_disturbed.json").read_text())
    imperfections = meta["imperfections"]
    assert imperfections["control_rate"] == 500.0 and imperfections["delay"] == 1
    assert imperfections["noise"]["zeta_std"] == [0.001] and imperfections["torque_limit"] == [80.0] * 4
    assert imperfections["plant"]["modified"] == [{"payload_mass": 0.5, "payload_offset": [0.0, 0.0, 0.0]}]
    assert main(["simulate", "--out", str(tmp_path / "x"), "--noise-zeta", "1e-3", "--quiet"]) == 2


def test_simulate_with_the_qp_keeps_the_torque_limit(tmp_path, capsys):
    """``--controller qp --torque-limit 25``: every case's torques within 25 N m (the summary's peak
    |tau|/effort at most 1), the QP's activity in the table, and the choice kept in scenario.toml."""
    code = main(["simulate", "--controller", "qp", "--torque-limit", "25", "--duration", "1.5", "--out",
                 str(tmp_path), "--no-replay", "--no-figures", "--quiet"])
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    limits = summary["limits"]
    assert limits["controller"] == "qp"
    for case in ("disturbed", "undisturbed"):
        peaks = [u["effort"] for u in limits["cases"][case]["joints"].values()]
        assert max(peaks) <= 1.0 + 1e-6 and limits["cases"][case]["violations"] == []
    assert limits["cases"]["disturbed"]["qp_active"]["torque"] > 0
    assert "the QP had a torque bound active" in capsys.readouterr().out
    text = (tmp_path / "scenario.toml").read_text()
    assert 'kind = "qp"' in text and "torque_limit = 25" in text


def test_closed_form_warns_when_it_breaks_a_urdf_limit(tmp_path, capsys):
    """TIAGo under the closed-form law: one warning line naming the joints whose URDF limits it broke."""
    code = main(["simulate", "--robot", "tiago", "--duration", "2.0", "--out", str(tmp_path), "--no-replay",
                 "--no-figures", "--quiet"])
    assert code == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "broke the urdf limits" in line]
    assert len(lines) == 1 and "wheel_right_joint" in lines[0] and "--controller qp" in lines[0]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["limits"]["cases"]["disturbed"]["joints"]["wheel_left_joint"]["effort"] > 1.0


@pytest.mark.parametrize(("argv", "words"), [
    (["--grip", "1.0"], ["--grip", "--controller qp"]),
    (["--singularity", "damped"], ["--singularity", "--controller qp"]),
    (["--controller", "qp", "--grip", "0"], ["mu"]),
    (["--controller", "qp", "--limits", "nowhere.toml"], ["nowhere.toml"]),
    (["--velocity-limit", "-1"], ["velocity scale"]),
    (["--controller", "qp", "--torque-limit", "nan"], ["torque_limit"]),
])
def test_bad_limit_options_exit_2(tmp_path, capsys, argv, words):
    """Bad limit and controller flags: exit 2 with one line naming the flag or value, before any run."""
    code = main(["simulate", *argv, "--duration", "0.5", "--out", str(tmp_path), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    for word in words:
        assert word in err[0]


def test_simulate_backend_option(tmp_path, capsys, monkeypatch):
    """``--backend reference`` runs every case on the Pinocchio path, ``auto`` (the default) on the kernel
    where it covers the case (all four here); the JSON says which; a name not in the list is a usage
    error. (``MM_PIN_BACKEND`` sets what ``auto`` means, test_kernel.py; here it is unset.)"""
    from mm_pin import kernel

    monkeypatch.delenv("MM_PIN_BACKEND", raising=False)

    for backend in ("reference", "auto"):
        out = tmp_path / backend
        assert main(["simulate", "--out", str(out), "--duration", "1.5", "--no-replay", "--no-figures", "--quiet",
                     "--backend", backend]) == 0
        ran = {case: json.loads((out / f"simulation1_{case}.json").read_text())["backend"]
               for case in ("disturbed", "undisturbed", "uncompensated", "estimated")}
        fast = "fast" if backend == "auto" and kernel.available() is None else "reference"
        assert ran == {"disturbed": fast, "undisturbed": fast, "uncompensated": fast, "estimated": fast}
    with pytest.raises(SystemExit):
        main(["simulate", "--out", str(tmp_path / "x"), "--backend", "gpu"])
    assert "invalid choice: 'gpu'" in capsys.readouterr().err


def test_a_scenario_files_controller_kind_is_the_controller_run(tmp_path):
    """``--scenario`` with ``[controller] kind = "qp"`` runs the limit-aware QP (the summary's limit
    report and the stored scenario.toml say so), not the closed-form default."""
    scenario = tmp_path / "case.toml"
    scenario.write_text('[robot]\npreset = "paper"\n[run]\nduration = 0.4\ndt = 0.05\n[push]\nwindow = [0.1, 0.3]\n'
                        '[controller]\nkind = "qp"\n[limits]\ntorque_limit = 25.0\n')
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", str(scenario), "--out", str(out), "--quiet", "--no-figures",
                 "--no-replay"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["limits"]["controller"] == "qp" and "qp_active" in summary["limits"]["cases"]["disturbed"]
    assert summary["scenario_document"]["controller"]["kind"] == "qp"


def test_a_run_without_a_scenario_stores_the_ideal_plant_it_ran(tmp_path):
    """A run without ``--plant`` runs the ideal model and its scenario.toml says ``[plant] kind = "ideal"``."""
    from mm_pin.scenario_file import load_scenario

    assert main(["simulate", "--duration", "0.3", "--dt", "0.05", "--window", "0.1", "0.2", "--out", str(tmp_path),
                 "--quiet", "--no-figures", "--no-replay"]) == 0
    assert 'kind = "ideal"' in (tmp_path / "scenario.toml").read_text()
    assert load_scenario(tmp_path / "scenario.toml").plant["kind"] == "ideal"
    assert json.loads((tmp_path / "summary.json").read_text())["scenario_document"]["plant"]["kind"] == "ideal"


def test_a_folder_in_place_of_the_decoupling_figure_is_refused_before_the_run(tmp_path, capsys):
    """A folder named like a figure the run will write (fig10_decoupling.png) exits 2 naming it, before any
    case runs (no data written)."""
    (tmp_path / "fig10_decoupling.png").mkdir()
    assert main(["simulate", "--duration", "0.3", "--dt", "0.05", "--out", str(tmp_path), "--quiet",
                 "--no-replay"]) == 2
    err = capsys.readouterr().err
    assert "holds folders where the run writes its files: fig10_decoupling.png" in err
    assert not (tmp_path / "simulation1_disturbed.csv").exists()


def test_the_mujoco_model_file_has_the_friction_and_timestep_given(monkeypatch, robot):
    """``--plant mujoco --friction MU --timestep DT``: the model the run writes (mujoco_model.xml) has
    that wheel-floor friction and that time step (the run itself is replaced by a stub here)."""
    import xml.etree.ElementTree as ET

    pytest.importorskip("mujoco")
    import mm_pin.mujoco_plant as mp
    from mm_pin.cli import _run_mujoco, build_parser
    from mm_pin.scenario import SIMULATION_I

    seen = {}

    def stub(robot, scenario, *, settings, **kwargs):
        seen["settings"] = settings
        return {}, {}

    monkeypatch.setattr(mp, "simulation_one_mujoco", stub)
    args = build_parser().parse_args(["simulate", "--plant", "mujoco", "--friction", "0.37", "--timestep", "0.001"])
    _, _, xml = _run_mujoco(args, robot, SIMULATION_I)
    root = ET.fromstring(xml)
    assert float(root.find("option").get("timestep")) == 0.001
    frictions = {float(g.get("friction").split()[0]) for g in root.iter("geom") if g.get("friction")}
    assert 0.37 in frictions
    assert seen["settings"].friction == 0.37 and seen["settings"].timestep == 0.001


def test_the_progress_bar_goes_to_stderr_and_leaves_stdout_clean(monkeypatch, capsys):
    """On a terminal the progress bar is written on stderr; stdout (the summary table) gets nothing of it."""
    import io
    import sys

    from mm_pin.cli import _Progress

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    progress = _Progress("disturbed")
    for t in (0.0, 0.5, 1.0):
        progress(t, 1.0)
    assert "disturbed" in terminal.getvalue() and "100%" in terminal.getvalue()
    assert capsys.readouterr().out == ""


TINY = ["--duration", "0.3", "--dt", "0.05", "--window", "0.1", "0.2", "--no-figures", "--no-replay"]


def test_a_closed_form_runs_limit_report_says_closed_form(tmp_path):
    """summary.json's limit report names the controller that ran: ``closed-form`` by default."""
    assert main(["simulate", *TINY, "--out", str(tmp_path), "--quiet"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["limits"]["controller"] == "closed-form"
    assert summary["scenario_document"]["controller"]["kind"] == "closed-form"


def test_a_run_without_quiet_reports_each_cases_progress(tmp_path, capsys):
    """Without ``--quiet``, each case's progress is reported on stderr while the cases run."""
    assert main(["simulate", *TINY, "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    for case in ("disturbed", "undisturbed", "uncompensated", "estimated"):
        assert f"  {case}: t=" in err


def test_the_stored_scenario_names_each_flag_it_cannot_hold(tmp_path):
    """scenario.toml's header lists, one by one, the flags this run used that the schema has no key for."""
    assert main(["simulate", *TINY, "--control-rate", "200", "--delay", "1", "--noise-zeta", "1e-3", "--out",
                 str(tmp_path), "--quiet"]) == 0
    text = (tmp_path / "scenario.toml").read_text()
    line = next(x for x in text.splitlines() if "This run also used" in x)
    used = line.split("This run also used ", 1)[1].split(", which this schema", 1)[0]
    assert set(used.split(", ")) == {"--delay", "--noise-zeta"}


def test_a_scenario_files_line_task_is_accepted_by_the_mujoco_plant(tmp_path, capsys, monkeypatch):
    """A scenario file on the MuJoCo plant with the default line task reaches the MuJoCo run (only
    other task kinds are refused there); the run itself is replaced by a stub."""
    from mm_pin import cli
    from mm_pin.errors import MmPinError

    def stub(args, robot, scenario):
        raise MmPinError("the MuJoCo run was reached")

    monkeypatch.setattr(cli, "_run_mujoco", stub)
    scenario = tmp_path / "case.toml"
    scenario.write_text('[robot]\npreset = "paper"\n[run]\nduration = 0.3\n[plant]\nkind = "mujoco"\n'
                        '[task]\nkind = "line"\n')
    assert main(["simulate", "--scenario", str(scenario), "--out", str(tmp_path / "out"), "--quiet",
                 "--no-figures", "--no-replay"]) == 2
    err = capsys.readouterr().err
    assert "the MuJoCo run was reached" in err and "cannot run on the MuJoCo plant" not in err


def test_the_committed_cli_reference_is_what_the_parser_says():
    """docs/cli.md lists every subcommand's options, arguments, defaults and help exactly as the parser
    holds them: an option, default or help changed in the code and not in the reference fails here
    (rewrite it with ``python -m mm_pin.clidoc docs/cli.md``)."""
    from pathlib import Path

    from mm_pin.clidoc import reference

    committed = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text(encoding="utf-8")
    written = reference()
    if committed != written:
        import difflib

        diff = "\n".join(difflib.unified_diff(committed.splitlines(), written.splitlines(), "docs/cli.md",
                                              "the parser", lineterm="", n=0))
        pytest.fail(f"docs/cli.md is not the parser's reference (python -m mm_pin.clidoc docs/cli.md):\n{diff}")


def test_the_reference_names_every_option_of_every_subcommand():
    """No option of any subcommand is left out of the reference, and each subcommand has its section."""
    import argparse

    from mm_pin.cli import build_parser
    from mm_pin.clidoc import reference

    parser = build_parser()
    text = reference(parser)
    (subparsers,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert set(subparsers.choices) == {"robots", "model", "init", "urdf", "simulate", "replay", "sweep"}
    for name, sub in subparsers.choices.items():
        section = text.split(f"\n## mm-pin {name}\n", 1)[1].split("\n## ", 1)[0]
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            label = f"`{action.option_strings[0]}`" if action.option_strings else f"`{action.dest}` (positional)"
            assert f"| {label}" in section, (name, label)


def test_the_reference_shows_each_kind_of_option_as_help_would():
    """On a parser written here: a flag, a required option, two named values, a repeated value with
    choices, an integer, a %(default)s, %(type)s or %(prog)s in the help, an option without a default
    (``SUPPRESS``) and a group each come out as written below (as ``--help`` shows them)."""
    import argparse

    from mm_pin.clidoc import reference

    parser = argparse.ArgumentParser(prog="demo", description="A demo | with a pipe.")
    parser.add_argument("--flag", action="store_true", help="a flag")
    parser.add_argument("--need", required=True, metavar="FILE", help="needed")
    parser.add_argument("--pair", type=float, nargs=2, default=[1.0, 2.0], metavar=("A", "B"), help="two")
    parser.add_argument("--pick", choices=("x", "y"), nargs="+", default=["x"], help="picked from %(choices)s")
    parser.add_argument("--count", type=int, default=3, help="how many (default %(default)s)")
    parser.add_argument("--maybe", nargs="?", default=None, help="")
    parser.add_argument("--scale", type=float, default=argparse.SUPPRESS, help="a %(type)s for %(prog)s")
    group = parser.add_argument_group("extra")
    group.add_argument("--many", action="append", default=[], metavar="V", help="repeatable")
    lines = reference(parser).splitlines()
    assert "`demo`: A demo | with a pipe." in lines
    assert "| `--flag` |  |  | a flag |" in lines
    assert "| `--need` | `FILE` | *required* | needed |" in lines
    assert "| `--pair` | `A B (number)` | `1.0 2.0` | two |" in lines
    assert "| `--pick` | `{x,y} [{x,y} ...]` | `x` | picked from x, y |" in lines
    assert "| `--count` | `COUNT (integer)` | `3` | how many (default 3) |" in lines
    assert "| `--maybe` | `[MAYBE]` |  |  |" in lines
    assert "| `--scale` | `SCALE (number)` |  | a float for demo |" in lines  # no default: none shown
    assert "| `--many` | `V` | `(none)` | repeatable |" in lines
    assert lines.index("**extra**") > lines.index("| `--maybe` | `[MAYBE]` |  |  |")


def test_the_reference_is_written_by_its_module_and_refuses_a_wrong_call(tmp_path, capsys):
    """``python -m mm_pin.clidoc FILE`` writes the reference to FILE (``-``: standard output); any
    other number of arguments is a usage error (exit code 2) that writes nothing."""
    from mm_pin.clidoc import main as clidoc_main
    from mm_pin.clidoc import reference

    assert clidoc_main([str(tmp_path / "cli.md")]) == 0
    assert (tmp_path / "cli.md").read_text(encoding="utf-8") == reference()
    assert clidoc_main(["-"]) == 0
    assert capsys.readouterr().out == reference()
    assert clidoc_main([]) == 2 and clidoc_main(["a", "b"]) == 2
    assert "usage: python -m mm_pin.clidoc FILE" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cli.md"]


def test_the_reference_module_takes_its_file_from_the_command_line(monkeypatch, capsys):
    """Called with no list, ``main`` reads the file from ``sys.argv`` after the program's name (as
    ``python -m mm_pin.clidoc -`` gives it): the one argument, not the program's name nor nothing."""
    from mm_pin.clidoc import main as clidoc_main
    from mm_pin.clidoc import reference

    monkeypatch.setattr(sys, "argv", ["python -m mm_pin.clidoc", "-"])
    assert clidoc_main() == 0
    assert capsys.readouterr().out == reference()
    monkeypatch.setattr(sys, "argv", ["python -m mm_pin.clidoc"])
    assert clidoc_main() == 2


class _Recorded(Exception):
    """Raised by a stand-in for the run, once it has recorded what it was given."""


def _run_given(monkeypatch, tmp_path, *flags, quiet=True):
    """The robot and keyword arguments ``mm-pin simulate FLAGS`` (``--quiet`` unless ``quiet`` is false) hands
    to ``simulation_one`` (the run itself is not made), and the scenario's fields."""
    from mm_pin import scenario as scenario_module

    given = {}

    def record(robot, **kwargs):
        given.update(kwargs, robot=robot)
        raise _Recorded

    monkeypatch.setattr(scenario_module, "simulation_one", record)
    with pytest.raises(_Recorded):
        main(["simulate", "--out", str(tmp_path / "out"), *(["--quiet"] if quiet else []), *flags])
    return given


def _no_run(monkeypatch):
    """``simulation_one`` replaced by a failure: a test that nothing may run."""
    from mm_pin import scenario as scenario_module

    def run(**kwargs):
        raise AssertionError("a case ran")

    monkeypatch.setattr(scenario_module, "simulation_one", run)


def test_every_run_option_of_simulate_reaches_the_run_with_its_value(monkeypatch, tmp_path):
    """The scenario's duration, gains, push and window, the sampling interval, the integrator and its
    tolerances, the paper's D, the observer gain and the cases: each option is handed to the run as given."""
    from mm_pin.scenario import CASES

    given = _run_given(monkeypatch, tmp_path, "--duration", "1.25", "--kp", "16", "--kv", "8", "--force", "5", "6",
                       "7", "8", "--window", "0.25", "0.5", "--dt", "0.02", "--method", "Radau", "--rtol", "1e-7",
                       "--atol", "1e-9", "--paper-D", "--observer-gain", "50")
    scenario = given["scenario"]
    assert (scenario.duration, scenario.kp, scenario.kv) == (1.25, 16.0, 8.0)
    assert scenario.force == (5.0, 6.0, 7.0, 8.0) and scenario.window == (0.25, 0.5)
    assert scenario.observer_gain == 50.0
    assert (given["dt"], given["method"], given["rtol"], given["atol"]) == (0.02, "Radau", 1e-7, 1e-9)
    assert given["paper_D"] is True and given["cases"] == CASES and given["task"] is None
    for unset in ("control_rate", "delay", "noise", "torque_limit", "plant", "controller"):
        assert unset not in given, unset
    assert given["robot"].preset is None  # the paper's robot
    defaults = _run_given(monkeypatch, tmp_path)
    assert defaults["paper_D"] is False and (defaults["dt"], defaults["method"]) == (0.01, "DOP853")
    assert defaults["scenario"].force == (100.0, 100.0, 100.0, 100.0)  # the paper's push
    assert _run_given(monkeypatch, tmp_path, "--force", "3")["scenario"].force == (3.0, 3.0, 3.0, 3.0)


def test_every_imperfection_option_of_simulate_reaches_the_run_with_its_value(monkeypatch, tmp_path):
    """Sampled control, delay, seeded noise on q and zeta, a torque limit, an unknown payload and scaled
    inertias reach the run as given; the plant is the robot changed by the payload and the scale, the
    controller's model is not."""
    given = _run_given(monkeypatch, tmp_path, "--control-rate", "250", "--delay", "2", "--noise-q", "1e-4",
                       "--noise-zeta", "2e-4", "--noise-seed", "7", "--torque-limit", "40", "--payload-mass", "1.5",
                       "--inertia-scale", "1.25")
    assert (given["control_rate"], given["delay"], given["torque_limit"]) == (250.0, 2, 40.0)
    noise = given["noise"]
    assert (noise.q_std, noise.zeta_std, noise.seed) == (1e-4, 2e-4, 7)
    robot, plant = given["robot"], given["plant"]
    assert plant is not robot and robot.total_mass() == pytest.approx(112.0)  # the controller's model: Table I
    assert plant.total_mass() == pytest.approx(1.25 * 112.0 + 1.5)  # every link scaled, then the payload
    only_noise = _run_given(monkeypatch, tmp_path, "--control-rate", "250", "--noise-zeta", "2e-4")
    assert only_noise["noise"].q_std == 0.0 and only_noise["noise"].zeta_std == 2e-4
    assert _run_given(monkeypatch, tmp_path, "--payload-mass", "2")["plant"].total_mass() == pytest.approx(114.0)
    assert _run_given(monkeypatch, tmp_path, "--inertia-scale", "2")["plant"].total_mass() == pytest.approx(224.0)


def test_the_qp_options_of_simulate_reach_the_limit_aware_controller(monkeypatch, tmp_path):
    """With --controller qp, the limits, the singularity mode, the grip bound and the control period reach the
    controller's options, and --torque-limit is every effort limit of the QP, not a clipping of the run."""
    given = _run_given(monkeypatch, tmp_path, "--controller", "qp", "--torque-limit", "30", "--grip", "0.8",
                       "--singularity", "damped", "--control-rate", "500", "--velocity-limit", "0.5")
    assert given["controller"] == "qp" and "torque_limit" not in given
    options = given["controller_options"]
    assert options["singularity"] == "damped" and options["period"] == pytest.approx(1 / 500)
    assert options["grip"].mu == 0.8
    assert all(e == 30.0 for e in options["limits"].effort)
    full = _run_given(monkeypatch, tmp_path, "--controller", "qp")["controller_options"]["limits"].velocity
    finite = np.isfinite(full)
    assert finite.any() and np.array_equal(options["limits"].velocity[finite], 0.5 * full[finite])
    plain = _run_given(monkeypatch, tmp_path, "--controller", "qp")["controller_options"]
    assert plain["singularity"] == "stop" and "grip" not in plain and "period" not in plain


def test_a_xacro_argument_is_split_at_its_first_assignment_and_a_malformed_one_is_refused():
    """``--xacro-arg NAME:=VALUE``: the name ends at the first ``:=`` (a value may hold one), it is taken without
    the spaces around it, the value as written; no ``:=`` or an empty name is refused naming the argument."""
    from mm_pin.errors import MmPinError
    from mm_pin.options import xacro_args

    assert xacro_args(["prefix:=left:=1", " arm :=ur5", "empty:=", "spaced:= a b"]) == {
        "prefix": "left:=1", "arm": "ur5", "empty": "", "spaced": " a b"}
    assert xacro_args([]) == {} and xacro_args(None) == {}
    assert xacro_args(["n:=1", "n:=2"]) == {"n": "2"}  # as on xacro's command line, the last one given
    for bad in ("arm=ur5", ":=ur5", "  :=ur5", "arm"):
        with pytest.raises(MmPinError, match="--xacro-arg expects NAME:=VALUE") as caught:
            xacro_args(["ok:=1", bad])
        assert repr(bad) in str(caught.value)


def test_the_backend_choice_holds_for_the_block_and_is_restored_after(monkeypatch):
    """``--backend NAME`` sets ``MM_PIN_BACKEND`` for the command's block and puts back what was there (unset
    stays unset), also when the block raises; ``auto`` leaves the environment as it is."""
    import os

    from mm_pin.options import backend_choice

    monkeypatch.delenv("MM_PIN_BACKEND", raising=False)
    with backend_choice("reference"):
        assert os.environ["MM_PIN_BACKEND"] == "reference"
    assert "MM_PIN_BACKEND" not in os.environ
    monkeypatch.setenv("MM_PIN_BACKEND", "reference")
    with pytest.raises(KeyError), backend_choice("fast"):
        assert os.environ["MM_PIN_BACKEND"] == "fast"
        raise KeyError("the block failed")
    assert os.environ["MM_PIN_BACKEND"] == "reference"
    with backend_choice("auto"):
        assert os.environ["MM_PIN_BACKEND"] == "reference"
    assert os.environ["MM_PIN_BACKEND"] == "reference"
    monkeypatch.delenv("MM_PIN_BACKEND")
    with backend_choice("auto"):
        assert "MM_PIN_BACKEND" not in os.environ


def test_the_backend_option_offers_the_kernels_backends_with_auto_by_default():
    """``--backend`` takes one of :data:`mm_pin.kernel.BACKENDS` (``auto``, ``reference``, ``fast``) and
    defaults to ``auto``, on every command that has it."""
    import argparse

    from mm_pin.options import add_backend_option

    parser = argparse.ArgumentParser()
    add_backend_option(parser, "the runs")
    assert parser.parse_args([]).backend == "auto"
    assert [parser.parse_args(["--backend", b]).backend for b in ("auto", "reference", "fast")] == [
        "auto", "reference", "fast"]
    with pytest.raises(SystemExit):
        parser.parse_args(["--backend", "gpu"])
    assert "where the runs is computed" in parser.format_help()


def _summary(**extra) -> dict:
    """A summary.json of two cases, written by hand: the disturbed case completed, the uncompensated one
    stopped before t = 3 s."""
    cases = {
        "disturbed": {"status": "completed", "stop_time": 6.0, "max_abs_error_after_3s": 1.5e-9,
                      "final_errors": [1e-3, -2e-3, 0.0, 5e-4]},
        "uncompensated": {"status": "singular", "stop_time": 2.25, "max_abs_error_after_3s": None,
                          "final_errors": [-0.25, 0.125, 0.0, 0.0]},
    }
    return {"cases": cases, "warnings": [], "scenario": {"observer_gain": 40.0}, **extra}


def test_the_summary_table_has_a_row_per_case_then_one_per_measured_comparison():
    """The printed table: a row per case (status, stop time, largest error after 3 s or "(stopped)", the
    largest final |e|), then a line for each comparison summary.json holds, with its number, in that order;
    a comparison not in the summary has no line."""
    from mm_pin.cli import _summary_table

    rows = _summary_table(_summary()).splitlines()
    assert rows[0].split() == ["case", "status", "stop", "[s]", "max|e|", "t>=3s", "[m]", "final", "|e|", "[m]"]
    assert rows[1].split() == ["disturbed", "completed", "6.000", "1.500e-09", "2.000e-03"]
    assert rows[2].split() == ["uncompensated", "singular", "2.250", "(stopped)", "2.500e-01"]
    assert len(rows) == 3
    full = _summary(max_decoupling_residual_m=3e-12, uncompensated_max_deviation_m=0.0625,
                    estimated_max_deviation_m=4.5e-5, ideal_max_decoupling_residual_m=7.25e-9,
                    peak_torque_change_Nm={"tau_r": 1.234, "tau1": -20.5})
    assert _summary_table(full).splitlines()[3:] == [
        "decoupling residual max|y_disturbed - y_undisturbed| = 3.000e-12 m",
        "uncompensated deviation max|y_uncompensated - y_undisturbed| = 6.250e-02 m",
        "estimated (observer K_O = 40 1/s, no force measured): max|y_estimated - y_undisturbed| = 4.500e-05 m",
        "ideal model sampled alike: decoupling residual = 7.250e-09 m",
        "peak torque change caused by the disturbance [N m]: tau_r=1.23, tau1=-20.50",
    ]


def test_the_summary_table_of_a_run_that_measured_nothing_says_so_and_stops():
    """When a decoupled case stopped before the push (``failure``), the table ends after the case rows with
    the line saying the residual was not measured, whatever numbers the summary holds."""
    from mm_pin.cli import _summary_table

    rows = _summary_table(_summary(failure="the disturbed case stopped at t=0.5 s", max_decoupling_residual_m=0.0,
                                   peak_torque_change_Nm={"tau_r": 0.0})).splitlines()
    assert len(rows) == 4 and rows[3] == ("decoupling residual: not measured (a decoupled case stopped before the "
                                          "push; see the last line)")


def test_the_summary_table_compares_each_contact_run_with_the_ideal_model_and_its_grip():
    """On the MuJoCo plant each case with an ideal-model comparison gets a line: its largest output difference,
    until when (for a case that stopped), its peak slip speed and friction use over both wheels, and SLIPPED
    when a wheel slid."""
    from mm_pin.cli import _summary_table

    summary = _summary()
    summary["cases"]["disturbed"].update(max_output_difference_from_ideal_m=2.5e-4, compared_until_s=6.0,
                                         contact={"peak_slip_m_s": [0.002, 0.004], "peak_friction_use": [0.5, 0.75],
                                                  "slipped": False})
    summary["cases"]["uncompensated"].update(max_output_difference_from_ideal_m=0.125, compared_until_s=2.25,
                                             contact={"peak_slip_m_s": [1.5, 0.25], "peak_friction_use": [1.0, 0.5],
                                                      "slipped": True})
    summary["cases"]["estimated"] = {"status": "unstable", "stop_time": 0.0, "max_abs_error_after_3s": None,
                                     "final_errors": [0.0] * 4, "max_output_difference_from_ideal_m": 0.0,
                                     "compared_until_s": 0.0,
                                     "contact": {"peak_slip_m_s": [11.5, 2.0], "peak_friction_use": [1.0, 1.0],
                                                 "slipped": True}}
    assert _summary_table(summary).splitlines()[4:] == [
        "disturbed      MuJoCo vs ideal max|dy| = 2.500e-04 m, peak slip 0.004 m/s, peak friction use 0.75",
        "uncompensated  MuJoCo vs ideal max|dy| = 1.250e-01 m (until t=2.25 s, where the run stopped), peak slip "
        "1.5 m/s, peak friction use 1, SLIPPED",
        "estimated      MuJoCo vs ideal max|dy| = 0.000e+00 m (until t=0 s, where the run stopped), peak slip "
        "11.5 m/s, peak friction use 1, SLIPPED",
    ]


def test_the_summary_tables_limit_rows_give_each_joints_use_of_its_limits_in_the_disturbed_case():
    """The limit rows: the source and the controller, then per joint of the disturbed case its peak
    |tau|/effort and |zeta|/velocity ("-" for a joint without that limit), its least position margin and
    the shares of samples at each bound; with the QP, how often its bounds were active."""
    from mm_pin.cli import _summary_table

    joints = {"arm_joint1": {"effort": 0.8, "velocity": 0.25, "position_margin": 1.5, "effort_active": 0.1,
                             "velocity_active": 0.0, "position_active": 0.05},
              "arm_joint2": {"effort": 0.0, "velocity": 0.0, "position_margin": 0.0, "effort_active": 0.0,
                             "velocity_active": 0.0, "position_active": 1.0},
              "wheel_right_joint": {"effort": None, "velocity": None, "position_margin": None, "effort_active": 0.0,
                                    "velocity_active": 0.0, "position_active": 0.0}}
    limits = {"source": "urdf", "controller": "qp",
              "cases": {"undisturbed": {"joints": {}},
                        "disturbed": {"joints": joints,
                                      "qp_active": {"torque": 0.125, "acceleration": 0.5, "damping": 0.0}}}}
    rows = _summary_table(_summary(limits=limits)).splitlines()[3:]
    assert rows[0].startswith("limits (urdf, qp), disturbed case: peak |tau|/effort")
    assert rows[1].split() == ["joint", "effort", "velocity", "margin", "at", "bound"]
    assert rows[2].split() == ["arm_joint1", "0.800", "0.250", "1.5", "0.10", "/", "0.00", "/", "0.05"]
    assert rows[3].split() == ["arm_joint2", "0.000", "0.000", "0", "0.00", "/", "0.00", "/", "1.00"]  # at its end
    assert rows[4].split() == ["wheel_right_joint", "-", "-", "-", "0.00", "/", "0.00", "/", "0.00"]
    assert rows[5] == ("  the QP had a torque bound active at 12.5% of the samples, an acceleration bound (velocity or "
                       "position limit) at 50.0%, damping at 0.0%")
    assert len(rows) == 6
    del limits["cases"]["disturbed"]  # no disturbed case (an interrupted run): no limit rows
    assert len(_summary_table(_summary(limits=limits)).splitlines()) == 3


def _contact_stand_in(res, friction: float):
    """``res`` (an ideal-model run) with a contact-physics record added, as a MuJoCo run carries it: the right
    wheel slipping 1 mm/s, the left one holding, both loaded."""
    import dataclasses

    n = len(res.t)
    contact = {"slip_long": np.full((n, 2), 1e-3) * [1.0, 0.0], "slip_lat": np.zeros((n, 2)),
               "friction_long": np.full((n, 2), 10.0), "friction_lat": np.zeros((n, 2)),
               "normal": np.full((n, 2), 500.0)}
    grip = {"peak_slip_m_s": [1e-3, 0.0], "peak_friction_use": [0.02, 0.02], "slipped": False,
            "first_slip_s": [None, None]}
    metadata = {**res.metadata, "mujoco": {"plant": "mujoco", "friction": friction}, "contact": grip,
                "max_tilt_rad": 1e-4}
    return dataclasses.replace(res, contact=contact, metadata=metadata)


def _light_figures(monkeypatch) -> dict:
    """Make ``mm-pin simulate`` write each figure's file empty, without rendering its PNG
    (test_simulate_writes_data_summary_and_figures checks those): returns ``{file name: figure}`` (closed,
    its lines kept), filled as the run saves them."""
    import matplotlib.pyplot as plt

    from mm_pin import plots

    saved: dict = {}

    def save(fig, path):
        saved[path.name] = fig
        plt.close(fig)
        path.write_bytes(b"")
        return path

    monkeypatch.setattr(plots, "save_figure", save)
    return saved


#: Ideal-model runs of the MuJoCo tests' scenario, by (scenario, dt).
_IDEAL_RUNS: dict = {}


def _mujoco_run_given(monkeypatch, tmp_path, *flags):
    """``mm-pin simulate --plant mujoco FLAGS`` with the contact-physics run replaced by a recorder: it records
    what it is handed and returns ideal-model runs of the scenario it got (with a stand-in contact record) as
    the MuJoCo runs and the same runs as the ideal ones. Returns what it got, the exit code, stdout and the
    folder."""
    import mm_pin.mujoco_plant as mp

    given = {}

    def record(robot, scenario, **kwargs):
        given.update(kwargs, robot=robot, scenario=scenario)
        key = (scenario, kwargs["dt"])
        if key not in _IDEAL_RUNS:  # the same scenario in every test here: run once
            _IDEAL_RUNS[key] = _simulation_one(robot, scenario=scenario, dt=kwargs["dt"])
        ideal = _IDEAL_RUNS[key]
        return {case: _contact_stand_in(res, 0.37) for case, res in ideal.items()}, ideal

    monkeypatch.setattr(mp, "simulation_one_mujoco", record)
    given["figures"] = _light_figures(monkeypatch)
    out = tmp_path / "mj"
    code = main(["simulate", "--plant", "mujoco", "--out", str(out), "--quiet", "--duration", "0.3", "--dt", "0.05",
                 "--window", "0.1", "0.2", *flags])
    return given, code, out


def test_a_mujoco_run_hands_every_option_to_the_contact_run_and_writes_its_own_files(monkeypatch, tmp_path,
                                                                                      capsys):
    """``--plant mujoco``: the contact settings, control rate, sampling, integrator, plant changes, torque
    limit and progress lines reach the MuJoCo run; the run writes the MuJoCo model it ran, the ideal model's
    runs, a summary with the plant and the ideal model's residual, the grip and limits figures, and prints the
    comparison."""
    pytest.importorskip("mujoco")
    import xml.etree.ElementTree as ET

    from mm_pin.cli import _output_names, build_parser
    from mm_pin.results import read_csv

    flags = ["--friction", "0.37", "--timestep", "0.001", "--control-rate", "500", "--method", "Radau", "--rtol",
             "1e-7", "--atol", "1e-9", "--payload-mass", "1.5", "--torque-limit", "40", "--no-replay"]
    given, code, out = _mujoco_run_given(monkeypatch, tmp_path, *flags)
    assert code == 0
    assert given["settings"].friction == 0.37 and given["settings"].timestep == 0.001
    assert (given["control_rate"], given["dt"], given["method"], given["rtol"], given["atol"]) == (
        500.0, 0.05, "Radau", 1e-7, 1e-9)
    assert given["plant"].total_mass() == pytest.approx(113.5) and given["robot"].total_mass() == pytest.approx(112.0)
    assert given["torque_limit"] == 40.0 and "controller" not in given
    assert given["progress_factory"]("disturbed").enabled is False  # its progress lines, silenced by --quiet
    assert (given["scenario"].duration, given["scenario"].window) == (0.3, (0.1, 0.2))
    root = ET.fromstring((out / "mujoco_model.xml").read_text())
    assert float(root.find("option").get("timestep")) == 0.001
    from mm_pin.model import MobileManipulator
    from mm_pin.mujoco_plant import ContactSettings, build_mujoco

    carried = build_mujoco(MobileManipulator.paper().with_payload(1.5), ContactSettings(friction=0.37, timestep=0.001))
    assert (out / "mujoco_model.xml").read_text() == carried.xml  # the plant's model: the payload is in it
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plant"] == {"plant": "mujoco", "friction": 0.37}
    assert summary["ideal_max_decoupling_residual_m"] == pytest.approx(summary["max_decoupling_residual_m"])
    assert summary["cases"]["disturbed"]["max_output_difference_from_ideal_m"] == 0.0  # the same runs here
    assert summary["limits"]["controller"] == "closed-form" and "disturbed" in summary["limits"]["cases"]
    for case in ("disturbed", "undisturbed", "uncompensated", "estimated"):
        ideal, _ = read_csv(out / f"simulation1_{case}_ideal.csv")
        assert np.array_equal(ideal["t"], read_csv(out / f"simulation1_{case}.csv")[0]["t"])
    table = capsys.readouterr().out
    assert "ideal model sampled alike: decoupling residual" in table and "disturbed      MuJoCo vs ideal" in table
    written = {p.name for p in out.iterdir()}
    assert {"fig12_slip.png", "fig13_limits.png", "mujoco_model.xml"} <= written
    assert given["figures"]["fig12_slip.png"].axes[0].get_title() == "Wheel grip on MuJoCo (friction 0.37)"
    [usage] = [line for line in given["figures"]["fig13_limits.png"].axes[0].get_lines()
               if line.get_label() == "arm_joint1"]  # |tau| / 1000 N m of the disturbed case
    assert np.allclose(usage.get_ydata(), np.abs(_tiny_runs()["disturbed"].tau[:, 2]) / 1000.0)
    manifest = {f["name"] for f in json.loads((out / "manifest.json").read_text())["files"]}
    assert manifest == written - {"manifest.json"}
    args = build_parser().parse_args(["simulate", "--plant", "mujoco", *flags])
    assert set(_output_names(args)) == written  # the names checked for folders before the run are those written


def test_a_mujoco_run_with_the_qp_samples_its_controller_at_the_control_rate(monkeypatch, tmp_path):
    """``--plant mujoco --controller qp``: the limit-aware controller reaches the MuJoCo run with its limits and
    its period, the control rate's (1000 samples/s without --control-rate)."""
    pytest.importorskip("mujoco")
    given, code, _ = _mujoco_run_given(monkeypatch, tmp_path, "--controller", "qp", "--torque-limit", "30",
                                       "--no-figures", "--no-replay")
    assert code == 0 and given["controller"] == "qp" and given["control_rate"] == 1000.0
    options = given["controller_options"]
    assert options["period"] == pytest.approx(1e-3) and all(e == 30.0 for e in options["limits"].effort)


def test_the_names_checked_before_a_run_are_the_files_it_writes(monkeypatch, tmp_path):
    """The folder check before a run (a folder in place of an output file is refused) looks at exactly the
    names the run then writes: data, NPZ files, scenario, summary, manifest, every figure but the MuJoCo grip
    figure (an ideal-plant run has none) and the replay; without figures and replay, none of those."""
    from mm_pin import replay
    from mm_pin.cli import _output_names, build_parser
    from mm_pin.scenario import CASES

    _light_figures(monkeypatch)
    def empty_replay(robot, table, path):
        path.write_text("")
        return path

    monkeypatch.setattr(replay, "write_replay_html", empty_replay)
    code, out = _simulate_with(monkeypatch, tmp_path, _tiny_runs(), "--npz")
    assert code == 0
    written = {p.name for p in out.iterdir()}
    assert {"fig2_motion.png", "fig13_limits.png", "replay.html", "simulation1_estimated.npz"} <= written
    manifest = {f["name"] for f in json.loads((out / "manifest.json").read_text())["files"]}
    assert manifest == written - {"manifest.json"}  # the NPZ files and the replay included
    names = _output_names(build_parser().parse_args(["simulate", *TINY_RUN, "--npz"]))
    assert len(names) == len(set(names)) and set(names) - written == {"fig12_slip.png"}
    assert written <= set(names)
    bare = _output_names(build_parser().parse_args(["simulate", "--no-figures", "--no-replay"]))
    assert set(bare) == ({f"simulation1_{case}.{ext}" for case in CASES for ext in ("csv", "json")}
                         | {"scenario.toml", "summary.json", "manifest.json"})


def test_a_runs_stored_scenario_rerun_hands_the_run_the_same_case_and_options(monkeypatch, tmp_path):
    """scenario.toml holds the complete case: rerun with ``--scenario``, it hands the run the same scenario,
    sampling, integrator, control rate, plant (payload, inertia scale), controller with its singularity mode,
    grip bound, period and limits (torque limit, velocity scale) as the flags that wrote it."""
    from mm_pin.cli import _write_scenario, build_parser

    flags = ["--duration", "1.25", "--kp", "16", "--kv", "8", "--force", "5", "6", "7", "8", "--window", "0.25",
             "0.5", "--observer-gain", "50", "--dt", "0.02", "--method", "Radau", "--rtol", "1e-7", "--atol", "1e-9",
             "--control-rate", "500", "--payload-mass", "1.5", "--inertia-scale", "1.25", "--controller", "qp",
             "--singularity", "damped", "--grip", "0.8", "--torque-limit", "30", "--velocity-limit", "0.5"]
    first = _run_given(monkeypatch, tmp_path, *flags)
    args = build_parser().parse_args(["simulate", *flags])
    path, _ = _write_scenario(tmp_path, args, None, first["robot"], first["scenario"])
    again = _run_given(monkeypatch, tmp_path, "--scenario", str(path))
    assert again["scenario"] == first["scenario"]
    for key in ("dt", "method", "rtol", "atol", "control_rate", "controller", "task"):
        assert again[key] == first[key], key
    assert again["plant"].total_mass() == pytest.approx(first["plant"].total_mass())
    assert first["plant"].total_mass() == pytest.approx(1.25 * 112.0 + 1.5)
    options, stored = first["controller_options"], again["controller_options"]
    assert (stored["singularity"], stored["grip"].mu, stored["period"]) == ("damped", 0.8, options["period"])
    for kind in ("effort", "velocity", "lower", "upper"):
        assert np.array_equal(getattr(stored["limits"], kind), getattr(options["limits"], kind)), kind
    assert all(e == 30.0 for e in stored["limits"].effort)


def test_a_run_without_a_scenario_stores_its_limits_source_relative_to_the_folder(tmp_path):
    """``--limits FILE`` is stored relative to the output folder (the stored scenario is moved with it);
    ``urdf`` and ``none`` are stored as they are; no plant change or controller option given, none stored."""
    from mm_pin.cli import _write_scenario, build_parser
    from mm_pin.model import MobileManipulator
    from mm_pin.scenario import SIMULATION_I

    robot = MobileManipulator.paper()
    (tmp_path / "limits.toml").write_text("[arm_joint1]\neffort = 50.0\n")
    out = tmp_path / "out"
    out.mkdir()
    for given, stored in ((str(tmp_path / "limits.toml"), "../limits.toml"), ("none", "none"), ("urdf", "urdf")):
        args = build_parser().parse_args(["simulate", "--limits", given])
        _, doc = _write_scenario(out, args, None, robot, SIMULATION_I)
        assert doc["limits"] == {"source": stored}, given
        assert doc["controller"] == {"kind": "closed-form", "singularity": "stop"}
        assert doc["plant"].get("payload_mass") is None and doc["plant"].get("inertia_scale") is None


def _loader_given(monkeypatch, *argv):
    """What ``mm-pin model ARGV`` hands the robot loaders (``from_urdf`` or ``from_name``), which record it
    and stop the command."""
    from mm_pin.model import MobileManipulator

    given = {}

    def record(loader):
        def stand_in(*args, **kwargs):
            given.update(kwargs, loader=loader, args=args)
            raise _Recorded
        return stand_in

    monkeypatch.setattr(MobileManipulator, "from_urdf", record("from_urdf"))
    monkeypatch.setattr(MobileManipulator, "from_name", record("from_name"))
    with pytest.raises(_Recorded):
        main(["model", *argv])
    return given


def test_every_urdf_option_reaches_the_robots_loader_with_its_value(monkeypatch, tmp_path):
    """``--urdf`` with its wheel and arm joints, end frame, locks, reference point, xacro arguments, package
    folders, wheel radius, axis tolerance and orientation: each reaches the URDF loader as given; a preset
    reaches the preset loader with its name and orientation."""
    given = _loader_given(monkeypatch, "--urdf", "r.xacro", "--wheel-joints", "rw", "lw", "--arm-joints", "a", "b",
                          "c", "--end-frame", "tool", "--lock", "head=0.25", "--lock", "torso=-1", "--reference-point",
                          "0.5", "-0.25", "--xacro-arg", "arm:=ur5", "--package-dir", str(tmp_path), "--package-dir",
                          "pkgs", "--wheel-radius", "0.0995", "--wheel-axis-tolerance", "0.002", "--orientation")
    assert given["loader"] == "from_urdf" and given["args"] == ("r.xacro",)
    assert (given["wheel_joints"], given["arm_joints"], given["end_frame"]) == (["rw", "lw"], ["a", "b", "c"], "tool")
    assert given["locked"] == {"head": 0.25, "torso": -1.0} and given["reference_point"] == [0.5, -0.25]
    assert given["xacro_args"] == {"arm": "ur5"} and given["package_dirs"] == [str(tmp_path), "pkgs"]
    assert (given["wheel_radius"], given["wheel_axis_tolerance"], given["orientation"]) == (0.0995, 0.002, True)
    plain = _loader_given(monkeypatch, "--urdf", "r.urdf")
    assert (plain["locked"], plain["reference_point"], plain["xacro_args"], plain["package_dirs"]) == (
        {}, None, None, None)
    assert plain["wheel_radius"] is None and "wheel_axis_tolerance" not in plain and plain["orientation"] is False
    preset = _loader_given(monkeypatch, "--robot", "tiago", "--orientation")
    assert preset["loader"] == "from_name" and preset["args"] == ("tiago", None) and preset["orientation"] is True
    arm = _loader_given(monkeypatch, "--robot", "panda-on-platform", "--param", "mc=50")
    assert arm["args"][0] == "panda-on-platform" and arm["args"][1].mc == 50.0  # the paper's platform, changed


@pytest.mark.parametrize("flag", [["--wheel-joints", "a", "b"], ["--arm-joints", "a", "b"], ["--end-frame", "tool"],
                                  ["--lock", "j=1"], ["--reference-point", "0.1", "0.2"], ["--xacro-arg", "a:=1"],
                                  ["--package-dir", "pkgs"], ["--wheel-radius", "0.1"],
                                  ["--wheel-axis-tolerance", "0.01"]])
def test_a_urdf_option_without_urdf_is_refused_naming_it(capsys, flag):
    """Each option that describes a --urdf file's robot, given with a preset (or none), exits 2 naming it."""
    assert main(["model", "--robot", "tiago", *flag]) == 2
    err = capsys.readouterr().err
    assert f"mm-pin: error: {flag[0]} describes a --urdf file's robot; give --urdf too" in err


def test_a_preset_and_a_urdf_together_are_refused_for_either_command(tmp_path, capsys):
    """``--robot NAME`` with ``--urdf FILE`` names two robots: ``model`` and ``simulate`` exit 2 saying to give
    one, rather than loading either."""
    from mm_pin.urdf import DEFAULT_URDF

    for command in (["model"], ["simulate", "--out", str(tmp_path / "out"), "--quiet"]):
        assert main([*command, "--robot", "tiago", "--urdf", str(DEFAULT_URDF)]) == 2, command
        assert "mm-pin: error: give either --robot or --urdf, not both" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_lock_needs_a_joint_and_a_number(capsys):
    """``--lock JOINT=VALUE``: no ``=``, no joint or a value that is not a number exits 2 naming the lock."""
    from mm_pin.cli import _locked

    assert _locked(["head=0.5", "torso=-2"]) == {"head": 0.5, "torso": -2.0} and _locked(None) == {}
    for bad, words in (("head", "--lock expects JOINT=VALUE, got 'head'"), ("=0.5", "--lock expects JOINT=VALUE"),
                       ("head=up", "--lock head: 'up' is not a number")):
        with pytest.raises(MmPinError, match=words):
            _locked([bad])


def _tiny_runs() -> dict:
    """Simulation I's four cases on the paper's robot, 0.3 s sampled every 0.05 s with the push for
    0.1 < t < 0.2 s (the scenario of :data:`TINY_RUN`), run once for the tests here."""
    import dataclasses

    from mm_pin.model import MobileManipulator
    from mm_pin.scenario import SIMULATION_I

    scenario = dataclasses.replace(SIMULATION_I, duration=0.3, window=(0.1, 0.2))
    if (scenario, 0.05) not in _IDEAL_RUNS:
        _IDEAL_RUNS[scenario, 0.05] = _simulation_one(MobileManipulator.paper(), scenario=scenario, dt=0.05)
    return dict(_IDEAL_RUNS[scenario, 0.05])


TINY_RUN = ["--duration", "0.3", "--dt", "0.05", "--window", "0.1", "0.2"]


def _simulate_with(monkeypatch, tmp_path, results: dict, *flags) -> tuple[int, Any]:
    """``mm-pin simulate`` of :data:`TINY_RUN` whose run returns ``results`` (its exit code and folder)."""
    from mm_pin import scenario as scenario_module

    monkeypatch.setattr(scenario_module, "simulation_one", lambda robot, **kwargs: results)
    out = tmp_path / "out"
    return main(["simulate", *TINY_RUN, "--out", str(out), "--quiet", *flags]), out


def test_an_interrupted_run_writes_what_it_computed_and_exits_130(monkeypatch, tmp_path, capsys):
    """A run stopped by Ctrl-C (a case missing, or a case's status ``interrupted``): the computed cases'
    data and summary are written, no figures, the manifest marks the folder incomplete, exit code 130."""
    import dataclasses

    runs = _tiny_runs()
    del runs["estimated"]
    code, out = _simulate_with(monkeypatch, tmp_path, runs, "--no-replay")
    assert code == 130 and "mm-pin: interrupted; writing what was computed" in capsys.readouterr().err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is False and "estimated" not in manifest["cases"]
    assert (out / "simulation1_uncompensated.csv").is_file() and not list(out.glob("fig*.png"))
    runs = _tiny_runs()
    runs["estimated"] = dataclasses.replace(runs["estimated"], status="interrupted")
    code, out = _simulate_with(monkeypatch, tmp_path, runs, "--no-figures", "--no-replay")
    assert code == 130 and json.loads((out / "manifest.json").read_text())["cases"]["estimated"] == "interrupted"


def test_a_run_that_measured_nothing_writes_no_figures_or_replay_and_ends_with_why(monkeypatch, tmp_path, capsys):
    """A decoupled case stopped before the push: data and summary are written, no figure and no replay, and
    the last line of stderr says why (exit code 1)."""
    import dataclasses

    runs = _tiny_runs()
    runs["disturbed"] = dataclasses.replace(runs["disturbed"], status="singular", stop_time=0.05,
                                            message="Phi is singular")
    code, out = _simulate_with(monkeypatch, tmp_path, runs)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and err[-1].startswith("mm-pin: error: the disturbed case stopped singular at t = 0.05 s")
    assert json.loads((out / "summary.json").read_text())["failure"] in err[-1]
    assert not list(out.glob("fig*.png")) and not (out / "replay.html").exists()
    assert json.loads((out / "manifest.json").read_text())["complete"] is True


def test_a_decoupled_case_that_stopped_after_the_push_fails_the_run_with_its_figures_written(monkeypatch, tmp_path,
                                                                                             capsys):
    """The undisturbed case stopped after the push began (nothing to say it measured nothing): figures and
    summary are written, and the run exits 1 pointing to summary.json."""
    import dataclasses

    _light_figures(monkeypatch)
    runs = _tiny_runs()
    runs["undisturbed"] = dataclasses.replace(runs["undisturbed"], status="solver_failed", stop_time=0.25)
    code, out = _simulate_with(monkeypatch, tmp_path, runs, "--no-replay")
    assert code == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "mm-pin: error: a decoupled case did not complete; see summary.json")
    assert (out / "fig13_limits.png").is_file()


def test_a_write_that_fails_exits_1_naming_the_complete_files_and_leaves_no_manifest(monkeypatch, tmp_path,
                                                                                     capsys):
    """A full disk while the results are written: exit code 1, one line naming the folder, the reason and
    the files written completely, and no manifest.json (the folder is marked unfinished)."""
    from mm_pin import cli

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cli, "_write_scenario", full)
    code, out = _simulate_with(monkeypatch, tmp_path, _tiny_runs(), "--no-figures", "--no-replay")
    [line] = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and line.startswith(f"mm-pin: error: writing the results to {out} failed (No space left on "
                                         "device); the folder has no manifest.json")
    assert line.endswith("Complete files: simulation1_disturbed.csv, simulation1_undisturbed.csv, "
                         "simulation1_uncompensated.csv, simulation1_estimated.csv")
    assert not (out / "manifest.json").exists()


def test_a_replay_that_cannot_be_written_is_reported_after_the_results(monkeypatch, tmp_path, capsys):
    """Without the replay's optional dependency the run says the replay was skipped and succeeds; a replay
    that fails otherwise is reported as such and the run exits 1; the data and summary are written both
    times, and the manifest lists no replay."""
    from mm_pin import replay
    from mm_pin.errors import MissingDependency

    for error, code, words in ((MissingDependency("pip install it"), 0, "mm-pin: replay skipped: pip install it"),
                               (MmPinError("no mesh"), 1, "mm-pin: error: the replay failed (data, figures and "
                                                          "summary.json are written): no mesh")):
        def fail(*args, error=error, **kwargs):
            raise error

        monkeypatch.setattr(replay, "write_replay_html", fail)
        got, out = _simulate_with(monkeypatch, tmp_path, _tiny_runs(), "--no-figures")
        assert got == code and words in capsys.readouterr().err
        names = {f["name"] for f in json.loads((out / "manifest.json").read_text())["files"]}
        assert "summary.json" in names and "replay.html" not in names


def test_a_control_rate_too_slow_for_the_observer_is_refused_before_any_case_runs(monkeypatch, tmp_path, capsys):
    """The estimated case's observer needs ``K_O / rate < 1``: ``--control-rate 80`` with the default gain
    100 1/s (and a gain equal to the rate) exits 2 before any run, naming the flag and a gain that works;
    the MuJoCo plant's 1000 samples/s count when no rate is given."""
    _no_run(monkeypatch)
    for flags, words in ((["--control-rate", "80"], "--control-rate 80 is too slow for the estimated case's observer "
                                                     "gain 100 1/s (K_O / rate must be < 1, it is 1.25): "
                                                     "--observer-gain 8 works"),
                         (["--control-rate", "100"], "it is 1): --observer-gain 10 works"),
                         (["--plant", "mujoco", "--observer-gain", "1000"],
                          "the MuJoCo plant's 1000 samples/s is too slow")):
        assert main(["simulate", *TINY_RUN, "--out", str(tmp_path / "o"), "--quiet", *flags]) == 2
        assert words in capsys.readouterr().err
    assert _run_given(monkeypatch, tmp_path, "--control-rate", "101")["control_rate"] == 101.0


def test_a_run_into_a_used_folder_removes_only_the_earlier_runs_files_and_lists_what_it_wrote(monkeypatch,
                                                                                              tmp_path):
    """A second run into a folder removes the earlier run's files it does not write again (NPZ files,
    figures, a replay), keeps other files and folders (even one named like a figure), and its manifest lists
    exactly the files there, each with its size and SHA-256, the CSVs' JSON sidecars included."""
    import hashlib

    _light_figures(monkeypatch)
    code, out = _simulate_with(monkeypatch, tmp_path, _tiny_runs(), "--npz", "--no-replay")
    assert code == 0 and list(out.glob("*.npz")) and list(out.glob("fig*.png"))
    (out / "replay.html").write_text("a replay of an earlier run")
    (out / "notes.txt").write_text("mine")
    (out / "fig99_old.png").mkdir()
    code, out = _simulate_with(monkeypatch, tmp_path, _tiny_runs(), "--no-figures", "--no-replay")
    assert code == 0
    assert not list(out.glob("*.npz")) and not (out / "replay.html").exists()
    assert sorted(p.name for p in out.glob("fig*.png")) == ["fig99_old.png"] and (out / "fig99_old.png").is_dir()
    assert (out / "notes.txt").read_text() == "mine"
    listed = {f["name"]: f for f in json.loads((out / "manifest.json").read_text())["files"]}
    assert set(listed) == {p.name for p in out.iterdir()} - {"manifest.json", "notes.txt", "fig99_old.png"}
    assert "simulation1_disturbed.json" in listed
    for name, entry in listed.items():
        data = (out / name).read_bytes()
        assert entry["bytes"] == len(data) and entry["sha256"] == hashlib.sha256(data).hexdigest(), name


def test_the_progress_off_a_terminal_is_one_line_per_quarter_of_the_run(monkeypatch):
    """Off a terminal, a case's progress is one line at the start and at each further quarter of the run
    (5 lines, however many steps report); disabled (``--quiet``), none."""
    import io
    import sys

    from mm_pin.cli import _Progress

    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    progress = _Progress("disturbed")
    for step in range(41):
        progress(0.15 * step, 6.0)
    assert log.getvalue().splitlines() == [f"  disturbed: t={t:.2f} s of 6 s" for t in (0.0, 1.5, 3.0, 4.5, 6.0)]
    quiet = _Progress("disturbed", enabled=False)
    for step in range(41):
        quiet(0.15 * step, 6.0)
    assert log.getvalue().count("\n") == 5


def test_a_ctrl_c_or_a_user_error_ends_the_command_with_one_line_and_its_exit_code(monkeypatch, capsys):
    """``main`` turns a package error into ``mm-pin: error: ...`` and exit code 2, a Ctrl-C into
    ``mm-pin: interrupted`` and 130."""
    from mm_pin import cli

    for error, code, line in ((MmPinError("bad input"), 2, "mm-pin: error: bad input"),
                              (KeyboardInterrupt(), 130, "mm-pin: interrupted")):
        def command(args, error=error):
            raise error

        monkeypatch.setattr(cli, "_cmd_robots", command)
        assert main(["robots"]) == code
        assert capsys.readouterr().err.strip().splitlines() == [line]


def _limited_run(tau_arm1: float, bounds: dict | None = None):
    """A 4-sample record of the paper's robot at rest whose first arm torque is ``tau_arm1`` [N m]."""
    from types import SimpleNamespace

    tau = np.zeros((4, 4))
    tau[:, 2] = tau_arm1
    return SimpleNamespace(t=np.arange(4.0), coords=np.zeros((4, 7)), zeta=np.zeros((4, 4)), tau=tau, bounds=bounds)


def test_the_limit_report_gives_each_cases_use_and_warns_once_for_the_disturbed_case_under_the_closed_form_law(
        robot):
    """summary.json's limit report: per case the usage of each limit and, for a QP run, the share of samples
    with a torque bound, an acceleration bound or damping active; one warning (naming the joint and the
    limits) when the closed-form law broke a limit in the disturbed case, none for the QP or for another
    case."""
    from mm_pin.cli import _limit_report
    from mm_pin.limits import limits_of

    limits = limits_of(robot)  # arm effort limits 1000 N m
    active = {"tau_active": np.array([[0, 0, 1, 0], [0, 0, 0, 0], [1, 1, 0, 0], [0, 0, 0, 0]], dtype=bool),
              "acc_active": np.array([[0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]], dtype=bool),
              "damping": np.array([[0.0], [0.0], [0.0], [0.5]])}
    summary = {"warnings": []}
    _limit_report({"disturbed": _limited_run(1500.0, active), "undisturbed": _limited_run(500.0)}, limits, summary,
                  qp=True)
    report = summary["limits"]
    assert (report["source"], report["controller"]) == ("urdf", "qp") and summary["warnings"] == []
    assert report["cases"]["disturbed"]["qp_active"] == {"torque": 0.5, "acceleration": 0.25, "damping": 0.25}
    assert "qp_active" not in report["cases"]["undisturbed"]
    assert report["cases"]["disturbed"]["joints"]["arm_joint1"]["effort"] == 1.5
    assert report["cases"]["undisturbed"]["joints"]["arm_joint1"]["effort"] == 0.5
    _limit_report({"disturbed": _limited_run(1500.0), "undisturbed": _limited_run(2000.0)}, limits, summary, qp=False)
    [warning] = summary["warnings"]
    assert summary["limits"]["controller"] == "closed-form"
    assert warning.startswith("the closed-form law broke the urdf limits (--controller qp keeps them): arm_joint1: "
                              "|tau| reached 1.5 x its effort limit")
    summary = {"warnings": []}
    _limit_report({"disturbed": _limited_run(500.0), "undisturbed": _limited_run(2000.0)}, limits, summary, qp=False)
    assert summary["warnings"] == []


def test_the_reported_limits_are_the_descriptions_changed_by_the_limit_flags(robot):
    """The limits a run reports against: the description's, every velocity limit scaled by
    ``--velocity-limit``, and every effort limit ``--torque-limit`` with the QP only (the closed-form law's
    torque limit clips the torques; the limits stay the description's); a scenario's per-joint torque limits
    replace those joints' effort limits."""
    from mm_pin.cli import _limits, build_parser
    from mm_pin.limits import limits_of

    urdf = limits_of(robot)

    def limits(*flags, table=None):
        args = build_parser().parse_args(["simulate", *flags])
        args.effort_table = table
        return _limits(args, robot)

    assert np.array_equal(limits("--torque-limit", "40").effort, urdf.effort)
    assert np.array_equal(limits("--controller", "qp", "--torque-limit", "40").effort, [40.0] * 4)
    scaled = limits("--velocity-limit", "0.5")
    assert np.array_equal(scaled.velocity, 0.5 * urdf.velocity) and np.array_equal(scaled.effort, urdf.effort)
    assert np.array_equal(limits().velocity, urdf.velocity) and limits().source == "urdf"
    table = limits(table={"arm_joint2": 12.5})
    assert table.effort[3] == 12.5 and np.array_equal(table.effort[:3], urdf.effort[:3])
    assert table.source == "urdf+torque_limit"
    assert limits("--limits", "none").source == "none" and not np.isfinite(limits("--limits", "none").effort).any()


@pytest.mark.parametrize("flag", [["--delay", "1"], ["--noise-q", "1e-3"], ["--noise-zeta", "1e-3"], ["--paper-D"]])
def test_an_ideal_plant_only_option_is_refused_on_the_mujoco_plant(tmp_path, capsys, flag):
    """Measurement delay and noise and the paper's D are options of the ideal plant's runs: with
    ``--plant mujoco`` each exits 2 naming it, before the run."""
    pytest.importorskip("mujoco")
    code = main(["simulate", "--plant", "mujoco", "--control-rate", "500", *flag, *TINY_RUN, "--out",
                 str(tmp_path / "o"), "--quiet"])
    assert code == 2
    assert f"mm-pin: error: {flag[0]} cannot be combined with --plant mujoco yet" in capsys.readouterr().err


#: A value other than the default for every ``mm-pin simulate`` flag a scenario file sets or cannot hold.
SCENARIO_FLAG_VALUES = {
    "robot": ["tiago"], "urdf": ["r.urdf"], "wheel_joints": ["a", "b"], "arm_joints": ["c", "d"], "end_frame": ["e"],
    "lock": ["j=1"], "reference_point": ["0.1", "0"], "xacro_arg": ["a:=1"], "package_dir": ["pkgs"],
    "wheel_radius": ["0.1"], "wheel_axis_tolerance": ["0.01"], "orientation": [], "param": ["mc=50"],
    "duration": ["2"], "kp": ["16"], "kv": ["8"], "force": ["5"], "window": ["0.5", "1"], "dt": ["0.02"],
    "method": ["Radau"], "rtol": ["1e-6"], "atol": ["1e-8"], "observer_gain": ["50"], "plant": ["mujoco"],
    "friction": ["0.5"], "timestep": ["0.001"], "control_rate": ["500"], "payload_mass": ["1"],
    "inertia_scale": ["2"], "controller": ["qp"], "singularity": ["damped"], "limits": ["none"],
    "velocity_limit": ["0.5"], "grip": ["0.8"], "torque_limit": ["30"], "delay": ["1"], "noise_q": ["1e-3"],
    "noise_zeta": ["1e-3"], "noise_seed": ["3"], "paper_D": [],
}


def test_every_flag_a_scenario_sets_is_refused_beside_it_naming_the_flag(tmp_path, capsys):
    """Beside ``--scenario``, each flag whose value the scenario file sets (or that the file cannot hold yet)
    exits 2 naming that flag, before the file is read; two flags are both named."""
    from mm_pin.cli import NOT_IN_SCENARIO, SCENARIO_FLAGS

    assert set(SCENARIO_FLAG_VALUES) == set(SCENARIO_FLAGS) | set(NOT_IN_SCENARIO)
    missing = str(tmp_path / "missing.toml")  # never read: the flags are refused first
    for name, values in SCENARIO_FLAG_VALUES.items():
        flag = f"--{name.replace('_', '-')}"
        assert main(["simulate", "--scenario", missing, flag, *values, "--out", str(tmp_path / "o")]) == 2, flag
        assert f"mm-pin: error: {flag} cannot be combined with --scenario: set it in the scenario file" in (
            capsys.readouterr().err), flag
    assert main(["simulate", "--scenario", missing, "--kp", "16", "--dt", "0.02", "--out", str(tmp_path / "o")]) == 2
    assert "--kp, --dt cannot be combined with --scenario: set them in the scenario file" in capsys.readouterr().err


def test_a_scenario_files_plant_and_per_joint_torque_limits_reach_the_run(monkeypatch, tmp_path):
    """``--scenario`` with ``[plant] kind = "mujoco"`` and its friction, time step and control rate hands those
    to the MuJoCo run; ``[limits] torque_limit`` as a table of joints gives those joints' effort limits to the
    limit-aware controller (the others keep the description's)."""
    pytest.importorskip("mujoco")
    import mm_pin.mujoco_plant as mp

    given = {}

    def record(robot, scenario, **kwargs):
        given.update(kwargs)
        raise _Recorded

    monkeypatch.setattr(mp, "simulation_one_mujoco", record)
    path = tmp_path / "case.toml"
    path.write_text('[robot]\npreset = "paper"\n[run]\nduration = 0.3\ndt = 0.05\n[push]\nwindow = [0.1, 0.2]\n'
                    '[plant]\nkind = "mujoco"\nfriction = 0.37\ntimestep = 0.001\ncontrol_rate = 500.0\n'
                    '[controller]\nkind = "qp"\n[limits]\ntorque_limit = {arm_joint2 = 12.5}\n')
    with pytest.raises(_Recorded):
        main(["simulate", "--scenario", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert (given["settings"].friction, given["settings"].timestep, given["control_rate"]) == (0.37, 0.001, 500.0)
    limits = given["controller_options"]["limits"]
    assert given["controller"] == "qp" and limits.effort[3] == 12.5 and limits.effort[2] == 1000.0
    assert given["controller_options"]["period"] == pytest.approx(1 / 500) and given["dt"] == 0.05


def test_the_replay_is_the_disturbed_case_on_the_robot_that_ran(monkeypatch, tmp_path):
    """The run's replay.html shows the disturbed case's table, on the robot of the run, and is listed in the
    manifest."""
    from mm_pin import replay

    given = {}

    def record(robot, table, path):
        given.update(robot=robot, table=table)
        path.write_text("<html></html>")
        return path

    monkeypatch.setattr(replay, "write_replay_html", record)
    runs = _tiny_runs()
    code, out = _simulate_with(monkeypatch, tmp_path, runs, "--no-figures")
    assert code == 0 and given["robot"].preset is None and given["robot"].total_mass() == pytest.approx(112.0)
    assert np.array_equal(given["table"]["w1"], runs["disturbed"].table()["w1"]) and given["table"]["w1"].any()
    assert "replay.html" in {f["name"] for f in json.loads((out / "manifest.json").read_text())["files"]}


def test_init_hands_its_description_options_to_the_detection_and_replaces_a_file_with_force(monkeypatch, tmp_path,
                                                                                             capsys):
    """``mm-pin init``: the URDF, xacro arguments and package folders reach the detection; an existing --out is
    replaced with --force (and kept without it), and the summary lines name the wheels, arm, end frame, locks
    and the file written."""
    from mm_pin import detect as detect_module
    from mm_pin.urdf import build_urdf

    given = {}

    def record(urdf, **kwargs):
        given.update(kwargs, urdf=urdf)
        raise _Recorded

    real = detect_module.detect
    monkeypatch.setattr(detect_module, "detect", record)
    with pytest.raises(_Recorded):
        main(["init", "--urdf", "r.xacro", "--xacro-arg", "arm:=ur5", "--package-dir", str(tmp_path), "--out",
              str(tmp_path / "new.toml")])
    assert given == {"urdf": "r.xacro", "xacro_args": {"arm": "ur5"}, "package_dirs": [str(tmp_path)]}
    with pytest.raises(_Recorded):
        main(["init", "--urdf", "r.urdf", "--out", str(tmp_path / "new.toml")])
    assert given["xacro_args"] is None and given["package_dirs"] is None
    monkeypatch.setattr(detect_module, "detect", real)
    urdf = tmp_path / "paper.urdf"
    urdf.write_text(build_urdf())
    case = tmp_path / "case.toml"
    case.write_text("an earlier file")
    assert main(["init", "--urdf", str(urdf), "--out", str(case)]) == 2
    assert case.read_text() == "an earlier file"
    capsys.readouterr()
    assert main(["init", "--urdf", str(urdf), "--out", str(case), "--force"]) == 0
    assert "[robot]" in case.read_text()
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "wheels (right, left): wheel_right_joint, wheel_left_joint"
    assert out[1] == "arm joints: arm_joint1, arm_joint2; end frame: end_point"
    assert out[2] == "locked: none" and out[3].startswith("start: ") and "cond(Phi) = " in out[3]
    assert out[-1] == f"wrote {case}; edit it, then: mm-pin simulate --scenario {case} --out results/"


def test_an_observer_gain_that_is_not_a_finite_positive_number_is_refused_before_any_case_runs(monkeypatch, tmp_path,
                                                                                               capsys):
    """``--observer-gain`` 0, negative, NaN or infinite exits 2 naming the flag and the value, before a run."""
    _no_run(monkeypatch)
    for bad, shown in (("0", "0.0"), ("-5", "-5.0"), ("nan", "nan"), ("inf", "inf")):
        assert main(["simulate", *TINY_RUN, "--observer-gain", bad, "--out", str(tmp_path / "o"), "--quiet"]) == 2
        assert f"mm-pin: error: --observer-gain must be a finite number > 0 [1/s], got {shown}" in (
            capsys.readouterr().err)
    assert _run_given(monkeypatch, tmp_path, "--observer-gain", "1e-3")["scenario"].observer_gain == 1e-3


def test_the_summary_keeps_what_loading_the_robot_assumed(monkeypatch, tmp_path):
    """summary.json's ``robot_notes`` are the robot's notes (what loading its description assumed: a radius
    from a bounding box, dropped inertias), in order."""
    from mm_pin import cli
    from mm_pin.model import MobileManipulator

    robot = MobileManipulator.paper()
    robot.notes = ["wheel radius from the bounding box of mesh wheel.stl", "dropped the inertia of link head"]
    monkeypatch.setattr(cli, "_robot", lambda args: robot)
    code, out = _simulate_with(monkeypatch, tmp_path, _tiny_runs(), "--no-figures", "--no-replay")
    assert code == 0 and json.loads((out / "summary.json").read_text())["robot_notes"] == robot.notes


def test_each_warning_of_the_summary_is_one_line_on_stderr_and_quiet_silences_only_the_progress(monkeypatch,
                                                                                                tmp_path, capsys):
    """Every warning summary.json holds is printed as one ``mm-pin: warning:`` line on stderr, ``--quiet`` or
    not; ``--quiet`` turns off the cases' progress (and the run's heading), not the table or the warnings."""
    from mm_pin import scenario as scenario_module

    real = scenario_module.summarize

    def with_warnings(results, scenario):
        summary = real(results, scenario)
        summary["warnings"] += ["the first thing", "the second thing"]
        return summary

    monkeypatch.setattr(scenario_module, "summarize", with_warnings)
    code, out = _simulate_with(monkeypatch, tmp_path, _tiny_runs(), "--no-figures", "--no-replay")
    captured = capsys.readouterr()
    assert code == 0 and "decoupling residual" in captured.out
    warnings = [line for line in captured.err.splitlines() if line.startswith("mm-pin: warning:")]
    assert warnings[-2:] == ["mm-pin: warning: the first thing", "mm-pin: warning: the second thing"]
    assert "Simulation I" not in captured.err
    assert _run_given(monkeypatch, tmp_path)["progress_factory"]("disturbed").enabled is False  # --quiet given
    loud = _run_given(monkeypatch, tmp_path, *TINY_RUN, quiet=False)
    assert loud["progress_factory"]("disturbed").enabled is True
    assert capsys.readouterr().err.startswith("Simulation I: 0.3 s, Kp=25, Kv=10, w=[100.0, 100.0, 100.0, 100.0] N "
                                              "for 0.1 < t < 0.2 s")


def test_any_payload_or_inertia_change_makes_the_plant_differ_from_the_controllers_model(monkeypatch, tmp_path):
    """A payload of any mass > 0 (a light one too) or an inertia scale other than 1 gives the run a plant that
    differs from the controller's model; neither given, the run gets no separate plant."""
    assert _run_given(monkeypatch, tmp_path, "--payload-mass", "0.25")["plant"].total_mass() == pytest.approx(112.25)
    assert _run_given(monkeypatch, tmp_path, "--inertia-scale", "0.5")["plant"].total_mass() == pytest.approx(56.0)
    assert "plant" not in _run_given(monkeypatch, tmp_path, "--payload-mass", "0", "--inertia-scale", "1")


def test_an_inertia_scale_scales_the_links_not_the_payload(monkeypatch, tmp_path):
    """With both given, the plant is the robot with its links scaled, carrying the payload's own mass: the
    paper's 112 kg scaled by 1.5 is 168 kg, plus 2 kg, not 1.5 * (112 + 2) = 171 kg."""
    plant = _run_given(monkeypatch, tmp_path, "--payload-mass", "2", "--inertia-scale", "1.5")["plant"]
    assert plant.total_mass() == pytest.approx(1.5 * 112.0 + 2.0, rel=1e-14)


def test_a_scenario_runs_stored_scenario_keeps_the_files_task_and_limits(tmp_path):
    """The scenario.toml of a ``--scenario`` run keeps what the file set beyond the flags: its (non-line) task
    and its limits (a limits file stored relative to the output folder, the torque and velocity bounds, the
    grip), so that reading it back gives the same task and limits as the file."""
    from mm_pin.cli import _write_scenario, build_parser
    from mm_pin.scenario_file import load_scenario, to_toml

    (tmp_path / "limits.toml").write_text("[arm_joint1]\neffort = 50.0\n")
    case = tmp_path / "case.toml"
    case.write_text('[robot]\npreset = "paper"\n[task]\nkind = "circle"\ncentre = [0.8, 0.2]\nradius = 0.3\n'
                    'angular_velocity = 0.4\n[limits]\nsource = "limits.toml"\ntorque_limit = 30.0\n'
                    'velocity_scale = 0.5\nfriction = 0.8\n')
    spec = load_scenario(case)
    robot = spec.build_robot()
    scenario = spec.scenario(robot)
    out = tmp_path / "out"
    out.mkdir()
    args = build_parser().parse_args(["simulate", "--scenario", str(case)])
    path, doc = _write_scenario(out, args, spec, robot, scenario)
    assert doc["task"]["kind"] == "circle"
    assert doc["limits"] == {"source": "../limits.toml", "torque_limit": 30.0, "velocity_scale": 0.5, "friction": 0.8}
    again = load_scenario(path)
    assert again.trajectory(robot, again.scenario(robot)) == spec.trajectory(robot, scenario)
    assert again.limits == spec.limits
    assert to_toml(again.complete(robot, scenario, relative_to=out)) == to_toml(doc)
