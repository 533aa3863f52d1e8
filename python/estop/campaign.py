"""A Monte Carlo campaign as the command line and the report run it: the resolved scenario
(:class:`Setup`), a progress bar (:class:`Progress`), the run itself (:func:`run_campaign`, in
chunks, locally or on a Dask cluster) and what it reports (:func:`tail_summary`: the summary,
the tail quantiles, the failure probability and the worst trials, each re-runnable alone)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np
import numpy.typing as npt

from estop._core import Vehicle
from estop.simulation import MonteCarloResult, PlantArgument, monte_carlo

#: How many of the worst trials a campaign's summary lists.
WORST_LISTED = 10


@dataclass(frozen=True)
class Setup:
    """The resolved scenario of a command line (or of a report section)."""

    name: str
    waypoints: npt.NDArray[np.float64]
    speed: float
    profile: str
    mu: float
    vehicle: Vehicle
    seed: int
    noise: bool
    plant: PlantArgument
    #: The path-tracking law (None: ``estop.DEFAULTS["law"]``).
    law: str | None = None


class Progress:
    """A one-line progress bar on a terminal; silent elsewhere."""

    def __init__(self, total: int, stream: TextIO, enabled: bool):
        self.total, self.stream, self.enabled = total, stream, enabled
        self.start = time.perf_counter()

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        width = 30
        filled = int(width * done / max(self.total, 1))
        elapsed = time.perf_counter() - self.start
        eta = elapsed / done * (self.total - done) if done else 0.0
        self.stream.write(
            f"\rmonte-carlo [{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} "
            f"{elapsed:5.1f} s (eta {eta:4.1f} s)"
        )
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


class ChunkLog:
    """Progress where there is no terminal (a pipe, a CI log): one line per chunk of trials."""

    def __init__(self, total: int, stream: TextIO, label: str = "monte-carlo"):
        self.total, self.stream, self.label = total, stream, label
        self.start = time.perf_counter()

    def update(self, done: int) -> None:
        elapsed = time.perf_counter() - self.start
        eta = elapsed / done * (self.total - done) if done else 0.0
        self.stream.write(
            f"{self.label}: {done}/{self.total} trials, {elapsed:.1f} s (eta {eta:.1f} s)\n"
        )
        self.stream.flush()

    def close(self) -> None:
        pass


def run_campaign(
    setup: Setup,
    trials: int,
    *,
    traces: bool = False,
    chunk: int | None = 100,
    threads: int | None = None,
    progress: Callable[[int], None] | None = None,
    executor: Any = None,
    worst: int | None = None,
    sample_traces: int | None = None,
) -> MonteCarloResult:
    """Run a campaign in chunks (results are identical to one call), reporting progress; on
    `executor` (a Dask client) when given. ``traces`` keeps every trial's trace; otherwise the
    worst and a uniform sample (``worst``, ``sample_traces``)."""
    return monte_carlo(
        setup.waypoints,
        setup.speed,
        trials=trials,
        seed=setup.seed,
        profile=setup.profile,
        mu=setup.mu,
        vehicle=setup.vehicle,
        plant=setup.plant,
        noise=setup.noise,
        traces=traces,
        threads=threads,
        worst=worst,
        sample_traces=sample_traces,
        law=setup.law,
        executor=executor,
        chunk=chunk,
        progress=progress,
    )


def worst_trials(mc: MonteCarloResult, count: int = WORST_LISTED) -> list[dict[str, Any]]:
    """The `count` trials with the largest peak |e1|: each its ``SEED:INDEX`` (what ``estop
    simulate --trial`` re-runs), its metrics and what it drew."""
    seed = mc.scenario.seed
    rows = []
    for i in mc.worst("max_lateral_error", count):
        trial = int(mc.trial[i])
        rows.append(
            {
                "trial": f"{seed}:{trial}",
                "max_lateral_error_m": float(mc.max_lateral_error[i]),
                "max_utilization": float(mc.max_utilization[i]),
                "stop_error_m": float(mc.stop_error[i]),
                "time_off_path_s": float(mc.time_off_path[i]),
                "failed": bool(mc.failed[i]),
                "timed_out": bool(mc.timed_out[i]),
                "drawn": {k: float(v[i]) for k, v in mc.parameters.items()},
            }
        )
    return rows


def tail_summary(mc: MonteCarloResult, wall: float) -> dict[str, Any]:
    """What a campaign reports: the summary (with the wall time), ``quantiles`` (p50, p90,
    p99, p99.9 and max of peak |e1|, stop error, worst-axle utilisation and time off the path,
    each with its 95 % bootstrap interval), ``failure_probability`` (with its Wilson and
    Clopper-Pearson intervals) and ``worst_trials``."""
    s: dict[str, Any] = dict(mc.summary())
    s["wall_time_s"] = wall
    s["plant"] = mc.scenario.draws
    return {
        "results": s,
        "quantiles": mc.quantiles(),
        "failure_probability": mc.failure_probability(),
        "worst_trials": worst_trials(mc),
    }


__all__ = [
    "WORST_LISTED",
    "ChunkLog",
    "Progress",
    "Setup",
    "run_campaign",
    "tail_summary",
    "worst_trials",
]
