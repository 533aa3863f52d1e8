"""``estop monitor``: the gateway's state, live, from any python-can bus.

One line per ``EstopStatus`` heartbeat (10 Hz): the decoded status (state, armed, cause, plan
source, counters) and what the monitor sees on the bus itself — how long ago the last complete
SafePath went by (the plan's age) and the DBW command rate (BrakeCmd, ThrottleCmd and
SteeringCmd frames per second over the last second). ``--json`` prints one JSON object per line
instead.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TextIO

from estop import can as estop_can

if TYPE_CHECKING:
    import can

#: Window of the command rate, s.
RATE_WINDOW = 1.0


@dataclass
class StatusMonitor:
    """What a monitor has seen on one bus; fed frame by frame with their timestamps (s)."""

    status: estop_can.EstopStatus | None = None
    status_time: float | None = None
    plan_time: float | None = None
    bad_status_frames: int = 0
    _commands: collections.deque[float] = field(default_factory=collections.deque)
    _path: dict[int, tuple[int, set[int]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._ids = {
            name: estop_can.frame_id(name)
            for name in (
                "EstopStatus",
                "BrakeCmd",
                "ThrottleCmd",
                "SteeringCmd",
                "SafePathHeader",
                "SafePath",
            )
        }
        self._command_ids = {self._ids[n] for n in ("BrakeCmd", "ThrottleCmd", "SteeringCmd")}
        db = estop_can.database()
        self._header = db.get_message_by_name("SafePathHeader")
        self._point = db.get_message_by_name("SafePath")

    def feed(self, frame_id: int, data: bytes, t: float, *, extended: bool = False) -> bool:
        """Account for one frame seen at time ``t``; True if it was an EstopStatus."""
        if extended:
            return False
        if frame_id in self._command_ids:
            self._commands.append(t)
        elif frame_id == self._ids["SafePathHeader"] and len(data) == self._header.length:
            v = self._header.decode(data, decode_choices=False, scaling=False)
            self._path[int(v["SEQ"])] = (int(v["POINTS"]), set())
        elif frame_id == self._ids["SafePath"] and len(data) == self._point.length:
            v = self._point.decode(data, decode_choices=False, scaling=False)
            seq = int(v["SEQ"])
            if seq in self._path:
                count, seen = self._path[seq]
                seen.add(int(v["INDEX"]))
                if len(seen) >= count:
                    self.plan_time = t
                    del self._path[seq]
        elif frame_id == self._ids["EstopStatus"]:
            try:
                self.status = estop_can.decode_status(data)
            except estop_can.CanCodecError:
                self.bad_status_frames += 1
                return False
            self.status_time = t
            return True
        while self._commands and self._commands[0] < t - RATE_WINDOW:
            self._commands.popleft()
        return False

    def commands_per_second(self, t: float) -> float:
        """DBW command frames per second over the last :data:`RATE_WINDOW`."""
        return sum(1 for c in self._commands if c >= t - RATE_WINDOW) / RATE_WINDOW

    def plan_age(self, t: float) -> float | None:
        """Seconds since the last complete SafePath went by, or None if none did."""
        return None if self.plan_time is None else max(0.0, t - self.plan_time)

    def record(self, t: float) -> dict[str, Any]:
        """The current view as a JSON-ready dict."""
        status = self.status.as_dict() if self.status else {}
        age = self.plan_age(t)
        return {
            "time": t,
            **status,
            "plan_age_s": None if age is None else round(age, 3),
            "commands_per_s": round(self.commands_per_second(t), 1),
        }

    def line(self, t: float) -> str:
        """The one-line human view."""
        s = self.status
        if s is None:
            return "no EstopStatus yet"
        age = self.plan_age(t)
        plan = f"{s.plan_source}{' ready' if s.plan_ready else ''}"
        return (
            f"{time.strftime('%H:%M:%S', time.localtime(t))}.{int(t % 1 * 1000):03d} "
            f"{s.state:<8} {'armed' if s.armed else 'unarmed':<7} cause {s.cause:<15} "
            f"plan {plan:<24} age {'-' if age is None else f'{age:.2f} s':>7}  "
            f"commands {self.commands_per_second(t):5.1f}/s  misses {s.deadline_misses} "
            f"blocked {s.blocked} replans {s.replans}"
        )


def _option(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    parsed: Any = value
    for kind in (int, float):
        try:
            parsed = kind(value)
            break
        except ValueError:
            continue
    return key, parsed


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (v > 0.0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return v


def add_monitor_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``estop monitor``."""
    p.add_argument(
        "--interface",
        required=True,
        help="python-can interface: socketcan, socketcand, virtual, pcan, kvaser, ...",
    )
    p.add_argument("--channel", required=True, help="the interface's channel (can0, autonomy)")
    p.add_argument("--host", help="server address (socketcand)")
    p.add_argument("--port", type=int, help="server port (socketcand)")
    p.add_argument("--bitrate", type=int, help="bit/s, for interfaces that set it")
    p.add_argument(
        "-o",
        "--bus-option",
        type=_option,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any other keyword of can.Bus (repeatable)",
    )
    p.add_argument("--json", action="store_true", help="one JSON object per status, per line")
    p.add_argument("--count", type=int, help="stop after this many status lines")
    p.add_argument("--duration", type=_seconds, metavar="S", help="stop after S seconds")


def _open_bus(args: argparse.Namespace) -> can.BusABC:
    import can

    options: dict[str, Any] = dict(args.bus_option)
    for key in ("host", "port", "bitrate"):
        if getattr(args, key) is not None:
            options[key] = getattr(args, key)
    bus: can.BusABC = can.Bus(interface=args.interface, channel=args.channel, **options)
    return bus


def run_monitor(
    bus: can.BusABC,
    out: TextIO,
    *,
    as_json: bool = False,
    count: int | None = None,
    duration: float | None = None,
) -> int:
    """Print the gateway's status from ``bus`` until ``count`` lines or ``duration`` s; returns
    the number of status lines printed."""
    monitor = StatusMonitor()
    printed = 0
    end = None if duration is None else time.monotonic() + duration
    while count is None or printed < count:
        timeout = 0.5 if end is None else max(0.0, min(0.5, end - time.monotonic()))
        msg = bus.recv(timeout)
        if msg is not None:
            t = float(msg.timestamp) or time.time()
            if monitor.feed(
                msg.arbitration_id, bytes(msg.data), t, extended=bool(msg.is_extended_id)
            ):
                text = json.dumps(monitor.record(t)) if as_json else monitor.line(t)
                out.write(text + "\n")
                out.flush()
                printed += 1
        if end is not None and time.monotonic() >= end:
            break
    return printed


def _fail(message: str) -> int:
    print(f"estop monitor: error: {message}", file=sys.stderr)
    return 2


def cmd_monitor(args: argparse.Namespace) -> int:
    """``estop monitor``: 0 when a status was seen, 1 when none came, 2 for bad arguments or a
    bus that cannot be opened."""
    if args.count is not None and args.count < 1:
        return _fail(f"--count must be at least 1, got {args.count}")
    try:
        bus = _open_bus(args)
    except ImportError as e:
        return _fail(f"python-can is needed ({e}): pip install 'estop[can]'")
    except Exception as e:  # python-can raises interface-specific errors
        return _fail(f"cannot open the {args.interface} bus on channel {args.channel!r}: {e}")
    try:
        printed = run_monitor(
            bus, sys.stdout, as_json=args.json, count=args.count, duration=args.duration
        )
    except KeyboardInterrupt:
        return 0
    finally:
        bus.shutdown()
    if printed == 0:
        print("estop monitor: no EstopStatus received", file=sys.stderr)
        return 1
    return 0


__all__ = ["RATE_WINDOW", "StatusMonitor", "add_monitor_arguments", "cmd_monitor", "run_monitor"]
