"""``estop monitor``: the gateway's state, live, from any python-can bus.

One line per ``EstopStatus`` heartbeat (10 Hz): the decoded status (state and the Autoware MRM
state it maps onto, :data:`estop.can.MRM_STATES`; armed, cause, plan source, counters) and what
the monitor sees on the bus itself — how long ago the last complete SafePath went by (the plan's
age) and the DBW command rate (BrakeCmd, ThrottleCmd and SteeringCmd frames per second over the
last second). ``--json`` prints one JSON object per line
instead.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import logging
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TextIO

from estop import _core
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
    _paths: _core.SafePathAssembler = field(default_factory=_core.SafePathAssembler)

    def __post_init__(self) -> None:
        self._status_id = estop_can.frame_id("EstopStatus")
        self._command_ids = {
            estop_can.frame_id(n) for n in ("BrakeCmd", "ThrottleCmd", "SteeringCmd")
        }

    def feed(self, frame_id: int, data: bytes, t: float, *, extended: bool = False) -> bool:
        """Account for one frame seen at time ``t``; True if it was an EstopStatus."""
        if extended:
            return False
        if frame_id in self._command_ids:
            self._commands.append(t)
        elif frame_id == self._status_id:
            try:
                self.status = estop_can.decode_status(data)
            except estop_can.CanCodecError:
                self.bad_status_frames += 1
                return False
            self.status_time = t
            return True
        else:
            # The gateway's own reassembly of the SafePath stream (a frame that does not
            # decode is one the gateway drops too).
            try:
                if self._paths.feed(frame_id, data) is not None:
                    self.plan_time = t
            except estop_can.CanCodecError:
                pass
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
            f"{s.state:<8} {s.mrm_state:<13} {'armed' if s.armed else 'unarmed':<7} "
            f"cause {s.cause:<15} "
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
        help="any other keyword of can.Bus (repeatable; default: none)",
    )
    p.add_argument("--json", action="store_true", help="one JSON object per status, per line")
    p.add_argument(
        "--count", type=int, metavar="N", help="stop after N status lines (default: no limit)"
    )
    p.add_argument(
        "--duration",
        type=_seconds,
        metavar="S",
        help="stop after S seconds, however the bus is doing (default: until Ctrl-C)",
    )
    p.add_argument(
        "--open-timeout",
        type=_seconds,
        metavar="S",
        help=f"give up (exit code 2) when the bus has not opened within S seconds (default: "
        f"--duration, or {OPEN_TIMEOUT:g} s without it); a bus lost after it opened is "
        "reopened until --duration ends",
    )


#: The wait between two attempts to open the bus: the first, doubled after each failure up to
#: the longest, s.
FIRST_RETRY = 0.25
LONGEST_RETRY = 4.0
#: How long a monitor without ``--duration`` or ``--open-timeout`` tries to open the bus, s.
OPEN_TIMEOUT = 10.0


class BusLost(Exception):
    """The bus stopped working after it opened (its ``recv`` failed, or returns nothing at
    once); carries the status lines printed before."""

    def __init__(self, reason: str, printed: int):
        super().__init__(reason)
        self.printed = printed


class BusUnusable(Exception):
    """The bus cannot be opened whatever the retries: an unknown interface, bad options, no
    python-can."""


def _reason(e: BaseException) -> str:
    text = str(e).strip() or type(e).__name__
    return text.splitlines()[0]


def _closed(bus: can.BusABC) -> bool:
    """True when ``bus`` is a socketcand bus whose server closed the connection. python-can
    reads the end of the stream as "no frame" (its ``recv`` spins until the timeout and returns
    None, forever), so the monitor looks at the socket itself: readable with nothing to read."""
    sock = getattr(bus, "_SocketCanDaemonBus__socket", None)
    if not isinstance(sock, socket.socket):
        return False
    if sock.fileno() < 0:
        return True
    try:
        return sock.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT) == b""
    except BlockingIOError:
        return False
    except OSError:
        return True


def _open_bus(args: argparse.Namespace) -> can.BusABC:
    """One attempt to open the bus of the command line. A retriable failure (nothing listens
    yet, no such device yet) raises OSError or can.CanError; one that no retry can mend raises
    :class:`BusUnusable`."""
    try:
        import can
    except ImportError as e:
        raise BusUnusable(f"python-can is needed ({e}): pip install 'estop[can]'") from e
    options: dict[str, Any] = dict(args.bus_option)
    for key in ("host", "port", "bitrate"):
        if getattr(args, key) is not None:
            options[key] = getattr(args, key)
    if args.interface == "socketcand" and args.host is not None and args.port is not None:
        # python-can's socketcand bus retries a refused connection for 10 s in a busy loop,
        # one warning per attempt, whatever the monitor's --duration: knock first, and open
        # the bus only when the server answers.
        with socket.create_connection((args.host, args.port), timeout=1.0):
            pass
    try:
        bus: can.BusABC = can.Bus(interface=args.interface, channel=args.channel, **options)
    except can.CanInterfaceNotImplementedError as e:
        raise BusUnusable(_reason(e)) from e
    except (TypeError, ValueError, NotImplementedError) as e:
        raise BusUnusable(_reason(e)) from e
    return bus


class BusLink:
    """Opens the bus, and reopens it after a loss, with back-off (:data:`FIRST_RETRY` doubled up
    to :data:`LONGEST_RETRY`), writing one line to ``log`` per change of state (opened, lost,
    failing for a new reason), never one per attempt.

    ``opener`` makes one attempt (OSError or can.CanError when it may work later,
    :class:`BusUnusable` when it never will); ``clock`` and ``sleep`` are injectable for tests.
    """

    def __init__(
        self,
        opener: Callable[[], can.BusABC],
        name: str,
        log: TextIO,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        stop: threading.Event | None = None,
    ):
        self.opener, self.name, self.log = opener, name, log
        self.clock, self.sleep, self.stop = clock, sleep, stop
        self.attempts = 0
        self.opened = 0
        self.last_failure: str | None = None
        self._shown: str | None = None

    def _say(self, text: str) -> None:
        self.log.write(f"estop monitor: {text}\n")
        self.log.flush()

    def open(self, until: float | None) -> can.BusABC | None:
        """The open bus, or None when ``until`` (a ``clock`` time) passed first, or ``stop``
        was set."""
        import can

        delay = FIRST_RETRY
        while True:
            self.attempts += 1
            try:
                bus = self.opener()
            except (OSError, can.CanError) as e:
                reason = _reason(e)
            else:
                self.opened += 1
                self._shown = None
                self._say(f"{self.name}: open")
                return bus
            self.last_failure = reason
            if reason != self._shown:
                self._shown = reason
                left = "" if until is None else f" for up to {max(0.0, until - self.clock()):.1f} s"
                self._say(
                    f"{self.name}: not open ({reason}); retrying every {FIRST_RETRY:g} to "
                    f"{LONGEST_RETRY:g} s{left}"
                )
            now = self.clock()
            if (until is not None and now >= until) or (self.stop and self.stop.is_set()):
                return None
            self.sleep(delay if until is None else min(delay, until - now))
            delay = min(2.0 * delay, LONGEST_RETRY)

    def lost(self, reason: str) -> None:
        """The bus that was open stopped working."""
        self._shown = None
        self._say(f"{self.name}: lost ({reason}); reopening")


def run_monitor(
    bus: can.BusABC,
    out: TextIO,
    *,
    as_json: bool = False,
    count: int | None = None,
    duration: float | None = None,
    until: float | None = None,
    monitor: StatusMonitor | None = None,
    stop: threading.Event | None = None,
) -> int:
    """Print the gateway's status from ``bus`` until ``count`` lines, ``duration`` s or the
    ``time.monotonic`` time ``until``; returns the number of status lines printed. A bus that
    fails, or whose server closed the connection, raises :class:`BusLost`. ``stop`` (set by
    Ctrl-C) ends it too, within one ``recv`` (0.5 s)."""
    import can

    monitor = monitor if monitor is not None else StatusMonitor()
    printed = 0
    end = until
    if duration is not None:
        end = time.monotonic() + duration if end is None else min(end, time.monotonic() + duration)
    try:
        while (count is None or printed < count) and not (stop is not None and stop.is_set()):
            timeout = 0.5 if end is None else max(0.0, min(0.5, end - time.monotonic()))
            try:
                msg = bus.recv(timeout)
            except (OSError, can.CanError) as e:
                raise BusLost(_reason(e), printed) from e
            if msg is None:
                if _closed(bus):
                    raise BusLost("the server closed the connection", printed)
            else:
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
    except KeyboardInterrupt:
        pass  # Ctrl-C ends the run as --duration does
    return printed


def _fail(message: str) -> int:
    print(f"estop monitor: error: {message}", file=sys.stderr)
    return 2


def _bus_name(args: argparse.Namespace) -> str:
    where = f" at {args.host}:{args.port}" if args.host is not None else ""
    return f"the {args.interface} bus on channel {args.channel!r}{where}"


def _on_interrupt(stop: threading.Event) -> Any:
    """SIGINT sets ``stop`` (in the main thread; elsewhere Ctrl-C stays KeyboardInterrupt);
    returns the handler it replaced, or None."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGINT, lambda _signum, _frame: stop.set())


def cmd_monitor(args: argparse.Namespace) -> int:
    """``estop monitor``: 0 when a status was seen, 1 when the bus opened but none came, 2 for
    bad arguments or a bus that never opened. ``--duration`` and ``--count`` bound the whole
    run, the attempts to open the bus included; Ctrl-C ends it like ``--duration``."""
    if args.count is not None and args.count < 1:
        return _fail(f"--count must be at least 1, got {args.count}")
    # python-can's import (a second or more where it finds asammdf, which it imports for MF4)
    # is no part of the wait for the bus.
    with contextlib.suppress(ImportError):
        import can  # noqa: F401
    start = time.monotonic()
    end = None if args.duration is None else start + args.duration
    wait = args.open_timeout if args.open_timeout is not None else args.duration or OPEN_TIMEOUT
    open_until = start + wait if end is None else min(end, start + wait)
    name = _bus_name(args)
    # Ctrl-C sets a flag the loops look at, rather than raising wherever the interpreter is (a
    # status printed but not yet counted would read as none): the run ends within 0.5 s.
    stop = threading.Event()

    def sleep(seconds: float) -> None:
        stop.wait(seconds)  # a back-off that Ctrl-C cuts short

    link = BusLink(lambda: _open_bus(args), name, sys.stderr, sleep=sleep, stop=stop)
    monitor = StatusMonitor()
    printed = 0
    # python-can's socketcand bus warns on every refused connection and every frame split
    # across TCP reads: the monitor says what matters itself, one line per change.
    chatter = logging.getLogger("can.interfaces.socketcand")
    level = chatter.level
    chatter.setLevel(logging.ERROR)
    handler = _on_interrupt(stop)
    try:
        while args.count is None or printed < args.count:
            bus = link.open(open_until if link.opened == 0 else end)
            if bus is None:
                break
            remaining = None if args.count is None else args.count - printed
            try:
                printed += run_monitor(
                    bus,
                    sys.stdout,
                    as_json=args.json,
                    count=remaining,
                    until=end,
                    monitor=monitor,
                    stop=stop,
                )
                break
            except BusLost as e:
                printed += e.printed
                link.lost(str(e))
            finally:
                bus.shutdown()
    except BusUnusable as e:
        return _fail(f"cannot open {name}: {e}")
    except KeyboardInterrupt:
        pass
    finally:
        chatter.setLevel(level)
        if handler is not None:
            signal.signal(signal.SIGINT, handler)
    if link.opened == 0:
        return _fail(
            f"{name} did not open within {time.monotonic() - start:.1f} s ({link.attempts} "
            f"attempts; last: {link.last_failure})"
        )
    if printed == 0:
        print("estop monitor: no EstopStatus received", file=sys.stderr)
        return 1
    return 0


__all__ = [
    "FIRST_RETRY",
    "LONGEST_RETRY",
    "OPEN_TIMEOUT",
    "RATE_WINDOW",
    "BusLink",
    "BusLost",
    "BusUnusable",
    "StatusMonitor",
    "add_monitor_arguments",
    "cmd_monitor",
    "run_monitor",
]
