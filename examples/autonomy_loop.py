"""An autonomy computer's side of the estop gateway: a 20 Hz loop over python-can.

Every cycle (50 ms) the loop publishes the SafePath — the path the gateway stops along if the
autonomy fails — in the vehicle body frame at the latest INS pose, and steers along that same
path (pure pursuit). Its DBW commands (BrakeCmd, ThrottleCmd, SteeringCmd, each with its rolling
COUNT) go out at 50 Hz, twice or three times per cycle: the DBW modules expect 50 Hz, and the
gateway takes a gap of 50 ms (``timing.command_timeout_s``) for a failed autonomy, so 20 Hz
commands would trigger it.

The path is a lane change ``--lead`` metres ahead of the first pose (or ``--path``, a CSV of
world-frame points). With ``--silence-after S`` the loop falls silent, as a crashed autonomy
would, S seconds after the gateway reports a plan along its SafePath ready: the gateway then
takes over and stops the car along the path. ``make test`` runs it against the gateway in SIL
(``tests/sil/test_autonomy_example.py``). By hand, on the SIL gateway::

    estop-gateway --sil 127.0.0.1:29536 &
    python examples/autonomy_loop.py --interface socketcand --host 127.0.0.1 --port 29536 \\
        --channel autonomy --silence-after 1.0 --summary out/autonomy.json

and ``estop monitor --interface socketcand --host 127.0.0.1 --port 29536 --channel autonomy`` in
another terminal. On a car: ``--interface socketcan --channel can0``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import can
import numpy as np
import numpy.typing as npt

import estop
import estop.can
import estop.inputs

#: Planning cycle: one SafePath per cycle, s (20 Hz).
CYCLE = 0.05
#: DBW command period, s (50 Hz).
COMMAND_PERIOD = 0.02
#: Pure-pursuit look-ahead, m.
LOOKAHEAD = 6.0
WHEELBASE = 2.85
STEERING_RATIO = 14.8
#: Pedal position with the pedal released (Dataspeed pedal mode).
PEDAL_RELEASED = 0.15
MAX_STEERING_WHEEL_DEG = 470.0


class Pose:
    """The latest INS sample (Pose + PoseMotion with the same STAMP)."""

    def __init__(self) -> None:
        self._xy: dict[int, tuple[float, float]] = {}
        self.latest: tuple[int, float, float, float, float] | None = None  # stamp, x, y, ψ, v

    def feed(self, msg: can.Message) -> None:
        try:
            decoded = estop.can.decode_frame(
                msg.arbitration_id,
                bytes(msg.data),
                extended=msg.is_extended_id,
                remote=msg.is_remote_frame,
            )
        except estop.can.CanCodecError:
            return  # not a valid INS frame: the gateway drops it too
        if decoded is None:
            return
        name, v = decoded
        if name == "Pose" and v["VALID"]:
            self._xy = {int(v["STAMP"]): (float(v["X"]), float(v["Y"]))}
        elif name == "PoseMotion":
            stamp = int(v["STAMP"])
            if stamp in self._xy:
                x, y = self._xy[stamp]
                self.latest = (stamp, x, y, float(v["HEADING"]), float(v["SPEED"]))


def to_body(points: npt.NDArray[np.float64], x: float, y: float, heading: float) -> Any:
    """World-frame points in the body frame at (x, y, heading)."""
    c, s = math.cos(heading), math.sin(heading)
    d = points - np.array([x, y])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


def pure_pursuit(body: npt.NDArray[np.float64]) -> float:
    """Steering-wheel angle (deg) towards the path point LOOKAHEAD ahead (body frame)."""
    ahead = body[body[:, 0] > 0.5]
    if not len(ahead):
        return 0.0
    distance = np.hypot(ahead[:, 0], ahead[:, 1])
    target = ahead[int(np.argmin(np.abs(distance - LOOKAHEAD)))]
    d2 = float(target @ target)
    road_wheel = math.atan(2.0 * WHEELBASE * float(target[1]) / max(d2, 1.0))
    angle = math.degrees(road_wheel * STEERING_RATIO)
    return max(-MAX_STEERING_WHEEL_DEG, min(MAX_STEERING_WHEEL_DEG, round(angle, 1)))


class Commands:
    """The three DBW commands with their rolling counters."""

    def __init__(self) -> None:
        self.count = {"BrakeCmd": 0, "ThrottleCmd": 0, "SteeringCmd": 0}
        self.sent = 0

    def frames(self, steering_deg: float) -> list[can.Message]:
        pedal = int(PEDAL_RELEASED * 65535)
        values: dict[str, dict[str, float]] = {
            "BrakeCmd": {
                "PCMD": pedal,
                "BCMD": 0,
                "ABOO": 0,
                "CMD_TYPE": 1,
                "EN": 1,
                "CLEAR": 0,
                "IGNORE": 0,
                "RES1": 0,
            },
            "ThrottleCmd": {
                "PCMD": pedal,
                "CMD_TYPE": 1,
                "EN": 1,
                "CLEAR": 0,
                "IGNORE": 0,
                "RES1": 0,
            },
            "SteeringCmd": {
                "SCMD": steering_deg,
                "EN": 1,
                "CLEAR": 0,
                "IGNORE": 0,
                "QUIET": 0,
                "SVEL": 0,
            },
        }
        out = []
        for name, v in values.items():
            data = estop.can.encode(name, {**v, "COUNT": self.count[name]})
            self.count[name] = (self.count[name] + 1) % 256
            out.append(
                can.Message(
                    arbitration_id=estop.can.frame_id(name), data=data, is_extended_id=False
                )
            )
        return out


def default_path(x: float, y: float, heading: float, lead: float) -> npt.NDArray[np.float64]:
    """A 0.5 m lane change to the left over 12 m, starting `lead` m ahead of (x, y) along
    `heading`; the path ends (the car stops) 18 m after its start."""
    local = estop.scenarios.lane_change(offset=0.5, start=3.0, length=12.0, end=18.0, spacing=1.5)
    local = local + np.array([lead, 0.0])
    c, s = math.cos(heading), math.sin(heading)
    return np.column_stack(
        [x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]]
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    options: dict[str, Any] = {}
    if args.host is not None:
        options["host"] = args.host
    if args.port is not None:
        options["port"] = args.port
    bus = can.Bus(interface=args.interface, channel=args.channel, **options)
    gateway = estop.can.GatewayClient(bus)
    pose, commands = Pose(), Commands()
    world = estop.inputs.load_waypoints(args.path) if args.path else None
    statuses: list[dict[str, Any]] = []
    paths = 0
    ready_at: float | None = None
    start = time.monotonic()
    next_command = next_cycle = start
    steering = 0.0
    try:
        while True:
            now = time.monotonic()
            if args.duration is not None and now - start > args.duration:
                break
            if ready_at is not None and now - ready_at > args.silence_after:
                break  # the autonomy "crashes": no more commands, no more paths
            if now >= next_cycle:
                next_cycle += CYCLE
                if pose.latest is not None:
                    stamp, x, y, heading, _ = pose.latest
                    if world is None:
                        world = default_path(x, y, heading, args.lead)
                    body = to_body(world, x, y, heading)
                    gateway.publish_safe_path(body, pose_stamp=stamp)  # 2 to 255 points
                    paths += 1
                    steering = pure_pursuit(body)
            if now >= next_command:
                next_command += COMMAND_PERIOD
                for frame in commands.frames(steering):
                    bus.send(frame)
                    commands.sent += 1
            timeout = max(0.0, min(next_command, next_cycle) - time.monotonic())
            msg = bus.recv(timeout)
            while msg is not None:
                pose.feed(msg)
                if gateway.is_status(msg):
                    status = estop.can.decode_status(bytes(msg.data))
                    statuses.append(status.as_dict())
                    if (
                        args.silence_after is not None
                        and ready_at is None
                        and status.plan_ready
                        and status.plan_source == "SAFE_PATH"
                    ):
                        ready_at = time.monotonic()
                msg = bus.recv(0.0)
    finally:
        bus.shutdown()
    return {
        "paths_published": paths,
        "commands_sent": commands.sent,
        "run_s": time.monotonic() - start,
        "fell_silent": ready_at is not None,
        "path_world": [] if world is None else world.tolist(),
        "last_status": statuses[-1] if statuses else None,
        "statuses_seen": len(statuses),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--interface", required=True, help="python-can interface")
    p.add_argument("--channel", required=True, help="the autonomy bus")
    p.add_argument("--host", help="socketcand server address")
    p.add_argument("--port", type=int, help="socketcand server port")
    p.add_argument("--path", help="CSV of world-frame waypoints (default: a lane change ahead)")
    p.add_argument("--lead", type=float, default=4.0, help="where the default path starts, m")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument(
        "--silence-after",
        type=float,
        help="fall silent this many seconds after the gateway has a plan along our path",
    )
    p.add_argument("--summary", help="write what was sent and seen to this JSON file")
    args = p.parse_args(argv)
    if args.duration is None and args.silence_after is None:
        p.error("give --duration or --silence-after (or both)")
    summary = run(args)
    text = json.dumps(summary, indent=2)
    if args.summary:
        Path(args.summary).write_text(text + "\n")
    last = summary["last_status"] or {}
    print(
        f"published {summary['paths_published']} SafePaths and {summary['commands_sent']} DBW "
        f"commands in {summary['run_s']:.1f} s; gateway {last.get('state', '?')}, plan "
        f"{last.get('plan_source', '?')}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
