"""Shared timing helper for the benchmarks: median of repeated batches."""

from __future__ import annotations

import statistics
import timeit
from collections.abc import Callable


def median_time(fn: Callable[[], object], number: int = 2000, repeat: int = 15) -> float:
    """Median over ``repeat`` batches of the mean time of one call [s]."""
    fn()  # warm up
    return statistics.median(t / number for t in timeit.repeat(fn, number=number, repeat=repeat))
