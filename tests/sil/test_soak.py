"""Soak of the real gateway binary (x86-64) in the software-in-the-loop harness: repeated
drive → trigger → stop → reset cycles on the wall clock, with sequence-numbered pass-through
frames counted at both ends, the gateway's resident memory sampled every cycle and its
deadline misses read from EstopStatus.

`ESTOP_SIL_SOAK_S` sets the duration (default 25 s, two cycles, for `make test`; `make soak`
runs 600 s). The hours of driving is covered on a simulated clock by the supervisor soak
(crates/estop-gateway/tests/soak.rs); this run
adds what only the real process shows: its
memory, its deadline misses on a loaded machine and the transport's frame path.
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from tests.sil import can_io
from tests.sil.binary import ROOT, gateway_binary
from tests.sil.faults import (
    MarkedAutonomy,
    Monitor,
    RobustDbw,
    check_takeover,
    rss_kib,
    straight_path,
)
from tests.sil.gateway import Gateway, wait_for
from tests.sil.plant import KinematicPlant

pytestmark = pytest.mark.sil

OUT = Path(os.environ.get("ESTOP_SOAK_OUT", ROOT / "out" / "soak"))
DURATION = float(os.environ.get("ESTOP_SIL_SOAK_S", "25"))
TOKEN = 0x5AFE57A2
SPEED = 13.4
SEQ_A2V, SEQ_V2A = 0x300, 0x301
SEQ_RATE = 200.0  # frames/s each way
# Stated bounds: deadline misses (control periods of 2 ms started late by a whole period)
# below 10 % of the periods on this shared two-core machine, where parallel builds saturate
# both cores (measured: ~0.1 % idle, ~3 % under a parallel build; the figure is reported);
# what a miss must never cause, a command gap near the DBW's 100 ms, is checked per stop.
# Resident memory within 2 MiB of its value after the first cycle.
MAX_MISS_FRACTION = 0.10
MAX_RSS_GROWTH_KIB = 2048


class SeqPeer(threading.Thread):
    """One client per channel: sends `send_id` frames carrying a u64 sequence number at
    `SEQ_RATE` (while `sending` is set) and checks the `expect_id` frames it receives."""

    def __init__(self, port: int, channel: str, send_id: int, expect_id: int) -> None:
        super().__init__(name=f"seq-{channel}", daemon=True)
        self.bus = can_io.connect(port, channel)
        self.send_id, self.expect_id = send_id, expect_id
        self.sending = threading.Event()
        self.sending.set()
        self.stop_event = threading.Event()
        self.sent = 0
        self.sent_at: list[float] = []  # wall-clock time of each sequence number
        self.received = 0
        self.seen: set[int] = set()
        self.out_of_order = 0
        self.last: int | None = None
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            period = 1.0 / SEQ_RATE
            due = time.monotonic()
            while not self.stop_event.is_set():
                if time.monotonic() >= due:
                    if self.sending.is_set():
                        self.sent_at.append(time.time())
                        can_io.send(self.bus, self.send_id, self.sent.to_bytes(8, "little"))
                        self.sent += 1
                    due += period
                frame = can_io.recv(self.bus, max(0.0, due - time.monotonic()))
                if frame is not None and frame.id == self.expect_id and not frame.extended:
                    n = int.from_bytes(frame.data, "little")
                    if self.last is not None and n != self.last + 1:
                        self.out_of_order += 1
                    self.last = n
                    self.received += 1
                    self.seen.add(n)
        except BaseException as e:
            self.error = e

    def close(self) -> None:
        self.stop_event.set()
        self.join(timeout=5)
        self.bus.shutdown()


def test_soak_repeated_stop_cycles(tmp_path: Path) -> None:
    config = tmp_path / "gateway.toml"
    config.write_text('[log]\nlevel = "info"\n')
    plant = KinematicPlant(speed=SPEED, y=20.0)
    with Gateway([str(gateway_binary())], config) as gw:
        dbw = RobustDbw(gw.port, plant)
        autonomy = MarkedAutonomy(gw.port)
        monitor = Monitor(gw.port, straight_path())
        a_peer = SeqPeer(gw.port, "autonomy", SEQ_A2V, SEQ_V2A)
        v_peer = SeqPeer(gw.port, "vehicle", SEQ_V2A, SEQ_A2V)
        threads: list[Any] = [dbw, autonomy, monitor, a_peer, v_peer]
        time.sleep(0.1)
        for t in threads:
            t.start()
        start = time.monotonic()
        cycles: list[dict[str, Any]] = []
        rss: list[int] = []
        try:
            while time.monotonic() - start < DURATION or not cycles:
                n = len(cycles) + 1
                # A SafePath on even cycles (the path-tracking stop, ~18 s from 13.4 m/s along
                # the 120 m path), none on odd ones (the fallback, ~5 s).
                if n % 2 == 0:
                    monitor.path_enabled.set()
                else:
                    monitor.path_enabled.clear()
                assert wait_for(lambda: monitor.latest() is not None, 10.0)
                if (monitor.latest() or {}).get("STATE") != 0:
                    # A takeover nobody asked for (a stall of the gateway, finding 4): let it
                    # finish, reset, go on; it is counted from the gateway's log.
                    autonomy.sending.clear()
                    assert wait_for(
                        lambda: (
                            (monitor.latest() or {}).get("STATE") == 2
                            and dbw.plant.state().speed == 0.0
                        ),
                        40.0,
                    ), f"cycle {n}: an unrequested takeover did not stop"
                    autonomy.send("EstopReset", TOKEN=TOKEN)
                    assert wait_for(lambda: (monitor.latest() or {}).get("STATE") == 0, 5.0)
                    with dbw.lock:
                        plant.speed = SPEED
                    autonomy.sending.set()
                assert wait_for(
                    lambda: (
                        (monitor.latest() or {}).get("ARMED") == 1
                        and (monitor.latest() or {}).get("STATE") == 0
                    ),
                    20.0,
                ), f"cycle {n}: not armed"
                time.sleep(1.5)
                # The autonomy's pass-through frames pause across the stop (blocked while
                # the gateway drives, by design), so every one sent must arrive.
                a_peer.sending.clear()
                time.sleep(0.1)
                t0 = time.monotonic()
                t0_wall = time.time()
                kind = ("silence", "trigger_frame", "sigusr1")[n % 3]
                if kind == "silence":
                    autonomy.sending.clear()
                elif kind == "trigger_frame":
                    autonomy.send("EstopTrigger", SOURCE=2, REASON=n % 256)
                else:
                    gw.process.send_signal(signal.SIGUSR1)
                assert wait_for(lambda: (monitor.latest() or {}).get("STATE") == 1, 5.0)
                autonomy.sending.clear()
                assert wait_for(
                    lambda: (
                        (monitor.latest() or {}).get("STATE") == 2
                        and dbw.plant.state().speed == 0.0
                    ),
                    30.0,
                ), (
                    f"cycle {n}: no stop",
                    kind,
                    dbw.plant.state().speed,
                    dbw.error,
                    monitor.latest(),
                    gw.log[-6:],
                )
                stop_s = time.monotonic() - t0
                with dbw.lock:
                    recs = [r for r in dbw.commands if r.timestamp >= t0_wall]
                takeover = check_takeover(recs)
                autonomy.send("EstopReset", TOKEN=TOKEN)
                assert wait_for(lambda: (monitor.latest() or {}).get("STATE") == 0, 5.0)
                # The autonomy drives again (the emulated one cannot accelerate the plant, so
                # the speed is restored directly).
                with dbw.lock:
                    plant.speed = SPEED
                autonomy.sending.set()
                time.sleep(0.3)
                a_peer.sending.set()
                rss.append(rss_kib(gw.process.pid))
                cycles.append({"kind": kind, "stop_s": stop_s, "takeover": takeover})
            elapsed = time.monotonic() - start
            a_peer.sending.clear()
            v_peer.sending.clear()
            time.sleep(0.5)
            final = monitor.latest() or {}
        finally:
            for t in reversed(threads):
                t.close()
        for t in threads:
            assert t.error is None, t.error
        log_tail = gw.log[-5:]
        triggered_events = gw.events("triggered")
    # Takeovers the test did not ask for (a stall of the gateway on this loaded machine looks
    # like the autonomy's silence: RELIABILITY.md, fault injection, finding 4) block the
    # autonomy's frames by design: a lost frame counts only if it was sent while the gateway
    # was PASSIVE (EstopStatus at 10 Hz, with 0.2 s either side of every takeover).
    with monitor.lock:
        statuses = [(t, int(st["STATE"])) for t, st in monitor.statuses]
    takeovers: list[list[float]] = []
    for t, state in statuses:
        open_ = bool(takeovers) and takeovers[-1][1] == math.inf
        if state != 0 and not open_:
            takeovers.append([t, math.inf])
        elif state == 0 and open_:
            takeovers[-1][1] = t
    lost = [n for n in range(a_peer.sent) if n not in v_peer.seen]
    lost_passive = [
        n for n in lost if not any(a - 0.2 <= a_peer.sent_at[n] <= b + 0.2 for a, b in takeovers)
    ]
    triggered = len(triggered_events)
    misses = int(final["DEADLINE_MISSES"])
    periods = int(elapsed / 0.002)
    result = {
        "duration_s": elapsed,
        "cycles": len(cycles),
        "stops_by_trigger": {
            k: sum(1 for c in cycles if c["kind"] == k)
            for k in ("silence", "trigger_frame", "sigusr1")
        },
        "max_trigger_to_stopped_s": max(c["stop_s"] for c in cycles),
        "max_command_gap_s": max(c["takeover"].max_gap for c in cycles),
        "autonomy_commands_after_takeover": sum(c["takeover"].autonomy_after for c in cycles),
        "en_clear": sum(c["takeover"].en_clear for c in cycles),
        "count_faults": sum(c["takeover"].count_faults for c in cycles),
        "rss_kib_after_first_cycle": rss[0],
        "rss_kib_end": rss[-1],
        "rss_kib_max": max(rss),
        "deadline_misses": misses,
        "control_periods": periods,
        "miss_fraction": misses / periods,
        "a2v": {
            "sent": a_peer.sent,
            "received": v_peer.received,
            "out_of_order": v_peer.out_of_order,
            "blocked_in_unrequested_takeovers": len(lost) - len(lost_passive),
            "lost_while_passive": len(lost_passive),
        },
        "takeovers": len(takeovers),
        "unrequested_takeovers": triggered - len(cycles),
        "v2a": {
            "sent": v_peer.sent,
            "received": a_peer.received,
            "out_of_order": a_peer.out_of_order,
        },
        "gateway_log_tail": log_tail,
    }
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "sil_soak.json").write_text(json.dumps(result, indent=2) + "\n")
    # No frame lost or reordered on the pass-through path, either way.
    assert lost_passive == [], result
    assert a_peer.received == v_peer.sent, result
    assert a_peer.out_of_order == 0
    assert rss[-1] - rss[0] <= MAX_RSS_GROWTH_KIB, result
    assert misses / periods < MAX_MISS_FRACTION, result
    # The takeover invariants held on every stop.
    assert result["max_command_gap_s"] < 0.1, result
    assert result["autonomy_commands_after_takeover"] == 0
    assert result["en_clear"] == 0
    assert result["count_faults"] == 0
