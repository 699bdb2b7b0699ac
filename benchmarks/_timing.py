"""Shared timing helper for the benchmarks: medians of interleaved batches."""

from __future__ import annotations

import statistics
import timeit
from collections.abc import Callable


def median_times(fns: dict[str, Callable[[], object]], number: int = 2000, repeat: int = 21) -> dict[str, float]:
    """Median time of one call [s] of each function.

    The functions are timed in turns (one batch of ``number`` calls each, ``repeat``
    rounds), so that a change of the machine's load during the run affects all alike.
    """
    for fn in fns.values():
        fn()  # warm up
    samples: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            samples[name].append(timeit.timeit(fn, number=number) / number)
    return {name: statistics.median(values) for name, values in samples.items()}
