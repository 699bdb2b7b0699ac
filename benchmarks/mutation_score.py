"""The mutation score of the package, per module, from mutmut's work folder (docs/validation.md).

A whole `make mutate` of every module is tens of thousands of mutants: many hours on 2 cores. This
script gives the score two ways:

* ``sample``: prints the names of a seeded random sample of every module's mutants (``--per-module``
  of each, all of a smaller module), for ``make mutate MUTANTS="$(python benchmarks/mutation_score.py
  sample)"``. mutmut must have generated the mutants (any ``make mutate`` run does, first thing).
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
import sys
from collections import Counter
from pathlib import Path

DETECTED = {"killed", "timeout", "segfault", "caught by type check"}
MISSED = {"survived", "no tests", "suspicious"}
# mutmut's exit codes (mutmut/stats.py); anything else is "suspicious"
STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped",
          36: "timeout", 24: "timeout", -24: "timeout", 152: "timeout", 255: "timeout",
          -11: "segfault", -9: "segfault", 37: "caught by type check", 2: "interrupted"}


def verdicts(mutants: Path) -> dict[str, dict[str, str | None]]:
    """Every mutant's status, by module (``mm_pin.qp``), from the ``.meta`` files mutmut writes."""
    files = sorted((mutants / "mm_pin").glob("*.py.meta"))
    if not files:
        sys.exit(f"no mutants in {mutants}/mm_pin: run `make mutate` (it generates them) first")
    out: dict[str, dict[str, str | None]] = {}
    for meta in files:
        codes = json.loads(meta.read_text())["exit_code_by_key"]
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


def wilson(detected: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a proportion detected/n."""
    if n == 0:
        return 0.0, 1.0
    p = detected / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def report(by_module: dict[str, dict[str, str | None]], only: set[str] | None) -> None:
    columns = ["killed", "timeout", "segfault", "survived", "no tests", "suspicious"]
    print(f"| module | mutants | checked | {' | '.join(columns)} | score | 95 % interval |")
    print("|---" * (len(columns) + 5) + "|")
    total = sum(len(v) for v in by_module.values())
    estimate = variance = 0.0
    all_checked = all_detected = 0
    empty = sorted(m for m, v in by_module.items() if not v)
    for module in sorted(m for m in by_module if by_module[m]):
        every = by_module[module]
        chosen = {k: v for k, v in every.items() if only is None or k in only}
        counts = Counter(v for v in chosen.values() if v is not None)
        checked = sum(counts[c] for c in DETECTED | MISSED)
        detected = sum(counts[c] for c in DETECTED)
        all_checked += checked
        all_detected += detected
        if checked:
            p = detected / checked
            lo, hi = wilson(detected, checked)
            weight = len(every) / total
            estimate += weight * p
            fpc = (len(every) - checked) / max(len(every) - 1, 1)  # finite population: 0 when all checked
            variance += weight * weight * p * (1 - p) / checked * fpc
            score, interval = f"{100 * p:.1f} %", ("exact" if checked == len(every) else
                                                  f"{100 * lo:.0f}–{100 * hi:.0f} %")
        else:
            score, interval = "—", "not run"
        cells = " | ".join(str(counts[c]) for c in columns)
        print(f"| {module.removeprefix('mm_pin.')} | {len(every)} | {checked} | {cells} | {score} | {interval} |")
    half = 1.96 * math.sqrt(variance)
    print(f"\n{total} mutants in {len(by_module) - len(empty)} modules; {all_checked} checked, {all_detected} "
          f"detected. No mutants in: {', '.join(m.removeprefix('mm_pin.') for m in empty) or 'none'}.")
    if all_checked:
        print(f"Package score (modules weighted by their mutant counts): {100 * estimate:.1f} % "
              f"± {100 * half:.1f} % (95 %), over the modules that were run.")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", nargs="?", choices=["report", "sample"], default="report")
    parser.add_argument("--mutants", type=Path, default=Path("mutants"), help="mutmut's work folder")
    parser.add_argument("--per-module", type=int, default=40, help="sample size per module (default 40)")
    parser.add_argument("--seed", type=int, default=0, help="the sample's seed (default 0)")
    parser.add_argument("--sample-only", action="store_true", help="report only the sample's verdicts")
    args = parser.parse_args(argv)
    if args.per_module < 1:
        parser.error(f"--per-module must be at least 1, not {args.per_module}")
    by_module = verdicts(args.mutants)
    if args.command == "sample":
        print(" ".join(sample(by_module, args.per_module, args.seed)))
    else:
        only = set(sample(by_module, args.per_module, args.seed)) if args.sample_only else None
        report(by_module, only)


if __name__ == "__main__":
    main()
