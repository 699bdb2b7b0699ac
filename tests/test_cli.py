"""The mm-pin command line."""

import json

import pytest

from mm_pin.cli import main
from mm_pin.results import COLUMNS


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
