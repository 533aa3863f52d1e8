"""Fault injection for the software-in-the-loop harness.

The faults sit between the emulated devices and the gateway's socketcand server, as wrappers
around the harness's python-can buses (`FaultyBus`), so the emulators stay unchanged:

* `FaultyBus(bus, rule)` passes every frame a device sends through `rule`, which may drop it,
  replace its payload or let it through (seeded randomness where there is any);
* `Babbler` floods a channel from a separate process at a CAN bus's full frame rate;
* `Monitor` listens on the autonomy bus (EstopStatus with wall-clock times, the INS stamp) and
  can keep a straight SafePath fresh, as an autonomy's planner would;
* `check_takeover` evaluates the invariants on what the DBW side received.

`python -m tests.sil.faults babble ...` is the babbler's process.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from tests.sil import can_io
from tests.sil.binary import ROOT
from tests.sil.can_io import decode, encode, frame_id
from tests.sil.emulators import (
    BRAKE,
    COMMANDS,
    GEAR,
    STATUS,
    STEERING,
    THROTTLE,
    AutonomyEmulator,
    CommandRecord,
    DbwEmulator,
)

# A rule sees (id, data) and returns None to drop the frame or the payload to send.
Rule = Callable[[int, bytes], bytes | None]

POSE, POSE_MOTION = frame_id("Pose"), frame_id("PoseMotion")
TRIGGER, RESET = frame_id("EstopTrigger"), frame_id("EstopReset")
SAFE_PATH_HEADER, SAFE_PATH = frame_id("SafePathHeader"), frame_id("SafePath")
REPORTS = tuple(
    frame_id(n)
    for n in ("BrakeReport", "ThrottleReport", "SteeringReport", "GearReport", "WheelSpeed", "Gyro")
)
# A 500 kbit/s bus carries at most ~4400 eight-byte standard frames per second (111 bits plus
# 3 bits of inter-frame space, before bit stuffing).
FULL_RATE = 4000.0


class FaultyBus:
    """A python-can bus whose outgoing frames pass through `rule` (thread-safe switch)."""

    def __init__(self, bus: Any, rule: Rule | None = None) -> None:
        self.bus = bus
        self.rule = rule
        self.lock = threading.Lock()
        self.sent = 0
        self.offered: dict[int, int] = {}
        self.dropped = 0
        self.altered = 0

    def set_rule(self, rule: Rule | None) -> None:
        with self.lock:
            self.rule = rule

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        with self.lock:
            rule = self.rule
        ident = int(msg.arbitration_id)
        self.offered[ident] = self.offered.get(ident, 0) + 1
        if rule is not None and not msg.is_extended_id:
            data = bytes(msg.data)
            out = rule(ident, data)
            if out is None:
                self.dropped += 1
                return
            if out != data:
                self.altered += 1
                msg = can.Message(arbitration_id=msg.arbitration_id, data=out, is_extended_id=False)
        self.sent += 1
        self.bus.send(msg, timeout)

    def recv(self, timeout: float | None = None) -> Any:
        return self.bus.recv(timeout)

    def shutdown(self) -> None:
        self.bus.shutdown()


def drop(ids: Iterable[int], probability: float, seed: int) -> Rule:
    """Drops each frame of `ids` with `probability`, reproducibly."""
    rng = random.Random(seed)
    targets = frozenset(ids)

    def rule(ident: int, data: bytes) -> bytes | None:
        if ident in targets and rng.random() < probability:
            return None
        return data

    return rule


def block(ids: Iterable[int]) -> Rule:
    """Never sends `ids` (a device that fell silent)."""
    targets = frozenset(ids)
    return lambda ident, data: None if ident in targets else data


def replace(ident: int, payload: Callable[[bytes], bytes], every: int = 1) -> Rule:
    """Replaces the payload of every `every`-th frame of `ident`."""
    n = [0]

    def rule(i: int, data: bytes) -> bytes | None:
        if i != ident:
            return data
        n[0] += 1
        return payload(data) if n[0] % every == 0 else data

    return rule


def chain(*rules: Rule) -> Rule:
    def rule(ident: int, data: bytes) -> bytes | None:
        out: bytes | None = data
        for r in rules:
            if out is None:
                return None
            out = r(ident, out)
        return out

    return rule


def set_bits(name: str, **flags: int) -> Callable[[bytes], bytes]:
    """Re-encodes a report with some fields changed (e.g. OVERRIDE=1)."""

    def payload(data: bytes) -> bytes:
        values = decode(name, data)
        values.update(flags)
        return encode(name, **values)

    return payload


def raw(ident: int, fields: dict[str, int]) -> Callable[[bytes], bytes]:
    """Writes raw (unscaled) field values, bypassing the DBC's ranges."""
    msg = can_io.DB.get_message_by_frame_id(ident)

    def payload(data: bytes) -> bytes:
        word = int.from_bytes(data.ljust(8, b"\0"), "little")
        for name, value in fields.items():
            sig = msg.get_signal_by_name(name)
            mask = (1 << sig.length) - 1
            word &= ~(mask << sig.start)
            word |= (value & mask) << sig.start
        return word.to_bytes(8, "little")[: len(data)]

    return payload


def truncate(n: int) -> Callable[[bytes], bytes]:
    """A frame with the wrong DLC."""
    return lambda data: data[:n]


class RobustDbw(DbwEmulator):
    """The DBW emulator, ignoring GearCmd and EstopStatus frames of the wrong length (as the
    DBW firmware ignores malformed frames) instead of failing on them: babbled and malformed
    traffic reaches the vehicle bus while the gateway is PASSIVE.

    It also drains its INS connection (on the autonomy channel), which the plain emulator
    only writes: a client that never reads is, rightly, disconnected by the gateway's server
    once its queue overflows (after a couple of minutes of traffic)."""

    def run(self) -> None:
        drain = threading.Thread(target=self._drain_ins, name="dbw-ins-drain", daemon=True)
        drain.start()
        try:
            super().run()
        finally:
            drain.join(timeout=5)

    def _drain_ins(self) -> None:
        try:
            while not self.stop_event.is_set():
                self.ins.recv(0.05)
        except Exception:
            return  # the connection closed under us: the main thread reports what matters

    def _receive(self, frame: can_io.Frame) -> None:
        expected = {GEAR: 1, STATUS: 8}.get(frame.id)
        if expected is not None and (frame.extended or len(frame.data) != expected):
            with self.lock:
                self.other.append(frame)
            return
        super()._receive(frame)


class MarkedAutonomy(AutonomyEmulator):
    """The emulated autonomy with QUIET set on its steering commands, so that every autonomy
    command on the vehicle bus is told apart from the gateway's (which never sets QUIET)."""

    def _frames(self) -> list[tuple[int, bytes]]:
        out = []
        for ident, data in super()._frames():
            if ident == STEERING:
                b = bytearray(data)
                b[2] |= 0x10
                data = bytes(b)
            out.append((ident, data))
        return out


# ---------------------------------------------------------------------------------- babbling


def babble_frames(rng: random.Random) -> tuple[int, bytes]:
    """One frame of a babbling autonomy: DBW commands with random counters and fields, random
    IDs and payloads, and EstopReset with random tokens. Never EstopTrigger (any trigger frame
    starts a stop by design), Pose or SafePath (the INS's and the planner's frames), nor
    EstopStatus (the gateway ignores it; the emulated autonomy would choke on it)."""
    r = rng.random()
    if r < 0.5:
        ident = rng.choice(COMMANDS)
        data = bytearray(rng.getrandbits(8) for _ in range(8))
        # Recognisably the autonomy's (pedal mode, QUIET) and enabled, but a wrong counter.
        if ident in (BRAKE, THROTTLE):
            data[2] = (data[2] & 0x0F) | (1 << 4)
            data[3] |= 0x01
            data[3] &= ~0x04 & 0xFF
        else:
            # A steering angle inside the DBW's +-470 deg, so that the frame decodes.
            data[0:2] = rng.randint(-4700, 4700).to_bytes(2, "little", signed=True)
            data[2] |= 0x01 | 0x10
            data[2] &= ~0x04 & 0xFF
        return ident, bytes(data)
    if r < 0.55:
        return RESET, rng.getrandbits(32).to_bytes(4, "little")
    while True:
        ident = rng.randrange(0x800)
        if ident not in (TRIGGER, STATUS, POSE, POSE_MOTION, SAFE_PATH_HEADER, SAFE_PATH):
            return ident, bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 8)))


def _babble(port: int, channel: str, seconds: float, rate: float, seed: int) -> dict[str, Any]:
    rng = random.Random(seed)
    bus = can_io.connect(port, channel)
    time.sleep(0.1)
    print("ready", flush=True)
    sent = 0
    start = time.perf_counter()
    end = start + seconds
    try:
        while (now := time.perf_counter()) < end:
            due = start + sent / rate
            if due > now:
                time.sleep(due - now)
            ident, data = babble_frames(rng)
            can_io.send(bus, ident, data)
            sent += 1
    finally:
        bus.shutdown()
    elapsed = time.perf_counter() - start
    return {"sent": sent, "seconds": elapsed, "rate": sent / elapsed}


@dataclass
class Babbler:
    """Floods `channel` at `rate` frames/s for `seconds`, from a separate process (so that the
    flood does not share the emulators' interpreter lock)."""

    port: int
    seconds: float
    channel: str = "autonomy"
    rate: float = FULL_RATE
    seed: int = 7
    process: subprocess.Popen[str] | None = None
    result: dict[str, Any] = field(default_factory=dict)

    def start(self) -> None:
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "tests.sil.faults",
                "babble",
                f"--port={self.port}",
                f"--channel={self.channel}",
                f"--seconds={self.seconds}",
                f"--rate={self.rate}",
                f"--seed={self.seed}",
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            text=True,
        )
        # Python's start-up takes a while: return once the flood starts.
        assert self.process.stdout is not None
        line = self.process.stdout.readline()
        assert line.strip() == "ready", line

    def join(self) -> dict[str, Any]:
        assert self.process is not None
        out, _ = self.process.communicate(timeout=self.seconds + 30)
        assert self.process.returncode == 0, out
        self.result = json.loads(out.strip().splitlines()[-1])
        return self.result


# ---------------------------------------------------------------------------------- monitor


class Monitor(threading.Thread):
    """Listens on the autonomy bus: EstopStatus (with wall-clock receive times) and the INS's
    latest stamp. With `path` set it sends that SafePath (body frame of the latest pose)
    every `path_period` s, like an autonomy's planner, until `path_enabled` is cleared."""

    def __init__(self, port: int, path: list[tuple[float, float]] | None = None) -> None:
        super().__init__(name="monitor", daemon=True)
        self.bus = can_io.connect(port, "autonomy")
        self.stop_event = threading.Event()
        self.path = path
        self.path_enabled = threading.Event()
        if path is not None:
            self.path_enabled.set()
        self.path_period = 0.2
        self.paths_sent = 0
        self.lock = threading.Lock()
        self.statuses: list[tuple[float, dict[str, Any]]] = []
        self.stamp: int | None = None
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            self._run()
        except BaseException as e:
            self.error = e

    def _run(self) -> None:
        next_path = time.monotonic() + 0.3
        seq = 0
        while not self.stop_event.is_set():
            frame = can_io.recv(self.bus, 0.01)
            if frame is not None and not frame.extended:
                if frame.id == STATUS and len(frame.data) == 8:
                    with self.lock:
                        self.statuses.append((frame.timestamp, decode("EstopStatus", frame.data)))
                elif frame.id == POSE and len(frame.data) == 8:
                    self.stamp = frame.data[6]
            if (
                self.path is not None
                and self.path_enabled.is_set()
                and self.stamp is not None
                and time.monotonic() >= next_path
            ):
                next_path = time.monotonic() + self.path_period
                seq = (seq + 1) % 256
                self._send_path(seq, self.stamp, self.path)

    def _send_path(self, seq: int, stamp: int, points: list[tuple[float, float]]) -> None:
        can_io.send(
            self.bus,
            SAFE_PATH_HEADER,
            encode("SafePathHeader", SEQ=seq, POINTS=len(points), POSE_STAMP=stamp),
        )
        for i, (x, y) in enumerate(points):
            can_io.send(
                self.bus,
                SAFE_PATH,
                encode("SafePath", SEQ=seq, INDEX=i, X=round(x, 3), Y=round(y, 3)),
            )
        self.paths_sent += 1

    def latest(self) -> dict[str, Any] | None:
        with self.lock:
            return self.statuses[-1][1] if self.statuses else None

    def first_time(self, **fields: int) -> float | None:
        with self.lock:
            for t, s in self.statuses:
                if all(int(s[k]) == v for k, v in fields.items()):
                    return t
        return None

    def close(self) -> None:
        self.stop_event.set()
        self.join(timeout=5)
        self.bus.shutdown()


def straight_path(length: float = 120.0, spacing: float = 4.0) -> list[tuple[float, float]]:
    """A straight safe path ahead, body frame."""
    n = int(length / spacing) + 1
    return [(i * spacing, 0.0) for i in range(n)]


# ---------------------------------------------------------------------------------- invariants


def is_gateway_command(r: CommandRecord) -> bool:
    """The gateway's own commands: torque-request brake, percent throttle, steering without
    QUIET (the emulated autonomy and the babbler use pedal mode and QUIET)."""
    if r.id == BRAKE:
        return int(decode("BrakeCmd", r.data)["CMD_TYPE"]) == 4
    if r.id == THROTTLE:
        return int(decode("ThrottleCmd", r.data)["CMD_TYPE"]) == 2
    return int(decode("SteeringCmd", r.data)["QUIET"]) == 0


def en(r: CommandRecord) -> bool:
    name = {BRAKE: "BrakeCmd", THROTTLE: "ThrottleCmd", STEERING: "SteeringCmd"}[r.id]
    return bool(decode(name, r.data)["EN"])


@dataclass
class Takeover:
    """What the vehicle bus saw of a takeover."""

    first_command: float  # server time of the gateway's first command
    autonomy_after: int  # autonomy commands on the vehicle bus after it
    gateway_commands: int
    en_clear: int  # gateway commands with EN clear
    ignore_or_clear: int  # gateway commands with IGNORE or CLEAR set
    count_faults: int  # gateway commands whose COUNT did not continue
    max_gap: float  # largest gap per ID from the first command to the end, s
    max_brake: float
    max_abs_steering_deg: float


def check_takeover(records: list[CommandRecord], until: float = math.inf) -> Takeover:
    """Evaluates the takeover invariants on the commands the DBW side received (server
    timestamps) up to `until`."""
    own = [r for r in records if is_gateway_command(r) and r.timestamp < until]
    assert own, "the gateway never sent a command"
    t0 = own[0].timestamp
    window = [r for r in records if t0 <= r.timestamp < until]
    autonomy_after = sum(1 for r in window if not is_gateway_command(r))
    count_faults = 0
    gaps: dict[int, float] = {}
    last: dict[int, CommandRecord] = {}
    ignore_or_clear = 0
    for r in window:
        if not is_gateway_command(r):
            continue
        p = last.get(r.id)
        if p is not None:
            if r.data[7] != (p.data[7] + 1) % 256:
                count_faults += 1
            gaps[r.id] = max(gaps.get(r.id, 0.0), r.timestamp - p.timestamp)
        last[r.id] = r
        name = {BRAKE: "BrakeCmd", THROTTLE: "ThrottleCmd", STEERING: "SteeringCmd"}[r.id]
        v = decode(name, r.data)
        if v["IGNORE"] or v["CLEAR"]:
            ignore_or_clear += 1
    brakes = [float(decode("BrakeCmd", r.data)["PCMD"]) for r in own if r.id == BRAKE]
    steering = [abs(float(decode("SteeringCmd", r.data)["SCMD"])) for r in own if r.id == STEERING]
    return Takeover(
        first_command=t0,
        autonomy_after=autonomy_after,
        gateway_commands=len(own),
        en_clear=sum(1 for r in own if not en(r)),
        ignore_or_clear=ignore_or_clear,
        count_faults=count_faults,
        max_gap=max(gaps.values(), default=math.inf),
        max_brake=max(brakes, default=0.0),
        max_abs_steering_deg=max(steering, default=0.0),
    )


def rss_kib(pid: int) -> int:
    """Resident set size of a process, KiB (Linux)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for {pid}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.sil.faults")
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("babble", help="flood a channel of the gateway's socketcand server")
    b.add_argument("--port", type=int, required=True)
    b.add_argument("--channel", default="autonomy")
    b.add_argument("--seconds", type=float, required=True)
    b.add_argument("--rate", type=float, default=FULL_RATE)
    b.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)
    result = _babble(args.port, args.channel, args.seconds, args.rate, args.seed)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
