"""benchmarks/mutation_score.py, which reports the mutation score of docs/validation.md: its sample is
seeded and uniform within a module, its table counts mutmut's verdicts, and its interval is Wilson's."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "mutation_score.py"
spec = importlib.util.spec_from_file_location("mutation_score", SCRIPT)
score = importlib.util.module_from_spec(spec)
spec.loader.exec_module(score)


def _mutants(tmp_path, modules):
    """A mutmut work folder: one ``.meta`` file a module, with each mutant's exit code."""
    folder = tmp_path / "mutants" / "mm_pin"
    folder.mkdir(parents=True)
    for module, codes in modules.items():
        names = {f"mm_pin.{module}.x_f__mutmut_{i + 1}": code for i, code in enumerate(codes)}
        (folder / f"{module}.py.meta").write_text(json.dumps({"exit_code_by_key": names}))
    return tmp_path / "mutants"


def test_the_sample_is_seeded_a_subset_and_all_of_a_small_module(tmp_path):
    folder = _mutants(tmp_path, {"big": [None] * 100, "small": [None] * 3})
    by_module = score.verdicts(folder)
    one = score.sample(by_module, 10, seed=0)
    assert one == score.sample(by_module, 10, seed=0)
    assert one != score.sample(by_module, 10, seed=1)
    big = [n for n in one if ".big." in n]
    assert len(big) == 10 == len(set(big)) and set(big) <= set(by_module["mm_pin.big"])
    assert sorted(n for n in one if ".small." in n) == sorted(by_module["mm_pin.small"])


def test_the_wilson_interval_solves_its_defining_quadratic():
    """Wilson's bounds are the p with (p_hat - p)^2 = z^2 p (1 - p) / n: the roots of a quadratic,
    found here by numpy instead of the closed form."""
    z = 1.96
    for detected, n in ((36, 40), (40, 40), (0, 7), (17, 25)):
        p_hat = detected / n
        a, b, c = 1 + z * z / n, -(2 * p_hat + z * z / n), p_hat * p_hat
        roots = sorted(np.roots([a, b, c]).real)
        assert score.wilson(detected, n) == pytest.approx(roots, abs=1e-12)


def test_the_table_counts_verdicts_and_weights_modules_by_size(tmp_path, capsys):
    # a: 4 checked of 8 (3 killed, 1 survived); b: all 2 checked (1 timeout, 1 "no tests")
    folder = _mutants(tmp_path, {"a": [1, 1, 1, 0, None, None, None, None], "b": [36, 33], "c": []})
    score.report(score.verdicts(folder), only=None)
    out = capsys.readouterr().out
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ") for line in out.splitlines() if line.startswith("| ")}
    assert rows["a"][1:4] == ["8", "4", "3"] and rows["a"][6] == "1" and rows["a"][-2] == "75.0 %"
    assert rows["b"][-2] == "50.0 %" and rows["b"][-1].strip(" |") == "exact"
    assert "c" not in rows and "No mutants in: c." in out
    weighted = (8 * 0.75 + 2 * 0.5) / 10
    assert f"{100 * weighted:.1f} %" in out
    # only b's finite-population-corrected variance is 0 (checked in full); a's is its share
    half = 1.96 * math.sqrt((8 / 10) ** 2 * 0.75 * 0.25 / 4 * (8 - 4) / 7)
    assert f"± {100 * half:.1f} %" in out


def test_an_empty_work_folder_says_what_to_run(tmp_path):
    with pytest.raises(SystemExit, match="run `make mutate`"):
        score.verdicts(tmp_path)
    with pytest.raises(SystemExit):
        score.main(["sample", "--mutants", str(tmp_path), "--per-module", "0"])


def test_the_budget_keeps_each_functions_fastest_tests_and_restores_the_full_map(tmp_path):
    durations = {"t::a": 1.0, "t::b": 2.0, "t::c": 30.0, "t::d": 0.5}
    full = {"tests_by_mangled_function_name": {"f": ["t::c", "t::a", "t::b", "t::d"], "g": ["t::c"]},
            "duration_by_test": durations, "stats_time": 1.0}
    stats = tmp_path / "mutmut-stats.json"
    stats.write_text(json.dumps(full))
    score.budget(tmp_path, 3.6)
    kept = json.loads(stats.read_text())["tests_by_mangled_function_name"]
    assert kept == {"f": ["t::d", "t::a", "t::b"], "g": ["t::c"]}  # 0.5 + 1 + 2 <= 3.6; one at least
    score.budget(tmp_path, 1.0)  # a second budget starts from the full map, not the trimmed one
    assert json.loads(stats.read_text())["tests_by_mangled_function_name"]["f"] == ["t::d"]
    score.budget(tmp_path, None)
    assert json.loads(stats.read_text()) == full
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(SystemExit, match="--seconds must be a finite number > 0"):
            score.budget(tmp_path, bad)


@pytest.mark.parametrize("text", ["{\"exit_code_by_key\": {", "[1, 2]", "{\"other\": {}}", "\udcff"])
def test_a_damaged_mutmut_file_is_named_with_what_to_do(tmp_path, text):
    """A ``.meta`` or map file that is cut short, not JSON of mutmut's shape, or not text stops the
    script with a message naming the file, not a traceback."""
    mutants = _mutants(tmp_path, {"a": [1, 0]})
    meta = mutants / "mm_pin" / "a.py.meta"
    meta.write_bytes(text.encode("utf-8", "surrogateescape"))
    with pytest.raises(SystemExit, match=r"a\.py\.meta.*run mutmut again"):
        score.verdicts(mutants)
    stats = mutants / "mutmut-stats.json"
    stats.write_bytes(text.encode("utf-8", "surrogateescape"))
    with pytest.raises(SystemExit, match=r"mutmut-stats.*run mutmut again"):
        score.budget(mutants, 15.0)


def test_mutants_argued_equivalent_leave_the_count_and_the_weight(tmp_path, capsys):
    """With a survivors list, the missed mutants it calls equivalent are not counted as checked, and a
    module's weight is its estimated share of mutants that are not equivalent; a listed mutant that
    was killed is not equivalent and stays counted; other verdicts in the list change nothing."""
    # a: 4 checked of 8 (2 killed, 2 survived, one of them argued equivalent); b: 2 of 2, both killed
    folder = _mutants(tmp_path, {"a": [1, 1, 0, 0, None, None, None, None], "b": [1, 1]})
    survivors = tmp_path / "survivors.md"
    survivors.write_text("| mutant | verdict | reason |\n|---|---|---|\n"
                         "| `mm_pin.a.x_f__mutmut_3` | equivalent | x * s is x / s for s = +-1 |\n"
                         "| `mm_pin.a.x_f__mutmut_4` | text | a label |\n"
                         "| `mm_pin.b.x_f__mutmut_1` | equivalent | (wrongly: it was killed) |\n")
    names = score.equivalent_names(survivors)
    assert names == {"mm_pin.a.x_f__mutmut_3", "mm_pin.b.x_f__mutmut_1"}
    score.report(score.verdicts(folder), only=None, equivalent=names)
    out = capsys.readouterr().out
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ") for line in out.splitlines() if line.startswith("| ")}
    assert rows["a"][2] == "3" and rows["a"][-3] == "1" and rows["a"][-2] == "66.7 %"
    assert rows["b"][2] == "2" and rows["b"][-3] == "0" and rows["b"][-2] == "100.0 %"
    # a stands for 8 * 3/4 = 6 mutants that are not equivalent, b for 2
    assert f"{100 * (6 * 2 / 3 + 2 * 1.0) / 8:.1f} %" in out
    # an equivalent mutant of a sample is not a sampled mutant left unchecked
    run = {f"mm_pin.a.x_f__mutmut_{i}" for i in range(1, 5)} | {"mm_pin.b.x_f__mutmut_1", "mm_pin.b.x_f__mutmut_2"}
    score.report(score.verdicts(folder), only=run, equivalent=names)
    assert "not checked" not in capsys.readouterr().out
    with pytest.raises(SystemExit, match="cannot read the list"):
        score.equivalent_names(tmp_path / "missing.md")
