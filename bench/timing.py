"""Timing helpers shared by the benchmark scripts: medians and spreads, never single runs."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class Stats:
    """Per-call time in seconds over repeated samples."""

    median: float
    q1: float
    q3: float
    samples: int
    calls_per_sample: int

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


def measure(fn: Callable[[], object], *, samples: int = 15, min_sample_time: float = 0.02) -> Stats:
    """Time ``fn``: calibrate the calls per sample to last ``min_sample_time``, then take
    ``samples`` samples and report the median and quartiles of the per-call time."""
    fn()  # warm up (imports, caches, first-call allocation)
    calls = 1
    while True:
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        elapsed = time.perf_counter() - start
        if elapsed >= min_sample_time or calls >= 1 << 20:
            break
        calls *= 2
    per_call = []
    for _ in range(samples):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        per_call.append((time.perf_counter() - start) / calls)
    q = statistics.quantiles(per_call, n=4)
    return Stats(statistics.median(per_call), q[0], q[2], samples, calls)
