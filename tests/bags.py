"""ROS 2 recordings for the tests, written by rosbags' own writer: Autoware trajectories
(``autoware_planning_msgs/msg/Trajectory``, the definitions estop ships) and nav_msgs paths."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from estop import ros

TOPIC = ros.AUTOWARE_TRAJECTORY_TOPIC


def _store() -> Any:
    return ros._typestore()


def _header(store: Any, t_ns: int, frame: str) -> Any:
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    return Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=frame)


def _pose(store: Any, x: float, y: float, heading: float) -> Any:
    Pose = store.types["geometry_msgs/msg/Pose"]
    Point = store.types["geometry_msgs/msg/Point"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    q = Quaternion(x=0.0, y=0.0, z=float(np.sin(heading / 2)), w=float(np.cos(heading / 2)))
    return Pose(position=Point(x=float(x), y=float(y), z=0.0), orientation=q)


def trajectory(
    store: Any,
    points: npt.NDArray[np.float64],
    speeds: npt.NDArray[np.float64],
    t_ns: int,
    frame: str = "map",
) -> Any:
    """An Autoware trajectory through ``points`` with the speed ``speeds`` at each."""
    Trajectory = store.types[ros.TRAJECTORY]
    TrajectoryPoint = store.types["autoware_planning_msgs/msg/TrajectoryPoint"]
    Duration = store.types["builtin_interfaces/msg/Duration"]
    dx, dy = np.gradient(points[:, 0]), np.gradient(points[:, 1])
    headings = np.arctan2(dy, dx)
    out = [
        TrajectoryPoint(
            time_from_start=Duration(sec=0, nanosec=0),
            pose=_pose(store, x, y, h),
            longitudinal_velocity_mps=float(v),
            lateral_velocity_mps=0.0,
            acceleration_mps2=0.0,
            heading_rate_rps=0.0,
            front_wheel_angle_rad=0.0,
            rear_wheel_angle_rad=0.0,
        )
        for (x, y), v, h in zip(points, speeds, headings, strict=True)
    ]
    return Trajectory(header=_header(store, t_ns, frame), points=out)


def nav_path(store: Any, points: npt.NDArray[np.float64], t_ns: int, frame: str = "map") -> Any:
    Path_ = store.types[ros.PATH]
    PoseStamped = store.types["geometry_msgs/msg/PoseStamped"]
    poses = [
        PoseStamped(header=_header(store, t_ns, frame), pose=_pose(store, x, y, 0.0))
        for x, y in points
    ]
    return Path_(header=_header(store, t_ns, frame), poses=poses)


def write_bag(
    directory: Path,
    messages: list[tuple[str, str, int, Any]],
    *,
    storage: str = "mcap",
) -> Path:
    """A rosbag2 recording in ``directory`` (which must not exist) of ``(topic, type, time in
    ns, message)``; returns its storage file (``.mcap`` or ``.db3``)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _store()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(directory, version=9, storage_plugin=plugin) as writer:
        connections: dict[str, Any] = {}
        for topic, msgtype, t_ns, message in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(connections[topic], t_ns, store.serialize_cdr(message, msgtype))
    (storage_file,) = directory.glob(f"*.{'mcap' if storage == 'mcap' else 'db3'}")
    return storage_file


#: When :func:`drive`'s messages were recorded: the recording starts with the first.
START_NS = 1_700_000_000 * 10**9


def drive(
    directory: Path, points: npt.NDArray[np.float64], speed: float, *, storage: str = "mcap"
) -> Path:
    """A drive with three trajectories on :data:`TOPIC`, 0, 1 and 2 s after the start: ``points``
    at ``speed`` at 1 s, the others 0.5 m to the left at other speeds; and a ``nav_msgs`` path
    on ``/planning/path`` at 1.5 s."""
    store = _store()
    speeds = np.full(len(points), speed)
    messages = []
    for k, (dy, v) in enumerate(((0.5, 0.8), (0.0, 1.0), (0.5, 1.2))):
        t = START_NS + k * 10**9
        shifted = points + np.array([0.0, dy])
        messages.append((TOPIC, ros.TRAJECTORY, t, trajectory(store, shifted, v * speeds, t)))
    t = START_NS + 1_500_000_000
    messages.append(("/planning/path", ros.PATH, t, nav_path(store, points, t)))
    return write_bag(directory, messages, storage=storage)
