"""The autonomy side of the estop gateway over any python-can bus.

An autonomy computer talks to the gateway with four of the messages of ``estop.dbc`` (shipped
in this package, :data:`PACKAGE_DBC`):

* ``SafePathHeader`` + ``SafePath`` (one frame per point): the path the gateway stops along if the
  autonomy fails, in the vehicle body frame at the INS ``Pose`` with the header's
  ``POSE_STAMP`` (origin at the centre of gravity, x forward, y left, metres);
* ``EstopTrigger``: stop now;
* ``EstopReset`` with the configured token: end a stop (only honoured at standstill);
* ``EstopStatus``: the gateway's 10 Hz heartbeat (state, cause, plan source, counters), which
  maps onto Autoware's MRM state (:data:`MRM_STATES`).

Every frame is encoded and decoded by the gateway's own Rust codec (``estop_supervisor::codec``,
through ``estop._core``): the same layouts, range checks and rounding (half away from zero) as
the binary on the car, from one table that ``tests/test_gateway_codec.py`` checks against the
DBC with cantools. :data:`MESSAGES` is that table. ``python-can`` is the optional dependency of
``estop[can]`` (for :class:`GatewayClient` and the frames as ``can.Message``).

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
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from estop import _core
from estop._core import CanCodecError

if TYPE_CHECKING:
    import can

#: The DBC of every frame the gateway reads or writes: package data of ``estop`` (the one copy
#: in the repository, ``python/estop/estop.dbc``, which the Rust codec follows), for the tools
#: of the vehicle's own (CAN loggers, viewers), found with :mod:`importlib.resources`.
PACKAGE_DBC = "estop.dbc"

#: Every message of the gateway's codec by name: ``{"name", "id", "dlc", "signals"}``, each
#: signal ``{"name", "start", "length", "signed", "scale", "offset", "minimum", "maximum",
#: "unit", "invalid", "choices"}`` (the DBC's table, little-endian throughout).
MESSAGES: Mapping[str, Mapping[str, Any]] = {m["name"]: m for m in _core.CAN_MESSAGES}

#: Most points of one SafePath (POINTS is 8 bits, INDEX 0 to 254).
MAX_POINTS = 255
#: Fewest points of a SafePath.
MIN_POINTS = 2


def _choices(message: str, signal: str) -> tuple[str, ...]:
    (s,) = (s for s in MESSAGES[message]["signals"] if s["name"] == signal)
    return tuple(s["choices"][k] for k in sorted(s["choices"]))


#: Trigger sources of EstopTrigger.SOURCE.
TRIGGER_SOURCES = _choices("EstopTrigger", "SOURCE")

#: Autoware's MRM state (``autoware_adapi_v1_msgs/msg/MrmState``: state, behavior) of each
#: EstopStatus STATE. The gateway is the vehicle's last resort below Autoware: its stop is an
#: emergency stop (along the SafePath, or the straight fallback), never a comfortable stop,
#: which stays Autoware's own while Autoware runs.
MRM_STATES: Mapping[str, tuple[str, str]] = {
    "PASSIVE": ("NORMAL", "NONE"),
    "ACTIVE": ("MRM_OPERATING", "EMERGENCY_STOP"),
    "STOPPED": ("MRM_SUCCEEDED", "EMERGENCY_STOP"),
}
#: Autoware's numbers of the MRM states and behaviours (MrmState's constants).
MRM_STATE_CODES = {
    "UNKNOWN": 0,
    "NORMAL": 1,
    "MRM_OPERATING": 2,
    "MRM_SUCCEEDED": 3,
    "MRM_FAILED": 4,
}
MRM_BEHAVIOR_CODES = {"UNKNOWN": 0, "NONE": 1, "EMERGENCY_STOP": 2, "COMFORTABLE_STOP": 3}


def dbc_path() -> Path:
    """The package's own DBC (:data:`PACKAGE_DBC`), for other tools; estop's codec is compiled
    from the same table and reads no file."""
    # The package is always installed as files (its extension module cannot be imported from
    # an archive), so its resources are files too.
    return Path(str(resources.files("estop").joinpath(PACKAGE_DBC)))


def _message(name: str) -> Mapping[str, Any]:
    if not isinstance(name, str):
        raise TypeError(f"`name`: expected a DBC message name, got {type(name).__name__}")
    try:
        return MESSAGES[name]
    except KeyError:
        raise CanCodecError(
            f"`name`: no message {name!r} in {PACKAGE_DBC} (the messages: {', '.join(MESSAGES)})"
        ) from None


def frame_id(name: str) -> int:
    """The CAN ID of message ``name`` in the DBC."""
    return int(_message(name)["id"])


def _integer(value: object, argument: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise TypeError(f"`{argument}`: expected an integer, got {type(value).__name__}")
    v = operator.index(value)
    if not low <= v <= high:
        raise CanCodecError(f"`{argument}`: must lie in [{low}, {high}], got {v}")
    return v


def encode(name: str, values: Mapping[str, float], *, argument: str = "values") -> bytes:
    """The payload of DBC message ``name`` from physical ``values`` (every signal, in the DBC's
    units; None for a signal's invalid value), range-checked and rounded by the gateway's
    codec. ``argument`` names the argument in errors."""
    _message(name)
    return _core.encode_message(name, values, argument=argument)


def decode(name: str, data: bytes) -> dict[str, Any]:
    """The signal values of a payload of message ``name`` (DBC units; integer signals as int,
    an invalid value as None), checked like the gateway checks it (length, every range)."""
    _message(name)
    return _core.decode_message(name, data)


def decode_frame(
    frame_id: int, data: bytes, *, extended: bool = False, remote: bool = False
) -> tuple[str, dict[str, Any]] | None:
    """The message a frame carries and its values, or None when its ID is none of the DBC's;
    a frame with one of the DBC's IDs that does not decode is a :class:`CanCodecError`."""
    ident = _integer(frame_id, "frame_id", 0, 0x1FFF_FFFF)
    return _core.decode_frame(ident, data, extended, remote)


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

    @property
    def mrm_state(self) -> str:
        """Autoware's MRM state of this status (:data:`MRM_STATES`): NORMAL, MRM_OPERATING or
        MRM_SUCCEEDED."""
        return MRM_STATES[self.state][0]

    @property
    def mrm_behavior(self) -> str:
        """Autoware's MRM behaviour: NONE (PASSIVE) or EMERGENCY_STOP."""
        return MRM_STATES[self.state][1]

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "mrm_state": self.mrm_state, "mrm_behavior": self.mrm_behavior}


def decode_status(data: bytes) -> EstopStatus:
    """Decode an ``EstopStatus`` payload; a wrong length or a value outside the DBC's ranges
    (an unknown STATE, CAUSE or PLAN_SOURCE) is a :class:`CanCodecError`, as in the gateway."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise TypeError(f"`data`: expected bytes, got {type(data).__name__}")
    v = decode("EstopStatus", bytes(data))

    def name(signal: str) -> str:
        (s,) = (s for s in MESSAGES["EstopStatus"]["signals"] if s["name"] == signal)
        return str(s["choices"][v[signal]])

    return EstopStatus(
        state=name("STATE"),
        armed=bool(v["ARMED"]),
        plan_ready=bool(v["PLAN_READY"]),
        cause=name("CAUSE"),
        plan_source=name("PLAN_SOURCE"),
        deadline_misses=int(v["DEADLINE_MISSES"]),
        blocked=int(v["BLOCKED"]),
        replans=int(v["REPLANS"]),
        counter=int(v["COUNTER"]),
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
    "MESSAGES",
    "MIN_POINTS",
    "MRM_BEHAVIOR_CODES",
    "MRM_STATES",
    "MRM_STATE_CODES",
    "PACKAGE_DBC",
    "TRIGGER_SOURCES",
    "CanCodecError",
    "EstopStatus",
    "GatewayClient",
    "dbc_path",
    "decode",
    "decode_frame",
    "decode_status",
    "encode",
    "frame_id",
    "reset_frame",
    "safe_path_frames",
    "trigger_frame",
]
