"""Parameter sweeps: specs, the rows of run_case, the executors, the journal and resume, the table files, the CLI."""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import time
from pathlib import Path

import pytest
from conftest import HANG_LIMIT_S

from mm_pin import sweep
from mm_pin.errors import InputError
from mm_pin.simulate import SimulationResult

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
RUN_CASE = sweep.run_case

#: Six short measured-force cases (about 0.1 s each).
FAST = {"base": {"duration": 1.0, "window": [0.3, 0.6]},
        "grid": {"kp": [16.0, 25.0, 36.0], "force_scale": [0.5, 1.0]}}

#: One case of each kind an executor must carry the same way: measured force, observer, sampled control
#: with seeded noise and a torque limit, and a case that raises (a force of 3 components for a robot with 4).
MIXED = {
    "base": {"duration": 1.0, "window": [0.3, 0.6]},
    "grids": [
        {"name": "plain", "observer_gain": ["none", 100.0]},
        {"name": "sampled", "control_rate": [200.0], "noise_zeta": [1e-3], "noise_seed": [7], "torque_limit": [40.0]},
        {"name": "raises", "force": [[1.0, 2.0, 3.0]]},
    ],
}


def _without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "wall_time"} for row in rows]


class _Counting:
    """``run_case`` that records the case ids it runs and raises KeyboardInterrupt at call ``stop_at``."""

    def __init__(self, stop_at: int | None = None) -> None:
        self.ids: list[int] = []
        self.stop_at = stop_at

    def __call__(self, params, **kwargs):
        if self.stop_at is not None and len(self.ids) == self.stop_at:
            raise KeyboardInterrupt
        self.ids.append(params["case"])
        return RUN_CASE(params, **kwargs)


def test_pool_and_dask_cluster_give_identical_tables(tmp_path):
    """Serial, a local process pool and a Dask LocalCluster give the same table (all but wall_time)."""
    distributed = pytest.importorskip("dask.distributed")
    serial = sweep.run_sweep(MIXED, tmp_path / "serial", workers=1, progress=False)
    pool = sweep.run_sweep(MIXED, tmp_path / "pool", workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        dask_rows = sweep.run_sweep(MIXED, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False,
                                    connect_timeout=HANG_LIMIT_S)  # the scheduler is up: a loaded machine is slow
    assert [r["case"] for r in serial] == list(range(4))
    assert [r["status"] for r in serial] == ["completed", "completed", "completed", "error"]
    assert serial[2]["clipped_fraction"] > 0  # the sampled case did meet its torque limit
    assert _without_wall_time(pool) == _without_wall_time(serial)
    assert _without_wall_time(dask_rows) == _without_wall_time(serial)
    for name in ("pool", "dask"):  # and the files agree too
        assert _without_wall_time(sweep.read_table(tmp_path / name / "sweep.csv")) == _without_wall_time(serial)


def test_case_that_raises_becomes_an_error_row(tmp_path):
    """A case that raises is a row with status 'error' and the message; the other cases still run."""
    spec = {"base": {"duration": 1.0}, "grid": {"force": [[1.0, 2.0, 3.0], [50.0, 50.0, 50.0, 50.0]]}}
    rows = sweep.run_sweep(spec, tmp_path, workers=1, progress=False)
    assert [r["status"] for r in rows] == ["error", "completed"]
    assert "force" in rows[0]["message"] and "3 components" in rows[0]["message"]
    assert rows[0]["decoupling_residual"] is None and rows[1]["decoupling_residual"] < 1e-8
    journal = (tmp_path / sweep.JOURNAL_NAME).read_text().splitlines()
    assert len(journal) == 3  # the header and both rows: an error is a finished case, not a lost one


def test_interrupt_keeps_the_journal_and_resume_skips_finished_cases(tmp_path, monkeypatch):
    """Ctrl-C keeps the finished rows; running again computes only the others and gives the full table."""
    first = _Counting(stop_at=2)
    monkeypatch.setattr(sweep, "run_case", first)
    with pytest.raises(sweep.SweepInterrupted) as info:
        sweep.run_sweep(FAST, tmp_path, workers=1, progress=False)
    assert info.value.done == 2 and info.value.total == 6 and "resume" in str(info.value)
    assert first.ids == [0, 1]
    assert not (tmp_path / sweep.TABLE_NAME).exists()
    kept = [json.loads(line) for line in (tmp_path / sweep.JOURNAL_NAME).read_text().splitlines()[1:]]
    assert [r["case"] for r in kept] == [0, 1]

    second = _Counting()
    monkeypatch.setattr(sweep, "run_case", second)
    rows = sweep.run_sweep(FAST, tmp_path, workers=1, progress=False)
    assert second.ids == [2, 3, 4, 5]
    assert [r["wall_time"] for r in rows[:2]] == [r["wall_time"] for r in kept]  # not recomputed
    fresh = sweep.run_sweep(FAST, tmp_path / "fresh", workers=1, progress=False)
    assert _without_wall_time(rows) == _without_wall_time(fresh)


def test_truncated_journal_resumes_the_missing_rows(tmp_path, monkeypatch):
    """A journal cut after two rows (and in the middle of a third) resumes with exactly the missing cases."""
    full = sweep.run_sweep(FAST, tmp_path, workers=2, progress=False)
    path = tmp_path / sweep.JOURNAL_NAME
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:3]) + lines[3][: len(lines[3]) // 2])
    done_before = {json.loads(line)["case"] for line in lines[1:3]}
    counting = _Counting()
    monkeypatch.setattr(sweep, "run_case", counting)
    rows = sweep.run_sweep(FAST, tmp_path, workers=1, progress=False)
    assert sorted(counting.ids) == sorted(set(range(6)) - done_before)
    assert _without_wall_time(rows) == _without_wall_time(full)
    assert len(path.read_text().splitlines()) == 7 and path.read_text().endswith("\n")


def test_a_different_spec_in_the_same_folder_is_refused(tmp_path):
    """Resuming into a folder that holds another spec's journal is an InputError that says so."""
    sweep.run_sweep({"base": {"duration": 1.0}, "grid": {"kp": [25.0]}}, tmp_path, workers=1, progress=False)
    with pytest.raises(InputError, match="different spec"):
        sweep.run_sweep({"base": {"duration": 1.0}, "grid": {"kp": [30.0]}}, tmp_path, workers=1, progress=False)


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        pytest.param({"grid": {"kpp": [1.0]}}, ["'kpp'", "did you mean 'kp'", "known parameters", "noise_zeta"],
                     id="unknown-parameter"),
        pytest.param({"base": {"kp": 25.0}, "grid": {}}, ["[grid]", "empty"], id="empty-grid"),
        pytest.param({"grid": {"kp": []}}, ["'kp'", "empty list"], id="empty-list"),
        pytest.param({"base": {"control_rate": 1000.0}, "grid": {"noise_zeta": [1e-3, -1e-3]}},
                     ["'noise_zeta'", ">= 0"], id="negative-noise"),
        pytest.param({"grid": {"kp": ["fast"]}}, ["'kp'", "'fast'"], id="text-for-a-number"),
        pytest.param({"base": {"kv": True}, "grid": {"kp": [25.0]}}, ["[base]", "'kv'", "True"],
                     id="bool-for-a-number"),
        pytest.param({"grid": {"delay": [2]}}, ["'delay'", "control_rate"], id="delay-without-rate"),
        pytest.param({"grid": {"window": [[2.0, 1.0]]}}, ["'window'", "t1 must be < t2"], id="reversed-window"),
        pytest.param({"grid": {"window": [1.0, 2.0]}}, ["'window'", "list of lists"], id="vector-not-nested"),
        pytest.param({"grid": {"robot": ["r2d2"]}}, ["'r2d2'", "tiago"], id="unknown-robot"),
        pytest.param({"grid": {"controller": ["mpc"]}}, ["'controller' must be one of 'closed-form', 'qp'", "'mpc'"],
                     id="unknown-choice"),
        pytest.param({"grid": {"duration": [0.5, 2.0], "dt": [1.0]}},
                     ["[grid], case duration=0.5, dt=1.0:", "'dt'", "must not exceed 'duration'"],
                     id="case-named-by-its-values"),
        pytest.param({"grid": {"kp": 25.0}}, ["'kp'", "list of values"], id="grid-value-not-a-list"),
        pytest.param({"bse": {}, "grid": {"kp": [1.0]}}, ["'bse'", "base"], id="unknown-section"),
        pytest.param({"base": {"kp": 25.0}}, ["no cases"], id="no-cases"),
        pytest.param({"random": {"n": 0, "kp": [10, 50]}}, ["n ", ">= 1"], id="random-n-zero"),
        pytest.param({"random": {"n": 3, "kp": [50, 10]}}, ["'kp'", "low <= high"], id="random-reversed-range"),
        pytest.param({"random": {"n": 3, "robot": {"choices": ["paper"], "log": True}}},
                     ["[random]", "'robot'", "only 'choices'"], id="random-choices-with-more"),
        pytest.param({"random": {"n": 3, "robot": {"choices": []}}}, ["'robot'", "non-empty list"],
                     id="random-choices-empty"),
        pytest.param({"random": {"n": 3, "robot": {"choices": "paper"}}}, ["'robot'", "non-empty list"],
                     id="random-choices-text"),
        pytest.param({"random": {"n": 3, "robot": {"choices": ["paper", "r2d2"]}}}, ["[random]", "'r2d2'"],
                     id="random-choice-unknown"),
        pytest.param({"random": {"n": 3, "kp": {"low": 1.0}}}, ["'kp'", "a range is", "{'low': 1.0}"],
                     id="random-range-without-high"),
        pytest.param({"random": {"n": 3, "kp": {"low": 1.0, "high": 2.0, "step": 0.1}}}, ["'kp'", "a range is"],
                     id="random-range-extra-key"),
        pytest.param({"random": {"n": 3, "kp": {"low": 1.0, "high": 2.0, "log": "yes"}}},
                     ["'kp'", "log must be true or false"], id="random-log-not-a-bool"),
        pytest.param({"random": {"n": 3, "noise_seed": {"low": 1, "high": 9, "log": True}}},
                     ["'noise_seed'", "integer: no log range"], id="random-integer-log"),
        pytest.param({"random": {"n": 3, "noise_q": {"low": 0.0, "high": 1.0, "log": True}}},
                     ["'noise_q'", "log range needs low > 0"], id="random-log-from-zero"),
        pytest.param({"random": {"n": 3, "controller": ["qp", "closed-form"]}}, ["'controller'", "not a number"],
                     id="random-range-of-a-choice"),
        pytest.param({"random": {"n": 3, "kp": [-1.0, 5.0]}}, ["range bound", "'kp'", "-1.0"],
                     id="random-bound-out-of-range"),
        pytest.param({"random": {"n": 3, "torque_limit": [10.0, float("inf")]}}, ["'torque_limit'", "finite low"],
                     id="random-infinite-bound"),
        pytest.param({"random": {"n": 3, "kp": [1.0, 2.0, 3.0]}}, ["'kp'", "a range is"], id="random-three-values"),
        pytest.param({"random": {"n": 3, "kp": 5.0}}, ["'kp'", "a range is"], id="random-one-value"),
        pytest.param({"random": {"n": 3, "seed": -1, "kp": [1.0, 2.0]}}, ["seed", ">= 0", "-1"],
                     id="random-negative-seed"),
        pytest.param({"random": {"n": 3, "seed": True, "kp": [1.0, 2.0]}}, ["seed", "True"], id="random-bool-seed"),
        pytest.param({"random": {"n": 3, "seed": 1}}, ["[random]", "no parameter to draw"], id="random-nothing"),
        pytest.param({"random": {"n": 3, "kpp": [1.0, 2.0]}}, ["[random]", "'kpp'", "did you mean 'kp'"],
                     id="random-unknown-parameter"),
        pytest.param({"random": {"n": True, "kp": [1.0, 2.0]}}, ["n (the number of cases)", "True"],
                     id="random-n-bool"),
        pytest.param({"random": {"n": 2.0, "kp": [1.0, 2.0]}}, ["n (the number of cases)", "2.0"],
                     id="random-n-small-float"),
        pytest.param({"random": [1, 2]}, ["[random]", "must be a table"], id="random-not-a-table"),
        pytest.param({"grid": [{"kp": [1.0]}]}, ["[grid]", "must be a table", "[[grids]]"], id="grid-list"),
        pytest.param({"grids": []}, ["[[grids]]", "non-empty list"], id="grids-empty"),
        pytest.param({"grids": "kp"}, ["[[grids]]", "non-empty list"], id="grids-text"),
        pytest.param({"grids": [{"kp": [1.0]}, {"kv": [-1.0]}]}, ["[[grids]] #2", "'kv'"], id="grids-second-bad"),
        pytest.param({"grids": [{"name": "soft", "kv": [-1.0]}]}, ["[[grids]] #1 'soft'", "'kv'"],
                     id="grids-named-bad"),
        pytest.param({"grid": {"name": 3, "kp": [1.0]}}, ["[grid]", "name must be text"], id="grid-name-not-text"),
        pytest.param({"description": 3, "grid": {"kp": [1.0]}}, ["description must be text"],
                     id="description-not-text"),
        pytest.param({"base": [1.0], "grid": {"kp": [1.0]}}, ["[base] must be a table"], id="base-not-a-table"),
        pytest.param({"base": {"kpp": 1.0}, "grid": {"kp": [1.0]}}, ["[base]", "'kpp'"], id="base-unknown"),
        pytest.param({"kp": 1.0, "grid": {"kp": [1.0]}}, ["'kp'", "parameters go into [base]"],
                     id="parameter-at-the-top"),
        pytest.param({"base": {"control_rate": 100.0, "delay": float("inf")}, "grid": {"kp": [1.0]}},
                     ["[base]", "'delay'", "an integer >= 0", "inf"], id="infinite-integer"),
        pytest.param({"grid": {"noise_seed": [float("nan")]}}, ["'noise_seed'", "nan"], id="nan-integer"),
    ],
)
def test_bad_spec_is_an_input_error_naming_the_culprit(spec, words, tmp_path):
    """A bad spec is an InputError whose message names the offending parameter or section."""
    with pytest.raises(InputError) as info:
        sweep.run_sweep(spec, tmp_path, workers=1, progress=False)
    for word in words:
        assert word in str(info.value)
    assert not (tmp_path / sweep.JOURNAL_NAME).exists()  # nothing is started for a bad spec


def test_bad_toml_file_is_an_input_error(tmp_path):
    """A spec file that is not TOML, or is missing, is an InputError naming the file."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[base\nkp = 1\n")
    with pytest.raises(InputError, match="bad.toml"):
        sweep.load_spec(bad)
    with pytest.raises(InputError, match="missing.toml"):
        sweep.load_spec(tmp_path / "missing.toml")


def test_bad_scheduler_address_fails_fast(tmp_path, monkeypatch):
    """An unreachable scheduler is a SchedulerError after the connect timeout, which Dask's connection is
    given (so it is Dask, not a wall clock here, that bounds the wait); a malformed one at once."""
    pytest.importorskip("dask.distributed")
    import distributed.comm

    given = []

    def connect(*args, **kwargs):
        given.append(kwargs.get("timeout"))
        return real_connect(*args, **kwargs)

    real_connect = distributed.comm.connect
    monkeypatch.setattr(distributed.comm, "connect", connect)
    start = time.perf_counter()
    with pytest.raises(sweep.SchedulerError, match=r"127.0.0.1:1 within 2 s"):
        sweep.run_sweep(FAST, tmp_path, scheduler="tcp://127.0.0.1:1", progress=False, connect_timeout=2.0)
    assert given == [2.0]
    assert time.perf_counter() - start < HANG_LIMIT_S  # a hang guard only: minutes on any machine
    with pytest.raises(InputError, match="tcp://HOST:PORT"):
        sweep.run_sweep(FAST, tmp_path, scheduler="not an address", progress=False)
    with pytest.raises(InputError, match="not both"):
        sweep.run_sweep(FAST, tmp_path, scheduler="tcp://127.0.0.1:1", workers=2, progress=False)


def test_csv_has_the_columns_and_values_of_the_rows(tmp_path):
    """sweep.csv has the header COLUMNS and reads back to exactly the rows run_sweep returned."""
    rows = sweep.run_sweep(MIXED, tmp_path, workers=1, progress=False)
    with open(tmp_path / sweep.TABLE_NAME, newline="") as fh:
        table = list(csv.reader(fh))
    assert tuple(table[0]) == sweep.COLUMNS and len(table) == 1 + len(rows)
    assert all(len(line) == len(sweep.COLUMNS) for line in table)
    assert sweep.read_table(tmp_path / sweep.TABLE_NAME) == rows
    assert rows[3]["message"] and rows[3]["status"] == "error" and rows[0]["message"] == ""


def test_parquet_equals_csv(tmp_path):
    """With pyarrow, sweep.parquet holds the same table as sweep.csv, with typed columns."""
    pq = pytest.importorskip("pyarrow.parquet")
    rows = sweep.run_sweep(MIXED, tmp_path, workers=1, progress=False)
    assert sweep.read_table(tmp_path / "sweep.parquet") == sweep.read_table(tmp_path / sweep.TABLE_NAME) == rows
    schema = pq.read_schema(tmp_path / "sweep.parquet")
    assert schema.names == list(sweep.COLUMNS)
    assert str(schema.field("decoupling_residual").type) == "double" and str(schema.field("case").type) == "int64"


def test_example_specs_expand_as_documented():
    """robustness.toml varies each imperfection alone at three levels, measured and observed; sweep_small has 4."""
    small = sweep.load_spec(EXAMPLES / "sweep_small.toml")
    assert len(small) == 4
    spec = sweep.load_spec(EXAMPLES / "robustness.toml")
    assert len(spec) == 38
    nominal = spec.cases[0]
    levels = {"payload": {"payload_mass"}, "inertia": {"inertia_scale"}, "control_rate": {"control_rate"},
              "delay": {"control_rate", "delay"}, "noise": {"control_rate", "noise_zeta"},
              "torque_limit": {"torque_limit"}}
    for grid, varied in levels.items():
        cases = [c for c in spec.cases if c["grid"] == grid]
        assert len(cases) == 6
        for case in cases:
            changed = {k for k in sweep.PARAMETERS if case[k] != nominal[k]} - {"observer_gain"}
            assert changed == varied, (grid, changed)
        main = sorted(varied - {"control_rate"} or varied)[0]
        assert len({json.dumps(c[main]) for c in cases}) == 3
        assert sorted({c["observer_gain"] or 0.0 for c in cases}) == [0.0, 100.0]
    assert {c["robot"] for c in spec.cases} == {"paper"} and {c["duration"] for c in spec.cases} == {6.0}


def test_random_block_is_seeded_and_within_its_ranges():
    """[random] draws the same cases for the same seed, others for another, each within its range."""
    def spec(seed: int) -> dict:
        return {"base": {"duration": 1.0},
                "random": {"n": 20, "seed": seed, "kp": [10.0, 50.0], "delay": [0, 3], "control_rate": [500, 1000],
                           "observer_gain": {"low": 10.0, "high": 1000.0, "log": True},
                           "robot": {"choices": ["paper", "tiago"]}}}

    a, b, c = sweep.parse_spec(spec(1)), sweep.parse_spec(spec(1)), sweep.parse_spec(spec(2))
    assert a.cases == b.cases and a.digest == b.digest
    assert a.cases != c.cases and a.digest != c.digest
    assert all(10.0 <= x["kp"] <= 50.0 and 10.0 <= x["observer_gain"] <= 1000.0 for x in a.cases)
    assert all(isinstance(x["delay"], int) and 0 <= x["delay"] <= 3 for x in a.cases)
    assert {x["delay"] for x in a.cases} == {0, 1, 2, 3} and {x["robot"] for x in a.cases} == {"paper", "tiago"}
    assert [x["grid"] for x in a.cases] == ["random"] * 20


def test_undisturbed_twin_has_the_same_imperfections():
    """The undisturbed twin shares the plant, the noise seed and the limit: with no push both runs are identical."""
    base = {"duration": 1.0, "window": [0.3, 0.6], "control_rate": 200.0, "noise_zeta": 1e-2, "noise_seed": 3,
            "torque_limit": 30.0, "payload_mass": 1.0}
    quiet = sweep.run_case({**base, "force_scale": 0.0})
    pushed = sweep.run_case(base)
    assert quiet["status"] == pushed["status"] == "completed"
    assert quiet["decoupling_residual"] < 1e-12  # noise of another seed would move y by far more
    assert pushed["decoupling_residual"] > 1e-4  # (the push does, under these imperfections)
    assert quiet["clipped_fraction"] > 0 and quiet["applied_force"] == [0.0] * 4
    other_seed = sweep.run_case({**base, "noise_seed": 4})
    assert other_seed["rms_error"] != pushed["rms_error"]


def test_run_case_writes_both_results(tmp_path):
    """run_case(write_results=True) writes the disturbed and undisturbed result files, loadable, with the case."""
    row = sweep.run_case({"case": 3, "duration": 1.0, "window": [0.3, 0.6]}, write_results=True, out_dir=tmp_path)
    assert row["status"] == "completed"
    disturbed = SimulationResult.load(tmp_path / "cases" / "case_3_disturbed.csv")
    undisturbed = SimulationResult.load(tmp_path / "cases" / "case_3_undisturbed.csv")
    assert disturbed.decoupling_residual(undisturbed) == pytest.approx(row["decoupling_residual"], abs=1e-12)
    assert disturbed.metadata["sweep"]["case"] == 3 and undisturbed.metadata["case"] == "undisturbed"


def _cli_main(monkeypatch: pytest.MonkeyPatch, argv: list[str]) -> int:
    """``mm-pin`` itself, with ``sweep`` registered by :func:`mm_pin.sweep.add_cli` if cli.py does not yet."""
    from mm_pin import cli

    original = cli.build_parser

    def build() -> argparse.ArgumentParser:
        parser = original()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        if "sweep" not in sub.choices:
            sweep.add_cli(sub)
        return parser

    monkeypatch.setattr(cli, "build_parser", build)
    return cli.main(argv)


def test_cli_small_spec_exits_0_and_writes_the_table(tmp_path, monkeypatch, capsys):
    """mm-pin sweep examples/sweep_small.toml --workers 1 exits 0 and writes sweep.csv with four rows."""
    code = _cli_main(monkeypatch, ["sweep", str(EXAMPLES / "sweep_small.toml"), "--workers", "1", "--out",
                                   str(tmp_path), "--quiet"])
    assert code == 0
    rows = sweep.read_table(tmp_path / sweep.TABLE_NAME)
    assert [r["status"] for r in rows] == ["completed"] * 4
    assert "4 completed" in capsys.readouterr().out


def test_cli_bad_spec_exits_2(tmp_path, monkeypatch, capsys):
    """mm-pin sweep with a bad spec exits 2 with a one-line message naming the parameter."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[grid]\nnoise_zeta = [-1.0]\n")
    code = _cli_main(monkeypatch, ["sweep", str(bad), "--workers", "1", "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "noise_zeta" in err and "Traceback" not in err
    assert not (tmp_path / "out" / sweep.TABLE_NAME).exists()


def test_unguarded_script_gets_a_clear_pool_error(tmp_path):
    """A script that starts a pool sweep without the __main__ guard stops with ExecutorError saying so."""
    import subprocess
    import sys

    script = tmp_path / "unguarded.py"
    script.write_text("from mm_pin.sweep import run_sweep\n"
                      f"run_sweep({FAST!r}, {str(tmp_path / 'out')!r}, workers=2, progress=False)\n")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=HANG_LIMIT_S,
                          cwd=tmp_path)
    assert proc.returncode != 0
    assert "ExecutorError" in proc.stderr and "if __name__ == '__main__'" in proc.stderr
    assert "run again to resume" in proc.stderr
    assert not (tmp_path / "out" / sweep.TABLE_NAME).exists()


def test_a_qp_case_keeps_its_torque_limit():
    """A case with controller = 'qp' runs the limit-aware controller: its peak torque stays within the
    case's torque limit (which the QP keeps instead of clipping), and grip without it is refused."""
    from mm_pin.sweep import run_case

    row = run_case({"controller": "qp", "torque_limit": 30.0, "duration": 1.5})
    assert row["status"] == "completed", row["message"]
    assert row["peak_tau"] <= 30.0 * (1 + 1e-6)
    assert row["clipped_fraction"] == 0.0
    bad = run_case({"grip": 1.0, "duration": 0.5})
    assert bad["status"] == "error" and "controller = 'qp'" in bad["message"]
    wrong = run_case({"controller": "mpc", "duration": 0.5})
    assert wrong["status"] == "error" and "'closed-form', 'qp'" in wrong["message"]


class _DoneFuture:
    """A finished future holding its row."""

    status = "finished"

    def __init__(self, row: dict) -> None:
        self.row = row

    def done(self) -> bool:
        return True

    def result(self) -> dict:
        return self.row


class _InlineClient:
    """A stand-in for a ``dask.distributed.Client``: each submitted case runs at once, here, with the
    options it was submitted with (what a cluster's worker would receive)."""

    def __init__(self) -> None:
        self.options: list[dict] = []

    def scheduler_info(self) -> dict:
        return {"workers": {"tcp://w1": {"nthreads": 1}}}

    def submit(self, fn, params, *, pure, key, **options):
        self.options.append(options)
        return _DoneFuture(fn(params, **options))

    def cancel(self, futures) -> None:
        pass

    def close(self) -> None:
        pass


def test_a_sweep_on_a_scheduler_sends_the_cases_their_options(tmp_path, monkeypatch):
    """On a Dask scheduler each case gets the sweep's case options: ``write_results`` writes the case's two
    result files into the sweep's folder, as the serial and pool executors do."""
    client = _InlineClient()
    monkeypatch.setattr(sweep, "_connect", lambda scheduler, timeout: client)
    spec = {"base": {"duration": 0.3, "dt": 0.05, "window": [0.1, 0.2]}, "grid": {"kp": [16.0, 25.0]}}
    rows = sweep.run_sweep(spec, tmp_path, scheduler="tcp://127.0.0.1:8786", progress=False, write_results=True)
    assert [r["status"] for r in rows] == ["completed", "completed"]
    assert [o["write_results"] for o in client.options] == [True, True]
    for case in (0, 1):
        for kind in ("disturbed", "undisturbed"):
            assert SimulationResult.load(tmp_path / "cases" / f"case_{case}_{kind}.csv").status == "completed"


class _FakeRun:
    """A finished run as ``_simulate_case`` reads it: samples at t = 0, 0.25, ..., 1 s, errors ``e``."""

    def __init__(self, e, message: str = "", status: str = "completed") -> None:
        import numpy as np

        self.t = np.linspace(0.0, 1.0, 5)
        self.e = np.asarray(e, dtype=float)
        self.tau = np.ones((5, 4))
        self.status, self.message, self.stop_time = status, message, 1.0
        self.clipped_fraction = None

    def decoupling_residual(self, other) -> float:
        return 0.0


def _fake_runs(monkeypatch: pytest.MonkeyPatch, disturbed: _FakeRun, undisturbed: _FakeRun) -> dict:
    """The row of a one-second case whose two runs are ``disturbed`` and ``undisturbed``."""
    import mm_pin.simulate

    runs = iter((disturbed, undisturbed))
    monkeypatch.setattr(mm_pin.simulate, "simulate", lambda *args, **kwargs: next(runs))
    case = sweep.normalize_case({"duration": 1.0, "dt": 0.25, "window": [0.3, 0.6]})
    return sweep._simulate_case(case, None)


def test_a_rows_error_metrics_are_over_the_disturbed_runs_finite_samples(monkeypatch):
    """``rms_error`` is the RMS over the samples where the error is finite (a sample where the law was
    singular does not void it), and ``late_error`` the largest |e| over the run's second half."""
    e = [[0.8, 0.0], [0.6, 0.0], [0.4, 0.0], [0.2, 0.0], [float("nan"), 0.0]]  # t = 0, 0.25, ..., 1
    row = _fake_runs(monkeypatch, _FakeRun(e), _FakeRun(e))
    finite = [0.8, 0.6, 0.4, 0.2]
    expected_rms = (sum(x * x for x in finite) / (2 * len(finite))) ** 0.5
    assert row["rms_error"] == pytest.approx(expected_rms, rel=1e-9)
    assert row["late_error"] == pytest.approx(0.4) and row["peak_error"] == pytest.approx(0.8)


def test_a_rows_message_names_the_run_it_comes_from(monkeypatch):
    """A run's message in the row is prefixed with the run that gave it (``disturbed: ...``)."""
    zero = [[0.0, 0.0]] * 5
    row = _fake_runs(monkeypatch, _FakeRun(zero, "the law was singular at t=0.5 s", "singular"), _FakeRun(zero))
    assert row["message"] == "disturbed: the law was singular at t=0.5 s"
    assert row["status"] == "singular" and row["undisturbed_status"] == "completed"


def test_a_rows_wall_time_is_the_time_its_case_took():
    """``wall_time`` is the case's own duration: not negative and within the time the call took."""
    before = time.perf_counter()
    row = sweep.run_case({"kp": -1.0})  # refused before any run: an error row
    took = time.perf_counter() - before
    assert row["status"] == "error"
    assert 0.0 <= row["wall_time"] <= took


def test_a_urdf_scenarios_robot_column_is_its_files_name(tmp_path):
    """The ``robot`` column of a sweep on a URDF scenario is the URDF's file name, not a preset."""
    from mm_pin.scenario_file import parse_scenario

    spec = parse_scenario({"robot": {"urdf": "robots/arm.urdf", "arm_joints": ["a", "b"], "end_frame": "tool"}},
                          source=tmp_path / "case.toml")
    assert sweep.scenario_label(spec) == "arm.urdf"
    assert sweep.scenario_defaults(spec)["robot"] == "arm.urdf"


def test_the_parent_watch_without_pidfd_ends_the_worker_once_the_parent_is_gone(monkeypatch):
    """Where there is no pidfd, the worker's parent watch polls the parent and ends the worker when it is gone."""
    import os
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()  # a process number that no longer runs

    class Ended(Exception):
        pass

    def ended(code: int) -> None:
        raise Ended(code)

    monkeypatch.delattr(os, "pidfd_open", raising=False)
    monkeypatch.setattr(sweep, "PARENT_POLL_SECONDS", 0.0)
    monkeypatch.setattr(os, "_exit", ended)
    with pytest.raises(Ended):
        sweep._exit_with(child.pid)


def test_cases_are_numbered_grid_then_grids_then_random_with_the_last_parameter_fastest():
    """A spec's cases come in the documented order: [grid] (its cartesian product, the last parameter varying
    fastest), each [[grids]] table in turn, then [random]; they are numbered 0, 1, ... in that order, each is
    labelled by its block's name (grid, grids#N for an unnamed [[grids]] table, random) and carries [base]."""
    spec = sweep.parse_spec({
        "base": {"duration": 1.5, "kp": 25.0},
        "grid": {"kp": [16.0, 36.0], "kv": [8.0, 10.0, 12.0]},
        "grids": [{"kv": [9.0]}, {"name": "heavy", "payload_mass": [1.0, 2.0]}],
        "random": {"n": 2, "seed": 3, "kv": [5.0, 6.0]},
    })
    cases = spec.cases
    assert [c["case"] for c in cases] == list(range(11)) and len(spec) == 11
    assert [c["grid"] for c in cases] == ["grid"] * 6 + ["grids#1", "heavy", "heavy", "random", "random"]
    assert [(c["kp"], c["kv"]) for c in cases[:6]] == [(16.0, 8.0), (16.0, 10.0), (16.0, 12.0),
                                                       (36.0, 8.0), (36.0, 10.0), (36.0, 12.0)]
    assert cases[6]["kv"] == 9.0 and cases[6]["kp"] == 25.0  # [base] where a grid does not set the parameter
    assert [c["payload_mass"] for c in cases[7:9]] == [1.0, 2.0]
    assert all(5.0 <= c["kv"] <= 6.0 for c in cases[9:])
    assert {c["duration"] for c in cases} == {1.5}
    nominal = sweep.parse_spec({"grid": {"kp": [16.0]}}).cases[0]
    assert all(c["payload_mass"] == nominal["payload_mass"] for c in cases[:7] + cases[9:])  # not set: default


def test_a_grids_size_is_counted_from_its_lists_alone():
    """The case count of a grid is the product of its lists' lengths; its name and a single value are not
    lists and count once."""
    from mm_pin.sweep import _grid_size

    assert _grid_size({"kp": [1.0, 2.0, 3.0], "kv": [1.0, 2.0], "name": "abcdef"}, "here") == 6
    assert _grid_size({"kp": [1.0], "duration": 2.0}, "here") == 1
    assert len(sweep.parse_spec({"grid": {"kp": [16.0, 25.0], "kv": [1.0, 2.0, 3.0], "name": "xy"}})) == 6


class _RecordedRun:
    """A finished run as ``_simulate_case`` reads it, with the torques, clipping and residual chosen by the test."""

    def __init__(self, status: str = "completed", message: str = "", tau=None, clipped=None, residual=0.0,
                 stop_time: float = 1.0) -> None:
        import numpy as np

        self.t = np.linspace(0.0, 1.0, 5)
        self.e = np.zeros((5, 2))
        self.tau = np.zeros((5, 4)) if tau is None else np.asarray(tau, dtype=float)
        self.status, self.message, self.stop_time = status, message, stop_time
        self.clipped_fraction = clipped
        self.residual, self.compared, self.saved = residual, [], []

    def decoupling_residual(self, other) -> float:
        self.compared.append(other)
        return self.residual

    def save_csv(self, path) -> None:
        self.saved.append(Path(path))


class _Recorder:
    """Stands for ``make_controller`` and ``simulate``: records what each receives and returns ``runs`` in turn."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, *runs: _RecordedRun) -> None:
        import mm_pin.qp
        import mm_pin.simulate

        self.controllers: list[tuple] = []
        self.simulations: list[tuple] = []
        self.runs = iter(runs)
        monkeypatch.setattr(mm_pin.qp, "make_controller", self.make_controller)
        monkeypatch.setattr(mm_pin.simulate, "simulate", self.simulate)

    def make_controller(self, kind, robot, task, **options):
        self.controllers.append((kind, robot, task, options))
        return f"controller {len(self.controllers)}"

    def simulate(self, plant, controller, **options):
        self.simulations.append((plant, controller, options))
        return next(self.runs)


def test_every_parameter_of_a_case_reaches_its_two_runs_and_every_result_its_row(monkeypatch, tmp_path):
    """``_simulate_case`` builds both runs from every parameter of the case: the law (kind, model, task line,
    gains, observer gain), the plant (payload at its offset, scaled inertias), the push (force times
    force_scale, window) on the disturbed run only, the run options (start, duration, dt, control rate,
    delay, torque limit, the noise with one seed for both runs) and the metadata; and the row takes the
    disturbed run's status, stop time, peak |tau|, largest clipped fraction, its residual against the
    undisturbed run, both statuses and each run's message under its name; the result files are named
    after the case."""
    import numpy as np

    from mm_pin.disturbance import Pulse
    from mm_pin.imperfections import MeasurementNoise
    from mm_pin.observer import MomentumObserver
    from mm_pin.scenario import scenario_for
    from mm_pin.trajectory import Line

    tau = np.zeros((5, 4))
    tau[2, 1], tau[3, 3] = -7.5, 6.0  # the peak is of the magnitude
    disturbed = _RecordedRun("singular", "the law was singular", tau=tau, clipped=np.array([0.1, 0.3, 0.2, 0.0]),
                             residual=0.125, stop_time=0.75)
    undisturbed = _RecordedRun("completed", "")
    record = _Recorder(monkeypatch, disturbed, undisturbed)
    case = sweep.normalize_case({
        "case": 7, "grid": "g", "robot": "paper", "kp": 30.0, "kv": 12.0, "force_scale": 0.5,
        "force": [10.0, 20.0, 30.0, 40.0], "window": [0.2, 0.4], "duration": 0.8, "dt": 0.02,
        "observer_gain": 50.0, "control_rate": 100.0, "delay": 2, "noise_q": 1e-3, "noise_zeta": 2e-3,
        "noise_seed": 5, "torque_limit": 40.0, "payload_mass": 0.5, "payload_offset": [0.1, 0.0, 0.05],
        "inertia_scale": 0.8,
    })
    row = sweep._simulate_case(case, tmp_path)

    nominal = sweep._nominal_robot("paper")
    scenario = scenario_for(nominal)
    assert len(record.controllers) == len(record.simulations) == 2
    for (kind, robot, task, options), (plant, controller, run), name, n in zip(
            record.controllers, record.simulations, ("disturbed", "undisturbed"), (1, 2), strict=True):
        assert kind == "closed-form" and robot is nominal  # the law's model is the nominal robot
        assert isinstance(task, Line)
        assert tuple(task.start) == tuple(scenario.line_start) and tuple(task.velocity) == tuple(scenario.line_velocity)
        assert set(options) == {"kp", "kv", "disturbance_estimate"}
        assert options["kp"] == 30.0 and options["kv"] == 12.0
        assert isinstance(options["disturbance_estimate"], MomentumObserver)
        assert float(options["disturbance_estimate"].gain) == 50.0 and options["disturbance_estimate"].robot is nominal
        assert controller == f"controller {n}"
        assert plant is not nominal
        changes = plant.source["modified"]  # the plant carries the payload and has its inertias scaled
        assert {"payload_mass": 0.5, "payload_offset": [0.1, 0.0, 0.05]} in changes
        assert any(change.get("inertia_scale") == 0.8 for change in changes)
        # the links are scaled, the payload is not: 0.5 kg stays 0.5 kg
        assert plant.total_mass() == pytest.approx(0.8 * nominal.total_mass() + 0.5, rel=1e-14)
        assert set(run) == {"initial_coordinates", "duration", "dt", "control_rate", "delay", "torque_limit",
                            "noise", "disturbance", "metadata"}
        assert tuple(run["initial_coordinates"]) == tuple(scenario.initial_coordinates)
        assert (run["duration"], run["dt"], run["control_rate"], run["delay"], run["torque_limit"]) == (
            0.8, 0.02, 100.0, 2, 40.0)
        noise = run["noise"]
        assert isinstance(noise, MeasurementNoise)
        assert (noise.q_std, noise.zeta_std, noise.seed) == (1e-3, 2e-3, 5)
        assert run["metadata"] == {"case": name, "sweep": case}
    first, second = (run for _, _, run in record.simulations)
    assert first["noise"] is not second["noise"]  # a fresh generator each: both runs see the same noise
    assert first["disturbance"] == Pulse((5.0, 10.0, 15.0, 20.0), 0.2, 0.4) and second["disturbance"] is None
    assert disturbed.compared == [undisturbed]
    assert disturbed.saved == [tmp_path / "case_7_disturbed.csv"]
    assert undisturbed.saved == [tmp_path / "case_7_undisturbed.csv"]
    assert row == {"applied_force": [5.0, 10.0, 15.0, 20.0], "status": "singular", "undisturbed_status": "completed",
                   "stop_time": 0.75, "decoupling_residual": 0.125, "rms_error": 0.0, "peak_error": 0.0,
                   "late_error": 0.0, "peak_tau": 7.5, "clipped_fraction": 0.3,
                   "message": "disturbed: the law was singular"}


def test_a_continuous_case_passes_no_option_it_does_not_set(monkeypatch):
    """A case with the defaults runs the robot's own scenario push (times force_scale) with no control rate,
    delay, noise, torque limit or observer: the runs get only the start, duration and dt; a run without
    clipping counts 0; a case without an id writes its files as case_x; both runs' messages are kept."""
    from mm_pin.scenario import scenario_for

    record = _Recorder(monkeypatch, _RecordedRun(message="a"), _RecordedRun(message="b"))
    case = sweep.normalize_case({"force_scale": 2.0})
    row = sweep._simulate_case(case, None)
    nominal = sweep._nominal_robot("paper")
    for _, robot, _, options in record.controllers:
        assert robot is nominal and options == {"kp": 25.0, "kv": 10.0, "disturbance_estimate": None}
    for plant, _, run in record.simulations:
        assert plant is nominal  # no payload, no scaling: the plant is the model
        assert set(run) == {"initial_coordinates", "duration", "dt", "disturbance", "metadata"}
        assert (run["duration"], run["dt"]) == (6.0, 0.01)
    push = record.simulations[0][2]["disturbance"]
    assert push.force == tuple(2.0 * f for f in scenario_for(nominal).force) and (push.start, push.stop) == (1.0, 2.0)
    assert row["applied_force"] == [2.0 * f for f in scenario_for(nominal).force]
    assert row["clipped_fraction"] == 0.0 and row["message"] == "disturbed: a; undisturbed: b"

    first, second = _RecordedRun(), _RecordedRun()
    _Recorder(monkeypatch, first, second)
    sweep._simulate_case({**case, "case": None}, Path("out"))
    assert first.saved == [Path("out") / "case_x_disturbed.csv"]
    assert second.saved == [Path("out") / "case_x_undisturbed.csv"]


def test_a_qp_case_gives_the_limit_aware_law_its_limits_grip_and_period(monkeypatch):
    """With controller = 'qp' the law is the limit-aware one with the robot's URDF limits, the case's torque
    limit as their effort, the case's grip bound and the control period 1 / control_rate; the torque limit is
    then the QP's, not a clipping of the run. Noise on zeta alone is noise."""
    import numpy as np

    from mm_pin.limits import GripBound, limits_of

    record = _Recorder(monkeypatch, _RecordedRun(), _RecordedRun())
    case = sweep.normalize_case({"controller": "qp", "torque_limit": 30.0, "grip": 0.8, "control_rate": 50.0,
                                 "noise_zeta": 1e-3})
    sweep._simulate_case(case, None)
    nominal = sweep._nominal_robot("paper")
    for kind, robot, _, options in record.controllers:
        assert kind == "qp" and robot is nominal
        assert set(options) == {"kp", "kv", "disturbance_estimate", "limits", "grip", "period"}
        assert options["period"] == pytest.approx(0.02, rel=1e-12)
        assert options["grip"] == GripBound(0.8)
        urdf = limits_of(nominal)
        assert np.array_equal(options["limits"].effort, np.full_like(urdf.effort, 30.0))
        assert np.array_equal(options["limits"].velocity, urdf.velocity)
    for _, _, run in record.simulations:
        assert "torque_limit" not in run and run["control_rate"] == 50.0
        assert (run["noise"].q_std, run["noise"].zeta_std, run["noise"].seed) == (0.0, 1e-3, 0)
    record = _Recorder(monkeypatch, _RecordedRun(), _RecordedRun())
    sweep._simulate_case(sweep.normalize_case({"controller": "qp"}), None)
    options = record.controllers[0][3]
    assert options["grip"] is None and "period" not in options
    assert np.array_equal(options["limits"].effort, limits_of(nominal).effort)  # no torque limit: the URDF's


def test_an_interrupted_run_interrupts_the_case(monkeypatch):
    """A run that ends 'interrupted' (Ctrl-C inside the simulation) raises KeyboardInterrupt: the case has no row."""
    for runs in ((_RecordedRun("interrupted"), _RecordedRun()), (_RecordedRun(), _RecordedRun("interrupted"))):
        _Recorder(monkeypatch, *runs)
        with pytest.raises(KeyboardInterrupt):
            sweep._simulate_case(sweep.normalize_case({}), None)


def test_a_run_without_a_finite_error_sample_has_no_error_metrics(monkeypatch):
    """A disturbed run whose every error sample is NaN (singular from the start) has no RMS, peak or late
    error: the row leaves them missing rather than NaN."""
    nan = float("nan")
    row = _fake_runs(monkeypatch, _FakeRun([[nan, 0.0]] * 5, "singular at t=0", "singular"), _FakeRun([[0.0, 0.0]] * 5))
    assert row["rms_error"] is None  # no sample whose every output is finite
    assert row["peak_error"] == row["late_error"] == 0.0  # the finite entries count for the peaks
    row = _fake_runs(monkeypatch, _FakeRun([[nan, nan]] * 5, "singular at t=0", "singular"), _FakeRun([[0.0, 0.0]] * 5))
    assert row["rms_error"] is None and row["peak_error"] is None and row["late_error"] is None


def _table_row(case: int, status: str, **values) -> dict:
    """A full row of the table, every column set, with ``values`` replacing the defaults."""
    row = {
        "case": case, "grid": "grid", "robot": "paper", "kp": 25.0, "kv": 10.0, "force_scale": 1.0, "force": None,
        "window": [1.0, 2.0], "duration": 6.0, "dt": 0.01, "observer_gain": None, "control_rate": None, "delay": 0,
        "noise_q": 0.0, "noise_zeta": 0.0, "noise_seed": 0, "torque_limit": None, "controller": "closed-form",
        "grip": None, "payload_mass": 0.0, "payload_offset": [0.0, 0.0, 0.0], "inertia_scale": 1.0,
        "applied_force": [100.0, 100.0, 100.0, 100.0], "status": status, "undisturbed_status": "completed",
        "stop_time": 6.0, "decoupling_residual": 1e-12, "rms_error": 0.1, "peak_error": 0.2, "late_error": 0.05,
        "peak_tau": 40.0, "clipped_fraction": 0.0, "wall_time": 0.5, "message": "",
    }
    assert set(values) <= set(row)
    return {**row, **values}


#: Rows that hold every kind of value a column can: each status, missing metrics and options (None), a
#: torque limit as one number and as a list (with inf), negative and tiny floats, integers, text with the
#: characters CSV quotes (comma, quote, newline) and non-ASCII text.
TABLE_ROWS = [
    _table_row(0, "completed", grid="payload", observer_gain=100.0, control_rate=500.0, delay=3, noise_seed=7,
               torque_limit=40.0, force=[-10.0, 0.5, 1e-300, 3.0], payload_offset=[0.1, -0.2, 0.3],
               rms_error=0.1 + 0.2, decoupling_residual=4.2e-15),
    _table_row(1, "singular", torque_limit=[float("inf"), 30.0, 20.0, 10.0], controller="qp", grip=0.8,
               decoupling_residual=None, rms_error=None, message='disturbed: singular at t=0.5 s, "P" drops rank'),
    _table_row(2, "solver_failed", undisturbed_status="solver_failed", stop_time=0.25, clipped_fraction=0.125,
               torque_limit=float("inf"),
               message="line one\nline two; µ = 0.8, Δt ≤ 1 ms"),
    _table_row(3, "error", grid="raises", undisturbed_status="", applied_force=None, stop_time=None,
               decoupling_residual=None, rms_error=None, peak_error=None, late_error=None, peak_tau=None,
               clipped_fraction=None, message="InputError: parameter 'force' has 3 components"),
]


def _assert_same_typed_rows(got: list[dict], expected: list[dict]) -> None:
    """Equal values of the same Python types (1 == 1.0 == True, so equality alone would not tell them apart)."""
    assert got == expected
    for a, b in zip(got, expected, strict=True):
        assert list(a) == list(sweep.COLUMNS)
        for column in sweep.COLUMNS:
            assert type(a[column]) is type(b[column]), (column, a[column], b[column])
            if isinstance(b[column], list):
                assert [type(x) for x in a[column]] == [type(x) for x in b[column]], column


def test_a_table_reads_back_every_column_kind_and_status_from_csv_and_parquet(tmp_path):
    """write_table then read_table gives back every row exactly, from sweep.csv and from sweep.parquet: each
    status, each column kind (int, float, text, JSON lists and numbers) with its type, a missing value as None
    (and missing text as ''), floats to the last digit, text with commas, quotes, newlines and non-ASCII."""
    written = sweep.write_table(TABLE_ROWS, tmp_path)
    csv_path, parquet_path = tmp_path / sweep.TABLE_NAME, tmp_path / "sweep.parquet"
    assert written[0] == csv_path
    _assert_same_typed_rows(sweep.read_table(csv_path), TABLE_ROWS)
    if len(written) > 1:  # pyarrow installed
        import pyarrow.parquet as pq

        assert written == [csv_path, parquet_path]
        _assert_same_typed_rows(sweep.read_table(parquet_path), TABLE_ROWS)
        stored = pq.read_table(parquet_path).to_pydict()  # as another program reads it
        assert stored["force"][1] is None and stored["force"][0] == "[-10.0, 0.5, 1e-300, 3.0]"  # missing: null
        assert stored["decoupling_residual"][1] is None and stored["delay"] == [3, 0, 0, 0]
        assert stored["message"][0] == "" and stored["undisturbed_status"][3] == ""  # text: never null
        sweep.write_table([_table_row(0, "error", message=None, undisturbed_status=None)], tmp_path / "none")
        stored = pq.read_table(tmp_path / "none" / "sweep.parquet").to_pydict()
        assert stored["message"] == stored["undisturbed_status"] == [""]
        import pyarrow as pa  # a Parquet file written elsewhere, its text missing: read as empty text

        table = pq.read_table(parquet_path)
        table = table.set_column(table.column_names.index("message"), "message", pa.nulls(len(TABLE_ROWS), pa.string()))
        pq.write_table(table, str(tmp_path / "nulls.parquet"))
        assert [r["message"] for r in sweep.read_table(tmp_path / "nulls.parquet")] == [""] * len(TABLE_ROWS)


def test_the_csv_holds_missing_values_as_empty_cells_and_lists_as_json(tmp_path):
    """In sweep.csv a missing value is an empty cell, a list or a JSON column's number is JSON text, a float
    is written to round-trip, and the text is UTF-8."""
    sweep.write_table(TABLE_ROWS[:2], tmp_path)
    raw = (tmp_path / sweep.TABLE_NAME).read_bytes()
    lines = list(csv.reader(raw.decode("utf-8").splitlines()))
    assert lines[0] == list(sweep.COLUMNS)
    first, second = (dict(zip(sweep.COLUMNS, line, strict=True)) for line in lines[1:])
    assert first["force"] == "[-10.0, 0.5, 1e-300, 3.0]" and first["torque_limit"] == "40.0"
    assert second["torque_limit"] == "[Infinity, 30.0, 20.0, 10.0]"
    assert first["grip"] == "" and second["decoupling_residual"] == "" and first["message"] == ""
    assert first["case"] == "0" and first["delay"] == "3" and second["stop_time"] == "6.0"
    assert first["kp"] == "25.0" and first["window"] == "[1.0, 2.0]"
    assert float(first["rms_error"]) == 0.1 + 0.2 and float(first["decoupling_residual"]) == 4.2e-15


def test_a_file_that_is_not_a_sweep_table_is_a_result_file_error(tmp_path):
    """read_table refuses, with a ResultFileError naming the file (and the row), a missing file, one that is
    not UTF-8, an empty one, another header, a row with too few values and a cell that is not of its
    column's type; and a Parquet file that is not one, or has other columns."""
    from mm_pin.errors import ResultFileError

    sweep.write_table(TABLE_ROWS[:1], tmp_path)
    good = (tmp_path / sweep.TABLE_NAME).read_text(encoding="utf-8")
    header, row = good.splitlines()[0], good.splitlines()[1]
    assert row.startswith("0,")  # the case id comes first
    cases = {
        "empty.csv": ("", "the header is not"),
        "other.csv": ("a,b\n1,2\n", "the header is not"),
        "swapped.csv": (good.replace("kp,kv", "kv,kp", 1), "the header is not"),  # as many columns, in another order
        "short.csv": (f"{header}\n{row}\n1,2\n", "row 3 has 2 values"),
        "number.csv": (f"{header}\n{row.replace('25.0', 'fast', 1)}\n", "row 2"),  # kp
        "integer.csv": (f"{header}\n0.5{row[1:]}\n", "row 2"),  # the case id
    }
    for name, (text, words) in cases.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
        with pytest.raises(ResultFileError) as info:
            sweep.read_table(tmp_path / name)
        assert name in str(info.value) and words in str(info.value), (name, str(info.value))
    with pytest.raises(ResultFileError, match="missing.csv"):
        sweep.read_table(tmp_path / "missing.csv")
    (tmp_path / "latin.csv").write_bytes(good.encode("utf-8") + "é\n".encode("latin-1"))
    with pytest.raises(ResultFileError, match="latin.csv is not UTF-8"):
        sweep.read_table(tmp_path / "latin.csv")
    pytest.importorskip("pyarrow")
    (tmp_path / "garbage.parquet").write_bytes(b"not a parquet file")
    with pytest.raises(ResultFileError, match="garbage.parquet"):
        sweep.read_table(tmp_path / "garbage.parquet")
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"case": [0]}), str(tmp_path / "other.parquet"))
    with pytest.raises(ResultFileError, match="other.parquet: columns"):
        sweep.read_table(tmp_path / "other.parquet")
    table = pq.read_table(str(tmp_path / "sweep.parquet"))
    pq.write_table(table.select(list(reversed(sweep.COLUMNS))), str(tmp_path / "reversed.parquet"))
    with pytest.raises(ResultFileError, match="reversed.parquet: columns"):
        sweep.read_table(tmp_path / "reversed.parquet")


def test_the_table_is_utf8_whatever_the_locale(tmp_path):
    """sweep.csv is UTF-8 text also where the locale's encoding is not (a C/POSIX locale without UTF-8 mode,
    as on many servers and containers): non-ASCII text in a row (a message, a block's name) is written,
    and read back, as it was."""
    import subprocess
    import sys

    rows = [_table_row(0, "error", grid="charge µ", message="InputError: Δt ≤ 1 ms")]
    script = ("import json, sys\nfrom mm_pin import sweep\n"
              "sweep.write_table(json.loads(sys.argv[1]), sys.argv[2])\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LC_", "LANG", "PYTHONUTF8", "PYTHONIOENCODING"))}
    env.update(LC_ALL="C", LANG="C", PYTHONUTF8="0", PYTHONCOERCECLOCALE="0")  # the locale's encoding: ASCII
    proc = subprocess.run([sys.executable, "-c", script, json.dumps(rows), str(tmp_path)], capture_output=True,
                          text=True, env=env, timeout=HANG_LIMIT_S)
    assert proc.returncode == 0, proc.stderr
    assert sweep.read_table(tmp_path / sweep.TABLE_NAME) == rows


def test_a_random_range_draws_uniformly_unless_it_is_log_uniform():
    """A ``{low, high}`` table without ``log`` draws what the list form ``[low, high]`` draws (uniform, the same
    values for the same seed); ``log = true`` draws log-uniformly: on [1, 10^4] half the draws fall below 100,
    where a uniform draw puts 1 %. Integer ranges include both ends in either form."""
    def cases(entry, n: int = 400, name: str = "observer_gain") -> list:
        return [c[name] for c in sweep.parse_spec({"random": {"n": n, "seed": 11, name: entry}}).cases]

    listed = cases([1.0, 1e4])
    assert cases({"low": 1.0, "high": 1e4}) == listed == cases({"low": 1.0, "high": 1e4, "log": False})
    assert all(1.0 <= x <= 1e4 for x in listed)
    below = sum(x < 100.0 for x in listed) / len(listed)
    assert below < 0.05  # uniform: P = 99 / 9999; 0.05 is eight standard deviations of 400 draws away
    logged = cases({"low": 1.0, "high": 1e4, "log": True})
    assert all(1.0 <= x <= 1e4 for x in logged)
    below = sum(x < 100.0 for x in logged) / len(logged)
    assert 0.4 < below < 0.6  # log-uniform: P = 1/2; the bounds are four standard deviations of 400 draws
    integers = cases({"low": 1, "high": 3}, n=60, name="noise_seed")
    assert integers == cases([1, 3], n=60, name="noise_seed") and set(integers) == {1, 2, 3}
    assert set(cases({"choices": [10.0, 20.0, 30.0]}, n=60)) == {10.0, 20.0, 30.0}
    assert all(10.0 <= x <= 50.0 for x in cases([10.0, 50.0], n=20, name="torque_limit"))  # a limit is a number
    assert cases([5.0, 5.0], n=3) == [5.0] * 3  # a range of one point
    assert cases({"low": 5.0, "high": 5.0, "log": True}, n=3) == pytest.approx([5.0] * 3, rel=1e-12)  # exp(log 5)


def test_every_choice_of_a_random_block_is_checked_even_one_never_drawn():
    """A {choices = [...]} entry is refused for a bad value among its choices, before anything is drawn: with
    seed 1 the one case draws the first choice, and the second is still refused."""
    with pytest.raises(InputError, match=r"\[random\]: parameter 'kp' must be a finite number > 0.*-1\.0"):
        sweep.parse_spec({"random": {"n": 1, "seed": 1, "kp": {"choices": [25.0, -1.0]}}})
    assert [c["kp"] for c in sweep.parse_spec({"random": {"n": 1, "seed": 1, "kp": {"choices": [25.0, 30.0]}}}).cases
            ] == [25.0]  # (the case draws the first choice)


def test_a_random_block_draws_each_parameter_within_its_own_range_and_keeps_base():
    """Each parameter of a [random] block is drawn from its own range (not another's), [base] fixes the others,
    and a block's name labels its cases."""
    spec = sweep.parse_spec({"base": {"duration": 1.0, "control_rate": 100.0},
                             "random": {"n": 30, "seed": 2, "name": "draws", "kp": [1.0, 2.0], "kv": [50.0, 60.0],
                                        "noise_seed": [5, 9]}})
    assert len(spec) == 30 and {c["grid"] for c in spec.cases} == {"draws"}
    assert all(1.0 <= c["kp"] <= 2.0 and 50.0 <= c["kv"] <= 60.0 and 5 <= c["noise_seed"] <= 9 for c in spec.cases)
    assert {c["duration"] for c in spec.cases} == {1.0} and {c["control_rate"] for c in spec.cases} == {100.0}
    assert len({c["kp"] for c in spec.cases}) == 30  # a fresh draw for each case
    unseeded = sweep.parse_spec({"random": {"n": 3, "kp": [1.0, 2.0]}})
    assert unseeded.cases == sweep.parse_spec({"random": {"n": 3, "seed": 0, "kp": [1.0, 2.0]}}).cases  # seed 0


def test_a_random_blocks_draws_do_not_depend_on_the_order_of_its_parameters():
    """The same [random] block with its parameters written in another order draws the same cases (the spec's
    hash too): each parameter's values come from the seed alone, not from the order of the table's keys."""
    kp, kv, gain = [10.0, 50.0], [2.0, 20.0], {"low": 1.0, "high": 100.0, "log": True}
    one = sweep.parse_spec({"random": {"n": 5, "seed": 4, "kp": kp, "kv": kv, "observer_gain": gain}})
    other = sweep.parse_spec({"random": {"observer_gain": gain, "kv": kv, "seed": 4, "kp": kp, "n": 5}})
    assert one.cases == other.cases and one.digest == other.digest


def _instant_case(params, **kwargs) -> dict:
    """``run_case`` without the simulation: the case's row, completed (an error row for a kp of 13, a singular
    run for 14)."""
    row = {**sweep.normalize_case(params), "status": "completed", "undisturbed_status": "completed", "message": ""}
    if row["kp"] == 13.0:
        row.update(status="error", message="InputError: unlucky")
    if row["kp"] == 14.0:
        row.update(status="singular", message="disturbed: singular")
    return sweep._typed_row(row)


class _Executors:
    """Stands for the serial and pool executors: records which ran how many cases on how many workers, and
    runs them at once here (with :func:`_instant_case`; the pool's finish last case first, as a pool's may)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.calls: list[tuple[str, int, int]] = []
        monkeypatch.setattr(sweep, "run_case", _instant_case)
        monkeypatch.setattr(sweep, "_run_serial", self.serial)
        monkeypatch.setattr(sweep, "_run_pool", self.pool)

    def serial(self, todo, sink, case_kwargs) -> None:
        self.calls.append(("serial", len(todo), 1))
        for params in todo:
            sink(_instant_case(params, **case_kwargs), True)

    def pool(self, todo, sink, case_kwargs, workers) -> None:
        self.calls.append(("pool", len(todo), workers))
        for params in reversed(todo):
            sink(_instant_case(params, **case_kwargs), True)


def test_a_sweep_runs_on_one_local_process_per_cpu_and_never_more_than_its_cases(tmp_path, monkeypatch, capsys):
    """Without ``workers`` a sweep uses one local process per CPU, but no more processes than cases to run,
    and this process alone where the CPU count is unknown or one case is left; ``workers=1`` is serial."""
    import os

    executors = _Executors(monkeypatch)
    five = {"grid": {"kp": [10.0, 20.0, 30.0, 40.0, 50.0]}}
    two = {"grid": {"kp": [10.0, 20.0]}}
    monkeypatch.setattr(os, "cpu_count", lambda: 3)
    sweep.run_sweep(five, tmp_path / "a", progress=False)
    sweep.run_sweep(two, tmp_path / "b", progress=False)
    sweep.run_sweep(two, tmp_path / "c", workers=1, progress=False)
    sweep.run_sweep(two, tmp_path / "d", workers=4, progress=False)
    sweep.run_sweep({"grid": {"kp": [10.0]}}, tmp_path / "e", progress=False)
    monkeypatch.setattr(os, "cpu_count", lambda: None)
    sweep.run_sweep(two, tmp_path / "f", progress=False)
    assert executors.calls == [("pool", 5, 3), ("pool", 2, 2), ("serial", 2, 1), ("pool", 2, 2), ("serial", 1, 1),
                               ("serial", 2, 1)]
    executors.calls.clear()
    monkeypatch.setattr(os, "cpu_count", lambda: 3)
    rows = sweep.run_sweep(five, tmp_path / "a", progress=True)  # every case in the journal: nothing runs
    assert all(n == 0 for _, n, _ in executors.calls) and [r["case"] for r in rows] == list(range(5))
    assert f"sweep: 5 cases (5 already in {tmp_path / 'a' / sweep.JOURNAL_NAME}); 0 to run in this process" in (
        capsys.readouterr().err)


def test_a_sweep_reports_where_it_runs_its_progress_by_quarters_and_what_it_wrote(tmp_path, monkeypatch, capsys):
    """With progress on (stderr not a terminal) a sweep says how many cases it runs and where, one line at each
    quarter of the cases (with the errors so far), and what it wrote; resumed, it counts the finished cases."""
    _Executors(monkeypatch)
    spec = {"grid": {"kp": [10.0, 13.0, 14.0, 30.0, 40.0, 50.0, 60.0, 70.0]}}
    rows = sweep.run_sweep(spec, tmp_path, workers=1, progress=True)
    assert [r["status"] for r in rows] == ["completed", "error", "singular"] + ["completed"] * 5  # singular: no error
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "sweep: 8 cases; 8 to run in this process"
    marks = [line.rsplit(", ", 1) for line in lines[1:5]]  # (what, the elapsed time)
    assert [what for what, _ in marks] == ["sweep: 2/8 cases (25%), 1 error", "sweep: 4/8 cases (50%), 1 error",
                                           "sweep: 6/8 cases (75%), 1 error", "sweep: 8/8 cases (100%), 1 error"]
    assert all(elapsed.endswith(" s") and float(elapsed[:-2]) >= 0.0 for _, elapsed in marks)
    assert lines[5].startswith(f"sweep: 8 cases, 1 error; wrote {tmp_path / sweep.TABLE_NAME}")
    assert len(lines) == 6
    journal = tmp_path / sweep.JOURNAL_NAME
    kept = journal.read_text().splitlines()[:4]  # the header and three rows
    journal.write_text("\n".join(kept) + "\n")
    rows = sweep.run_sweep(spec, tmp_path, workers=2, progress=True)
    assert [r["case"] for r in rows] == list(range(8))  # in case order, however the pool finished them
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == f"sweep: 8 cases (3 already in {journal}); 5 to run on 2 local processes"
    assert [line.rsplit(", ", 1)[0] for line in lines[1:4]] == [  # the error row is the journal's, not run again
        "sweep: 4/8 cases (50%)", "sweep: 6/8 cases (75%)", "sweep: 8/8 cases (100%)"]
    sweep.run_sweep(spec, tmp_path / "quiet", workers=1, progress=False)
    assert capsys.readouterr().err == ""
    sweep.run_sweep({"grid": {"kp": [10.0, 20.0, 30.0, 40.0, 50.0]}}, tmp_path / "five", workers=1, progress=True)
    lines = capsys.readouterr().err.splitlines()  # a quarter of 5 cases is 2 cases (rounded up), half is 3...
    assert [line.rsplit(", ", 1)[0] for line in lines[1:5]] == [
        "sweep: 2/5 cases (40%)", "sweep: 3/5 cases (60%)", "sweep: 4/5 cases (80%)", "sweep: 5/5 cases (100%)"]


def test_the_sweep_bar_follows_the_terminals_width_as_it_changes(monkeypatch):
    """On a terminal the sweep's bar is drawn at the terminal's width of the moment: a terminal widened from 60 to
    100 columns while the sweep runs gets its last drawing wider than 60 columns, and no drawing is wider than the
    terminal was when it was drawn."""
    import io
    import sys

    pytest.importorskip("tqdm")

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

        def fileno(self) -> int:
            return 2

    width = {"columns": 60}
    monkeypatch.setattr(os, "get_terminal_size", lambda fd=None: os.terminal_size((width["columns"], 24)))
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    progress = sweep._Progress(4, 0, True)
    first = terminal.getvalue()
    width["columns"] = 100
    progress.update({"status": "completed"})
    progress.close()
    drawings = [d for d in terminal.getvalue().replace("\n", "\r").split("\r") if d.strip()]
    opening = [d for d in first.replace("\n", "\r").split("\r") if d.strip()]
    assert opening and all(len(d) <= 60 for d in opening)
    assert 60 < len(drawings[-1]) <= 100 and "1/4" in drawings[-1]


def test_a_resumed_sweeps_bar_starts_at_its_finished_cases_and_counts_the_errors(monkeypatch):
    """On a terminal the bar of a sweep resumed with 2 of its 5 cases done starts at 2/5, moves to 3/5 with the
    next case, and names the errors so far once a case failed."""
    import io
    import sys

    pytest.importorskip("tqdm")

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    progress = sweep._Progress(5, 2, True)
    assert "2/5" in terminal.getvalue() and "0/5" not in terminal.getvalue()
    progress.update({"status": "error"})
    progress.close()
    last = [d for d in terminal.getvalue().replace("\n", "\r").split("\r") if d.strip()][-1]
    assert "3/5" in last and "errors=1" in last


def test_each_sweep_progress_line_reaches_a_block_buffered_stderr_at_once(monkeypatch):
    """Off a terminal each quarter's progress line, and each line the sweep says, is written through to stderr when
    it is printed, even when stderr is a block-buffered stream (a log file): it is there before the next case
    finishes."""
    import io
    import sys

    class Log(io.RawIOBase):
        def __init__(self) -> None:
            self.data = b""

        def writable(self) -> bool:
            return True

        def write(self, b) -> int:
            self.data += bytes(b)
            return len(b)

    log = Log()
    monkeypatch.setattr(sys, "stderr", io.TextIOWrapper(io.BufferedWriter(log, buffer_size=1 << 16), encoding="utf-8"))
    progress = sweep._Progress(4, 0, True)
    seen = []
    for _ in range(4):
        progress.update({"status": "completed"})
        seen.append(log.data.decode().count("\n"))
    assert seen == [1, 2, 3, 4] and log.data.decode().startswith("sweep: 1/4 cases (25%), ")
    progress.say("sweep: a line said")
    assert log.data.decode().endswith("sweep: a line said\n")


def test_the_sweep_command_passes_its_options_and_summarises_the_statuses(tmp_path, monkeypatch, capsys):
    """``mm-pin sweep`` hands every option to run_sweep (the output folder defaulting to results/<spec name>),
    prints the count of each status and the table's path, and exits 0; with error rows it names the first
    five on stderr and exits 1; interrupted, it exits 128 + the signal; --workers 0 is refused."""
    import signal

    from mm_pin.errors import MmPinError

    calls: list[tuple] = []
    statuses = ["singular", "error", "completed", "completed", "error", "error", "error", "error", "error"]

    def fake_run_sweep(spec, out, **options):
        calls.append((spec, out, options, os.environ.get("MM_PIN_BACKEND")))
        return [{"case": i, "grid": "g", "status": s, "message": f"m{i}"} for i, s in enumerate(statuses)]

    monkeypatch.setattr(sweep, "run_sweep", fake_run_sweep)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MM_PIN_BACKEND", raising=False)
    code = _cli_main(monkeypatch, ["sweep", "specs/heavy.toml", "--workers", "3", "--write-results",
                                   "--connect-timeout", "7.5", "--backend", "reference", "--quiet"])
    spec, out, options, backend = calls[-1]
    assert (spec, out, backend) == ("specs/heavy.toml", Path("results") / "heavy", "reference")
    assert options == {"workers": 3, "scheduler": None, "progress": False, "write_results": True,
                       "connect_timeout": 7.5}
    captured = capsys.readouterr()
    assert captured.out.splitlines() == ["9 cases: 2 completed, 6 error, 1 singular",
                                         f"table: {Path('results') / 'heavy' / sweep.TABLE_NAME}"]
    errors = captured.err.splitlines()
    assert code == 1 and errors == [f"mm-pin: case {i} (g) raised: m{i}" for i in (1, 4, 5, 6, 7)]  # the first five

    statuses[:] = ["completed", "singular"]
    code = _cli_main(monkeypatch, ["sweep", "s.toml", "--scheduler", "tcp://127.0.0.1:8786", "--out", "elsewhere"])
    spec, out, options, backend = calls[-1]
    assert code == 0 and out == Path("elsewhere") and backend is None
    assert options == {"workers": None, "scheduler": "tcp://127.0.0.1:8786", "progress": True, "write_results": False,
                       "connect_timeout": sweep.DEFAULT_CONNECT_TIMEOUT}
    assert capsys.readouterr().out.splitlines()[0] == "2 cases: 1 completed, 1 singular"

    def interrupted(spec, out, **options):
        raise sweep.SweepInterrupted(1, 4, Path("j.jsonl"), signal.SIGTERM)

    monkeypatch.setattr(sweep, "run_sweep", interrupted)
    assert _cli_main(monkeypatch, ["sweep", "s.toml"]) == 128 + signal.SIGTERM
    assert "terminated (SIGTERM) after 1 of 4 cases" in capsys.readouterr().err
    with pytest.raises(MmPinError, match="--workers must be >= 1, got 0"):
        sweep._cmd_sweep(argparse.Namespace(out=None, spec="s.toml", workers=0))


def test_an_interrupted_sweep_exits_with_128_plus_its_signal():
    """SweepInterrupted's exit code is 130 for Ctrl-C (or no signal recorded) and 143 for SIGTERM; its message
    says which and how far the sweep got."""
    import signal

    ctrl_c = sweep.SweepInterrupted(2, 5, Path("j.jsonl"), signal.SIGINT)
    assert ctrl_c.exit_code == 130 and ctrl_c.signum == signal.SIGINT
    assert str(ctrl_c).startswith("sweep interrupted after 2 of 5 cases; the finished rows are kept in j.jsonl")
    assert sweep.SweepInterrupted(0, 1, Path("j")).exit_code == 130
    term = sweep.SweepInterrupted(3, 4, Path("j.jsonl"), signal.SIGTERM)
    assert term.exit_code == 143 and str(term).startswith("sweep terminated (SIGTERM) after 3 of 4 cases")
    assert (term.done, term.total, term.journal) == (3, 4, Path("j.jsonl"))


#: A case's parameters when a spec sets none (docs/sweeps.md, the parameters' table).
DOCUMENTED_DEFAULTS = {
    "robot": "paper", "kp": 25.0, "kv": 10.0, "force_scale": 1.0, "force": None, "window": [1.0, 2.0],
    "duration": 6.0, "dt": 0.01, "observer_gain": None, "control_rate": None, "delay": 0, "noise_q": 0.0,
    "noise_zeta": 0.0, "noise_seed": 0, "torque_limit": None, "controller": "closed-form", "grip": None,
    "payload_mass": 0.0, "payload_offset": [0.0, 0.0, 0.0], "inertia_scale": 1.0,
}


def test_a_case_without_parameters_takes_the_documented_defaults():
    """normalize_case of an empty table is the documented default of every parameter (no id, no block label),
    each of its column's type; an id and a label are kept."""
    case = sweep.normalize_case({})
    assert case == {"case": None, "grid": "", **DOCUMENTED_DEFAULTS}
    assert list(case) == ["case", "grid", *sweep.PARAMETERS]
    assert all(type(case[k]) is type(v) for k, v in DOCUMENTED_DEFAULTS.items())
    assert sweep.normalize_case({"case": 4, "grid": "heavy"})["case"] == 4
    assert sweep.normalize_case({"case": 4, "grid": "heavy"})["grid"] == "heavy"


@pytest.mark.parametrize(("name", "value", "expected"), [
    ("kp", 25, 25.0), ("kv", 0.5, 0.5), ("force_scale", -1.0, -1.0), ("force_scale", 0, 0.0),
    ("noise_q", 0, 0.0), ("noise_zeta", 1e-3, 1e-3), ("payload_mass", 0.0, 0.0), ("inertia_scale", 2, 2.0),
    ("delay", 2.0, 2), ("delay", 0, 0), ("noise_seed", 7, 7),
    ("observer_gain", "none", None), ("observer_gain", " NULL ", None), ("observer_gain", None, None),
    ("observer_gain", 100, 100.0), ("control_rate", "None", None), ("grip", "null", None),
    ("torque_limit", float("inf"), float("inf")), ("torque_limit", 40, 40.0),
    ("torque_limit", [float("inf"), 30, 20.0, 10.0], [float("inf"), 30.0, 20.0, 10.0]),
    ("torque_limit", "none", None), ("force", (1, 2, 3, 4), [1.0, 2.0, 3.0, 4.0]), ("force", [-5.0], [-5.0]),
    ("window", (0, 1.5), [0.0, 1.5]), ("payload_offset", [-0.1, 0, 0.2], [-0.1, 0.0, 0.2]),
    ("controller", "qp", "qp"), ("robot", "tiago", "tiago"),
])
def test_a_parameter_value_is_accepted_and_normalised(name, value, expected):
    """A value within its parameter's rule is accepted and stored as its column's type: floats for numbers,
    an int for an integral delay or seed, a list of floats for a vector, None for "none" of an optional one."""
    got = sweep._check_value(sweep.PARAMETERS[name], value)
    assert got == expected and type(got) is type(expected)
    if isinstance(expected, list):
        assert all(type(x) is float for x in got)


@pytest.mark.parametrize(("name", "value"), [
    ("kp", 0.0), ("kp", -1.0), ("kp", float("nan")), ("kp", float("inf")), ("kp", True), ("kp", "25"),
    ("kp", None), ("kp", "none"), ("kv", 0), ("duration", 0.0), ("dt", -0.01), ("inertia_scale", 0.0),
    ("delay", 1.5), ("delay", -1), ("delay", float("inf")), ("delay", False), ("noise_seed", -1),
    ("noise_seed", float("nan")), ("noise_seed", float("-inf")),
    ("noise_q", -1e-9), ("noise_zeta", float("-inf")), ("payload_mass", -0.5), ("force_scale", float("nan")),
    ("observer_gain", 0.0), ("observer_gain", -5.0), ("observer_gain", "fast"), ("control_rate", 0.0), ("grip", 0.0),
    ("torque_limit", 0.0), ("torque_limit", [30.0, -1.0]), ("torque_limit", []), ("torque_limit", "inf"),
    ("torque_limit", [30.0, float("nan")]), ("force", [1.0, 2.0, "a", 4.0]), ("force", 5.0), ("force", {"x": 1.0}),
    ("force", {0: 1.0, 1: 1.0, 2: 1.0, 3: 1.0}),
    ("force", [float("inf")] * 4), ("force", "none1"), ("window", [1.0]), ("window", [1.0, 1.0]),
    ("window", [2.0, 1.0]), ("window", [-1.0, 1.0]), ("window", [0.0, 1.0, 2.0]), ("payload_offset", [0.0, 0.0]),
    ("payload_offset", None), ("controller", "QP"), ("controller", None), ("robot", 3), ("robot", "r2d2"),
])
def test_a_parameter_value_outside_its_rule_is_refused_naming_it(name, value):
    """A value outside its parameter's rule (type, bound, strictness, size, order of a window, optionality) is
    an InputError naming the parameter and the value."""
    with pytest.raises(InputError) as info:
        sweep._check_value(sweep.PARAMETERS[name], value)
    assert repr(name) in str(info.value) and repr(value) in str(info.value)


@pytest.mark.parametrize("name", sorted(sweep.PARAMETERS))
def test_a_refusal_offers_none_exactly_when_the_parameter_accepts_it(name):
    """The refusal of a value says what the parameter takes: its rule ends with ``, or "none"`` (then the
    value refused) exactly for the optional parameters, and the word it offers is then accepted as no value;
    a parameter that is not optional refuses ``"none"`` and does not offer it."""
    p = sweep.PARAMETERS[name]
    with pytest.raises(InputError) as info:
        sweep._check_value(p, {"not": "a value"})
    message = str(info.value)
    assert message.startswith(f"parameter {name!r} must be {p.rule()}, got ")
    assert p.rule().endswith(', or "none"') is p.optional and ('"none"' in message) is p.optional, message
    if p.optional:
        assert sweep._check_value(p, "none") is None
    else:
        with pytest.raises(InputError):
            sweep._check_value(p, "none")


def test_a_case_is_refused_for_options_that_do_not_go_together():
    """normalize_case refuses an id that is not an integer, an unknown parameter, a dt longer than the run, and
    a delay or noise without control_rate; a dt equal to the duration and the same options with a rate are
    accepted."""
    for bad, words in [({"case": True}, "case id"), ({"case": "3"}, "case id"), ({"case": 3.0}, "case id"),
                       ({"kvv": 1.0}, "did you mean 'kv'"), ({"duration": 1.0, "dt": 1.5}, "'dt'"),
                       ({"delay": 1}, "'delay'=1 needs 'control_rate'"),
                       ({"noise_q": 1e-3}, "'noise_q'=0.001 needs 'control_rate'"),
                       ({"noise_zeta": 1e-3}, "'noise_zeta'=0.001 needs 'control_rate'")]:
        with pytest.raises(InputError, match=re.escape(words)):
            sweep.normalize_case(bad)
    with pytest.raises(InputError, match="a case must be a table"):
        sweep.normalize_case([("kp", 1.0)])
    assert sweep.normalize_case({"duration": 1.0, "dt": 1.0})["dt"] == 1.0
    case = sweep.normalize_case({"control_rate": 100.0, "delay": 1, "noise_q": 1e-3, "noise_zeta": 2e-3})
    assert (case["delay"], case["noise_q"], case["noise_zeta"]) == (1, 1e-3, 2e-3)


def test_a_rows_values_are_plain_python_of_their_columns_types():
    """A row's values become plain Python of their column's type: numpy scalars and arrays converted, NaN a
    missing value, an integral float an int in an int column (a fractional or infinite one missing), a number
    in a float column a float, anything else in a number column missing, text kept and other values in a text
    column their repr, a JSON column a number or a list of numbers (else missing)."""
    import numpy as np

    typed = sweep._typed
    assert typed("case", np.int64(3)) == 3 and type(typed("case", np.int64(3))) is int
    assert typed("case", 3.0) == 3 and type(typed("case", 3.0)) is int
    assert typed("case", 2.5) is None and typed("case", float("inf")) is None and typed("case", "3") is None
    assert typed("case", True) is None and typed("delay", None) is None
    assert typed("kp", np.float32(0.5)) == 0.5 and type(typed("kp", 2)) is float and typed("kp", 2) == 2.0
    assert typed("rms_error", float("nan")) is None and typed("rms_error", np.nan) is None
    assert typed("peak_tau", float("inf")) == float("inf") and typed("stop_time", "1.0") is None
    assert typed("stop_time", [1.0]) is None
    assert typed("message", None) == "" and typed("message", "ok") == "ok" and typed("grid", 3) == "3"
    assert typed("status", np.str_("completed")) == "completed"
    assert typed("applied_force", np.array([1.0, np.float64(2.0)])) == [1.0, 2.0]
    assert all(type(x) is float for x in typed("applied_force", np.array([1.0, 2.0])))
    assert typed("torque_limit", np.float64(40.0)) == 40.0 and type(typed("torque_limit", np.float64(40.0))) is float
    assert typed("force", (1.0, 2.0)) == [1.0, 2.0]
    assert typed("force", [1.0, "a"]) is None and typed("force", "[1.0]") is None and typed("force", None) is None
    assert typed("force", [1.0, float("nan")]) is None  # a NaN entry is missing: not a list of numbers
    assert typed("applied_force", np.array([1.0, np.nan])) is None
    assert sweep._clean([np.float64(1.5), (np.int64(2), float("nan"))]) == [1.5, [2, None]]
    row = sweep._typed_row({"case": 1, "kp": 3, "extra": "dropped"})
    assert list(row) == list(sweep.COLUMNS) and row["kp"] == 3.0 and row["message"] == "" and row["force"] is None


def test_a_case_whose_parameters_are_not_valid_is_an_error_row_with_what_it_was_given(monkeypatch):
    """run_case of a case that normalize_case refuses is a row with status 'error', the message naming the
    exception, its given parameters where they fit their columns (its id and label too), and nothing run."""
    ran = []
    monkeypatch.setattr(sweep, "_simulate_case", lambda *args: ran.append(args))
    row = sweep.run_case({"case": 5, "grid": "g", "kp": -1.0, "kv": 3.0, "force": [1.0, 2.0]})
    assert ran == []
    assert row["status"] == "error" and row["undisturbed_status"] == ""
    assert row["message"].startswith("InputError: parameter 'kp' must be")
    assert (row["case"], row["grid"], row["kp"], row["kv"], row["force"]) == (5, "g", -1.0, 3.0, [1.0, 2.0])
    assert row["duration"] is None and row["decoupling_residual"] is None  # not given: missing, not a default
    assert list(row) == list(sweep.COLUMNS)
    assert sweep.run_case(["kp"])["message"].startswith("InputError: a case must be a table")


def test_a_case_that_raises_while_it_runs_is_an_error_row_with_its_parameters(monkeypatch):
    """A case whose simulation raises is a row with status 'error', the exception's type and text as the message,
    and every parameter normalised (defaults filled in); Ctrl-C inside it is not a row but propagates."""
    errors = [RuntimeError(), RuntimeError("the solver blew up")]

    def boom(case, results_dir, base=None):
        raise errors.pop(0)

    monkeypatch.setattr(sweep, "_simulate_case", boom)
    assert sweep.run_case({})["message"] == "RuntimeError:"  # an exception without text
    row = sweep.run_case({"case": 2, "kp": 30.0})
    assert row["status"] == "error" and row["message"] == "RuntimeError: the solver blew up"
    assert row["kp"] == 30.0 and row["kv"] == 10.0 and row["window"] == [1.0, 2.0] and row["case"] == 2
    assert row["wall_time"] >= 0.0

    def interrupted(case, results_dir, base=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep, "_simulate_case", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_case({"case": 2})
    seen = []
    monkeypatch.setattr(sweep, "_simulate_case", lambda case, results_dir, base=None: seen.append(results_dir) or {})
    sweep.run_case({"case": 1}, write_results=True, out_dir="out")
    sweep.run_case({"case": 1})
    assert seen == [Path("out") / "cases", None]


def _rows_of(spec) -> dict:
    """A row for each case of ``spec``: one of each status, with missing metrics, lists and an infinite value."""
    statuses = ["completed", "singular", "solver_failed", "error"]
    rows = {}
    for case in sweep.load_spec(spec).cases:
        i = case["case"]
        metrics = {"status": statuses[i % 4], "undisturbed_status": "completed" if i % 4 != 3 else "",
                   "applied_force": [100.0, -50.0, 0.0, 1e-300] if i % 4 != 3 else None, "stop_time": 0.5 + i,
                   "decoupling_residual": None if i % 4 else 4.2e-15, "rms_error": 0.1 + 0.2, "peak_error": None,
                   "late_error": float(i), "peak_tau": float("inf"), "clipped_fraction": 0.0, "wall_time": 0.25,
                   "message": f"disturbed: case {i}, \"quoted\"; µ" if i % 4 else ""}
        rows[i] = sweep._typed_row({**case, **metrics})
    return rows


def test_a_journal_keeps_every_kind_of_row_and_a_resume_takes_them_back_exactly(tmp_path, monkeypatch):
    """The journal records each finished row (each status, missing values, lists, infinities, text with quotes
    and non-ASCII) under a header naming the spec; a second run of the same spec runs nothing and returns the
    journal's rows exactly, with their types."""
    spec = {"description": "every kind", "base": {"torque_limit": [float("inf"), 30.0, 20.0, 10.0]},
            "grid": {"kp": [10.0, 20.0, 30.0, 40.0]}}
    expected = _rows_of(spec)
    monkeypatch.setattr(sweep, "run_case", lambda params, **kwargs: dict(expected[params["case"]]))
    first = sweep.run_sweep(spec, tmp_path, workers=1, progress=False)
    _assert_same_typed_rows(first, [expected[i] for i in range(4)])
    lines = (tmp_path / sweep.JOURNAL_NAME).read_text(encoding="utf-8").splitlines()
    header = json.loads(lines[0])
    from mm_pin import __version__

    assert header == {"kind": "mm_pin sweep journal", "version": sweep.JOURNAL_VERSION,
                      "spec_hash": sweep.parse_spec(spec).digest, "cases": 4, "source": "<dict>",
                      "description": "every kind", "mm_pin_version": __version__, "checksums": True}
    assert [json.loads(line)["case"] for line in lines[1:]] == [0, 1, 2, 3]

    def never(params, **kwargs):
        raise AssertionError(f"case {params['case']} ran again")

    monkeypatch.setattr(sweep, "run_case", never)
    again = sweep.run_sweep(spec, tmp_path, workers=1, progress=False)
    _assert_same_typed_rows(again, first)
    _assert_same_typed_rows(sweep.read_table(tmp_path / sweep.TABLE_NAME), first)


def test_a_journal_from_another_spec_without_rows_starts_afresh_and_a_foreign_file_is_refused(tmp_path,
                                                                                             monkeypatch, capsys):
    """A journal whose spec differs but that holds no row is started afresh (nothing to keep); a file of that
    name that is not a journal is refused; rows another mm_pin version wrote are kept, and the sweep says so."""
    spec = {"grid": {"kp": [10.0, 20.0]}}
    expected = _rows_of(spec)
    monkeypatch.setattr(sweep, "run_case", lambda params, **kwargs: dict(expected[params["case"]]))
    journal = tmp_path / sweep.JOURNAL_NAME
    journal.write_text(json.dumps({"kind": "mm_pin sweep journal", "spec_hash": "0" * 20}) + "\n")
    assert len(sweep.run_sweep(spec, tmp_path, workers=1, progress=False)) == 2
    assert json.loads(journal.read_text().splitlines()[0])["spec_hash"] == sweep.parse_spec(spec).digest
    lines = journal.read_text().splitlines()
    header = json.loads(lines[0])
    header["mm_pin_version"] = "0.0.1"
    journal.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    monkeypatch.setattr(sweep, "run_case", lambda params, **kwargs: pytest.fail("a kept row ran again"))
    sweep.run_sweep(spec, tmp_path, workers=1, progress=True)
    assert "the journal's rows were computed by mm_pin 0.0.1" in capsys.readouterr().err
    for text in ("", "not json\n", json.dumps({"kind": "notes"}) + "\n", "[1, 2]\n"):
        journal.write_text(text)
        with pytest.raises(InputError, match="is not a sweep journal"):
            sweep.run_sweep(spec, tmp_path, workers=1, progress=False)


def test_a_journal_value_must_be_of_its_columns_type():
    """What a journal row may hold in each column: text in a text column (not None), an int (not a bool) in an
    int column, a number or None in a float column, a number, a list of numbers or None in a JSON column."""
    ok = [("message", ""), ("case", 3), ("delay", 0), ("kp", 2.5), ("kp", 2), ("rms_error", None),
          ("force", None), ("force", [1.0, 2]), ("torque_limit", 40.0), ("torque_limit", float("inf"))]
    bad = [("message", None), ("grid", 3), ("case", True), ("case", 3.0), ("case", None), ("delay", "0"),
           ("kp", "2.5"), ("kp", True), ("kp", [1.0]), ("force", [1.0, "a"]), ("force", "[1.0]"), ("force", {}),
           ("torque_limit", True)]
    assert [c for c, v in ok if not sweep._of_column_type(c, v)] == []
    assert [c for c, v in bad if sweep._of_column_type(c, v)] == []


def test_a_journal_begun_before_checksums_still_checks_its_rows(tmp_path, monkeypatch, caplog):
    """In a journal whose header does not promise checksums (an older mm_pin's), a row is still checked: one
    whose block label is not its case's, or that carries a checksum that does not match, is ignored and runs
    again; a number of another numeric type is read as its column's type."""
    spec = {"grid": {"kp": [10.0, 20.0, 30.0, 40.0]}}
    expected = _rows_of(spec)
    monkeypatch.setattr(sweep, "run_case", lambda params, **kwargs: dict(expected[params["case"]]))
    sweep.run_sweep(spec, tmp_path, workers=1, progress=False)
    journal = tmp_path / sweep.JOURNAL_NAME
    header, *rows = (json.loads(line) for line in journal.read_text().splitlines())
    header.pop("checksums")
    for row in rows:
        row.pop("checksum")
    rows[0]["grid"] = "another"
    rows[1]["checksum"] = "0" * 16
    rows[2]["stop_time"], expected[2]["stop_time"] = 3, 3.0  # an int in a float column: read as a float
    journal.write_text("".join(json.dumps(x) + "\n" for x in [header, *rows]))
    ran: list[int] = []

    def again(params, **kwargs):
        ran.append(params["case"])
        return dict(expected[params["case"]])

    monkeypatch.setattr(sweep, "run_case", again)
    with caplog.at_level("WARNING", logger="mm_pin"):
        resumed = sweep.run_sweep(spec, tmp_path, workers=1, progress=False)
    assert ran == [0, 1]
    notes = [r.getMessage() for r in caplog.records if "ignored line" in r.getMessage()]
    assert len(notes) == 2 and "line 2" in notes[0] and "'grid'" in notes[0] and "line 3" in notes[1]
    assert "checksum does not match" in notes[1]
    _assert_same_typed_rows(resumed, [expected[i] for i in range(4)])


def test_a_journal_cut_in_a_line_is_mended_so_that_every_row_stays_readable(tmp_path, monkeypatch, caplog):
    """A journal whose last line was cut short (an interruption while it was written) loses that line only:
    the resumed sweep reruns that case, the file then holds one whole JSON row per line, and a third run
    finds every case there (it runs nothing and warns of nothing)."""
    spec = {"grid": {"kp": [10.0, 20.0, 30.0]}}
    expected = _rows_of(spec)
    ran: list[int] = []

    def run(params, **kwargs):
        ran.append(params["case"])
        return dict(expected[params["case"]])

    monkeypatch.setattr(sweep, "run_case", run)
    sweep.run_sweep(spec, tmp_path, workers=1, progress=False)
    journal = tmp_path / sweep.JOURNAL_NAME
    text = journal.read_text()
    journal.write_text(text[: text.rindex("\n", 0, len(text) - 1) + 20])  # the last row cut after 19 characters
    ran.clear()
    sweep.run_sweep(spec, tmp_path, workers=1, progress=False)
    assert ran == [2]
    lines = journal.read_text().splitlines()
    assert len(lines) == 4 and all(isinstance(json.loads(line), dict) for line in lines)
    ran.clear()
    with caplog.at_level("WARNING", logger="mm_pin"):
        rows = sweep.run_sweep(spec, tmp_path, workers=1, progress=False)
    assert ran == [] and not [r for r in caplog.records if "ignored" in r.getMessage()]
    _assert_same_typed_rows(rows, [expected[i] for i in range(3)])


def test_a_spec_file_is_its_own_source_and_description(tmp_path):
    """A spec read from a TOML file records the file as its source (the journal's header names it) and its
    description; a dict's source is '<dict>'; an expanded spec is returned as it is."""
    path = tmp_path / "mine.toml"
    path.write_text('description = "two gains"\n[grid]\nkp = [16.0, 25.0]\n', encoding="utf-8")
    spec = sweep.load_spec(path)
    assert (spec.source, spec.description, len(spec)) == (str(path), "two gains", 2)
    assert spec.digest == sweep.load_spec({"description": "other text", "grid": {"kp": [16.0, 25.0]}}).digest
    assert sweep.load_spec({"grid": {"kp": [16.0]}}).source == "<dict>"
    assert sweep.load_spec(spec) is spec
    assert sweep.load_spec(str(path)).cases == spec.cases


class _FailedFuture:
    """A future whose case never came back: its worker died (``error``) or it was cancelled."""

    def __init__(self, status: str) -> None:
        self.status = status

    def done(self) -> bool:
        return True

    def exception(self):
        if self.status == "cancelled":
            raise RuntimeError("cancelled by the scheduler")
        return OSError("worker tcp://w1 died")


class _LossyClient(_InlineClient):
    """An inline client whose worker dies on case 1 and which cancels case 2."""

    def __init__(self) -> None:
        super().__init__()
        self.keys: list[str] = []

    def submit(self, fn, params, *, pure, key, **options):
        self.keys.append(key)
        assert pure is False  # each case runs, never a cached result of an earlier one
        if params["case"] == 1:
            return _FailedFuture("error")
        if params["case"] == 2:
            return _FailedFuture("cancelled")
        return super().submit(fn, params, pure=pure, key=key, **options)


def test_a_case_the_cluster_loses_is_an_error_row_that_the_next_run_retries(tmp_path, monkeypatch):
    """On a Dask scheduler, a case whose worker died or that was cancelled is an 'error' row of this run's table
    whose message says the executor failed and why, but it is not journaled: running the sweep again runs
    those cases only. Each submission has its own key, named after its case."""
    monkeypatch.setattr(sweep, "run_case", _instant_case)
    spec = {"grid": {"kp": [10.0, 20.0, 30.0]}}
    lossy = _LossyClient()
    monkeypatch.setattr(sweep, "_connect", lambda scheduler, timeout: lossy)
    rows = sweep.run_sweep(spec, tmp_path, scheduler="tcp://127.0.0.1:8786", progress=False)
    assert [r["status"] for r in rows] == ["completed", "error", "error"]
    assert rows[1]["message"] == "executor failed: OSError: worker tcp://w1 died"
    assert rows[2]["message"] == "executor failed: RuntimeError: cancelled by the scheduler"
    assert (rows[1]["kp"], rows[2]["kp"]) == (20.0, 30.0) and rows[1]["undisturbed_status"] == ""
    assert [k.rsplit("-", 1)[0] for k in lossy.keys] == ["mm_pin-case-0", "mm_pin-case-1", "mm_pin-case-2"]
    assert len(set(lossy.keys)) == 3
    journaled = [json.loads(line)["case"] for line in (tmp_path / sweep.JOURNAL_NAME).read_text().splitlines()[1:]]
    assert journaled == [0]
    healthy = _InlineClient()
    monkeypatch.setattr(sweep, "_connect", lambda scheduler, timeout: healthy)
    rows = sweep.run_sweep(spec, tmp_path, scheduler="tcp://127.0.0.1:8786", progress=False)
    assert len(healthy.options) == 2 and [r["status"] for r in rows] == ["completed"] * 3

    def unreachable(scheduler, timeout):
        raise sweep.SchedulerError("down")

    monkeypatch.setattr(sweep, "_connect", unreachable)  # every case is journaled: no scheduler is needed
    assert sweep.run_sweep(spec, tmp_path, scheduler="tcp://127.0.0.1:8786", progress=False) == rows


def test_a_sweeps_options_are_checked_before_anything_runs(tmp_path, monkeypatch):
    """run_sweep refuses, before it writes anything, workers that are not an integer >= 1, a scheduler that is
    not an address, a connect timeout that is not a finite number > 0, an output folder that is a file, and a
    journal or table name taken by a folder; addresses of the documented forms are accepted."""
    monkeypatch.setattr(sweep, "run_case", _instant_case)
    spec = {"grid": {"kp": [10.0]}}
    for options, words in [({"workers": 0}, "workers must be an integer >= 1, got 0"),
                           ({"workers": True}, "got True"), ({"workers": 2.0}, "got 2.0"),
                           ({"scheduler": "localhost"}, "tcp://HOST:PORT"),
                           ({"scheduler": "tcp://host:port"}, "tcp://HOST:PORT"),
                           ({"scheduler": "tcp://a b:8786"}, "tcp://HOST:PORT"), ({"scheduler": 8786}, "got 8786"),
                           ({"scheduler": "tcp://h:8786", "connect_timeout": 0}, "connect_timeout"),
                           ({"scheduler": "tcp://h:8786", "connect_timeout": float("inf")}, "connect_timeout"),
                           ({"scheduler": "tcp://h:8786", "connect_timeout": "5"}, "connect_timeout"),
                           ({"scheduler": "tcp://h:8786", "connect_timeout": True}, "connect_timeout")]:
        with pytest.raises(InputError, match=re.escape(words)):
            sweep.run_sweep(spec, tmp_path / "out", progress=False, **options)
    assert not (tmp_path / "out").exists()
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="the sweep's output folder .*file is a file, not a folder"):
        sweep.run_sweep(spec, tmp_path / "file", workers=1, progress=False)
    for name in (sweep.JOURNAL_NAME, sweep.TABLE_NAME):
        (tmp_path / name / name).mkdir(parents=True)
        with pytest.raises(InputError, match=f"{re.escape(name)} is a folder"):
            sweep.run_sweep(spec, tmp_path / name, workers=1, progress=False)
    connected = []
    monkeypatch.setattr(sweep, "_connect", lambda scheduler, timeout: connected.append((scheduler, timeout)) or
                        _InlineClient())
    for i, address in enumerate(["tcp://127.0.0.1:8786", " tls://scheduler.example:8786/ ", "[::1]:8786",
                                 "tcp://[fe80::1]:1", "TCP://[FE80::1]:8786"]):
        sweep.run_sweep(spec, tmp_path / f"ok{i}", scheduler=address, progress=False, connect_timeout=2)
    assert connected == [("tcp://127.0.0.1:8786", 2), ("tls://scheduler.example:8786/", 2), ("[::1]:8786", 2),
                         ("tcp://[fe80::1]:1", 2), ("TCP://[FE80::1]:8786", 2)]


class _InlinePool:
    """Stands for ProcessPoolExecutor: runs each submitted case at once, here; a case with kp = 20 cannot
    be sent (its future fails), one with kp = 30 finds the pool broken, one with kp = 80 too with a long cause."""

    made: list[_InlinePool] = []

    def __init__(self, max_workers, mp_context=None, initializer=None, initargs=()) -> None:
        self.max_workers, self.initializer, self.initargs = max_workers, initializer, initargs
        self.submitted: list[int] = []
        self.shutdowns: list[bool] = []
        _InlinePool.made.append(self)

    def submit(self, fn, params):
        from concurrent.futures import Future
        from concurrent.futures.process import BrokenProcessPool

        future: Future = Future()
        self.submitted.append(params["case"])
        if params["kp"] == 20.0:
            future.set_exception(TypeError("cannot pickle the case"))
        elif params["kp"] == 30.0:
            future.set_exception(BrokenProcessPool("a worker died\n  abruptly"))
        elif params["kp"] == 80.0:
            future.set_exception(BrokenProcessPool("died: " + "traceback line " * 100))
        else:
            future.set_result(fn(params))
        return future

    def shutdown(self, wait=True, cancel_futures=False) -> None:
        self.shutdowns.append(wait)


def test_a_pool_sweep_journals_its_rows_and_reports_a_lost_case_or_a_broken_pool(tmp_path, monkeypatch):
    """On a local pool (here one that runs the cases inline) each row is journaled as it comes; a case whose
    future fails is an error row that is not journaled; a broken pool stops the sweep at once with an
    ExecutorError that says what broke and how many cases the journal keeps; the pool's workers start with the
    sweep's process id (which they watch)."""
    import concurrent.futures

    monkeypatch.setattr(sweep, "run_case", _instant_case)
    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", _InlinePool)
    _InlinePool.made.clear()
    rows = sweep.run_sweep({"grid": {"kp": [10.0, 20.0, 40.0]}}, tmp_path / "a", workers=2, progress=False)
    pool = _InlinePool.made[-1]
    assert pool.max_workers == 2 and pool.initializer is sweep._worker_start and pool.initargs == (os.getpid(),)
    assert pool.submitted == [0, 1, 2] and pool.shutdowns == [True]
    assert [r["status"] for r in rows] == ["completed", "error", "completed"]
    assert rows[1]["message"] == "executor failed: TypeError: cannot pickle the case"
    journal = tmp_path / "a" / sweep.JOURNAL_NAME
    assert sorted(json.loads(line)["case"] for line in journal.read_text().splitlines()[1:]) == [0, 2]
    with pytest.raises(sweep.ExecutorError) as info:
        sweep.run_sweep({"grid": {"kp": [10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0]}}, tmp_path / "b", workers=2,
                        progress=False)
    message = str(info.value)
    assert "BrokenProcessPool: a worker died abruptly" in message and "if __name__ == '__main__':" in message
    # the first window (two cases a worker) came back together: its two good rows are kept (not the lost one)
    assert _InlinePool.made[-1].submitted == [0, 1, 2, 3]
    assert f"2 of 7 cases are finished and kept in {tmp_path / 'b' / sweep.JOURNAL_NAME}" in message
    kept = (tmp_path / "b" / sweep.JOURNAL_NAME).read_text().splitlines()[1:]
    assert sorted(json.loads(line)["case"] for line in kept) == [0, 3]  # (in the order they came back)
    assert _InlinePool.made[-1].shutdowns == [False]  # stopped at once


def test_a_broken_pools_long_cause_is_cut_to_one_short_line(tmp_path, monkeypatch):
    """A broken pool whose cause is a 1500-character text is reported with the cause cut to its first 157
    characters and "..." (160 in all), and the advice that follows is still there in full: the error stays
    a readable line however long the worker's dying words."""
    import concurrent.futures

    monkeypatch.setattr(sweep, "run_case", _instant_case)
    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", _InlinePool)
    cause = " ".join(("died: " + "traceback line " * 100).split())
    with pytest.raises(sweep.ExecutorError) as info:
        sweep.run_sweep({"grid": {"kp": [10.0, 80.0]}}, tmp_path / "a", workers=2, progress=False)
    message = str(info.value)
    assert f"(BrokenProcessPool: {cause[:157]}...): a worker process died" in message
    assert cause[:158] not in message and "if __name__ == '__main__':" in message


class _CountingClient(_InlineClient):
    """An inline client with the given workers, which records how many cases were submitted before the sweep
    first looked at a result."""

    def __init__(self, workers: dict) -> None:
        super().__init__()
        self.workers, self.submitted, self.first_look = workers, 0, None

    def scheduler_info(self) -> dict:
        return {"workers": self.workers}

    def submit(self, fn, params, *, pure, key, **options):
        self.submitted += 1
        future = super().submit(fn, params, pure=pure, key=key, **options)
        client = self

        class Watched(_DoneFuture):
            def done(self) -> bool:
                if client.first_look is None:
                    client.first_look = client.submitted
                return True

        return Watched(future.row)


def test_a_dask_sweep_keeps_two_cases_a_worker_thread_in_flight(tmp_path, monkeypatch, capsys):
    """On a Dask scheduler the sweep submits two cases per worker thread (at least 8) before it waits for a
    result, so that the cluster is never idle and its queue never holds the whole sweep; a scheduler without
    workers yet is said, and the cases wait for them."""
    monkeypatch.setattr(sweep, "run_case", _instant_case)
    spec = {"grid": {"kp": [float(k) for k in range(10, 26)]}}  # 16 cases
    for workers, window in [({"w1": {"nthreads": 4}, "w2": {"nthreads": 3}}, 14), ({"w1": {"nthreads": 1}}, 8),
                            ({}, 8)]:
        client = _CountingClient(workers)
        monkeypatch.setattr(sweep, "_connect", lambda scheduler, timeout, client=client: client)
        rows = sweep.run_sweep(spec, tmp_path / str(window) / str(len(workers)), scheduler="tcp://h:1", progress=True)
        assert client.first_look == window and client.submitted == 16 and len(rows) == 16
        said = "sweep: the scheduler has no workers yet; the cases wait for them" in capsys.readouterr().err
        assert said == (not workers)


def test_specs_of_different_cases_have_different_hashes():
    """The spec's hash tells a journal's cases apart from another spec's: 300 specs of one case each, differing in
    one gain only, give 300 different hashes (a hash of a few bits would repeat among so many), each the same
    when the spec is parsed again."""
    specs = [{"base": {"duration": 1.0}, "grid": {"kp": [1.0 + 0.5 * i]}} for i in range(300)]
    digests = [sweep.parse_spec(spec).digest for spec in specs]
    assert len(set(digests)) == len(specs)
    assert sweep.parse_spec(specs[7]).digest == digests[7]
