"""Replay of a recorded stop through the gateway's own supervisor (``estop replay``).

A CAN log (the gateway's candump log, or any log python-can's :class:`can.LogReader` reads:
candump, Vector ASC and BLF, ASAM MDF 4 through asammdf, PCAN TRC, CSV; a bus map says which of
its channels is which bus) is fed, frame by frame and with its timestamps, into
:class:`estop.gateway.Supervisor`, the state machine the gateway binary runs, configured by the
same TOML. The result is the stop as the supervisor saw it (trigger, cause, plan, commands,
state timeline) and, where the log holds the gateway's own output frames, a frame-by-frame
comparison of those with what the supervisor produces now.

Exact replay. The frames alone do not determine a run: the binary ticks its control loop when
its run loop wakes, and a stop plan arrives when the planner thread finishes it. The gateway
records both, with the exact supervisor times, in ``<candump>.journal`` beside its candump log
(see ``crates/estop-gateway/src/journal.rs``); the candump timestamps are the run's origin plus
the supervisor time of each frame. With the journal the replay makes the very calls the run
made, at the very times, runs each planning job when the run received its result, and must
reproduce every output frame, bit for bit and at the same microsecond. Without it (another
tool's log) the replay ticks the supervisor at each deadline between frames and delivers each
plan at once, as an ideal shell would: the same decisions, commands that may differ in their
last bits; summary.json's ``cannot_prove`` lists what such a replay does not establish.

The package, one part per job: :mod:`~estop.replay.logs` (reading the log, the bus map and the
journal), :mod:`~estop.replay.drive` (driving the supervisor; every frame decoded by the
gateway's own codec), :mod:`~estop.replay.metrics` (the match, the measurements, the verdict)
and :mod:`~estop.replay.report` (timeline, figures, HTML).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from estop import verdicts
from estop._core import EstopError
from estop.replay import metrics, report
from estop.replay.drive import Output, Trace, drive
from estop.replay.logs import (
    JournalCall,
    LoggedFrame,
    Recording,
    ReplayError,
    parse_bus_map,
    read_journal,
    read_log,
)
from estop.replay.metrics import REPLAY_LIMITS, Match


class Replay(Trace):
    """What the supervisor did with the recording, and what it measures."""

    def compare(self) -> Match:
        """The log's output frames against the replay's, in order."""
        return metrics.compare(self)

    def measure(self) -> dict[str, Any]:
        """summary.json's measurements (None where not measurable; why in ``reasons``)."""
        return metrics.measure(self)

    def verdict(self, limits: Mapping[str, float]) -> verdicts.Verdict:
        """The stop against ``limits`` (keys of :data:`estop.verdicts.LIMITS`) and the match."""
        return metrics.judge(self.measure(), self.compare(), limits, exact=self.exact)

    def write(
        self, out: Path, limits: Mapping[str, float], *, command: str = "", fmt: str = "csv"
    ) -> tuple[dict[str, Any], verdicts.Verdict]:
        """Writes out/summary.json, out/timeline.<fmt> (csv, mf4 or mcap) and out/report.html;
        returns the summary and the verdict."""
        return report.write(self, out, limits, command=command, fmt=fmt)


def _config_text(config: str | Path) -> str:
    """The gateway's TOML: a path to read (a Path, or a one-line str ending in .toml), or the
    text itself."""
    if isinstance(config, Path) or (
        isinstance(config, str) and "\n" not in config and config.endswith(".toml")
    ):
        try:
            return Path(config).read_text()
        except OSError as e:
            raise ReplayError(f"`config`: {config}: {e.strerror}") from e
        except UnicodeDecodeError as e:
            raise ReplayError(f"`config`: {config}: not text ({e.reason})") from e
    if not isinstance(config, str):
        raise TypeError(f"`config`: expected TOML text or a path, got {type(config).__name__}")
    return config


def replay(
    log: str | Path,
    config: str | Path,
    *,
    journal: str | Path | None = None,
    bus_map: Mapping[str, str] | str | None = None,
) -> Replay:
    """Replays the CAN log ``log`` through a supervisor configured by ``config`` (the gateway's
    TOML: a ``.toml`` path or the text).

    ``journal``: the gateway's journal (default ``<log>.journal`` when present; ``""`` replays
    without it, as for a foreign log). ``bus_map``: which channel of the log is which bus (see
    :func:`read_log`). Raises :class:`ReplayError` for a log, journal, bus map or configuration
    that cannot be used.
    """
    text = _config_text(config)
    recording = read_log(log, text, journal, bus_map=bus_map)
    result = Replay(recording)
    try:
        drive(result, text)
    except EstopError as e:
        raise ReplayError(str(e)) from e
    return result


__all__ = [
    "REPLAY_LIMITS",
    "JournalCall",
    "LoggedFrame",
    "Match",
    "Output",
    "Recording",
    "Replay",
    "ReplayError",
    "parse_bus_map",
    "read_journal",
    "read_log",
    "replay",
]
