"""Software-in-the-loop tests of the real gateway binary (x86-64, and aarch64 under qemu) on
its socketcand server, with the autonomy and the DBW modules emulated in this process.

Real time on loopback. Assertions are on behaviour; timing bounds carry a scheduling
allowance for a shared machine, and the measured figures are written to out/sil/.
"""

from __future__ import annotations

import itertools
import json
import os
import random
import statistics
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.sil import can_io
from tests.sil.binary import ROOT, aarch64_command, gateway_binary
from tests.sil.can_io import Frame, decode, frame_id
from tests.sil.emulators import (
    BRAKE,
    COMMANDS,
    STATUS,
    STEERING,
    THROTTLE,
    AutonomyEmulator,
    DbwEmulator,
)
from tests.sil.gateway import Gateway, wait_for
from tests.sil.plant import KinematicPlant

pytestmark = pytest.mark.sil

OUT = Path(os.environ.get("ESTOP_SIL_OUT", ROOT / "out" / "sil"))
TOKEN = 0x5AFE57A2
COMMAND_TIMEOUT = 0.05
CONTROL_PERIOD = 0.002
# Allowance for the gateway's loop waking late on a loaded two-core machine (counted by the
# gateway as deadline misses); the measured figure is reported either way.
SCHEDULING_ALLOWANCE = 0.025
# Our own IDs with side effects, and the commands whose silence would arm and trigger: kept out
# of the random pass-through traffic (the stop test exercises them).
RESERVED = {0x050, 0x051, 0x058, 0x060, 0x062, 0x064}


def variants() -> list[Any]:
    return [
        pytest.param("x86_64", id="x86_64"),
        pytest.param("aarch64", id="aarch64-qemu"),
    ]


def command_for(variant: str) -> list[str]:
    if variant == "x86_64":
        return [str(gateway_binary())]
    command = aarch64_command()
    if command is None:
        pytest.fail(
            "the aarch64 gateway or qemu-aarch64-static is missing: run `make gateway-aarch64` "
            "(and `make cross-deps` as root)"
        )
    return command


@pytest.fixture
def config(tmp_path: Path) -> Path:
    path = tmp_path / "gateway.toml"
    path.write_text(f'[log]\nlevel = "info"\ncandump = "{tmp_path / "frames.log"}"\n')
    return path


@dataclass(frozen=True)
class Logged:
    time: float
    bus: str
    direction: str
    id: int
    data: bytes


def read_candump(path: Path) -> list[Logged]:
    out = []
    for line in path.read_text().splitlines():
        stamp, iface, frame = line.split()
        bus, direction = iface.split("-")
        ident, _, payload = frame.partition("#")
        out.append(
            Logged(float(stamp.strip("()")), bus, direction, int(ident, 16), bytes.fromhex(payload))
        )
    return out


def random_frames(rng: random.Random, n: int) -> list[tuple[int, bool, bytes]]:
    frames: list[tuple[int, bool, bytes]] = []
    while len(frames) < n:
        extended = rng.random() < 0.3
        ident = rng.randrange(0x2000_0000) if extended else rng.randrange(0x800)
        if not extended and ident in RESERVED:
            continue
        frames.append(
            (ident, extended, bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 8))))
        )
    return frames


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


@pytest.mark.parametrize("variant", variants())
def test_passive_forwards_random_traffic_unchanged_and_in_order(variant: str, config: Path) -> None:
    n = 10_000
    rng = random.Random(5)
    outbound = {"autonomy": random_frames(rng, n), "vehicle": random_frames(rng, n)}
    with Gateway(command_for(variant), config) as gw:
        buses = {name: can_io.connect(gw.port, name) for name in ("autonomy", "vehicle")}
        time.sleep(0.1)  # past the server's handshake delay
        sent_at: dict[str, list[float]] = {"autonomy": [], "vehicle": []}
        received: dict[str, list[Frame]] = {"autonomy": [], "vehicle": []}
        errors: list[BaseException] = []

        def sender(name: str) -> None:
            try:
                start = time.perf_counter()
                for i, (ident, ext, data) in enumerate(outbound[name]):
                    # 2000 frames/s in each direction: a busy 500 kbit/s bus.
                    delay = start + i / 2000.0 - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    sent_at[name].append(time.perf_counter())
                    can_io.send(buses[name], ident, data, ext)
            except BaseException as e:
                errors.append(e)

        def receiver(name: str) -> None:
            try:
                end = time.monotonic() + 120.0
                while len(received[name]) < n and time.monotonic() < end:
                    f = can_io.recv(buses[name], 0.5)
                    if f is None or (f.id == STATUS and not f.extended):
                        continue
                    received[name].append(
                        Frame(f.id, f.data, f.extended, f.timestamp, time.perf_counter())
                    )
            except BaseException as e:
                errors.append(e)

        threads = [
            threading.Thread(target=receiver, args=("autonomy",)),
            threading.Thread(target=receiver, args=("vehicle",)),
            threading.Thread(target=sender, args=("autonomy",)),
            threading.Thread(target=sender, args=("vehicle",)),
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=180)
        for bus in buses.values():
            bus.shutdown()
        assert not errors, errors
        assert gw.events("triggered") == []
    report: dict[str, Any] = {
        "variant": variant,
        "binary": " ".join(command_for(variant)),
        "frames_each_way": n,
    }
    for src, dst in (("autonomy", "vehicle"), ("vehicle", "autonomy")):
        got = [(f.id, f.extended, f.data) for f in received[dst]]
        assert got == outbound[src], f"{src} -> {dst}: frames changed, lost or reordered"
        latency = [
            (f.local_time - t) * 1e3 for f, t in zip(received[dst], sent_at[src], strict=True)
        ]
        report[f"{src}_to_{dst}_ms"] = {
            "p50": statistics.median(latency),
            "p99": percentile(latency, 0.99),
            "max": max(latency),
        }
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"passive_latency_{variant}.json").write_text(json.dumps(report, indent=2) + "\n")


@dataclass
class Run:
    variant: str
    gateway: Gateway
    dbw: DbwEmulator
    autonomy: AutonomyEmulator
    plant: KinematicPlant


@pytest.fixture
def sil_run(request: pytest.FixtureRequest, config: Path) -> Iterator[Run]:
    variant = request.param
    plant = KinematicPlant(speed=13.4)
    with Gateway(command_for(variant), config) as gw:
        dbw = DbwEmulator(gw.port, plant)
        autonomy = AutonomyEmulator(gw.port)
        time.sleep(0.1)
        dbw.start()
        autonomy.start()
        try:
            yield Run(variant, gw, dbw, autonomy, plant)
        finally:
            autonomy.close()
            dbw.close()
    assert dbw.error is None, dbw.error
    assert autonomy.error is None, autonomy.error


def status_is(run: Run, **fields: int) -> bool:
    s = run.autonomy.latest_status()
    return s is not None and all(int(s[k]) == v for k, v in fields.items())


def speed(run: Run) -> float:
    with run.dbw.lock:
        return run.plant.state().speed


@pytest.mark.parametrize("sil_run", variants(), indirect=True)
def test_autonomy_silence_without_a_path_gives_a_straight_fallback_stop_then_reset(
    sil_run: Run, config: Path
) -> None:
    run = sil_run
    # PASSIVE: the autonomy drives; the gateway arms once it has seen its commands.
    assert wait_for(lambda: status_is(run, STATE=0, ARMED=1), 20.0), run.gateway.log[-20:]
    time.sleep(0.5)
    assert speed(run) == pytest.approx(13.4, abs=0.05)
    # The autonomy falls silent.
    run.autonomy.sending.clear()
    assert wait_for(lambda: status_is(run, STATE=1), 5.0)
    assert status_is(run, CAUSE=2, PLAN_SOURCE=2)  # command timeout, fallback: no SafePath
    # The autonomy comes back with stale commands: blocked, and they cannot cancel the stop.
    time.sleep(0.3)
    run.autonomy.sending.set()
    # A correct reset while moving is ignored.
    run.autonomy.send("EstopReset", TOKEN=TOKEN)
    time.sleep(0.3)
    assert status_is(run, STATE=1)
    assert speed(run) > 1.0
    # The car stops and the gateway holds it.
    assert wait_for(lambda: speed(run) == 0.0 and status_is(run, STATE=2), 30.0)
    run.autonomy.sending.clear()
    time.sleep(0.5)
    # A wrong token is ignored; the right one returns to PASSIVE at standstill.
    run.autonomy.send("EstopReset", TOKEN=TOKEN ^ 1)
    time.sleep(0.5)
    assert status_is(run, STATE=2)
    reset_wall = time.time()
    run.autonomy.send("EstopReset", TOKEN=TOKEN)
    assert wait_for(lambda: status_is(run, STATE=0), 5.0)
    assert run.dbw.gear == 1, "Park requested once stopped"

    # ---- what the vehicle bus saw
    with run.dbw.lock:
        watchdog = run.dbw.watchdog
        records = [r for r in run.dbw.commands if r.timestamp < reset_wall]
        history = list(run.dbw.history)
    log = read_candump(config.parent / "frames.log")
    rx_auto = [e for e in log if e.bus == "autonomy" and e.direction == "rx" and e.id in COMMANDS]
    tx_vehicle = [e for e in log if e.bus == "vehicle" and e.direction == "tx" and e.id in COMMANDS]
    own = [e for e in tx_vehicle if e.id == BRAKE and decode("BrakeCmd", e.data)["CMD_TYPE"] == 4]
    assert own, "the gateway never sent its own BrakeCmd"
    t_first_own = own[0].time
    last_auto = {
        i: max(e.time for e in rx_auto if e.id == i and e.time < t_first_own) for i in COMMANDS
    }
    reaction = t_first_own - min(last_auto.values())
    # First gateway command within command_timeout + one control period of the silence.
    assert reaction <= COMMAND_TIMEOUT + CONTROL_PERIOD + SCHEDULING_ALLOWANCE, reaction
    # No autonomy command reached the vehicle after the trigger, though it sent again.
    assert any(e.time > t_first_own for e in rx_auto), "the autonomy did not come back"
    after = [e for e in tx_vehicle if t_first_own <= e.time < reset_wall]
    assert all(
        (e.id == BRAKE and decode("BrakeCmd", e.data)["CMD_TYPE"] == 4)
        or (e.id == THROTTLE and decode("ThrottleCmd", e.data)["CMD_TYPE"] == 2)
        or e.id == STEERING
        for e in after
    )
    # The DBW rules held on every command ID: no gap over 100 ms, COUNT continued, EN never
    # dropped while moving, IGNORE never set.
    gaps = {}
    for i in COMMANDS:
        times = [r.timestamp for r in records if r.id == i]
        gaps[i] = max(b - a for a, b in itertools.pairwise(times))
    assert max(gaps.values()) < 0.1, gaps
    assert watchdog.counter_faults == []
    assert watchdog.en_drops_while_moving == []
    assert watchdog.ignore_set == []
    # A straight stop: the fallback holds the (centred) steering.
    lateral = max(abs(y) for _, _, y, _ in history)
    assert lateral < 0.05
    stop_distance = history[-1][1] - next(x for t, x, _, v in history if v < 13.39)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"fallback_stop_{run.variant}.json").write_text(
        json.dumps(
            {
                "variant": run.variant,
                "reaction_s": reaction,
                "max_command_gap_s": {hex(k): v for k, v in gaps.items()},
                "stop_distance_m": stop_distance,
                "max_lateral_m": lateral,
                "deadline_misses": int(
                    (run.autonomy.latest_status() or {}).get("DEADLINE_MISSES", -1)
                ),
            },
            indent=2,
        )
        + "\n"
    )
    assert frame_id("EstopStatus") == STATUS
