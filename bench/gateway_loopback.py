"""The release gateway binary on loopback (socketcand on 127.0.0.1), measured from outside.

Only the binary's interfaces are used: its socketcand server, its CAN traffic, its candump log
(the gateway's own timestamps of every frame in and out), its EstopStatus frames and /proc.

* pass-through: frames sent at 1000 frames/s each way (IDs the gateway does not act on); the
  added latency is measured two ways: rx → tx inside the gateway (its candump timestamps, the
  gateway's clock), and end to end (this process's send to this process's receive, two TCP
  hops and the Python client included: an upper bound);
* trigger to first command: the autonomy (emulated) falls silent while the DBW side (emulated,
  kinematic plant at 13.4 m/s) keeps reporting; the trigger instant is the last autonomy
  command + the configured command timeout (50 ms), the first command is the gateway's first
  own BrakeCmd on the vehicle bus (candump timestamps);
* command-period jitter: intervals between the gateway's own SteeringCmd frames during the
  stop (nominal: the configured command period) and the deadline misses it reports;
* resident memory: VmRSS and VmHWM (peak) of the process after the stop.

Writes JSON to the path given (default: stdout). `ESTOP_GATEWAY` names the binary (default:
target/release/estop-gateway).
"""

from __future__ import annotations

import itertools
import logging
import random
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from tests.sil import can_io
from tests.sil.binary import gateway_binary
from tests.sil.can_io import decode
from tests.sil.emulators import BRAKE, COMMANDS, STATUS, STEERING, AutonomyEmulator, DbwEmulator
from tests.sil.gateway import Gateway, wait_for
from tests.sil.plant import KinematicPlant
from tests.sil.test_gateway_sil import RESERVED, read_candump

from bench.timing import write_result

COMMAND_TIMEOUT = 0.05
RATE = 1000.0  # frames/s each way
FRAMES = 5000


def quantiles(values: list[float]) -> dict[str, float]:
    ordered = sorted(values)

    def q(p: float) -> float:
        return ordered[min(len(ordered) - 1, int(p * len(ordered)))]

    return {
        "p01": q(0.01),
        "p50": statistics.median(ordered),
        "p99": q(0.99),
        "max": ordered[-1],
        "min": ordered[0],
        "n": len(ordered),
    }


def memory(pid: int) -> dict[str, int]:
    fields = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            fields[key] = int(value.split()[0]) * 1024
    return fields


def frames(rng: random.Random, n: int) -> list[tuple[int, bytes]]:
    out: list[tuple[int, bytes]] = []
    while len(out) < n:
        ident = rng.randrange(0x800)
        if ident in RESERVED or ident in COMMANDS or ident == STATUS:
            continue
        out.append((ident, bytes(rng.getrandbits(8) for _ in range(8))))
    return out


def pass_through(command: list[str], config: Path, log: Path) -> dict[str, Any]:
    rng = random.Random(6)
    outbound = {"autonomy": frames(rng, FRAMES), "vehicle": frames(rng, FRAMES)}
    result: dict[str, Any] = {}
    with Gateway(command, config) as gw:
        buses = {name: can_io.connect(gw.port, name) for name in ("autonomy", "vehicle")}
        time.sleep(0.1)
        sent: dict[str, list[float]] = {"autonomy": [], "vehicle": []}
        got: dict[str, list[float]] = {"autonomy": [], "vehicle": []}

        def sender(name: str) -> None:
            start = time.perf_counter()
            for i, (ident, data) in enumerate(outbound[name]):
                delay = start + i / RATE - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                sent[name].append(time.perf_counter())
                can_io.send(buses[name], ident, data)

        def receiver(name: str) -> None:
            end = time.monotonic() + 60.0
            while len(got[name]) < FRAMES and time.monotonic() < end:
                msg = buses[name].recv(0.5)
                if msg is None or msg.arbitration_id == STATUS:
                    continue
                got[name].append(time.perf_counter())

        threads = [threading.Thread(target=receiver, args=(n,)) for n in buses] + [
            threading.Thread(target=sender, args=(n,)) for n in buses
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
        for bus in buses.values():
            bus.shutdown()
        result["rss_bytes_passive"] = memory(gw.process.pid)
    for src, dst in (("autonomy", "vehicle"), ("vehicle", "autonomy")):
        n = min(len(sent[src]), len(got[dst]))
        result[f"end_to_end_{src}_to_{dst}_us"] = quantiles(
            [(b - a) * 1e6 for a, b in zip(sent[src][:n], got[dst][:n], strict=True)]
        )
    # Inside the gateway: each frame's rx on one bus to its tx on the other, in order.
    entries = [e for e in read_candump(log) if e.id != STATUS]
    for src, dst in (("autonomy", "vehicle"), ("vehicle", "autonomy")):
        rx = [e.time for e in entries if e.bus == src and e.direction == "rx"]
        tx = [e.time for e in entries if e.bus == dst and e.direction == "tx"]
        n = min(len(rx), len(tx))
        result[f"gateway_{src}_to_{dst}_us"] = quantiles(
            [(b - a) * 1e6 for a, b in zip(rx[:n], tx[:n], strict=True)]
        )
    return result


def stop(command: list[str], config: Path, log: Path) -> dict[str, Any]:
    plant = KinematicPlant(speed=13.4)
    with Gateway(command, config) as gw:
        dbw = DbwEmulator(gw.port, plant)
        autonomy = AutonomyEmulator(gw.port)
        time.sleep(0.1)
        dbw.start()
        autonomy.start()
        try:

            def armed() -> bool:
                s = autonomy.latest_status()
                return s is not None and int(s["STATE"]) == 0 and int(s["ARMED"]) == 1

            if not wait_for(armed, 20.0):
                raise RuntimeError("the gateway did not arm:\n" + "\n".join(gw.log[-20:]))
            time.sleep(0.5)
            autonomy.sending.clear()

            def stopped() -> bool:
                with dbw.lock:
                    moving = plant.state().speed > 0.0
                s = autonomy.latest_status()
                return not moving and s is not None and int(s["STATE"]) == 2

            if not wait_for(stopped, 30.0):
                raise RuntimeError("the gateway did not stop the car")
            time.sleep(0.3)
            status = autonomy.latest_status() or {}
            mem = memory(gw.process.pid)
        finally:
            autonomy.close()
            dbw.close()
    entries = read_candump(log)
    own = [
        e
        for e in entries
        if e.bus == "vehicle"
        and e.direction == "tx"
        and e.id == BRAKE
        and decode("BrakeCmd", e.data)["CMD_TYPE"] == 4
    ]
    first = own[0].time
    rx_auto = [
        e for e in entries if e.bus == "autonomy" and e.direction == "rx" and e.id in COMMANDS
    ]
    last = min(max(e.time for e in rx_auto if e.id == i and e.time < first) for i in COMMANDS)
    steering = [
        e.time for e in entries if e.bus == "vehicle" and e.direction == "tx" and e.id == STEERING
    ]
    steering = [t for t in steering if t >= first]
    intervals = [(b - a) * 1e3 for a, b in itertools.pairwise(steering)]
    nominal = statistics.median(intervals)
    return {
        "trigger_to_first_command_us": (first - last - COMMAND_TIMEOUT) * 1e6,
        "silence_to_first_command_ms": (first - last) * 1e3,
        "command_interval_ms": quantiles(intervals),
        "command_interval_jitter_ms": {
            "p99_abs": sorted(abs(x - nominal) for x in intervals)[int(0.99 * len(intervals))],
            "max_abs": max(abs(x - nominal) for x in intervals),
            "stdev": statistics.pstdev(intervals),
        },
        "deadline_misses": int(status.get("DEADLINE_MISSES", -1)),
        "rss_bytes_after_stop": mem,
    }


def main() -> None:
    # python-can logs every partial TCP read of the socketcand stream.
    logging.getLogger("can").setLevel(logging.ERROR)
    command = [str(gateway_binary())]
    out: dict[str, Any] = {"binary": command[0]}
    with tempfile.TemporaryDirectory() as tmp:
        for name, run in (("pass_through", pass_through), ("stop", stop)):
            log = Path(tmp) / f"{name}.log"
            config = Path(tmp) / f"{name}.toml"
            config.write_text(f'[log]\nlevel = "info"\ncandump = "{log}"\n')
            out[name] = run(command, config, log)
    write_result(out)


if __name__ == "__main__":
    main()
