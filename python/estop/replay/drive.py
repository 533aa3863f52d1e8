"""Driving the gateway's supervisor through a recording, as the gateway's shell drove it (with
the journal) or as an ideal shell would (without): the outputs, events, plans and one row per
control tick of what the frames said (pose, commands, reports), decoded by the gateway's codec."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from estop import can as codec
from estop.gateway import Supervisor
from estop.replay.logs import LoggedFrame, Recording

#: BrakeCmd CMD_TYPE values whose PCMD is a torque, N·m per bit (the DBC's comment).
TORQUE_TYPES = ("TORQUE", "TORQUE_RQ")
#: ThrottleCmd PCMD per bit as a pedal fraction (pedal position and percent modes).
PEDAL_PER_BIT = 1.0 / 65535.0


@dataclass(frozen=True)
class Output:
    """A frame the replayed supervisor sent (forwarded or its own), at supervisor time t_us."""

    t_us: int
    kind: str
    frame: LoggedFrame


@dataclass
class Trace:
    """What the supervisor did with the recording."""

    recording: Recording
    outputs: list[Output] = field(default_factory=list)
    events: list[tuple[float, str, dict[str, Any]]] = field(default_factory=list)
    plans: dict[int, npt.NDArray[np.float64]] = field(default_factory=dict)
    rows: list[dict[str, Any]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    #: Every SafePath the supervisor took, in the world frame (its own transform).
    safe_paths: list[npt.NDArray[np.float64]] = field(default_factory=list)
    command_timeout: float = 0.05

    @property
    def exact(self) -> bool:
        """Made with the run's journal: every call at its recorded time."""
        return self.recording.journal is not None

    def event_time(self, name: str) -> float | None:
        return next((t for t, n, _ in self.events if n == name), None)

    def event(self, name: str) -> dict[str, Any] | None:
        return next((f for _, n, f in self.events if n == name), None)


def _choice(message: str, signal: str, raw: int) -> str:
    (s,) = (s for s in codec.MESSAGES[message]["signals"] if s["name"] == signal)
    return str(s["choices"].get(raw, raw))


class _Observer:
    """The latest pose, reports and commands on the buses, for the timeline."""

    def __init__(self) -> None:
        self.pose: tuple[float, float] | None = None
        self.heading = math.nan
        self.steering_report = math.nan
        self.brake_cmd = math.nan
        self.throttle_cmd = math.nan
        self.steering_cmd = math.nan

    @staticmethod
    def _decode(f: LoggedFrame) -> tuple[str, dict[str, Any]] | None:
        try:
            return codec.decode_frame(f.id, f.data, extended=f.extended, remote=f.remote)
        except codec.CanCodecError:
            return None  # the supervisor drops it too

    def received(self, f: LoggedFrame) -> None:
        decoded = self._decode(f)
        if decoded is None:
            return
        name, v = decoded
        if name == "Pose":
            self.pose = (float(v["X"]), float(v["Y"]))
        elif name == "PoseMotion":
            self.heading = float(v["HEADING"])
        elif name == "SteeringReport" and f.bus == "vehicle":
            self.steering_report = math.nan if v["ANGLE"] is None else float(v["ANGLE"])

    def sent(self, f: LoggedFrame) -> None:
        decoded = self._decode(f) if f.bus == "vehicle" else None
        if decoded is None:
            return
        name, v = decoded
        if name == "BrakeCmd":
            torque = _choice(name, "CMD_TYPE", v["CMD_TYPE"]) in TORQUE_TYPES
            self.brake_cmd = float(v["PCMD"]) if torque else math.nan
        elif name == "ThrottleCmd":
            self.throttle_cmd = v["PCMD"] * PEDAL_PER_BIT
        elif name == "SteeringCmd":
            self.steering_cmd = float(v["SCMD"])


class _Driver:
    def __init__(self, supervisor: Supervisor, trace: Trace) -> None:
        self.sup = supervisor
        self.trace = trace
        self.requested: list[int] = []
        self.observer = _Observer()

    def drain(self, t_us: int) -> None:
        while (out := self.sup.poll_output()) is not None:
            kind = out[0]
            if kind in ("forward", "transmit"):
                _, bus, ident, data, extended, remote = out
                frame = LoggedFrame(t_us, bus, False, ident, bytes(data), extended, remote)
                self.trace.outputs.append(Output(t_us, kind, frame))
                self.observer.sent(frame)
            elif kind == "plan":
                self.requested.append(int(out[1]))
            else:
                name = str(out[1])
                self.trace.events.append((t_us / 1e6, name, dict(out[2])))
                path = self.sup.safe_path
                if name == "path_received" and path is not None:
                    self.trace.safe_paths.append(np.asarray(path))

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
            self.trace.plans[ident] = np.asarray(samples)
        self.requested = [r for r in self.requested if r > ident]
        self.drain(t_us)

    def local(self, t_us: int, trigger: str) -> None:
        self.sup.handle_local_trigger(t_us / 1e6, trigger)
        self.drain(t_us)

    def row(self, t_us: int) -> None:
        o = self.observer
        speed = self.sup.speed
        x, y = o.pose if o.pose is not None else (math.nan, math.nan)
        self.trace.rows.append(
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


def drive(trace: Trace, config_text: str) -> None:
    """Drives a :class:`Supervisor` configured by ``config_text`` through ``trace.recording``,
    filling ``trace``."""
    supervisor = Supervisor(config_text)
    trace.command_timeout = supervisor.command_timeout
    d = _Driver(supervisor, trace)
    recording = trace.recording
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
                            trace.problems.append(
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
        trace.problems.append(f"the supervisor refused the recording: {e}")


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


__all__ = ["Output", "Trace", "drive"]
