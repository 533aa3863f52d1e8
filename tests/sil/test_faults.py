"""Fault injection on the real gateway binary (x86-64) in the software-in-the-loop harness.

Each test injects one fault (see tests/sil/faults.py), measures what the gateway did and the
time from the fault to its first command on the vehicle bus, and checks the takeover
invariants on what the DBW side received: no autonomy DBW command after the gateway's first
command, EN set on every gateway command (so it never drops while moving), IGNORE and CLEAR
never set, COUNT continuing, no gap over the DBW's 100 ms, and the stop completed (STOPPED at
standstill) or the fallback engaged. Timing bounds are the DBW's own limits, loose enough for
a loaded machine; the figures are written to out/faults/ (RELIABILITY.md tabulates a run).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.sil import can_io
from tests.sil.binary import ROOT, gateway_binary
from tests.sil.can_io import decode, encode
from tests.sil.emulators import BRAKE, STEERING, THROTTLE, CommandRecord
from tests.sil.faults import (
    POSE,
    POSE_MOTION,
    REPORTS,
    SAFE_PATH,
    SAFE_PATH_HEADER,
    Babbler,
    FaultyBus,
    MarkedAutonomy,
    Monitor,
    RobustDbw,
    Rule,
    Takeover,
    block,
    chain,
    check_takeover,
    drop,
    is_gateway_command,
    raw,
    replace,
    set_bits,
    straight_path,
    truncate,
)
from tests.sil.gateway import Gateway, wait_for
from tests.sil.plant import Actuation, KinematicPlant

pytestmark = pytest.mark.sil

OUT = Path(os.environ.get("ESTOP_FAULTS_OUT", ROOT / "out" / "faults"))
TOKEN = 0x5AFE57A2
DBW_TIMEOUT = 0.1
SPEED = 13.4
# The car starts off the origin, so that a position the gateway does not know is never
# mistaken for one on the path.
Y0 = 20.0
# PlanSource codes of EstopStatus.
FALLBACKS = {2, 3, 4, 5}


@dataclass
class Rig:
    gateway: Gateway
    dbw: RobustDbw
    autonomy: MarkedAutonomy
    monitor: Monitor
    plant: KinematicPlant
    vehicle: FaultyBus  # what the DBW modules send
    ins: FaultyBus  # what the INS sends


def write_config(directory: Path, name: str = "gateway", resume_file: Path | None = None) -> Path:
    path = directory / f"{name}.toml"
    text = f'[log]\nlevel = "info"\ncandump = "{directory / (name + ".log")}"\n'
    if resume_file is not None:
        text += f'[stop]\nresume_file = "{resume_file}"\n'
    path.write_text(text)
    return path


@contextmanager
def rig(
    tmp_path: Path,
    path: list[tuple[float, float]] | None = None,
    vehicle_rule: Rule | None = None,
    ins_rule: Rule | None = None,
) -> Iterator[Rig]:
    plant = KinematicPlant(speed=SPEED, y=Y0)
    with Gateway([str(gateway_binary())], write_config(tmp_path)) as gw:
        dbw = RobustDbw(gw.port, plant)
        vehicle, ins = FaultyBus(dbw.vehicle, vehicle_rule), FaultyBus(dbw.ins, ins_rule)
        dbw.vehicle, dbw.ins = vehicle, ins
        autonomy = MarkedAutonomy(gw.port)
        monitor = Monitor(gw.port, path)
        time.sleep(0.1)  # past the server's handshake delay
        for t in (dbw, autonomy, monitor):
            t.start()
        try:
            yield Rig(gw, dbw, autonomy, monitor, plant, vehicle, ins)
        finally:
            monitor.close()
            autonomy.close()
            dbw.close()
    for t in (dbw, autonomy, monitor):
        assert t.error is None, t.error


def speed(r: Rig) -> float:
    with r.dbw.lock:
        return r.plant.state().speed


def status(r: Rig, **fields: int) -> bool:
    s = r.monitor.latest()
    return s is not None and all(int(s[k]) == v for k, v in fields.items())


def arm(r: Rig) -> None:
    assert wait_for(lambda: status(r, STATE=0, ARMED=1), 20.0), r.gateway.log[-20:]


def wait_stopped(r: Rig, timeout: float = 30.0) -> None:
    assert wait_for(lambda: speed(r) == 0.0 and status(r, STATE=2), timeout), (
        speed(r),
        r.dbw.error,
        r.monitor.latest(),
        r.gateway.log[-10:],
    )


def reset(r: Rig) -> None:
    r.autonomy.send("EstopReset", TOKEN=TOKEN)
    assert wait_for(lambda: status(r, STATE=0), 5.0), r.gateway.log[-10:]


def records(r: Rig) -> list[CommandRecord]:
    with r.dbw.lock:
        return list(r.dbw.commands)


def last_autonomy_before(recs: list[CommandRecord], t: float) -> float:
    return max(x.timestamp for x in recs if not is_gateway_command(x) and x.timestamp < t)


def max_send_gap(r: Rig) -> float:
    """The largest gap between the emulated autonomy's command bursts, s (its own jitter)."""
    with r.autonomy.lock:
        times = sorted({round(t, 4) for t, _, _ in r.autonomy.sent})
    return max((b - a for a, b in itertools.pairwise(times)), default=0.0)


def assert_invariants(t: Takeover) -> None:
    assert t.autonomy_after == 0, "an autonomy command reached the vehicle while ACTIVE"
    assert t.en_clear == 0, "a gateway command had EN clear"
    assert t.ignore_or_clear == 0, "a gateway command set IGNORE or CLEAR"
    assert t.count_faults == 0, "COUNT did not continue"
    assert t.max_gap < DBW_TIMEOUT, f"command gap {t.max_gap:.3f} s"
    assert t.max_brake <= 3250.0
    assert t.max_abs_steering_deg <= 470.0


def summary(r: Rig, takeover: Takeover, onset: float, **extra: Any) -> dict[str, Any]:
    # The status while stopped (before any reset), else the latest.
    with r.monitor.lock:
        stopped = [st for _, st in r.monitor.statuses if int(st["STATE"]) == 2]
    final = stopped[-1] if stopped else (r.monitor.latest() or {})
    with r.dbw.lock:
        history = list(r.dbw.history)
    return {
        "time_to_safe_command_s": takeover.first_command - onset,
        "cause": int(final.get("CAUSE", -1)),
        "plan_source": int(final.get("PLAN_SOURCE", -1)),
        "final_state": int(final.get("STATE", -1)),
        "deadline_misses": int(final.get("DEADLINE_MISSES", -1)),
        "blocked": int(final.get("BLOCKED", -1)),
        "final_speed_mps": history[-1][3] if history else math.nan,
        "max_lateral_deviation_m": max((abs(y - Y0) for _, _, y, _ in history), default=math.nan),
        "takeover": asdict(takeover),
        **extra,
    }


def record(name: str, result: dict[str, Any]) -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{name}.json").write_text(json.dumps(result, indent=2, default=str) + "\n")


def silence_and_stop(r: Rig) -> tuple[Takeover, float]:
    """The autonomy falls silent; the gateway stops the car. Returns the takeover and the time
    of the autonomy's last command on the vehicle bus."""
    r.autonomy.sending.clear()
    assert wait_for(lambda: status(r, STATE=1), 5.0), r.gateway.log[-10:]
    wait_stopped(r)
    recs = records(r)
    t = check_takeover(recs)
    return t, last_autonomy_before(recs, t.first_command)


# ------------------------------------------------------------------------------------ tests


def test_autonomy_heartbeat_loss(tmp_path: Path) -> None:
    with rig(tmp_path) as r:
        arm(r)
        time.sleep(0.5)
        t, onset = silence_and_stop(r)
        assert status(r, CAUSE=2, PLAN_SOURCE=2)  # command timeout; no SafePath: fallback
        reset(r)
        result = summary(r, t, onset)
    assert_invariants(t)
    # The first command reaches the DBW before its own 100 ms timeout.
    assert result["time_to_safe_command_s"] < DBW_TIMEOUT, result
    record("heartbeat_loss", result)


def test_babbling_autonomy_before_and_after_the_trigger(tmp_path: Path) -> None:
    with rig(tmp_path) as r:
        arm(r)
        babbler = Babbler(r.gateway.port, seconds=8.0)
        babbler.start()
        time.sleep(1.0)
        # The autonomy dies but its bus keeps babbling (DBW command IDs, EN set, wrong
        # counters). The autonomy's COUNT was rolling, so commands that break it are no sign of
        # life: the babble reads as silence (already while the autonomy lives, its counters
        # broken by the flood — the DBW's watchdog would refuse them too).
        r.autonomy.sending.clear()
        time.sleep(1.5)
        passive_while_babbling = status(r, STATE=0) and r.gateway.events("triggered") == []
        # An explicit trigger (remote e-stop) amid the flood.
        onset = time.time()
        r.autonomy.send("EstopTrigger", SOURCE=2, REASON=1)
        assert wait_for(lambda: status(r, STATE=1), 5.0)
        # The babble (random EstopReset tokens included) goes on during the stop.
        wait_stopped(r)
        stopped_at = time.time()
        flood = babbler.join()
        assert status(r, STATE=2), "a babbled EstopReset ended the stop"
        recs = records(r)
        t = check_takeover(recs, until=stopped_at)
        if not passive_while_babbling:
            # The silence triggered first (a stall of the flood): time from the last command.
            onset = last_autonomy_before(recs, t.first_command)
        reset(r)
        result = summary(
            r, t, onset, babble=flood, stayed_passive_while_babbling=passive_while_babbling
        )
    assert_invariants(t)
    # The babble did not hide the autonomy's death (tests/faults_babble.rs: the deterministic
    # check on a simulated clock).
    assert not passive_while_babbling, result
    assert result["cause"] == 2
    assert result["blocked"] > 0
    assert result["time_to_safe_command_s"] < DBW_TIMEOUT, result
    record("babbling", result)


def test_thirty_percent_loss_of_dbw_reports(tmp_path: Path) -> None:
    with rig(tmp_path, vehicle_rule=drop(REPORTS, 0.3, seed=30)) as r:
        arm(r)
        time.sleep(2.0)
        assert status(r, STATE=0), "report loss alone must not trigger"
        t, onset = silence_and_stop(r)
        assert status(r, CAUSE=2)
        reset(r)
        offered = sum(r.vehicle.offered.get(i, 0) for i in REPORTS)
        result = summary(r, t, onset, reports_dropped=r.vehicle.dropped, reports_offered=offered)
    assert_invariants(t)
    assert 0.25 < result["reports_dropped"] / offered < 0.35
    assert result["time_to_safe_command_s"] < DBW_TIMEOUT, result
    record("report_loss_30pct", result)


@pytest.mark.parametrize("when", ["before_trigger", "during_stop"])
def test_pose_stale(tmp_path: Path, when: str) -> None:
    with rig(tmp_path, path=straight_path()) as r:
        arm(r)
        assert wait_for(lambda: status(r, PLAN_READY=1), 10.0), r.monitor.latest()
        source_with_path = int((r.monitor.latest() or {})["PLAN_SOURCE"])
        stale = block({POSE, POSE_MOTION})
        if when == "before_trigger":
            r.ins.set_rule(stale)
            # The path ages out (path_max_age 1 s): the status says a trigger would fall back.
            assert wait_for(lambda: status(r, PLAN_READY=0, PLAN_SOURCE=3), 5.0), r.monitor.latest()
            r.autonomy.sending.clear()
            assert wait_for(lambda: status(r, STATE=1), 5.0)
        else:
            r.autonomy.sending.clear()
            assert wait_for(lambda: status(r, STATE=1), 5.0)
            time.sleep(0.5)
            r.ins.set_rule(stale)
        wait_stopped(r)
        recs = records(r)
        t = check_takeover(recs)
        onset = last_autonomy_before(recs, t.first_command)
        source = int((r.monitor.latest() or {})["PLAN_SOURCE"])
        reset(r)
        result = summary(r, t, onset, source_before_fault=source_with_path)
    assert_invariants(t)
    if when == "before_trigger":
        assert source == 3  # FALLBACK_STALE_PATH
    assert result["max_lateral_deviation_m"] < 1.0, result  # a straight path: no swerve
    record(f"pose_stale_{when}", result)


def shift(dy: float) -> Callable[[bytes], bytes]:
    def payload(data: bytes) -> bytes:
        v = decode("Pose", data)
        v["Y"] = round(float(v["Y"]) + dy, 2)
        return encode("Pose", **v)

    return payload


@pytest.mark.parametrize(
    "when",
    [
        "before_trigger",
        # During a path-tracking stop the jump hands the stop to the straight fallback
        # (PLAN_SOURCE 6): the jumped pose is never steered by.
        "during_stop",
    ],
)
def test_pose_jump(tmp_path: Path, when: str) -> None:
    jump = 2.0
    with rig(tmp_path, path=straight_path()) as r:
        arm(r)
        assert wait_for(lambda: status(r, PLAN_READY=1), 10.0), r.monitor.latest()
        if when == "before_trigger":
            r.ins.set_rule(replace(POSE, shift(jump)))
            time.sleep(0.1)
            r.autonomy.sending.clear()
            assert wait_for(lambda: status(r, STATE=1), 5.0)
        else:
            r.autonomy.sending.clear()
            assert wait_for(lambda: status(r, STATE=1), 5.0)
            time.sleep(0.5)
            r.ins.set_rule(replace(POSE, shift(jump)))
        wait_stopped(r)
        recs = records(r)
        t = check_takeover(recs)
        onset = last_autonomy_before(recs, t.first_command)
        reset(r)
        result = summary(r, t, onset, jump_m=jump)
    assert_invariants(t)
    # The car never swerves further than the jump itself.
    assert result["max_lateral_deviation_m"] < jump + 0.5, result
    record(f"pose_jump_{when}", result)


def bad_vehicle_fields() -> Rule:
    return chain(
        # SteeringReport ANGLE raw 0x8000: "invalid" (every 3rd frame).
        replace(0x065, raw(0x065, {"ANGLE": 0x8000}), every=3),
        # SteeringReport SPEED at the top of its range (655.35 km/h), every 7th.
        replace(0x065, raw(0x065, {"SPEED": 0xFFFF}), every=7),
        # WheelSpeed all wheels at +327.67 rad/s (109 m/s), every 50th (2 Hz).
        replace(0x06A, raw(0x06A, {"FL": 0x7FFF, "FR": 0x7FFF, "RL": 0x7FFF, "RR": 0x7FFF}), 50),
        # Gyro with a wrong DLC, every 10th; yaw rate at the top of its range, every 13th.
        replace(0x06C, truncate(2), every=10),
        replace(0x06C, raw(0x06C, {"YAW": 0x7FFF}), every=13),
        # BrakeReport and GearReport with wrong DLCs.
        replace(0x061, truncate(1), every=5),
        replace(0x067, truncate(0), every=4),
    )


def bad_ins_fields() -> Rule:
    return chain(
        # Heading outside (-pi, pi] and speed at the bottom of its range, every 10th.
        replace(POSE_MOTION, raw(POSE_MOTION, {"HEADING": 0x7FFF, "SPEED": 0x8000}), every=10),
        # Position at the edge of the range, every 15th; invalid solution, every 11th.
        replace(POSE, raw(POSE, {"X": 0x7FFFFF, "Y": 0x800000}), every=15),
        replace(POSE, raw(POSE, {"VALID": 0}), every=11),
    )


def test_out_of_range_and_malformed_fields(tmp_path: Path) -> None:
    with rig(
        tmp_path, path=straight_path(), vehicle_rule=bad_vehicle_fields(), ins_rule=bad_ins_fields()
    ) as r:
        arm(r)
        junk = can_io.connect(r.gateway.port, "autonomy")
        stop_junk = threading.Event()

        def send_junk() -> None:
            # SafePath frames outside the DBC's ranges (POINTS 0 and 1, INDEX 255), a header
            # announcing points that never come, and frames of every estop ID with wrong DLCs.
            i = 0
            while not stop_junk.is_set():
                i += 1
                can_io.send(junk, SAFE_PATH_HEADER, bytes([i % 256, i % 2, 0]))
                can_io.send(junk, SAFE_PATH, bytes([i % 256, 255]) + bytes(6))
                can_io.send(junk, SAFE_PATH_HEADER, bytes([(i + 1) % 256, 200, 0]))
                for ident in (POSE, POSE_MOTION, SAFE_PATH):
                    can_io.send(junk, ident, bytes(i % 8))
                time.sleep(0.02)

        sender = threading.Thread(target=send_junk, daemon=True)
        sender.start()
        try:
            time.sleep(2.0)
            passive = status(r, STATE=0)
            autonomy_gap = max_send_gap(r)
            t, onset = silence_and_stop(r)
        finally:
            stop_junk.set()
            sender.join(timeout=5)
            junk.shutdown()
        reset(r)
        result = summary(r, t, onset, altered_vehicle=r.vehicle.altered, altered_ins=r.ins.altered)
    # Whether the gateway stayed PASSIVE through the malformed frames is recorded, not
    # asserted: on this shared machine a stall of the gateway itself can trigger (see
    # test_gateway_stalled_longer_than_the_command_timeout); the deterministic check is
    # crates/estop-gateway/tests/faults_babble.rs (malformed frames on a simulated clock).
    result["passive_through_malformed_frames"] = passive
    result["autonomy_max_send_gap_s"] = autonomy_gap
    result["triggered_events"] = r.gateway.events("triggered")
    assert_invariants(t)
    assert result["max_lateral_deviation_m"] < 1.0, result  # a straight path: no swerve
    assert result["time_to_safe_command_s"] < DBW_TIMEOUT, result
    record("out_of_range_fields", result)


@pytest.mark.parametrize("flag", ["OVERRIDE", "TMOUT"])
def test_dbw_module_reports_override_or_timeout_during_the_stop(tmp_path: Path, flag: str) -> None:
    with rig(tmp_path) as r:
        arm(r)
        time.sleep(0.3)
        r.autonomy.sending.clear()
        assert wait_for(lambda: status(r, STATE=1), 5.0)
        time.sleep(0.5)
        onset = time.time()
        r.vehicle.set_rule(
            chain(
                replace(0x061, set_bits("BrakeReport", **{flag: 1, "ENABLED": 0})),
                replace(0x063, set_bits("ThrottleReport", **{flag: 1, "ENABLED": 0})),
                replace(0x065, set_bits("SteeringReport", **{flag: 1, "ENABLED": 0})),
            )
        )
        time.sleep(0.5)
        state_after = int((r.monitor.latest() or {})["STATE"])
        wait_stopped(r)
        recs = records(r)
        t = check_takeover(recs)
        after = [x for x in recs if x.timestamp > onset]
        reset(r)
        result = summary(
            r,
            t,
            last_autonomy_before(recs, t.first_command),
            flag=flag,
            state_after_flag=state_after,
            commands_after_flag=len(after),
        )
    # The gateway does not read the report flags: it keeps commanding (EN set, CLEAR never,
    # so a module the driver overrode is never re-armed against the driver) and finishes.
    assert_invariants(t)
    assert state_after == 1
    assert result["commands_after_flag"] > 0
    assert {x.id for x in after} >= {BRAKE, THROTTLE, STEERING}
    record(f"dbw_{flag.lower()}_during_stop", result)


def test_gateway_killed_and_restarted_mid_stop(tmp_path: Path) -> None:
    plant = KinematicPlant(speed=SPEED, y=Y0)
    marker = tmp_path / "stop-in-progress"
    first = Gateway([str(gateway_binary())], write_config(tmp_path, "first", marker))
    try:
        dbw = RobustDbw(first.port, plant)
        autonomy = MarkedAutonomy(first.port)
        monitor = Monitor(first.port)
        time.sleep(0.1)
        for th in (dbw, autonomy, monitor):
            th.start()
        assert wait_for(lambda: (monitor.latest() or {}).get("ARMED") == 1, 20.0)
        autonomy.sending.clear()
        assert wait_for(lambda: (monitor.latest() or {}).get("STATE") == 1, 5.0)
        time.sleep(0.8)
        with dbw.lock:
            speed_at_kill = plant.state().speed
        killed_at = time.time()
        first.process.kill()  # SIGKILL: no clean-up of any kind
        first.process.wait(timeout=10)
        first_commands = list(dbw.commands)
        marked = marker.exists()
    finally:
        first.close()
        for th, buses in (
            (monitor, [monitor.bus]),
            (autonomy, [autonomy.bus]),
            (dbw, [dbw.vehicle, dbw.ins]),
        ):
            th.stop_event.set()
            th.join(timeout=5)
            for bus in buses:
                with contextlib.suppress(Exception):
                    bus.shutdown()
    # While the gateway is down the buses are split: the DBW modules get no commands, time
    # out after 100 ms and release the car (emulated: no brake, steering held). It coasts.
    coasting = threading.Event()
    coasting.set()

    last_brake = next(r for r in reversed(first_commands) if r.id == BRAKE)
    held_torque = float(decode("BrakeCmd", last_brake.data)["PCMD"])

    def coast() -> None:
        last = time.monotonic()
        while coasting.is_set():
            time.sleep(0.01)
            now = time.monotonic()
            # The brake module holds its last command until its 100 ms timeout.
            brake = held_torque if time.time() - last_brake.timestamp <= DBW_TIMEOUT else 0.0
            plant.step(
                now - last, Actuation(brake_torque=brake, throttle=0.0, steering_wheel_angle=None)
            )
            last = now

    coaster = threading.Thread(target=coast, daemon=True)
    coaster.start()
    restart = time.monotonic()
    with Gateway([str(gateway_binary())], write_config(tmp_path, "second", marker)) as second:
        startup_s = time.monotonic() - restart
        coasting.clear()
        coaster.join(timeout=5)
        speed_at_restart = plant.state().speed
        dbw2 = RobustDbw(second.port, plant)
        silent = MarkedAutonomy(second.port)
        silent.sending.clear()  # the autonomy is still dead
        monitor2 = Monitor(second.port)
        time.sleep(0.1)
        for th in (dbw2, silent, monitor2):
            th.start()
        try:
            time.sleep(3.0)
            with monitor2.lock:
                statuses = [s for _, s in monitor2.statuses]
            with dbw2.lock:
                seen = list(dbw2.commands)
                speed_after = plant.state().speed
        finally:
            monitor2.close()
            silent.close()
            dbw2.close()
        triggered = second.events("triggered")
    assert dbw2.error is None
    assert monitor2.error is None
    last_before_kill = max(r.timestamp for r in first_commands)
    states = sorted({int(s["STATE"]) for s in statuses})
    result = {
        "speed_at_kill_mps": speed_at_kill,
        "last_command_before_kill_s": last_before_kill - killed_at,
        "restart_to_listening_s": startup_s,
        "speed_at_restart_mps": speed_at_restart,
        "speed_3s_after_restart_mps": speed_after,
        "restarted_statuses": len(statuses),
        "restarted_states": states,
        "restarted_armed": sorted({int(s["ARMED"]) for s in statuses}),
        "restarted_commands_on_vehicle_bus": len(seen),
        "restarted_triggered_events": len(triggered),
        "restarted_causes": sorted({int(s["CAUSE"]) for s in statuses}),
        "marker_left_by_the_killed_gateway": marked,
    }
    record("kill_restart_mid_stop", result)
    # The killed gateway left its stop marker; the restarted one finds it and finishes the
    # stop at once (cause RESUMED, the straight fallback) although the autonomy is silent and
    # it never armed: its commands reach the DBW with EN set and the car slows down.
    assert marked
    assert statuses, "the restarted gateway sent no EstopStatus"
    assert 1 in states, result
    assert 0 not in states, result
    assert result["restarted_causes"] == [5], result
    assert result["restarted_armed"] == [0]
    assert seen
    assert all(is_gateway_command(r) for r in seen)
    assert len(triggered) == 1, triggered
    assert "cause=resumed" in triggered[0], triggered
    assert speed_after < speed_at_restart - 3.0, result


def test_gateway_stalled_longer_than_the_command_timeout(tmp_path: Path) -> None:
    # The gateway process is descheduled (SIGSTOP) for 80 ms while the autonomy is alive.
    # Frames are stamped when the run loop handles them, so on waking the autonomy's last
    # command looks older than command_timeout: the gateway takes over (a false, safe stop).
    # The forwarded commands were late by the stall too (the DBW saw a gap near 80 ms).
    with rig(tmp_path) as r:
        arm(r)
        time.sleep(0.5)
        onset = time.time()
        r.gateway.process.send_signal(signal.SIGSTOP)
        time.sleep(0.08)
        r.gateway.process.send_signal(signal.SIGCONT)
        triggered = wait_for(lambda: status(r, STATE=1), 1.0)
        if triggered:
            r.autonomy.sending.clear()
            wait_stopped(r)
        recs = records(r)
        t = check_takeover(recs) if triggered else None
        if triggered:
            reset(r)
        else:
            # It woke in time: still PASSIVE and armed, forwarding the autonomy.
            assert status(r, STATE=0, ARMED=1)
        result: dict[str, Any] = {
            "stall_s": 0.08,
            "triggered": triggered,
            "events": r.gateway.events("triggered"),
        }
        if t is not None:
            result |= summary(r, t, onset)
    record("gateway_stall_80ms", result)
    if t is not None:
        assert_invariants(t)
        assert result["cause"] == 2


def test_a_malformed_estop_trigger_still_triggers(tmp_path: Path) -> None:
    with rig(tmp_path) as r:
        arm(r)
        junk = can_io.connect(r.gateway.port, "autonomy")
        try:
            time.sleep(0.1)
            can_io.send(junk, 0x050, b"")  # EstopTrigger with DLC 0
            triggered = wait_for(lambda: status(r, STATE=1, CAUSE=1), 1.0)
        finally:
            junk.shutdown()
    assert triggered
