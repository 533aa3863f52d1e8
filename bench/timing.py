"""Timing helpers shared by the benchmark scripts: medians and spreads, never single runs."""

from __future__ import annotations

import json
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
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


def write_result(result: dict[str, Any]) -> None:
    """Writes a benchmark's result as JSON to the file named by the first argument, or prints
    it when there is none."""
    text = json.dumps(result, indent=2)
    if len(sys.argv) > 1:
        Path(sys.argv[1]).write_text(text + "\n")
    else:
        print(text)
