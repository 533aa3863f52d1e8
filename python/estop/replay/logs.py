"""Reading a recorded run: the CAN log (the gateway's candump log, or any format python-can
reads), which channel is which bus, and the gateway's journal beside it."""

from __future__ import annotations

import gc
import re
import sys
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from estop._core import EstopError

#: The buses of the gateway; a channel of a log maps onto one of them, or is ignored.
BUSES = ("autonomy", "vehicle")
#: What a channel of a bus map may be mapped to besides a bus: its frames are left out.
IGNORE = "ignore"

#: The formats python-can's LogReader reads, by suffix (MF4 through asammdf, ``estop[mf4]``).
PYTHON_CAN_FORMATS = {
    ".log": "candump log",
    ".asc": "Vector ASC",
    ".blf": "Vector BLF",
    ".mf4": "ASAM MDF 4",
    ".trc": "PCAN TRC",
    ".csv": "python-can CSV",
}
#: Formats whose channels python-can numbers from 0 while the file (and the logging tool)
#: numbers them from 1: a bus map names them as the tool does.
_ONE_BASED = (".asc", ".blf")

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
    """A supervisor call of the run that is not a received frame (see the package doc)."""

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


def parse_bus_map(bus_map: str) -> dict[str, str]:
    """``1=autonomy,2=vehicle[,3=ignore]`` → ``{"1": "autonomy", "2": "vehicle", ...}``."""
    if not isinstance(bus_map, str):
        raise TypeError(f"`bus_map`: expected CHANNEL=BUS pairs, got {type(bus_map).__name__}")
    out: dict[str, str] = {}
    for pair in (p.strip() for p in bus_map.split(",")):
        channel, sep, bus = pair.partition("=")
        if not sep or not channel.strip():
            raise ReplayError(f"`bus_map`: expected CHANNEL=BUS, got {pair!r}")
        out[channel.strip()] = bus.strip()
    return check_bus_map(out)


def check_bus_map(bus_map: Mapping[Any, Any]) -> dict[str, str]:
    """A channel → bus map with every value a bus or ``ignore`` and each bus mapped once."""
    if not isinstance(bus_map, Mapping):
        raise TypeError(
            f"`bus_map`: expected a dict of channel → bus, got {type(bus_map).__name__}"
        )
    out: dict[str, str] = {}
    for channel, bus in bus_map.items():
        if not isinstance(bus, str) or bus not in (*BUSES, IGNORE):
            raise ReplayError(
                f"`bus_map`: channel {channel}: {bus!r} is not a bus ({', '.join(BUSES)} or "
                f"{IGNORE})"
            )
        out[str(channel)] = bus
    for bus in BUSES:
        if list(out.values()).count(bus) > 1:
            raise ReplayError(f"`bus_map`: more than one channel is mapped to the {bus} bus")
    return out


def _default_names(config_text: str) -> dict[str, str]:
    """Channel name → bus without a bus map: the bus names themselves and the configured
    SocketCAN interfaces."""
    names = {"autonomy": "autonomy", "vehicle": "vehicle"}
    try:
        buses = tomllib.loads(config_text).get("buses", {})
    except tomllib.TOMLDecodeError:
        buses = {}
    names[str(buses.get("autonomy", "can0"))] = "autonomy"
    names[str(buses.get("vehicle", "can1"))] = "vehicle"
    return names


def _channel(suffix: str, msg: Any) -> str:
    """The channel of a python-can message as the logging tool names it ("-" for none)."""
    channel = msg.channel
    if channel is None:
        return "-"
    if suffix in _ONE_BASED and isinstance(channel, int):
        return str(channel + 1)
    return str(channel)


@contextmanager
def _half_built_readers_quiet() -> Iterator[None]:
    """asammdf's reader of a damaged MDF file fails in its constructor and then again in its
    ``__del__`` (on attributes it never set), which Python reports as an unraisable exception:
    that second failure is the first one's echo, and the first is reported."""
    previous = sys.unraisablehook

    def hook(unraisable: Any) -> None:
        if getattr(unraisable.object, "__qualname__", "") != "MDF4.__del__":
            previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        gc.collect()
        sys.unraisablehook = previous


def _read_python_can(path: Path) -> list[Any]:
    """Every message python-can's LogReader reads from ``path``, or a ReplayError saying what
    is wrong with the file."""
    import can

    suffix = path.suffix.lower()
    if suffix not in PYTHON_CAN_FORMATS:
        raise ReplayError(
            f"`log`: {path}: not the gateway's candump log, and {suffix or 'no suffix'} is none "
            f"of the formats python-can reads ({', '.join(PYTHON_CAN_FORMATS)})"
        )
    if suffix == ".mf4":
        try:
            import asammdf  # noqa: F401
        except ImportError:
            raise ReplayError(
                f"`log`: {path}: reading MF4 needs asammdf: pip install 'estop[mf4]'"
            ) from None
    what = PYTHON_CAN_FORMATS[suffix]
    failure: str | None = None
    # The reader's own exception is not chained: it holds asammdf's half-built reader, whose
    # __del__ must run inside the quiet hook.
    with _half_built_readers_quiet():
        try:
            if suffix == ".mf4":
                # From a file of ours, closed whatever the reader does with a damaged one.
                with path.open("rb") as f, can.MF4Reader(f) as reader:
                    return list(reader)
            with can.LogReader(str(path)) as reader:
                return list(reader)
        except Exception as e:  # any reader's exception for a damaged file (asammdf, struct)
            text = str(e).strip().splitlines()[0] if str(e).strip() else ""
            failure = f"{type(e).__name__}: {text}" if text else type(e).__name__
    raise ReplayError(f"`log`: {path}: not a complete {what} file ({failure})")


def _python_can_frames(
    path: Path, config_text: str, bus_map: Mapping[str, str] | None
) -> list[LoggedFrame]:
    messages = _read_python_can(path)
    suffix = path.suffix.lower()
    channels = sorted({_channel(suffix, m) for m in messages})
    if bus_map is not None:
        names = dict(bus_map)
        for bus in BUSES:
            if bus not in names.values():
                none = (
                    "; the format records no channel: its log holds one bus"
                    if channels == ["-"]
                    else ""
                )
                raise ReplayError(
                    f"`bus_map`: {path}: no channel is mapped to the {bus} bus (the log's "
                    f"channels: {', '.join(channels)}; the map: "
                    + ",".join(f"{k}={v}" for k, v in names.items())
                    + f"{none})"
                )
    else:
        names = _default_names(config_text)
    frames: list[LoggedFrame] = []
    for n, msg in enumerate(messages, 1):
        frame = _python_can_frame(path, n, suffix, msg, names, channels, bus_map is not None)
        if frame is not None:
            frames.append(frame)
    return frames


def _python_can_frame(
    path: Path,
    n: int,
    suffix: str,
    msg: Any,
    names: Mapping[str, str],
    channels: Sequence[str],
    mapped: bool,
) -> LoggedFrame | None:
    channel = _channel(suffix, msg)
    rx = bool(msg.is_rx)
    for end, is_rx in (("-rx", True), ("-tx", False)):
        if channel.endswith(end):
            channel, rx = channel[: -len(end)], is_rx
    bus = names.get(channel)
    if bus == IGNORE:
        return None
    if bus is None:
        if mapped:
            raise ReplayError(
                f"`bus_map`: {path}: frame {n} is on channel {channel}, which the map leaves "
                f"out (the log's channels: {', '.join(channels)}; map a channel to {IGNORE} "
                "to leave its frames out)"
            )
        interfaces = sorted(k for k in names if k not in BUSES)
        raise ReplayError(
            f"`log`: {path}: frame {n} is on channel {channel!r}, neither bus (autonomy, "
            f"vehicle, or the [buses] interfaces {interfaces}); say which channel is which "
            "bus with a bus map (--bus-map 1=autonomy,2=vehicle)"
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
    log: str | Path,
    config_text: str = "",
    journal: str | Path | None = None,
    *,
    bus_map: Mapping[str, str] | str | None = None,
) -> Recording:
    """Reads a CAN log (and the gateway's journal beside it, ``<log>.journal``, when present).

    ``config_text``: the gateway's TOML, for the names of its interfaces (``[buses]``) in a
    python-can log. ``journal``: another journal file; ``""`` ignores the journal (a replay as
    from a foreign log). ``bus_map``: which channel of a python-can log is which bus, as the
    logging tool numbers them (``{"1": "autonomy", "2": "vehicle"}`` or the text
    ``"1=autonomy,2=vehicle"``; a channel mapped to ``ignore`` is left out); both buses must
    be mapped."""
    if not isinstance(log, str | Path):
        raise TypeError(f"`log`: expected a path, got {type(log).__name__}")
    if not isinstance(config_text, str):
        raise TypeError(f"`config_text`: expected TOML text, got {type(config_text).__name__}")
    if journal is not None and not isinstance(journal, str | Path):
        raise TypeError(f"`journal`: expected a path, got {type(journal).__name__}")
    channels: dict[str, str] | None = None
    if isinstance(bus_map, str):
        channels = parse_bus_map(bus_map)
    elif bus_map is not None:
        channels = check_bus_map(bus_map)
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
        frames = _python_can_frames(path, config_text, channels)
        suffix = path.suffix.lower()
        fmt = f"{PYTHON_CAN_FORMATS.get(suffix, suffix)} (python-can)"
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


__all__ = [
    "BUSES",
    "IGNORE",
    "PYTHON_CAN_FORMATS",
    "JournalCall",
    "LoggedFrame",
    "Recording",
    "ReplayError",
    "check_bus_map",
    "parse_bus_map",
    "read_journal",
    "read_log",
]
