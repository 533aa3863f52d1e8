"""A Monte Carlo campaign as the command line and the report run it, of a resolved scenario
(:class:`estop.inputs.Scenario`): a progress bar (:class:`Progress`), the run itself
(:func:`run_campaign`, in chunks, locally or on a Dask cluster) and what it reports
(:func:`tail_summary`: the summary, the tail quantiles, the failure probability and the worst
trials, each re-runnable alone)."""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any, TextIO

import numpy as np

from estop.inputs import Scenario
from estop.simulation import (
    FIELD_DESCRIPTIONS,
    FIELD_UNITS,
    TRIAL_FIELDS,
    MonteCarloResult,
    monte_carlo,
)

#: How many of the worst trials a campaign's summary lists.
WORST_LISTED = 10

#: The per-trial measurements a campaign's summary gives the worst (largest) value of: the
#: schema's real-valued results of a trial (between its index and its flags), less the rest
#: position's coordinates.
WORST_METRICS: tuple[str, ...] = tuple(
    name
    for name in TRIAL_FIELDS[1 : TRIAL_FIELDS.index("failed")]
    if name not in ("stop_x", "stop_y")
)


#: Set by the command line's Ctrl-C handler. Python drops a KeyboardInterrupt raised where it
#: cannot propagate (in a finaliser or a weakref callback, "Exception ignored in ..."); the flag
#: outlives it, and the next chunk's progress ends the campaign.
INTERRUPTED = threading.Event()


def check_interrupted() -> None:
    """KeyboardInterrupt if Ctrl-C was pressed since the command began."""
    if INTERRUPTED.is_set():
        raise KeyboardInterrupt


class Progress:
    """A one-line progress bar on a terminal; silent elsewhere."""

    def __init__(self, total: int, stream: TextIO, enabled: bool, label: str = "monte-carlo"):
        self.total, self.stream, self.enabled, self.label = total, stream, enabled, label
        self.start = time.perf_counter()

    def update(self, done: int) -> None:
        check_interrupted()
        if not self.enabled:
            return
        width = 30
        filled = int(width * done / max(self.total, 1))
        elapsed = time.perf_counter() - self.start
        eta = elapsed / done * (self.total - done) if done else 0.0
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} "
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
        check_interrupted()
        elapsed = time.perf_counter() - self.start
        eta = elapsed / done * (self.total - done) if done else 0.0
        self.stream.write(
            f"{self.label}: {done}/{self.total} trials, {elapsed:.1f} s (eta {eta:.1f} s)\n"
        )
        self.stream.flush()

    def close(self) -> None:
        pass


def run_campaign(
    setup: Scenario,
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
        mu=setup.friction,
        vehicle=setup.vehicle,
        plant=setup.plant,
        noise=setup.noise,
        traces=traces,
        threads=threads,
        worst=worst,
        sample_traces=sample_traces,
        law=setup.law,
        **setup.loop_arguments(),
        executor=executor,
        chunk=chunk,
        progress=progress,
    )


#: The tyre models by their code in the per-trial field ``tire`` (read from the schema's own
#: description of the field, "tyre model (0 linear, 1 fiala)").
TIRES: dict[int, str] = {
    int(code): name for code, name in re.findall(r"(\d+) (\w+)", FIELD_DESCRIPTIONS["tire"])
}


def drawn(values: Mapping[str, Any]) -> dict[str, Any]:
    """What a trial drew, for people: numbers, and the tyre model by its name."""
    out: dict[str, Any] = {k: float(v) for k, v in values.items()}
    if "tire" in out:
        out["tire"] = TIRES.get(int(out["tire"]), str(out["tire"]))
    return out


#: What a listed worst trial shows of its results.
WORST_ROW = ("max_lateral_error", "max_utilization", "stop_error", "time_off_path")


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
                **{name: float(getattr(mc, name)[i]) for name in WORST_ROW},
                "failed": bool(mc.failed[i]),
                "timed_out": bool(mc.timed_out[i]),
                "drawn": drawn({k: v[i] for k, v in mc.parameters.items()}),
            }
        )
    return rows


def tail_summary(mc: MonteCarloResult, wall: float) -> dict[str, Any]:
    """What a campaign reports, every quantity under its schema name: ``results`` (the trials,
    the plant, the wall time, the ``worst`` value of each of :data:`WORST_METRICS`, how many
    trials ``violated`` a circle, the ``fallbacks``), ``units``, ``quantiles`` (p50, p90, p99,
    p99.9 and max of max_lateral_error, stop_error, max_utilization and time_off_path, each
    with its 95 % bootstrap interval), ``failure_probability`` (with its Wilson and
    Clopper-Pearson intervals) and ``worst_trials``."""
    n = mc.trials
    s: dict[str, Any] = {
        "trials": n,
        "plant": mc.scenario.draws,
        "wall_time": wall,
        "worst": {name: float(np.max(getattr(mc, name), initial=0.0)) for name in WORST_METRICS},
        "violated": int(np.count_nonzero(mc.violated)),
        "fallbacks": int(np.sum(mc.fallbacks)),
    }
    return {
        "results": s,
        "units": {**{name: FIELD_UNITS[name] for name in WORST_METRICS}, "wall_time": "s"},
        "quantiles": mc.quantiles(),
        "failure_probability": mc.failure_probability(),
        "worst_trials": worst_trials(mc),
    }


class Campaigns:
    """Progress of campaigns run one after another, ``each`` trials apiece (the report's: the
    paper's plant, then the realistic one), fed the trials done over all of them: each bar
    counts its own campaign's trials (``200/200`` then ``1/200``, not ``201/400``)."""

    def __init__(self, bars: list[Progress | ChunkLog], each: int):
        self.bars, self.each = bars, max(each, 1)
        self.current = 0

    def update(self, done: int) -> None:
        check_interrupted()
        k = min(max(done - 1, 0) // self.each, len(self.bars) - 1)
        while self.current < k:
            self.bars[self.current].close()
            self.current += 1
        self.bars[k].update(done - k * self.each)

    def close(self) -> None:
        self.bars[self.current].close()


__all__ = [
    "TIRES",
    "WORST_LISTED",
    "WORST_METRICS",
    "WORST_ROW",
    "Campaigns",
    "ChunkLog",
    "Progress",
    "drawn",
    "run_campaign",
    "tail_summary",
    "worst_trials",
]
