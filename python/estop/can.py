"""The autonomy side of the estop gateway over any python-can bus.

An autonomy computer talks to the gateway with four of the messages of ``estop.dbc`` (shipped
in this package, :data:`PACKAGE_DBC`):

* ``SafePathHeader`` + ``SafePath`` (one frame per point): the path the gateway stops along if the
  autonomy fails, in the vehicle body frame at the INS ``Pose`` with the header's
  ``POSE_STAMP`` (origin at the centre of gravity, x forward, y left, metres);
* ``EstopTrigger``: stop now;
* ``EstopReset`` with the configured token: end a stop (only honoured at standstill);
* ``EstopStatus``: the gateway's 10 Hz heartbeat (state, cause, plan source, counters).

The DBC is the single source of the layout: this module reads every ID, bit position, scale and
range from it (with cantools). Physical values are rounded to the signal's grid half away from
zero, as the gateway's Rust codec does (``tests/test_can_client.py`` checks every frame against
it). ``python-can`` and ``cantools`` are the optional dependencies of ``estop[can]``.

Example::

    import can
    import estop.can

    bus = can.Bus(interface="socketcan", channel="can0")
    gateway = estop.can.GatewayClient(bus)
    gateway.publish_safe_path(points_in_body_frame, pose_stamp=stamp)
    status = gateway.read_status(timeout=0.2)        # EstopStatus or None
    gateway.trigger()                                # stop now
    gateway.reset(0x5AFE57A2)                        # at standstill: back to PASSIVE
"""

from __future__ import annotations

import math
import operator
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from estop._core import EstopError

if TYPE_CHECKING:
    import can

#: The DBC of every frame the gateway reads or writes: package data of ``estop`` (the one copy
#: in the repository, ``python/estop/estop.dbc``, which the Rust codec follows), found with
#: :mod:`importlib.resources` wherever the package is installed. ``$ESTOP_DBC`` overrides it.
PACKAGE_DBC = "estop.dbc"

#: Most points of one SafePath (POINTS is 8 bits, INDEX 0 to 254).
MAX_POINTS = 255
#: Fewest points of a SafePath.
MIN_POINTS = 2
#: Trigger sources of EstopTrigger.SOURCE.
TRIGGER_SOURCES = ("UNSPECIFIED", "AUTONOMY", "REMOTE", "OPERATOR")


class CanCodecError(EstopError, ValueError):
    """A value that does not fit its CAN signal, or a frame that is not a valid message; the
    message names the argument or the signal."""


def dbc_path() -> Path:
    """The DBC in use: ``$ESTOP_DBC`` when set, else the package's own :data:`PACKAGE_DBC`."""
    env = os.environ.get("ESTOP_DBC")
    if env:
        return Path(env)
    # The package is always installed as files (its extension module cannot be imported from
    # an archive), so its resources are files too.
    return Path(str(resources.files("estop").joinpath(PACKAGE_DBC)))


@cache
def _database(path: str) -> Any:
    import cantools

    return cantools.database.load_file(path)


def database() -> Any:
    """The cantools database of :func:`dbc_path` (loaded once)."""
    path = dbc_path()
    if not path.is_file():
        where = "$ESTOP_DBC" if os.environ.get("ESTOP_DBC") else "the package's DBC"
        raise CanCodecError(f"the DBC {path} ({where}) does not exist")
    return _database(str(path))


def _message(name: str) -> Any:
    if not isinstance(name, str):
        raise TypeError(f"`name`: expected a DBC message name, got {type(name).__name__}")
    try:
        return database().get_message_by_name(name)
    except KeyError:
        raise CanCodecError(f"`name`: no message {name!r} in {dbc_path().name}") from None


def frame_id(name: str) -> int:
    """The CAN ID of message ``name`` in the DBC."""
    return int(_message(name).frame_id)


def _round_half_away(q: float) -> int:
    """Round to the nearest integer, halves away from zero (Rust's ``f64::round``)."""
    r = math.trunc(q)
    if abs(q - r) >= 0.5:
        r += 1 if q > 0 else -1
    return int(r)


def _raw(signal: Any, value: float, argument: str) -> int:
    """The raw integer of a physical ``value`` of ``signal``: range-checked like the gateway's
    codec (within [minimum, maximum], then rounded to the signal's grid)."""
    if not math.isfinite(value):
        raise CanCodecError(f"`{argument}`: {signal.name} must be finite, got {value}")
    tolerance = abs(signal.scale) * 1e-6
    lo, hi = float(signal.minimum), float(signal.maximum)
    if not lo - tolerance <= value <= hi + tolerance:
        raise CanCodecError(
            f"`{argument}`: {signal.name} must lie in [{lo:g}, {hi:g}], got {value:g}"
        )
    raw = _round_half_away((value - signal.offset) / signal.scale)
    bits = signal.length
    low, high = (
        (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signal.is_signed else (0, (1 << bits) - 1)
    )
    if not low <= raw <= high:
        raise CanCodecError(f"`{argument}`: {signal.name} {value:g} does not fit {bits} bits")
    return raw


def _integer(value: object, argument: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise TypeError(f"`{argument}`: expected an integer, got {type(value).__name__}")
    v = operator.index(value)
    if not low <= v <= high:
        raise CanCodecError(f"`{argument}`: must lie in [{low}, {high}], got {v}")
    return v


def encode(name: str, values: Mapping[str, float], *, argument: str = "values") -> bytes:
    """The payload of DBC message ``name`` from physical ``values`` (every signal, in the DBC's
    units), range-checked and rounded like the gateway's codec."""
    message = _message(name)
    if not isinstance(values, Mapping):
        raise TypeError(
            f"`{argument}`: expected a dict of signal values, got {type(values).__name__}"
        )
    missing = [s.name for s in message.signals if s.name not in values]
    extra = sorted(str(k) for k in set(values) - {s.name for s in message.signals})
    if missing or extra:
        raise CanCodecError(f"`{argument}`: {name} needs {missing} (unknown: {extra})")
    raw = {}
    for s in message.signals:
        v = values[s.name]
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise TypeError(f"`{argument}`: {s.name} must be a number, got {type(v).__name__}")
        raw[s.name] = _raw(s, float(v), argument)
    return bytes(message.encode(raw, scaling=False, strict=True))


def _message_frame(name: str, data: bytes) -> can.Message:
    import can

    return can.Message(arbitration_id=frame_id(name), data=data, is_extended_id=False)


def _points(points: npt.ArrayLike) -> npt.NDArray[np.float64]:
    if isinstance(points, str | bytes):
        raise TypeError("`points`: expected an (n, 2) array of numbers, got a string")
    try:
        kind = np.asarray(points).dtype.kind
        if kind not in "fiu":
            raise TypeError(f"numpy dtype kind {kind!r}")
        array = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as e:
        raise TypeError(f"`points`: expected an (n, 2) array of real numbers ({e})") from None
    if array.ndim != 2 or array.shape[1] != 2:
        raise CanCodecError(f"`points`: must have shape (n, 2), got {array.shape}")
    if not MIN_POINTS <= len(array) <= MAX_POINTS:
        raise CanCodecError(
            f"`points`: a SafePath has {MIN_POINTS} to {MAX_POINTS} points, got {len(array)}"
        )
    if not np.isfinite(array).all():
        raise CanCodecError("`points`: must be finite")
    return array


def safe_path_frames(points: npt.ArrayLike, *, seq: int, pose_stamp: int) -> list[can.Message]:
    """The frames of one SafePath: a ``SafePathHeader`` then one ``SafePath`` per point.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        2 to 255 points, m, in the body frame of the Pose with STAMP ``pose_stamp`` (x forward,
        y left); within ±8388.607 m, rounded to 1 mm.
    seq : int
        Sequence id of this path, 0-255 (the gateway takes a path whose frames share it).
    pose_stamp : int
        STAMP of the INS Pose the points are relative to, 0-255.
    """
    array = _points(points)
    seq = _integer(seq, "seq", 0, 255)
    pose_stamp = _integer(pose_stamp, "pose_stamp", 0, 255)
    frames = [
        _message_frame(
            "SafePathHeader",
            encode(
                "SafePathHeader",
                {"SEQ": seq, "POINTS": len(array), "POSE_STAMP": pose_stamp},
                argument="points",
            ),
        )
    ]
    for index, (x, y) in enumerate(array):
        data = encode(
            "SafePath",
            {"SEQ": seq, "INDEX": index, "X": float(x), "Y": float(y)},
            argument="points",
        )
        frames.append(_message_frame("SafePath", data))
    return frames


def trigger_frame(source: str = "AUTONOMY", reason: int = 0) -> can.Message:
    """An ``EstopTrigger`` (any frame with its ID triggers; SOURCE and REASON are logged)."""
    if not isinstance(source, str):
        raise TypeError(f"`source`: expected one of {TRIGGER_SOURCES}, got {type(source).__name__}")
    if source not in TRIGGER_SOURCES:
        raise CanCodecError(f"`source`: expected one of {TRIGGER_SOURCES}, got {source!r}")
    reason = _integer(reason, "reason", 0, 255)
    data = encode("EstopTrigger", {"SOURCE": TRIGGER_SOURCES.index(source), "REASON": reason})
    return _message_frame("EstopTrigger", data)


def reset_frame(token: int) -> can.Message:
    """An ``EstopReset`` carrying ``token`` (the gateway's ``reset.token``, 32 bits)."""
    token = _integer(token, "token", 0, 2**32 - 1)
    return _message_frame("EstopReset", encode("EstopReset", {"TOKEN": token}))


@dataclass(frozen=True)
class EstopStatus:
    """A decoded ``EstopStatus``: the gateway's heartbeat."""

    #: PASSIVE (forwarding), ACTIVE (stopping the car) or STOPPED (holding it).
    state: str
    #: The gateway has seen the autonomy's commands and will take over on their silence.
    armed: bool
    #: A plan along a fresh SafePath is ready (PASSIVE) or in use.
    plan_ready: bool
    #: What triggered the stop: NONE, TRIGGER_FRAME, COMMAND_TIMEOUT, LOCAL_SIGNAL, GPIO, RESUMED.
    cause: str
    #: The stop in use (ACTIVE, STOPPED) or the one a trigger would start now (PASSIVE).
    plan_source: str
    deadline_misses: int
    blocked: int
    replans: int
    counter: int

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def decode_status(data: bytes) -> EstopStatus:
    """Decode an ``EstopStatus`` payload; a wrong length or a value outside the DBC's ranges
    (an unknown STATE, CAUSE or PLAN_SOURCE) is a :class:`CanCodecError`, as in the gateway."""
    message = _message("EstopStatus")
    if not isinstance(data, bytes | bytearray | memoryview):
        raise TypeError(f"`data`: expected bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) != message.length:
        raise CanCodecError(f"`data`: EstopStatus has {message.length} bytes, got {len(data)}")
    raw = message.decode(data, decode_choices=False, scaling=False)
    for s in message.signals:
        value = raw[s.name]
        if s.choices is not None and value not in s.choices:
            raise CanCodecError(f"`data`: EstopStatus {s.name} = {value} is not in the DBC")
        if not s.minimum <= value <= s.maximum:
            raise CanCodecError(
                f"`data`: EstopStatus {s.name} = {value} outside [{s.minimum}, {s.maximum}]"
            )
    names = {s.name: s.choices for s in message.signals if s.choices is not None}
    return EstopStatus(
        state=str(names["STATE"][raw["STATE"]]),
        armed=bool(raw["ARMED"]),
        plan_ready=bool(raw["PLAN_READY"]),
        cause=str(names["CAUSE"][raw["CAUSE"]]),
        plan_source=str(names["PLAN_SOURCE"][raw["PLAN_SOURCE"]]),
        deadline_misses=int(raw["DEADLINE_MISSES"]),
        blocked=int(raw["BLOCKED"]),
        replans=int(raw["REPLANS"]),
        counter=int(raw["COUNTER"]),
    )


class GatewayClient:
    """The autonomy's side of the gateway on one python-can bus (any interface).

    Parameters
    ----------
    bus : can.BusABC
        The bus the gateway's autonomy side is on (or the vehicle side, for status only).
    """

    def __init__(self, bus: can.BusABC) -> None:
        import can

        if not isinstance(bus, can.BusABC):
            raise TypeError(f"`bus`: expected a python-can bus, got {type(bus).__name__}")
        self.bus = bus
        self._seq = 0
        self._status_id = frame_id("EstopStatus")

    def publish_safe_path(
        self, points: npt.ArrayLike, *, pose_stamp: int, seq: int | None = None
    ) -> int:
        """Send one SafePath (header and points, see :func:`safe_path_frames`); returns its
        sequence id (by default one more than the last, modulo 256)."""
        if seq is None:
            seq = self._seq
        frames = safe_path_frames(points, seq=seq, pose_stamp=pose_stamp)
        for frame in frames:
            self.bus.send(frame)
        self._seq = (int(seq) + 1) % 256
        return int(seq)

    def trigger(self, source: str = "AUTONOMY", reason: int = 0) -> None:
        """Send an ``EstopTrigger``: the gateway takes over and stops the car."""
        self.bus.send(trigger_frame(source, reason))

    def reset(self, token: int) -> None:
        """Send an ``EstopReset`` with ``token``; honoured only while STOPPED at standstill."""
        self.bus.send(reset_frame(token))

    def read_status(self, timeout: float = 1.0) -> EstopStatus | None:
        """The next ``EstopStatus`` on the bus within ``timeout`` s (other frames are read and
        dropped), or None. A status frame that does not decode is skipped."""
        import time

        if isinstance(timeout, bool) or not isinstance(timeout, int | float):
            raise TypeError(f"`timeout`: expected seconds, got {type(timeout).__name__}")
        if not (math.isfinite(timeout) and timeout >= 0.0):
            raise CanCodecError(f"`timeout`: must be finite and >= 0, got {timeout}")
        end = time.monotonic() + timeout
        while True:
            remaining = end - time.monotonic()
            msg = self.bus.recv(max(0.0, remaining))
            if msg is not None and self.is_status(msg):
                try:
                    return decode_status(bytes(msg.data))
                except CanCodecError:
                    pass
            if remaining <= 0.0:
                return None

    def is_status(self, msg: can.Message) -> bool:
        """True for an ``EstopStatus`` frame (standard ID)."""
        return msg.arbitration_id == self._status_id and not msg.is_extended_id


__all__ = [
    "MAX_POINTS",
    "MIN_POINTS",
    "PACKAGE_DBC",
    "TRIGGER_SOURCES",
    "CanCodecError",
    "EstopStatus",
    "GatewayClient",
    "database",
    "dbc_path",
    "decode_status",
    "encode",
    "frame_id",
    "reset_frame",
    "safe_path_frames",
    "trigger_frame",
]
