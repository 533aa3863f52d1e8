"""Replay of a recorded stop through the gateway's own supervisor (``estop replay``).

A CAN log (the gateway's candump log, or any log python-can's :class:`can.LogReader` reads:
candump, ASC, BLF, CSV, ...) is fed, frame by frame and with its timestamps, into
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
last bits.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from estop import verdicts
from estop._core import EstopError
from estop.gateway import Supervisor

#: The limits a replayed stop is judged by (utilisation is not measurable from a CAN log).
REPLAY_LIMITS = (
    verdicts.LATERAL_ERROR,
    verdicts.STOP_ERROR,
    verdicts.REACTION_TIME,
    verdicts.COMMAND_GAP,
)

#: DBW command IDs (python/estop/estop.dbc): BrakeCmd, ThrottleCmd, SteeringCmd.
BRAKE_CMD, THROTTLE_CMD, STEERING_CMD = 0x060, 0x062, 0x064
STEERING_REPORT = 0x065
POSE, POSE_MOTION = 0x0A0, 0x0A1
SAFE_PATH_HEADER, SAFE_PATH_POINT = 0x0B0, 0x0B1
DBW_COMMANDS = (BRAKE_CMD, THROTTLE_CMD, STEERING_CMD)
#: BrakeCmd CMD_TYPE values whose PCMD is a torque, N·m per bit.
TORQUE_TYPES = (3, 4)

_GATEWAY_LINE = re.compile(
    r"^\((\d+)\.(\d{6})\) (autonomy|vehicle)-(rx|tx) "
    r"([0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})#(R\d|[0-9A-Fa-f]*)$"
)


class ReplayError(EstopError, ValueError):
    """A log, journal or configuration that cannot be replayed (names the file and line)."""


@dataclass(frozen=True)
class LoggedFrame:
    """One frame of the log. ``t_us``: its timestamp, integer µs (the log's own clock)."""

    t_us: int
    bus: str
    rx: bool
    id: int
    data: bytes
    extended: bool = False
    remote: bool = False

    def key(self) -> tuple[str, int, bool, bool, bytes]:
        return (self.bus, self.id, self.extended, self.remote, self.data)

    def text(self) -> str:
        ident = f"{self.id:08X}" if self.extended else f"{self.id:03X}"
        body = f"R{len(self.data)}" if self.remote else self.data.hex().upper()
        return f"{self.bus} {ident}#{body}"


@dataclass(frozen=True)
class JournalCall:
    """A supervisor call of the run that is not a received frame (see the module doc)."""

    t_us: int
    rx: int
    kind: str
    argument: str = ""
    line: int = 0


@dataclass
class Recording:
    """A log to replay: its frames, the supervisor time origin of their timestamps, and the
    run's journal when there is one."""

    path: Path
    frames: list[LoggedFrame]
    origin_us: int
    journal: list[JournalCall] | None
    format: str

    @property
    def received(self) -> list[LoggedFrame]:
        return [f for f in self.frames if f.rx]

    @property
    def sent(self) -> list[LoggedFrame]:
        return [f for f in self.frames if not f.rx]


def _gateway_frames(path: Path, lines: Sequence[str]) -> list[LoggedFrame] | None:
    """The frames of a gateway candump log, or None if ``lines`` are not one."""
    frames: list[LoggedFrame] = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        m = _GATEWAY_LINE.match(line.strip())
        if m is None:
            if frames:
                raise ReplayError(
                    f"`log`: {path}:{number}: not a line of the gateway's log: {line!r}"
                )
            return None
        secs, micros, bus, direction, ident, body = m.groups()
        remote = body.startswith("R")
        data = bytes(int(body[1:])) if remote else bytes.fromhex(body)
        frames.append(
            LoggedFrame(
                t_us=int(secs) * 1_000_000 + int(micros),
                bus=bus,
                rx=direction == "rx",
                id=int(ident, 16),
                data=data,
                extended=len(ident) == 8,
                remote=remote,
            )
        )
    return frames


def _bus_names(config_text: str) -> dict[str, str]:
    """Channel name → bus: the bus names themselves and the configured interfaces."""
    names = {"autonomy": "autonomy", "vehicle": "vehicle"}
    try:
        buses = tomllib.loads(config_text).get("buses", {})
    except tomllib.TOMLDecodeError:
        buses = {}
    names[str(buses.get("autonomy", "can0"))] = "autonomy"
    names[str(buses.get("vehicle", "can1"))] = "vehicle"
    return names


def _python_can_frames(path: Path, config_text: str) -> list[LoggedFrame]:
    import can

    names = _bus_names(config_text)
    frames: list[LoggedFrame] = []
    try:
        reader = can.LogReader(str(path))
    except (ValueError, OSError) as e:
        raise ReplayError(f"`log`: {path}: python-can cannot read it: {e}") from e
    with reader:
        for n, msg in enumerate(reader, 1):
            frames.append(_python_can_frame(path, n, msg, names))
    return frames


def _python_can_frame(path: Path, n: int, msg: Any, names: Mapping[str, str]) -> LoggedFrame:
    channel = str(msg.channel)
    rx = bool(msg.is_rx)
    for suffix, is_rx in (("-rx", True), ("-tx", False)):
        if channel.endswith(suffix):
            channel, rx = channel[: -len(suffix)], is_rx
    bus = names.get(channel)
    if bus is None:
        interfaces = sorted(k for k in names if k not in ("autonomy", "vehicle"))
        raise ReplayError(
            f"`log`: {path}: frame {n} is on channel {channel!r}, neither bus (autonomy, "
            f"vehicle, or the [buses] interfaces {interfaces})"
        )
    return LoggedFrame(
        t_us=round(float(msg.timestamp) * 1e6),
        bus=bus,
        rx=rx,
        id=int(msg.arbitration_id),
        data=bytes(msg.dlc) if msg.is_remote_frame else bytes(msg.data),
        extended=bool(msg.is_extended_id),
        remote=bool(msg.is_remote_frame),
    )


def read_journal(journal: str | Path) -> tuple[int, list[JournalCall]]:
    """The last run of a gateway journal: its origin (µs since the epoch) and its calls."""
    if not isinstance(journal, str | Path):
        raise TypeError(f"`journal`: expected a path, got {type(journal).__name__}")
    path = Path(journal)
    try:
        text = path.read_text()
    except OSError as e:
        raise ReplayError(f"`journal`: {path}: {e.strerror}") from e
    except UnicodeDecodeError as e:
        raise ReplayError(f"`journal`: {path}: not text ({e.reason})") from e
    origin: int | None = None
    calls: list[JournalCall] = []
    for number, line in enumerate(text.splitlines(), 1):
        words = line.split()
        if not words:
            continue
        try:
            if words[0] == "start" and len(words) == 2:
                origin, calls = int(words[1]), []
                continue
            t_us, rx, kind = int(words[0]), int(words[1]), words[2]
            argument = words[3] if len(words) > 3 else ""
        except (ValueError, IndexError):
            raise ReplayError(f"`journal`: {path}:{number}: not a journal line: {line!r}") from None
        if kind not in ("tick", "plan", "local") or (kind != "tick") != (len(words) == 4):
            raise ReplayError(f"`journal`: {path}:{number}: not a journal line: {line!r}")
        calls.append(JournalCall(t_us, rx, kind, argument, number))
    if origin is None:
        raise ReplayError(f"`journal`: {path}: no `start` line: not a gateway journal")
    return origin, calls


def read_log(
    log: str | Path, config_text: str = "", journal: str | Path | None = None
) -> Recording:
    """Reads a CAN log (and the gateway's journal beside it, ``<log>.journal``, when present).

    ``config_text``: the gateway's TOML, for the names of its interfaces (``[buses]``) in a
    python-can log. ``journal``: another journal file; ``""`` ignores the journal (a replay as
    from a foreign log)."""
    if not isinstance(log, str | Path):
        raise TypeError(f"`log`: expected a path, got {type(log).__name__}")
    if not isinstance(config_text, str):
        raise TypeError(f"`config_text`: expected TOML text, got {type(config_text).__name__}")
    if journal is not None and not isinstance(journal, str | Path):
        raise TypeError(f"`journal`: expected a path, got {type(journal).__name__}")
    path = Path(log)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise ReplayError(f"`log`: {path}: {e.strerror}") from e
    frames: list[LoggedFrame] | None = None
    try:
        frames = _gateway_frames(path, raw.decode("utf-8").splitlines())
    except UnicodeDecodeError:
        frames = None
    fmt = "gateway candump log"
    if frames is None:
        frames = _python_can_frames(path, config_text)
        fmt = f"python-can ({path.suffix or 'log'})"
    if not frames:
        raise ReplayError(f"`log`: {path}: holds no frames")
    journal_path = path.with_name(path.name + ".journal") if journal is None else Path(journal)
    calls: list[JournalCall] | None = None
    origin = frames[0].t_us
    if journal != "" and journal_path.is_file():
        origin, calls = read_journal(journal_path)
        # The run the journal describes: a log appended to by earlier runs holds theirs too.
        frames = [f for f in frames if f.t_us >= origin]
    elif journal not in (None, ""):
        raise ReplayError(f"`journal`: {journal_path}: no such journal")
    return Recording(path, frames, origin, calls, fmt)


# --- Driving the supervisor ----------------------------------------------------------------------


@dataclass(frozen=True)
class Output:
    """A frame the replayed supervisor sent (forwarded or its own), at supervisor time t_us."""

    t_us: int
    kind: str
    frame: LoggedFrame


@dataclass
class Replay:
    """What the supervisor did with the recording."""

    recording: Recording
    outputs: list[Output] = field(default_factory=list)
    events: list[tuple[float, str, dict[str, Any]]] = field(default_factory=list)
    plans: dict[int, npt.NDArray[np.float64]] = field(default_factory=dict)
    rows: list[dict[str, Any]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    safe_paths: list[npt.NDArray[np.float64]] = field(default_factory=list)
    command_timeout: float = 0.05

    @property
    def exact(self) -> bool:
        """Made with the run's journal: every call at its recorded time."""
        return self.recording.journal is not None

    def compare(self) -> Match:
        """The log's output frames against the replay's, in order."""
        return _compare(self)

    def measure(self) -> dict[str, Any]:
        """summary.json's measurements (None where not measurable; why in ``reasons``)."""
        return _measure(self)

    def verdict(self, limits: Mapping[str, float]) -> verdicts.Verdict:
        """The stop against ``limits`` (keys of :data:`estop.verdicts.LIMITS`) and the match."""
        return _verdict(self.measure(), self.compare(), limits, exact=self.exact)

    def write(
        self, out: Path, limits: Mapping[str, float], *, command: str = ""
    ) -> tuple[dict[str, Any], verdicts.Verdict]:
        """Writes out/summary.json, out/timeline.csv and out/report.html; returns the summary
        and the verdict."""
        match = self.compare()
        measured = self.measure()
        judged = _verdict(measured, match, limits, exact=self.exact)
        reasons = dict(measured.pop("reasons"))
        summary = {
            **measured,
            "log": str(self.recording.path),
            "log_format": self.recording.format,
            "journal": self.exact,
            "match": match.as_dict(),
            "problems": self.problems,
            "limits": dict(limits),
            "verdict": judged.as_dict(),
        }
        # Written as null with its reason under "null_reasons" (estop.verdicts.strict_json).
        unmeasured = {k: math.nan for k in reasons if summary.get(k) is None}
        (out / "summary.json").write_text(verdicts.strict_json({**summary, **unmeasured}, reasons))
        _write_timeline(self, out / "timeline.csv")
        page = _report_html(self, {**measured, "reasons": reasons}, match, judged, command=command)
        (out / "report.html").write_text(page, encoding="utf-8")
        return {**summary, "reasons": reasons}, judged

    def event_time(self, name: str) -> float | None:
        return next((t for t, n, _ in self.events if n == name), None)

    def event(self, name: str) -> dict[str, Any] | None:
        return next((f for _, n, f in self.events if n == name), None)


def _signed(value: int, bits: int) -> int:
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


def _u(data: bytes, start: int, length: int) -> int:
    """An unsigned little-endian signal (the layout of python/estop/estop.dbc: ``@1+``)."""
    return (int.from_bytes(data.ljust(8, b"\0"), "little") >> start) & ((1 << length) - 1)


class _Observer:
    """Decodes the frames the replay needs for its figures: pose, SafePath, reports, commands."""

    def __init__(self) -> None:
        self.pose: tuple[float, float] | None = None
        self.heading = math.nan
        self.steering_report = math.nan
        self.brake_cmd = math.nan
        self.throttle_cmd = math.nan
        self.steering_cmd = math.nan
        self.poses: dict[int, tuple[float, float]] = {}
        self.headings: dict[int, float] = {}
        self.header: tuple[int, int, int] | None = None
        self.points: dict[int, tuple[float, float]] = {}
        self.paths: list[npt.NDArray[np.float64]] = []

    def received(self, f: LoggedFrame) -> None:
        d = f.data
        if f.extended or f.remote:
            return
        if f.id == POSE and len(d) == 8:
            x, y = _signed(_u(d, 0, 24), 24) * 0.01, _signed(_u(d, 24, 24), 24) * 0.01
            self.pose = (x, y)
            self.poses[_u(d, 48, 8)] = (x, y)
        elif f.id == POSE_MOTION and len(d) == 8:
            self.heading = _signed(_u(d, 0, 16), 16) * 1e-4
            self.headings[_u(d, 48, 8)] = self.heading
        elif f.id == STEERING_REPORT and len(d) == 8 and f.bus == "vehicle":
            raw = _signed(_u(d, 0, 16), 16)
            self.steering_report = math.nan if raw == -32768 else raw * 0.1
        elif f.id == SAFE_PATH_HEADER and len(d) >= 3 and f.bus == "autonomy":
            self.header = (d[0], d[1], d[2])
            self.points = {}
        elif f.id == SAFE_PATH_POINT and len(d) == 8 and self.header is not None:
            seq, count, stamp = self.header
            if d[0] != seq:
                return
            self.points[d[1]] = (
                _signed(_u(d, 16, 24), 24) * 1e-3,
                _signed(_u(d, 40, 24), 24) * 1e-3,
            )
            if len(self.points) == count and stamp in self.poses and stamp in self.headings:
                (px, py), h = self.poses[stamp], self.headings[stamp]
                body = np.array([self.points[i] for i in range(count)])
                c, s = math.cos(h), math.sin(h)
                world = np.column_stack(
                    (px + c * body[:, 0] - s * body[:, 1], py + s * body[:, 0] + c * body[:, 1])
                )
                self.paths.append(world)
                self.header = None

    def sent(self, f: LoggedFrame) -> None:
        d = f.data
        if f.bus != "vehicle" or f.extended or f.remote or len(d) != 8:
            return
        if f.id == BRAKE_CMD:
            self.brake_cmd = float(_u(d, 0, 16)) if _u(d, 20, 4) in TORQUE_TYPES else math.nan
        elif f.id == THROTTLE_CMD:
            self.throttle_cmd = _u(d, 0, 16) / 65535.0
        elif f.id == STEERING_CMD:
            self.steering_cmd = _signed(_u(d, 0, 16), 16) * 0.1


class _Driver:
    def __init__(self, supervisor: Supervisor, replay: Replay) -> None:
        self.sup = supervisor
        self.replay = replay
        self.requested: list[int] = []
        self.observer = _Observer()

    def drain(self, t_us: int) -> None:
        while (out := self.sup.poll_output()) is not None:
            kind = out[0]
            if kind in ("forward", "transmit"):
                _, bus, ident, data, extended, remote = out
                frame = LoggedFrame(t_us, bus, False, ident, bytes(data), extended, remote)
                self.replay.outputs.append(Output(t_us, kind, frame))
                self.observer.sent(frame)
            elif kind == "plan":
                self.requested.append(int(out[1]))
            else:
                self.replay.events.append((t_us / 1e6, str(out[1]), dict(out[2])))

    def frame(self, t_us: int, f: LoggedFrame) -> None:
        self.observer.received(f)
        self.sup.handle_frame(t_us / 1e6, f.bus, f.id, f.data, f.extended, f.remote)
        self.drain(t_us)

    def tick(self, t_us: int) -> None:
        self.sup.handle_tick(t_us / 1e6)
        self.drain(t_us)
        self.row(t_us)

    def plan(self, t_us: int, ident: int) -> None:
        samples = self.sup.deliver_plan(t_us / 1e6, ident)
        if samples is not None:
            self.replay.plans[ident] = np.asarray(samples)
        self.requested = [r for r in self.requested if r > ident]
        self.drain(t_us)

    def local(self, t_us: int, trigger: str) -> None:
        self.sup.handle_local_trigger(t_us / 1e6, trigger)
        self.drain(t_us)

    def row(self, t_us: int) -> None:
        o = self.observer
        speed = self.sup.speed
        x, y = o.pose if o.pose is not None else (math.nan, math.nan)
        self.replay.rows.append(
            {
                "t_s": t_us / 1e6,
                "state": self.sup.state,
                "cause": self.sup.cause,
                "plan_source": self.sup.plan_source,
                # As EstopStatus reports it: silence would trigger (PASSIVE and armed).
                "armed": int(self.sup.armed and self.sup.state == "passive"),
                "speed_mps": math.nan if speed is None else speed,
                "brake_cmd_nm": o.brake_cmd,
                "throttle_cmd": o.throttle_cmd,
                "steering_cmd_deg": o.steering_cmd,
                "steering_report_deg": o.steering_report,
                "x_m": x,
                "y_m": y,
                "heading_rad": o.heading,
            }
        )


def _drive(recording: Recording, config_text: str) -> Replay:
    """Drives a :class:`Supervisor` configured by ``config_text`` through ``recording``."""
    supervisor = Supervisor(config_text)
    result = Replay(recording, command_timeout=supervisor.command_timeout)
    d = _Driver(supervisor, result)
    received = recording.received
    origin = recording.origin_us
    try:
        if recording.journal is not None:
            calls = recording.journal
            j = 0
            for k in range(len(received) + 1):
                while j < len(calls) and calls[j].rx <= k:
                    c = calls[j]
                    j += 1
                    if c.kind == "tick":
                        d.tick(c.t_us)
                    elif c.kind == "plan":
                        ident = int(c.argument)
                        if ident not in d.requested:
                            result.problems.append(
                                f"journal line {c.line}: the run received plan {ident}, which "
                                "the replay never asked for"
                            )
                            continue
                        d.plan(c.t_us, ident)
                    else:
                        d.local(c.t_us, c.argument)
                if k < len(received):
                    f = received[k]
                    d.frame(f.t_us - origin, f)
        else:
            last = 0
            for f in received:
                t = f.t_us - origin
                _tick_until(d, t, last)
                d.frame(t, f)
                last = t
                _deliver_now(d, t)
            _tick_until(d, last, last)
    except (ValueError, KeyError) as e:
        result.problems.append(f"the supervisor refused the recording: {e}")
    result.safe_paths = d.observer.paths
    return result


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


def replay(log: str | Path, config: str | Path, *, journal: str | Path | None = None) -> Replay:
    """Replays the CAN log ``log`` through a supervisor configured by ``config`` (the gateway's
    TOML: a ``.toml`` path or the text).

    ``journal``: the gateway's journal (default ``<log>.journal`` when present; ``""`` replays
    without it, as for a foreign log). Raises :class:`ReplayError` for a log, journal or
    configuration that cannot be used.
    """
    text = _config_text(config)
    recording = read_log(log, text, journal)
    try:
        return _drive(recording, text)
    except EstopError as e:
        raise ReplayError(str(e)) from e


def _deliver_now(d: _Driver, t_us: int) -> None:
    """Without a journal each planning job's result is delivered as soon as it is asked for."""
    while d.requested:
        d.plan(t_us, d.requested[-1])


def _tick_until(d: _Driver, t_us: int, last: int) -> None:
    """Ticks at every deadline up to ``t_us`` (an ideal shell), at the first microsecond of
    the gateway's clock not before it (the silence deadline is 1 ns past its period)."""
    for _ in range(1_000_000):
        due = max(math.ceil(d.sup.poll_timeout() * 1e6 - 1e-4), last)
        if due > t_us:
            return
        d.tick(due)
        _deliver_now(d, due)
        if math.ceil(d.sup.poll_timeout() * 1e6 - 1e-4) <= due:
            return


# --- Comparison and measurements -----------------------------------------------------------------


@dataclass(frozen=True)
class Match:
    """The replayed output frames against the log's."""

    compared: int
    logged: int
    replayed: int
    identical: bool
    same_times: bool
    first_difference: dict[str, Any] | None

    def as_dict(self) -> dict[str, Any]:
        return {
            "logged_frames_out": self.logged,
            "replayed_frames_out": self.replayed,
            "compared": self.compared,
            "identical": self.identical,
            "same_times": self.same_times,
            "first_difference": self.first_difference,
        }

    def line(self) -> str:
        if self.logged == 0:
            return "the log holds no output frames of the gateway: nothing to compare"
        if self.identical:
            timing = "at the same microsecond" if self.same_times else "(times differ)"
            return f"all {self.logged} output frames identical to the log's, {timing}"
        fd = self.first_difference or {}
        return (
            f"output frame {fd.get('index')} differs: log {fd.get('logged')}, "
            f"replay {fd.get('replayed')}"
        )


def _compare(result: Replay) -> Match:
    """Frame by frame, in order: the log's sent frames against the replay's outputs."""
    logged = result.recording.sent
    origin = result.recording.origin_us
    replayed = result.outputs
    n = min(len(logged), len(replayed))
    first: dict[str, Any] | None = None
    same_times = True
    for i in range(n):
        a, b = logged[i], replayed[i].frame
        if a.key() != b.key():
            first = {
                "index": i,
                "t_s": (a.t_us - origin) / 1e6,
                "logged": a.text(),
                "replayed": b.text(),
                "replayed_t_s": b.t_us / 1e6,
            }
            break
        if a.t_us - origin != b.t_us:
            same_times = False
    if first is None and len(logged) != len(replayed) and logged:
        i = n
        first = {
            "index": i,
            "t_s": None,
            "logged": logged[i].text() if i < len(logged) else "(end of log)",
            "replayed": replayed[i].frame.text() if i < len(replayed) else "(end of replay)",
            "replayed_t_s": None,
        }
    identical = bool(logged) and first is None
    return Match(n, len(logged), len(replayed), identical, same_times and identical, first)


def _distance_to_polyline(
    points: npt.NDArray[np.float64], line: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Distance of each point (n, 2) to the polyline (m, 2), m."""
    a, b = line[:-1], line[1:]
    ab = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    out = np.empty(len(points))
    for k, p in enumerate(points):
        s = np.clip(np.einsum("ij,ij->i", p - a, ab) / length2, 0.0, 1.0)
        closest = a + s[:, None] * ab
        out[k] = float(np.min(np.hypot(*(p - closest).T)))
    return out


def _followed_plan(result: Replay) -> tuple[int | None, npt.NDArray[np.float64] | None]:
    """The plan the stop followed: the last plan ready before the trigger (None for a
    fallback stop)."""
    triggered = result.event_time("triggered")
    fields = result.event("triggered") or {}
    if triggered is None or fields.get("source") != "safe_path":
        return None, None
    ready = [int(f["id"]) for t, n, f in result.events if n == "plan_ready" and t <= triggered]
    for ident in reversed(ready):
        if ident in result.plans:
            return ident, result.plans[ident]
    return None, None


def _measure(result: Replay) -> dict[str, Any]:
    """summary.json's measurements of the stop (None where not measurable, with the reason in
    ``reasons``)."""
    rec = result.recording
    armed_at = result.event_time("armed")
    triggered_at = result.event_time("triggered")
    stopped_at = result.event_time("stopped")
    trig = result.event("triggered") or {}
    reasons: dict[str, str] = {}
    reaction: float | None = None
    gap: float | None = None
    if triggered_at is not None:
        first = next(
            (
                o.t_us / 1e6
                for o in result.outputs
                if o.kind == "transmit"
                and o.frame.id in DBW_COMMANDS
                and o.t_us / 1e6 >= triggered_at
            ),
            None,
        )
        # The autonomy's last DBW command of each kind before the trigger.
        before = [
            [
                (f.t_us - rec.origin_us) / 1e6
                for f in rec.received
                if f.id == ident
                and f.bus == "autonomy"
                and (f.t_us - rec.origin_us) / 1e6 <= triggered_at
            ]
            for ident in DBW_COMMANDS
        ]
        last = [max(times) for times in before if times]
        start = triggered_at
        if trig.get("cause") == "command_timeout" and last:
            # The stop is owed from the silence deadline, not from when it was noticed.
            start = min(last) + result.command_timeout
        reaction = None if first is None else first - start
        if first is None:
            reasons["reaction_time"] = "no command of the gateway after the trigger"
            reasons["command_gap"] = reasons["reaction_time"]
        elif last:
            # What the DBW modules see: from the oldest of those last commands to the first
            # of the gateway's own.
            gap = first - min(last)
        else:
            reasons["command_gap"] = "no autonomy DBW command before the trigger"
    else:
        reasons["reaction_time"] = reasons["command_gap"] = "no trigger in the log"
    rows = result.rows
    t = np.array([r["t_s"] for r in rows]) if rows else np.zeros(0)
    xy = np.array([(r["x_m"], r["y_m"]) for r in rows]) if rows else np.zeros((0, 2))
    plan_id, plan = _followed_plan(result)
    deviation: float | None = None
    stop_error: float | None = None
    if triggered_at is not None and len(t):
        end = stopped_at if stopped_at is not None else float(t[-1])
        during = (t >= triggered_at) & (t <= end) & np.isfinite(xy).all(axis=1)
        if plan is not None and during.any():
            deviation = float(np.max(_distance_to_polyline(xy[during], plan[:, 1:3])))
        else:
            reasons["max_lateral_error"] = (
                "a fallback stop follows no planned path"
                if plan is None
                else "no pose during the stop"
            )
        if stopped_at is not None:
            rest = xy[(t >= stopped_at) & np.isfinite(xy).all(axis=1)]
            goal = (
                result.safe_paths[-1][-1]
                if result.safe_paths
                else (plan[-1, 1:3] if plan is not None else None)
            )
            if len(rest) and goal is not None:
                stop_error = float(np.hypot(*(rest[0] - goal)))
            else:
                reasons["stop_error"] = "no SafePath end or no pose at rest"
        else:
            reasons["stop_error"] = "the vehicle did not stop in the log"
    else:
        reasons["max_lateral_error"] = reasons["stop_error"] = "no trigger in the log"
    if stopped_at is None:
        reasons["stopped_at"] = "the vehicle did not stop in the log"
    return {
        "armed_at": armed_at,
        "triggered_at": triggered_at,
        "cause": trig.get("cause"),
        "reaction_time": reaction,
        "command_gap": gap,
        "plan_source": trig.get("source"),
        "plan_id": plan_id,
        "replans": sum(1 for _, n, _ in result.events if n == "replanned"),
        "max_lateral_error": deviation,
        "stop_error": stop_error,
        "stopped_at": stopped_at,
        "frames_in": len(rec.received),
        "frames_out": len(rec.sent),
        "reasons": reasons,
    }


def _verdict(
    measured: Mapping[str, Any], match: Match, limits: Mapping[str, float], *, exact: bool = True
) -> verdicts.Verdict:
    """The replayed stop against ``limits``, plus the frame-for-frame match where the log holds
    the gateway's output and the replay is ``exact`` (made with the run's journal); without the
    journal the comparison is reported as a finding, as the commands are not expected to match
    to the bit."""
    reasons = measured["reasons"]
    checks = [
        verdicts.check_limit(
            verdicts.LATERAL_ERROR,
            measured["max_lateral_error"],
            limits[verdicts.LATERAL_ERROR.key],
            detail=reasons.get("max_lateral_error", ""),
        ),
        verdicts.check_limit(
            verdicts.STOP_ERROR,
            measured["stop_error"],
            limits[verdicts.STOP_ERROR.key],
            detail=reasons.get("stop_error", ""),
        ),
        verdicts.check_limit(
            verdicts.REACTION_TIME,
            measured["reaction_time"],
            limits[verdicts.REACTION_TIME.key],
            detail=reasons.get(
                "reaction_time",
                ""
                if measured["reaction_time"] is None
                else "from "
                + (
                    "the silence deadline"
                    if measured["cause"] == "command_timeout"
                    else "the trigger"
                ),
            ),
        ),
        verdicts.check_limit(
            verdicts.COMMAND_GAP,
            measured["command_gap"],
            limits[verdicts.COMMAND_GAP.key],
            detail=reasons.get("command_gap", ""),
        ),
        verdicts.Check(
            key="stopped",
            quantity="vehicle stopped (STOPPED) in the log",
            measured=None,
            bound=None,
            unit="",
            passed=measured["stopped_at"] is not None,
            detail=reasons.get("stopped_at", ""),
        ),
    ]
    findings: list[verdicts.Finding] = []
    if match.logged and not exact:
        findings.append(
            verdicts.Finding(
                "inexact_replay",
                "replayed without the gateway's journal (ticks at the deadlines, plans at "
                f"once): {match.line()}",
            )
        )
    elif match.logged:
        checks.append(
            verdicts.Check(
                key="replay_match",
                quantity="the supervisor reproduces the logged output frames",
                measured=None,
                bound=None,
                unit="",
                passed=match.identical,
                detail=match.line(),
            )
        )
    if measured["plan_source"] not in (None, "safe_path"):
        findings.append(
            verdicts.Finding(
                "fallback_stop",
                f"the stop was the straight fallback ({measured['plan_source']}), not along "
                "the SafePath",
            )
        )
    return verdicts.Verdict(tuple(checks), tuple(findings))


def _timeline_columns() -> list[str]:
    return [
        "t_s",
        "state",
        "cause",
        "plan_source",
        "armed",
        "speed_mps",
        "plan_speed_mps",
        "brake_cmd_nm",
        "throttle_cmd",
        "steering_cmd_deg",
        "steering_report_deg",
        "x_m",
        "y_m",
        "heading_rad",
    ]


def _plan_speed(result: Replay, times: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """The speed of the plan being followed at each time (NaN outside a followed plan)."""
    out = np.full(len(times), np.nan)
    triggered = result.event_time("triggered")
    _, plan = _followed_plan(result)
    if triggered is None or plan is None:
        return out
    segments: list[tuple[float, npt.NDArray[np.float64]]] = [(triggered, plan)]
    for t, n, f in result.events:
        if n == "replanned" and int(f["id"]) in result.plans:
            segments.append((t, result.plans[int(f["id"])]))
    for k, (start, p) in enumerate(segments):
        stop = segments[k + 1][0] if k + 1 < len(segments) else math.inf
        sel = (times >= start) & (times < stop) & (times <= p[-1, 0])
        out[sel] = np.interp(times[sel], p[:, 0], p[:, 3])
    return out


def _write_timeline(result: Replay, path: Path) -> None:
    """timeline.csv: one row per control tick; units in the headers."""
    import csv

    columns = _timeline_columns()
    times = np.array([r["t_s"] for r in result.rows])
    planned = _plan_speed(result, times) if len(times) else np.zeros(0)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r, ps in zip(result.rows, planned, strict=True):
            row = {**r, "plan_speed_mps": ps}
            w.writerow(
                [
                    ""
                    if isinstance(row[c], float) and not math.isfinite(row[c])
                    else (f"{row[c]:.6f}" if isinstance(row[c], float) else row[c])
                    for c in columns
                ]
            )


def _events_table(result: Replay) -> Iterable[list[str]]:
    for t, n, f in result.events:
        if n in ("path_received", "plan_ready"):
            continue
        yield [f"{t:.6f}", n, ", ".join(f"{k}={v}" for k, v in f.items())]


# --- Report --------------------------------------------------------------------------------------

_STATES = {"passive": 0, "active": 1, "stopped": 2}


def _series(result: Replay, key: str) -> npt.NDArray[np.float64]:
    return np.array([float(r[key]) for r in result.rows], dtype=float)


def _mark(ax: Any, result: Replay) -> None:
    for name, colour in (("triggered", "tab:red"), ("stopped", "tab:green")):
        t = result.event_time(name)
        if t is not None:
            ax.axvline(t, color=colour, lw=0.8, ls="--", label=name)


def _figures(result: Replay, name: str) -> list[tuple[str, Any]]:
    """The report's figures: path vs SafePath, speed vs plan, steering, brake, states."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    t = _series(result, "t_s")
    out: list[tuple[str, Any]] = []
    triggered = result.event_time("triggered")
    stopped = result.event_time("stopped")

    fig = Figure(figsize=(10, 4.2), layout="constrained")
    ax = fig.add_subplot()
    x, y = _series(result, "x_m"), _series(result, "y_m")
    ax.plot(x, y, color="0.6", lw=1, label="pose (whole log)")
    if triggered is not None:
        end = stopped if stopped is not None else math.inf
        sel = (t >= triggered) & (t <= end)
        ax.plot(x[sel], y[sel], color="tab:blue", lw=2, label="pose during the stop")
    _, plan = _followed_plan(result)
    if plan is not None:
        ax.plot(plan[:, 1], plan[:, 2], color="tab:orange", lw=1.2, ls="--", label="planned stop")
    if result.safe_paths:
        sp = result.safe_paths[-1]
        ax.plot(sp[:, 0], sp[:, 1], "o", ms=3, color="tab:purple", label="SafePath points (last)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{name}: path vs SafePath")
    ax.legend(loc="best", fontsize=8)
    out.append(("Path of the vehicle (INS pose) against the SafePath and the planned stop", fig))
    if plan is not None and triggered is not None:
        end = stopped if stopped is not None else math.inf
        sel = (t >= triggered) & (t <= end) & np.isfinite(x) & np.isfinite(y)
        fig = Figure(figsize=(10, 2.8), layout="constrained")
        ax = fig.add_subplot()
        deviation = _distance_to_polyline(np.column_stack((x[sel], y[sel])), plan[:, 1:3])
        ax.plot(t[sel], 100 * deviation, color="tab:blue")
        ax.set_xlabel("supervisor time (s)")
        ax.set_ylabel("distance (cm)")
        ax.set_title(f"{name}: distance of the pose to the planned path during the stop")
        out.append(
            (
                "Distance of the INS pose (1 cm resolution) to the planned path, trigger to "
                "standstill: its peak is max_lateral_error",
                fig,
            )
        )

    fig = Figure(figsize=(10, 3.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(t, _series(result, "speed_mps"), label="measured speed")
    ax.plot(t, _plan_speed(result, t), ls="--", label="planned speed")
    _mark(ax, result)
    ax.set_xlabel("supervisor time (s)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title(f"{name}: speed vs plan")
    ax.legend(loc="best", fontsize=8)
    out.append(("Measured speed (wheel speeds) and the speed of the plan followed", fig))

    fig = Figure(figsize=(10, 3.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(t, _series(result, "steering_cmd_deg"), label="SteeringCmd to the vehicle")
    ax.plot(t, _series(result, "steering_report_deg"), ls="--", label="SteeringReport")
    _mark(ax, result)
    ax.set_xlabel("supervisor time (s)")
    ax.set_ylabel("steering-wheel angle (deg)")
    ax.set_title(f"{name}: steering")
    ax.legend(loc="upper right", fontsize=8)
    out.append(
        ("Steering-wheel angle commanded (forwarded or the gateway's own) and reported", fig)
    )

    fig = Figure(figsize=(10, 3.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(t, _series(result, "brake_cmd_nm"), color="tab:red", label="BrakeCmd torque")
    ax.set_ylabel("brake torque (N·m)")
    ax.set_ylim(bottom=0.0)
    twin = ax.twinx()
    twin.plot(t, _series(result, "throttle_cmd"), color="tab:gray", lw=0.8, label="ThrottleCmd")
    twin.set_ylabel("throttle (0-1)")
    twin.set_ylim(bottom=0.0)
    _mark(ax, result)
    ax.set_xlabel("supervisor time (s)")
    ax.set_title(f"{name}: brake and throttle commands")
    handles = ax.get_legend_handles_labels()
    extra = twin.get_legend_handles_labels()
    ax.legend(handles[0] + extra[0], handles[1] + extra[1], loc="center left", fontsize=8)
    out.append(("Brake torque and throttle sent to the vehicle bus", fig))

    fig = Figure(figsize=(10, 2.6), layout="constrained")
    ax = fig.add_subplot()
    state = np.array([_STATES.get(str(r["state"]), -1) for r in result.rows])
    ax.step(t, state, where="post", label="state")
    ax.step(t, _series(result, "armed") * 0.5, where="post", ls=":", label="armed (0.5)")
    ax.set_yticks([0, 1, 2], ["PASSIVE", "ACTIVE", "STOPPED"])
    _mark(ax, result)
    ax.set_xlabel("supervisor time (s)")
    ax.set_title(f"{name}: supervisor state")
    ax.legend(loc="upper left", fontsize=8)
    out.append(("State of the supervisor at every control tick", fig))
    return out


def _report_html(
    result: Replay,
    measured: Mapping[str, Any],
    match: Match,
    judged: verdicts.Verdict,
    *,
    command: str = "",
) -> str:
    """report.html: the summary, the verdict, the match and the figures."""
    from estop.report import Section, render

    rec = result.recording
    name = rec.path.name

    def fmt(key: str, unit: str, scale: float = 1.0) -> str:
        v = measured.get(key)
        if v is None:
            return "—  (" + str(measured["reasons"].get(key, "not measured")) + ")"
        return f"{scale * v:.3f} {unit}" if isinstance(v, float) else str(v)

    summary = Section(
        "Summary",
        text=(
            f"{len(rec.received)} frames received and {len(rec.sent)} sent in {rec.path} "
            f"({rec.format}); "
            + (
                "replayed with the run's journal: every call at its recorded microsecond."
                if rec.journal is not None
                else "no journal: the supervisor was ticked at its deadlines and each plan "
                "delivered at once, so commands may differ from the run's in their last bits."
            )
        ),
        columns=["quantity", "value"],
        cells=[
            ["armed at", fmt("armed_at", "s")],
            ["triggered at", fmt("triggered_at", "s")],
            ["cause", fmt("cause", "")],
            ["stop", fmt("plan_source", "")],
            ["reaction_time", fmt("reaction_time", "ms", 1e3)],
            ["command_gap", fmt("command_gap", "ms", 1e3)],
            ["max_lateral_error", fmt("max_lateral_error", "m")],
            ["stop_error", fmt("stop_error", "m")],
            ["stopped at", fmt("stopped_at", "s")],
            ["replans", fmt("replans", "")],
        ],
    )
    checks = Section(
        "Verdict",
        columns=["result", "check"],
        cells=[
            [line.split("  ", 1)[0], line.split("  ", 1)[-1]]
            for line in (c.line() for c in judged.checks)
        ]
        + [["NOTE", f.text] for f in judged.findings],
    )
    fd = match.first_difference
    comparison = Section(
        "Frame-for-frame comparison with the log",
        text=match.line()
        + (
            f" First difference at output {fd['index']}: the log has {fd['logged']}, the "
            f"replay {fd['replayed']}."
            if fd
            else ""
        ),
    )
    problems = Section("Problems", text="\n\n".join(result.problems)) if result.problems else None
    events = Section(
        "Events", columns=["t (s)", "event", "fields"], cells=list(_events_table(result))
    )
    figs = Section("Figures", figures=_figures(result, name))
    sections = [summary, checks, comparison, *([problems] if problems else []), figs, events]
    return render(f"Replay of {name}", sections, command=command)


__all__ = [
    "REPLAY_LIMITS",
    "JournalCall",
    "LoggedFrame",
    "Match",
    "Output",
    "Recording",
    "Replay",
    "ReplayError",
    "read_journal",
    "read_log",
    "replay",
]
