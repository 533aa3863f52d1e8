"""Safe paths from ROS 2 recordings: an Autoware trajectory or a ``nav_msgs/msg/Path`` read
from a bag (a rosbag2 directory, or its ``.mcap`` or ``.db3`` file; ROS 1 ``.bag`` too) with
``rosbags`` (``estop[ros]``), at a chosen time.

Autoware plans on ``/planning/scenario_planning/trajectory``
(``autoware_planning_msgs/msg/Trajectory``: points with a pose and a longitudinal velocity);
its message definitions are not on PyPI, so estop ships them (``estop/ros_msgs``). A message
becomes waypoints in the path's own frame (``header.frame_id``, Autoware's ``map``) and, for a
trajectory, the recorded speed at its first point.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from estop._core import EstopError

#: Autoware's trajectory topic.
AUTOWARE_TRAJECTORY_TOPIC = "/planning/scenario_planning/trajectory"
#: The message types read as a path: Autoware's trajectory, its pre-2024 name, nav_msgs' path.
TRAJECTORY = "autoware_planning_msgs/msg/Trajectory"
PATH = "nav_msgs/msg/Path"
PATH_TYPES = (TRAJECTORY, PATH)
#: The suffixes read as a recording (besides a rosbag2 directory).
BAG_SUFFIXES = (".mcap", ".db3", ".bag")


class BagError(EstopError, ValueError):
    """A recording that holds no usable path: the message names the file and what is missing."""


@dataclass(frozen=True)
class RecordedPath:
    """A path read from a recording."""

    #: Waypoints, m, (n, 2), in ``frame_id``.
    waypoints: npt.NDArray[np.float64]
    #: The recorded speed at the first point, m/s (Autoware's ``longitudinal_velocity_mps``);
    #: None for a ``nav_msgs/msg/Path``, which carries none.
    speed: float | None
    frame_id: str
    #: The message's time, s since the start of the recording.
    time: float
    topic: str
    message_type: str
    source: Path


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    root = resources.files("estop").joinpath("ros_msgs")
    types: dict[str, Any] = {}
    for package in root.iterdir():
        msg_dir = package.joinpath("msg")
        for definition in sorted(msg_dir.iterdir(), key=lambda p: p.name):
            if definition.name.endswith(".msg"):
                name = f"{package.name}/msg/{definition.name[:-4]}"
                types.update(get_types_from_msg(definition.read_text(), name))
    store.register(types)
    return store


def _reader(path: Path) -> Any:
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        raise BagError(
            f"`path`: {path}: reading ROS bags needs rosbags: pip install 'estop[ros]'"
        ) from None
    if not path.exists():
        raise BagError(f"`path`: {path}: no such file or directory")
    if not (path.is_dir() or path.suffix in BAG_SUFFIXES):
        raise BagError(
            f"`path`: {path}: not a ROS bag (a rosbag2 directory or a "
            f"{', '.join(BAG_SUFFIXES)} file)"
        )
    return AnyReader([path], default_typestore=_typestore())


def _points(message: Any, msgtype: str) -> tuple[npt.NDArray[np.float64], float | None]:
    if msgtype == TRAJECTORY:
        xy = [(p.pose.position.x, p.pose.position.y) for p in message.points]
        speed = float(message.points[0].longitudinal_velocity_mps) if message.points else None
    else:
        xy = [(p.pose.position.x, p.pose.position.y) for p in message.poses]
        speed = None
    return np.array(xy, dtype=float).reshape(-1, 2), speed


def load_bag_path(path: str | Path, *, topic: str, at: float | None = None) -> RecordedPath:
    """The path on ``topic`` of the recording ``path``: the last message at or before ``at`` s
    after the recording's start (the last message of all without ``at``).

    Raises
    ------
    BagError
        For a recording that cannot be read, has no ``topic`` (the message lists the topics it
        has), whose topic is not of a path type (:data:`PATH_TYPES`), or has no message by
        ``at``, or a message with fewer than two points.
    """
    if not isinstance(path, str | Path):
        raise TypeError(f"`path`: expected a path, got {type(path).__name__}")
    if not isinstance(topic, str):
        raise TypeError(f"`topic`: expected a topic name, got {type(topic).__name__}")
    if at is not None and (isinstance(at, bool) or not isinstance(at, int | float)):
        raise TypeError(f"`at`: expected seconds, got {type(at).__name__}")
    if at is not None and not (np.isfinite(at) and at >= 0.0):
        raise BagError(f"`at`: must be finite and >= 0 s after the start, got {at}")
    source = Path(path)
    reader = _reader(source)
    from rosbags.highlevel import AnyReaderError

    try:
        with reader:
            connections = [c for c in reader.connections if c.topic == topic]
            if not connections:
                have = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
                raise BagError(
                    f"`topic`: {source}: no topic {topic!r} (the recording has: "
                    f"{', '.join(have) or 'no topics'})"
                )
            types = {c.msgtype for c in connections}
            wrong = sorted(types - set(PATH_TYPES))
            if wrong:
                raise BagError(
                    f"`topic`: {source}: {topic} carries {', '.join(wrong)}, not a path "
                    f"({' or '.join(PATH_TYPES)})"
                )
            start = reader.start_time
            limit = None if at is None else start + round(at * 1e9)
            chosen: tuple[Any, int, bytes] | None = None
            for connection, stamp, raw in reader.messages(connections=connections):
                if limit is not None and stamp > limit:
                    break
                chosen = (connection, stamp, raw)
            if chosen is None:
                raise BagError(
                    f"`at`: {source}: no message on {topic} by {at} s after the start (the "
                    f"first is at {(_first(reader, connections) - start) / 1e9:.3f} s)"
                )
            connection, stamp, raw = chosen
            message = reader.deserialize(raw, connection.msgtype)
    except AnyReaderError as e:
        raise BagError(f"`path`: {source}: not a readable ROS bag ({e})") from e
    waypoints, speed = _points(message, connection.msgtype)
    time = (stamp - start) / 1e9
    if len(waypoints) < 2:
        raise BagError(
            f"`path`: {source}: the {connection.msgtype} on {topic} at {time:.3f} s has "
            f"{len(waypoints)} points; a path needs at least 2"
        )
    return RecordedPath(
        waypoints=waypoints,
        speed=speed,
        frame_id=str(message.header.frame_id),
        time=time,
        topic=topic,
        message_type=connection.msgtype,
        source=source,
    )


def _first(reader: Any, connections: list[Any]) -> int:
    for _, stamp, _ in reader.messages(connections=connections):
        return int(stamp)
    return int(reader.start_time)


__all__ = [
    "AUTOWARE_TRAJECTORY_TOPIC",
    "BAG_SUFFIXES",
    "PATH",
    "PATH_TYPES",
    "TRAJECTORY",
    "BagError",
    "RecordedPath",
    "load_bag_path",
]
