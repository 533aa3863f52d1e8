"""Thin typed helpers over python-can's socketcand client and cantools."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import can
import cantools

from tests.sil.binary import DBC

DB: Any = cantools.database.load_file(str(DBC))


@dataclass(frozen=True)
class Frame:
    """A received or sent frame."""

    id: int
    data: bytes
    extended: bool = False
    timestamp: float = 0.0  # the server's send time (wall clock), for received frames
    local_time: float = 0.0  # time.monotonic() when this process saw it


def connect(port: int, channel: str) -> Any:
    """A python-can socketcand bus on the gateway's server."""
    return can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel=channel)


def send(bus: Any, frame_id: int, data: bytes, extended: bool = False) -> None:
    bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=extended))


def recv(bus: Any, timeout: float) -> Frame | None:
    msg = bus.recv(timeout)
    if msg is None:
        return None
    return Frame(
        id=int(msg.arbitration_id),
        data=bytes(msg.data),
        extended=bool(msg.is_extended_id),
        timestamp=float(msg.timestamp),
        local_time=time.monotonic(),
    )


def encode(name: str, **values: float | str) -> bytes:
    message = DB.get_message_by_name(name)
    return bytes(message.encode(values, scaling=True, strict=True))


def decode(name: str, data: bytes) -> dict[str, Any]:
    message = DB.get_message_by_name(name)
    return dict(message.decode(data, decode_choices=False, scaling=True))


def frame_id(name: str) -> int:
    return int(DB.get_message_by_name(name).frame_id)
