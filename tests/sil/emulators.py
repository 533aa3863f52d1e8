"""The autonomy computer and the DBW modules, emulated on the gateway's socketcand server.

`DbwEmulator` plays the drive-by-wire side (channel `vehicle`): it applies the commands it
receives to a `Plant`, enforces the modules' 100 ms command timeout and the rolling-counter
rule, and sends the reports at their real rates (brake, throttle, steering 50 Hz; wheel speed
and gyro 100 Hz; gear 20 Hz). It also plays the INS, a separate device on the autonomy bus
(Pose and PoseMotion at 50 Hz), whose frames keep coming when the autonomy dies.

`AutonomyEmulator` plays the autonomy computer (channel `autonomy`): BrakeCmd, ThrottleCmd
and SteeringCmd at 50 Hz with rolling counters, until it is told to fall silent.

Watchdog checks use the server's timestamps of the frames (the time the gateway sent them),
so a stall of this Python process does not look like a gap on the bus. For the same reason
the plant is stepped on those timestamps, not on the time this process reads the frames: a
command takes effect at the (wall-clock) time the gateway sent it, the plant is integrated
piecewise between commands, and the DBW's command timeout is judged at plant time. A late
wake-up of this process then delays the reports the gateway sees, but not the actuation.

`AutonomyEmulator.stream_path` also makes the autonomy stream a SafePath (5 Hz, body frame at
the latest pose the INS sent) until it falls silent.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from tests.sil import can_io
from tests.sil.can_io import Frame, decode, encode, frame_id
from tests.sil.plant import Actuation, Plant, VehicleState

BRAKE, THROTTLE, STEERING, GEAR = (
    frame_id(n) for n in ("BrakeCmd", "ThrottleCmd", "SteeringCmd", "GearCmd")
)
COMMANDS = (BRAKE, THROTTLE, STEERING)
STATUS = frame_id("EstopStatus")
DBW_TIMEOUT = 0.1
MAX_BRAKE_TORQUE = 3412.0


@dataclass
class CommandRecord:
    """One command frame as the DBW side saw it."""

    id: int
    data: bytes
    timestamp: float  # server wall-clock time


@dataclass
class Watchdog:
    """The DBW rules, evaluated per command ID."""

    last: dict[int, CommandRecord] = field(default_factory=dict)
    counter_faults: list[tuple[int, int, int]] = field(default_factory=list)
    gaps: dict[int, float] = field(default_factory=dict)
    en_drops_while_moving: list[int] = field(default_factory=list)
    ignore_set: list[int] = field(default_factory=list)

    def check(self, record: CommandRecord, moving: bool) -> None:
        previous = self.last.get(record.id)
        count = record.data[7]
        if previous is not None:
            expected = (previous.data[7] + 1) % 256
            if count != expected:
                self.counter_faults.append((record.id, expected, count))
            gap = record.timestamp - previous.timestamp
            self.gaps[record.id] = max(self.gaps.get(record.id, 0.0), gap)
            if enabled(previous) and not enabled(record) and moving:
                self.en_drops_while_moving.append(record.id)
        if ignore(record):
            self.ignore_set.append(record.id)
        self.last[record.id] = record


def enabled(r: CommandRecord) -> bool:
    name = {BRAKE: "BrakeCmd", THROTTLE: "ThrottleCmd", STEERING: "SteeringCmd"}[r.id]
    return bool(decode(name, r.data)["EN"])


def ignore(r: CommandRecord) -> bool:
    name = {BRAKE: "BrakeCmd", THROTTLE: "ThrottleCmd", STEERING: "SteeringCmd"}[r.id]
    return bool(decode(name, r.data)["IGNORE"])


class DbwEmulator(threading.Thread):
    """The DBW modules and the INS."""

    def __init__(self, port: int, plant: Plant) -> None:
        super().__init__(name="dbw", daemon=True)
        self.plant = plant
        self.vehicle = can_io.connect(port, "vehicle")
        self.ins = can_io.connect(port, "autonomy")
        self.lock = threading.Lock()
        self.stop_event = threading.Event()
        self.watchdog = Watchdog()
        self.commands: list[CommandRecord] = []
        self.statuses: list[dict[str, Any]] = []
        self.other: list[Frame] = []
        self.gear = 4  # drive
        self.history: list[tuple[float, float, float, float]] = []  # t, x, y, speed
        # (plant time = wall clock of the server's timestamps, state), one per report tick.
        self.states: list[tuple[float, VehicleState]] = []
        # The INS sample last sent: (stamp, x, y, heading) as encoded.
        self.last_pose: tuple[int, float, float, float] | None = None
        self.plant_time = 0.0
        self._pending: list[CommandRecord] = []  # received, not yet applied (by timestamp)
        self._applied: dict[int, CommandRecord] = {}  # the command each module acts on
        # Longest lateness of a 10 ms report tick, s: this process could not keep up (a
        # loaded machine), so the gateway's measurements were late too.
        self.max_lateness = 0.0
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            self._run()
        except BaseException as e:  # surfaced by the test
            self.error = e

    def _module_active(self, frame_id_: int, now_wall: float) -> CommandRecord | None:
        r = self._applied.get(frame_id_)
        if r is None or now_wall - r.timestamp > DBW_TIMEOUT or not enabled(r):
            return None
        return r

    def _actuation(self) -> Actuation:
        now = self.plant_time
        brake = 0.0
        if (b := self._module_active(BRAKE, now)) is not None:
            v = decode("BrakeCmd", b.data)
            if v["CMD_TYPE"] in (3, 4):
                brake = float(v["PCMD"])
            elif v["CMD_TYPE"] == 1:  # pedal: 0.15 released, 0.50 full
                pedal = float(v["PCMD"]) / 65535.0
                brake = max(0.0, (pedal - 0.15) / 0.35) * MAX_BRAKE_TORQUE
            elif v["CMD_TYPE"] == 2:  # percent
                brake = float(v["PCMD"]) / 65535.0 * MAX_BRAKE_TORQUE
        throttle = 0.0
        if (t := self._module_active(THROTTLE, now)) is not None:
            v = decode("ThrottleCmd", t.data)
            fraction = float(v["PCMD"]) / 65535.0
            throttle = max(0.0, (fraction - 0.15) / 0.65) if v["CMD_TYPE"] == 1 else fraction
        steering: float | None = None
        if (s := self._module_active(STEERING, now)) is not None:
            steering = math.radians(float(decode("SteeringCmd", s.data)["SCMD"]))
        if self.plant.state().speed <= 0.0 and self.gear == 1:
            brake = max(brake, 1000.0)  # parked
        return Actuation(brake_torque=brake, throttle=throttle, steering_wheel_angle=steering)

    def _receive(self, frame: Frame) -> None:
        with self.lock:
            if frame.id in COMMANDS and len(frame.data) == 8 and not frame.extended:
                record = CommandRecord(frame.id, frame.data, frame.timestamp)
                self.watchdog.check(record, self.plant.state().speed > 0.0)
                self.commands.append(record)
                self._pending.append(record)
            elif frame.id == GEAR and not frame.extended:
                gcmd = int(decode("GearCmd", frame.data)["GCMD"])
                if gcmd == 1 and self.plant.state().speed < 0.05:
                    self.gear = 1
            elif frame.id == STATUS and not frame.extended:
                self.statuses.append(decode("EstopStatus", frame.data))
            else:
                self.other.append(frame)

    def _advance(self, until: float) -> None:
        """Integrates the plant to `until` (wall clock), applying each pending command at its
        timestamp (a command stamped before the plant's time applies at once)."""
        self._pending.sort(key=lambda r: r.timestamp)
        while self._pending and self._pending[0].timestamp <= until:
            record = self._pending.pop(0)
            if record.timestamp > self.plant_time:
                self.plant.step(record.timestamp - self.plant_time, self._actuation())
                self.plant_time = record.timestamp
            self._applied[record.id] = record
        if until > self.plant_time:
            self.plant.step(until - self.plant_time, self._actuation())
            self.plant_time = until

    def _run(self) -> None:
        dt = 0.01
        start = time.monotonic()
        wall_start = time.time()
        self.plant_time = wall_start
        tick = 0
        stamp = 0
        while not self.stop_event.is_set():
            due = start + tick * dt
            while True:
                remaining = due - time.monotonic()
                frame = can_io.recv(self.vehicle, max(0.0, remaining))
                if frame is not None:
                    self._receive(frame)
                if remaining <= 0.0:
                    break
            self.max_lateness = max(self.max_lateness, time.monotonic() - due)
            with self.lock:
                self._advance(wall_start + tick * dt)
                s = self.plant.state()
                self.history.append((time.monotonic(), s.x, s.y, s.speed))
                self.states.append((self.plant_time, s))
            w = s.speed / 0.334
            can_io.send(
                self.vehicle,
                frame_id("WheelSpeed"),
                encode(
                    "WheelSpeed", FL=round(w, 2), FR=round(w, 2), RL=round(w, 2), RR=round(w, 2)
                ),
            )
            can_io.send(
                self.vehicle,
                frame_id("Gyro"),
                encode("Gyro", ROLL=0.0, YAW=round(s.yaw_rate / 0.0002) * 0.0002),
            )
            if tick % 2 == 0:
                self._reports(s)
                stamp = (stamp + 1) % 256
                can_io.send(
                    self.ins,
                    frame_id("Pose"),
                    encode("Pose", X=round(s.x, 2), Y=round(s.y, 2), STAMP=stamp, VALID=1),
                )
                heading = math.atan2(math.sin(s.heading), math.cos(s.heading))
                with self.lock:
                    self.last_pose = (stamp, round(s.x, 2), round(s.y, 2), round(heading, 4))
                can_io.send(
                    self.ins,
                    frame_id("PoseMotion"),
                    encode(
                        "PoseMotion",
                        HEADING=round(heading, 4),
                        SPEED=round(s.speed, 2),
                        YAW_RATE=round(s.yaw_rate, 4),
                        STAMP=stamp,
                    ),
                )
            if tick % 5 == 0:
                can_io.send(
                    self.vehicle,
                    frame_id("GearReport"),
                    encode(
                        "GearReport", STATE=self.gear, OVERRIDE=0, CMD=self.gear, FLTBUS=0, REJECT=0
                    ),
                )
            tick += 1

    def _reports(self, s: Any) -> None:
        now = self.plant_time
        flags = {f: 0 for f in ("OVERRIDE", "DRIVER", "FLTWDC", "FLT1", "FLT2", "FLTPWR")}
        for name, frame_name, module in (
            ("BrakeReport", "BrakeReport", BRAKE),
            ("ThrottleReport", "ThrottleReport", THROTTLE),
        ):
            active = self._module_active(module, now) is not None
            extra = {"WDCBRK": 0} if name == "BrakeReport" else {}
            data = encode(
                frame_name,
                PI=0.0,
                PC=0.0,
                PO=0.0,
                WDCSRC=0,
                ENABLED=int(active),
                TMOUT=int(not active),
                **extra,
                **flags,
            )
            can_io.send(self.vehicle, frame_id(frame_name), data)
        angle = round(math.degrees(s.steering_wheel_angle), 1)
        active = self._module_active(STEERING, now) is not None
        can_io.send(
            self.vehicle,
            frame_id("SteeringReport"),
            encode(
                "SteeringReport",
                ANGLE=angle,
                CMD=angle,
                SPEED=round(s.speed * 3.6, 2),
                TORQUE=0.0,
                ENABLED=int(active),
                OVERRIDE=0,
                FLTPWR=0,
                FLTWDC=0,
                FLTBUS1=0,
                FLTBUS2=0,
                FLTCAL=0,
                TMOUT=int(not active),
            ),
        )

    def close(self) -> None:
        self.stop_event.set()
        self.join(timeout=5)
        self.vehicle.shutdown()
        self.ins.shutdown()


class AutonomyEmulator(threading.Thread):
    """The autonomy computer: DBW commands at 50 Hz with rolling counters."""

    # Recognisable content: pedal-mode brake and throttle (the gateway uses torque and percent).
    BRAKE_TYPE = 1
    THROTTLE_TYPE = 1

    def __init__(self, port: int) -> None:
        super().__init__(name="autonomy", daemon=True)
        self.bus = can_io.connect(port, "autonomy")
        self.stop_event = threading.Event()
        self.sending = threading.Event()
        self.sending.set()
        self.counts = [17, 200, 254]
        self.sent: list[tuple[float, int, bytes]] = []  # monotonic time, id, data
        self.statuses: list[dict[str, Any]] = []
        self.lock = threading.Lock()
        self.error: BaseException | None = None
        self._path: list[tuple[float, float]] | None = None
        self._pose: Callable[[], tuple[int, float, float, float] | None] | None = None
        self._path_seq = 0
        self._next_path = 0.0
        self.paths_sent = 0
        # Longest gap between two command rounds while alive, s (nominally 0.02): over the
        # gateway's command_timeout it is a silence this process did not intend.
        self.max_gap = 0.0
        self._last_round: float | None = None

    def run(self) -> None:
        try:
            self._run()
        except BaseException as e:
            self.error = e

    def stream_path(
        self,
        points: Sequence[tuple[float, float]],
        pose: Callable[[], tuple[int, float, float, float] | None],
    ) -> None:
        """Streams `points` (world frame) as a SafePath at 5 Hz, each time in the body frame of
        the latest INS sample `pose()` returns ((stamp, x, y, heading) as the INS sent it),
        until the autonomy falls silent (`sending` cleared): a dead autonomy sends no paths."""
        with self.lock:
            self._path = [(float(x), float(y)) for x, y in points]
            self._pose = pose

    def _path_frames(self) -> list[tuple[int, bytes]]:
        if self._path is None or self._pose is None:
            return []
        pose = self._pose()
        if pose is None:
            return []
        stamp, px, py, heading = pose
        c, s = math.cos(heading), math.sin(heading)
        seq = self._path_seq
        self._path_seq = (seq + 1) % 256
        frames = [
            (
                frame_id("SafePathHeader"),
                encode("SafePathHeader", SEQ=seq, POINTS=len(self._path), POSE_STAMP=stamp),
            )
        ]
        for i, (x, y) in enumerate(self._path):
            dx, dy = x - px, y - py
            frames.append(
                (
                    frame_id("SafePath"),
                    encode(
                        "SafePath",
                        SEQ=seq,
                        INDEX=i,
                        X=round(c * dx + s * dy, 3),
                        Y=round(-s * dx + c * dy, 3),
                    ),
                )
            )
        return frames

    def _frames(self) -> list[tuple[int, bytes]]:
        b, t, s = self.counts
        self.counts = [(c + 1) % 256 for c in self.counts]
        return [
            (
                BRAKE,
                encode(
                    "BrakeCmd",
                    PCMD=int(0.15 * 65535),
                    BCMD=0,
                    ABOO=0,
                    CMD_TYPE=self.BRAKE_TYPE,
                    EN=1,
                    CLEAR=0,
                    IGNORE=0,
                    RES1=0,
                    COUNT=b,
                ),
            ),
            (
                THROTTLE,
                encode(
                    "ThrottleCmd",
                    PCMD=int(0.15 * 65535),
                    CMD_TYPE=self.THROTTLE_TYPE,
                    EN=1,
                    CLEAR=0,
                    IGNORE=0,
                    RES1=0,
                    COUNT=t,
                ),
            ),
            (
                STEERING,
                encode("SteeringCmd", SCMD=0.0, EN=1, CLEAR=0, IGNORE=0, QUIET=0, SVEL=0, COUNT=s),
            ),
        ]

    def _run(self) -> None:
        period = 0.02
        next_send = time.monotonic()
        while not self.stop_event.is_set():
            now = time.monotonic()
            if now >= next_send:
                if self.sending.is_set():
                    if self._last_round is not None:
                        self.max_gap = max(self.max_gap, now - self._last_round)
                    self._last_round = now
                    for fid, data in self._frames():
                        can_io.send(self.bus, fid, data)
                        with self.lock:
                            self.sent.append((time.monotonic(), fid, data))
                    if now >= self._next_path:
                        with self.lock:
                            path = self._path_frames()
                        for fid, data in path:
                            can_io.send(self.bus, fid, data)
                        self.paths_sent += bool(path)
                        self._next_path = now + 0.2
                else:
                    self._last_round = None
                    with self.lock:
                        self._path = None  # a dead autonomy sends no more paths
                next_send += period
                if next_send < now:
                    next_send = now + period
            frame = can_io.recv(self.bus, max(0.0, next_send - time.monotonic()))
            if frame is not None and frame.id == STATUS and not frame.extended:
                with self.lock:
                    self.statuses.append(decode("EstopStatus", frame.data))

    def send(self, name: str, **values: float | str) -> None:
        can_io.send(self.bus, frame_id(name), encode(name, **values))

    def latest_status(self) -> dict[str, Any] | None:
        with self.lock:
            return self.statuses[-1] if self.statuses else None

    def close(self) -> None:
        self.stop_event.set()
        self.join(timeout=5)
        self.bus.shutdown()
