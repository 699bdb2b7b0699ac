"""The mutation score of the package, per module, from mutmut's work folder (docs/validation.md).

A whole `make mutate` of every module is tens of thousands of mutants: many hours on 2 cores. This
script gives the score two ways:

* ``sample``: prints the names of a seeded random sample of every module's mutants (``--per-module``
  of each, all of a smaller module), for ``make mutate MUTANTS="$(python benchmarks/mutation_score.py
  sample)"``. mutmut must have generated the mutants (any ``make mutate`` run does, first thing).
* ``budget --seconds S``: bounds each mutant's cost. mutmut runs, for a mutant, every test that calls
  its function (fastest first, until one fails); a mutant that survives a function called by most of
  the suite runs most of the suite. This keeps, in mutmut's map of the tests (``mutmut-stats.json``),
  each function's fastest tests up to S seconds of their recorded durations (at least one). A mutant
  that those tests miss counts as survived although a slower test might kill it: the score errs low.
  The full map is kept beside it (``mutmut-stats.full.json``); ``budget --restore`` puts it back.
* ``survivors``: each mutant not detected (of the sample with ``--sample-only``), with the line it
  changes, as ``mutmut show`` gives it: the list to read and argue.
* ``report`` (the default): a table per module of every mutant's verdict so far, and the score of
  what was checked with its 95 % Wilson interval. When the checked mutants are the seeded sample, the
  interval bounds the score over **all** of the module's mutants; the package's line combines the
  modules in proportion to their mutant counts (a stratified estimate). A module checked in full has
  its exact score. Mutants checked by a name pattern (one function) are not a random sample: the
  ``--sample-only`` option counts only the sample's verdicts.

A mutant counts as detected when mutmut reports it killed, timed out or crashed (mutmut's own score);
"no tests" (no selected test calls its function in the test's process) and "survived" are not.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import re
import sys
from collections import Counter
from pathlib import Path

DETECTED = {"killed", "timeout", "segfault", "caught by type check"}
MISSED = {"survived", "no tests", "suspicious"}
# mutmut's exit codes (mutmut/stats.py); anything else is "suspicious"
STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped",
          36: "timeout", 24: "timeout", -24: "timeout", 152: "timeout", 255: "timeout",
          -11: "segfault", -9: "segfault", 37: "caught by type check", 2: "interrupted"}


def _read(path: Path, key: str) -> dict:
    """The JSON object in ``path`` (a file mutmut wrote), which must hold ``key``; a damaged or foreign
    file stops the script with a message naming it (mutmut rewrites it on its next run)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        sys.exit(f"cannot read {path}: {exc}; delete it and run mutmut again")
    if not isinstance(data, dict) or not isinstance(data.get(key), dict):
        sys.exit(f"{path} is not a mutmut file: it has no {key!r} table; delete it and run mutmut again")
    return data


def verdicts(mutants: Path) -> dict[str, dict[str, str | None]]:
    """Every mutant's status, by module (``mm_pin.qp``), from the ``.meta`` files mutmut writes."""
    files = sorted((mutants / "mm_pin").glob("*.py.meta"))
    if not files:
        sys.exit(f"no mutants in {mutants}/mm_pin: run `make mutate` (it generates them) first")
    out: dict[str, dict[str, str | None]] = {}
    for meta in files:
        codes = _read(meta, "exit_code_by_key")["exit_code_by_key"]
        module = "mm_pin." + meta.name.removesuffix(".py.meta")
        out[module] = {name: (None if code is None else STATUS.get(code, "suspicious"))
                       for name, code in codes.items()}
    return out


def sample(by_module: dict[str, dict[str, str | None]], per_module: int, seed: int) -> list[str]:
    """A seeded uniform sample of each module's mutants (all of them when it has fewer)."""
    names: list[str] = []
    for module in sorted(by_module):
        every = sorted(by_module[module])
        names += every if len(every) <= per_module else random.Random(f"{seed}:{module}").sample(every, per_module)
    return names


def budget(mutants: Path, seconds: float | None) -> None:
    """Keep each function's fastest tests up to ``seconds`` of recorded duration, or restore the full map."""
    stats, full = mutants / "mutmut-stats.json", mutants / "mutmut-stats.full.json"
    if seconds is None:
        if not full.exists():
            sys.exit(f"no full map to restore: {full} does not exist")
        full.replace(stats)
        print(f"restored the full map of the tests to {stats}")
        return
    if not math.isfinite(seconds) or seconds <= 0:
        sys.exit(f"--seconds must be a finite number > 0, not {seconds}")
    if not stats.exists():
        sys.exit(f"no map of the tests in {mutants}: run mutmut once first (make mutate-sample does)")
    if not full.exists():
        full.write_bytes(stats.read_bytes())
    data = _read(full, "tests_by_mangled_function_name")
    durations = data.get("duration_by_test") or {}
    kept = dropped = 0
    for function, tests in data["tests_by_mangled_function_name"].items():
        chosen, spent = [], 0.0
        for test in sorted(tests, key=lambda t: (durations.get(t, 0.0), t)):
            if chosen and spent + durations.get(test, 0.0) > seconds:
                break
            chosen.append(test)
            spent += durations.get(test, 0.0)
        kept, dropped = kept + len(chosen), dropped + len(tests) - len(chosen)
        data["tests_by_mangled_function_name"][function] = chosen
    tmp = stats.with_suffix(".tmp")
    tmp.write_text(json.dumps(data))
    tmp.replace(stats)
    print(f"kept {kept} (function, test) pairs of {kept + dropped}: each function's fastest tests up to {seconds} s")


def wilson(detected: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a proportion detected/n."""
    if n == 0:
        return 0.0, 1.0
    p = detected / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def equivalent_names(path: Path) -> set[str]:
    """The mutants a survivors list argues equivalent: the rows ``| `name` | equivalent ... |`` of a
    Markdown table such as docs/mutation-survivors.md."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        sys.exit(f"cannot read the list of equivalent mutants {path}: {exc}")
    return set(re.findall(r"^\|\s*`(mm_pin\.[^`\s]+)`\s*\|\s*equivalent", text, flags=re.MULTILINE))


def report(by_module: dict[str, dict[str, str | None]], only: set[str] | None,
           equivalent: set[str] | None = None) -> None:
    """The table and the package's score. Mutants in ``equivalent`` that were missed leave both the
    count checked and the module's weight (its share of mutants that are not equivalent, as the
    sample estimates it): the score over the mutants a test can detect."""
    columns = ["killed", "timeout", "segfault", "survived", "no tests", "suspicious"]
    eq_column = "equivalent | " if equivalent is not None else ""
    print(f"| module | mutants | {'sampled | ' if only is not None else ''}checked | {' | '.join(columns)} | "
          f"{eq_column}score | 95 % interval |")
    print("|---" * (len(columns) + 5 + (only is not None) + (equivalent is not None)) + "|")
    total = sum(len(v) for v in by_module.values())
    estimate = variance = run_weight = 0.0
    all_checked = all_detected = all_chosen = 0
    empty = sorted(m for m, v in by_module.items() if not v)
    for module in sorted(m for m in by_module if by_module[m]):
        every = by_module[module]
        chosen = {k: v for k, v in every.items() if only is None or k in only}
        counts = Counter(v for v in chosen.values() if v is not None)
        checked = sum(counts[c] for c in DETECTED | MISSED)
        detected = sum(counts[c] for c in DETECTED)
        eq = sum(1 for k, v in chosen.items() if v in MISSED and k in (equivalent or ()))
        share = (checked - eq) / checked if checked else 1.0  # of the module's mutants, those not equivalent
        checked -= eq
        all_checked += checked
        all_detected += detected
        all_chosen += len(chosen) - eq
        if checked:
            p = detected / checked
            lo, hi = wilson(detected, checked)
            weight = share * len(every) / total
            estimate += weight * p
            run_weight += weight
            fpc = (len(every) - checked) / max(len(every) - 1, 1)  # finite population: 0 when all checked
            variance += weight * weight * p * (1 - p) / checked * fpc
            score, interval = f"{100 * p:.1f} %", ("exact" if checked == len(every) else
                                                  f"{100 * lo:.0f}–{100 * hi:.0f} %")
        else:
            score, interval = "—", "not run"
        cells = " | ".join(str(counts[c]) for c in columns) + (f" | {eq}" if equivalent is not None else "")
        sampled = f"{len(chosen)} | " if only is not None else ""
        print(f"| {module.removeprefix('mm_pin.')} | {len(every)} | {sampled}{checked} | {cells} | {score} "
              f"| {interval} |")
    if run_weight:  # the modules run stand for themselves: their weights are renormalised
        estimate, variance = estimate / run_weight, variance / run_weight**2
    half = 1.96 * math.sqrt(variance)
    print(f"\n{total} mutants in {len(by_module) - len(empty)} modules; {all_checked} checked, {all_detected} "
          f"detected. No mutants in: {', '.join(m.removeprefix('mm_pin.') for m in empty) or 'none'}.")
    if equivalent is not None:
        print("Mutants argued equivalent are left out of the checked ones and of each module's weight.")
    if all_checked:
        print(f"Package score (modules weighted by their mutant counts): {100 * estimate:.1f} % "
              f"± {100 * half:.1f} % (95 %), over the modules that were run.")
    if only is not None and all_chosen > all_checked:
        print(f"{all_chosen - all_checked} sampled mutants were not checked; counted as missed, the sample's "
              f"score is at least {100 * all_detected / all_chosen:.1f} %.")


def survivors(by_module: dict[str, dict[str, str | None]], only: set[str] | None, mutants: Path) -> None:
    """Print each missed mutant (survived, no tests, suspicious) with its changed lines."""
    import shutil
    import subprocess
    import sys

    beside = Path(sys.executable).with_name("mutmut")  # the environment's own, also when it is not on PATH
    mutmut = str(beside) if beside.exists() else shutil.which("mutmut")
    if mutmut is None:
        raise SystemExit("mutation_score.py survivors: mutmut is not installed (pip install -e '.[dev]')")
    for module in sorted(by_module):
        for name, status in sorted(by_module[module].items()):
            if status not in MISSED or (only is not None and name not in only):
                continue
            diff = subprocess.run([mutmut, "show", name], capture_output=True, text=True,
                                  cwd=mutants.resolve().parent).stdout.splitlines()
            old = " ".join(line[1:].strip() for line in diff if line.startswith("-") and not line.startswith("---"))
            new = " ".join(line[1:].strip() for line in diff if line.startswith("+") and not line.startswith("+++"))
            print(f"{name} [{status}]\n    - {old}\n    + {new}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", nargs="?", choices=["report", "sample", "budget", "survivors"], default="report")
    parser.add_argument("--mutants", type=Path, default=Path("mutants"), help="mutmut's work folder")
    parser.add_argument("--per-module", type=int, default=40, help="sample size per module (default 40)")
    parser.add_argument("--seed", type=int, default=0, help="the sample's seed (default 0)")
    parser.add_argument("--seconds", type=float, default=15.0, help="budget: tests per function (default 15 s)")
    parser.add_argument("--restore", action="store_true", help="budget: put the full map of the tests back")
    parser.add_argument("--sample-only", action="store_true", help="report only the sample's verdicts")
    parser.add_argument("--equivalent", type=Path, metavar="SURVIVORS.md",
                        help="report: leave out the mutants this list argues equivalent (docs/mutation-survivors.md)")
    args = parser.parse_args(argv)
    if args.per_module < 1:
        parser.error(f"--per-module must be at least 1, not {args.per_module}")
    if args.command == "budget":
        budget(args.mutants, None if args.restore else args.seconds)
        return
    by_module = verdicts(args.mutants)
    if args.command == "sample":
        print(" ".join(sample(by_module, args.per_module, args.seed)))
        return
    only = set(sample(by_module, args.per_module, args.seed)) if args.sample_only else None
    if args.command == "survivors":
        survivors(by_module, only, args.mutants)
    else:
        report(by_module, only, None if args.equivalent is None else equivalent_names(args.equivalent))


if __name__ == "__main__":
    main()
