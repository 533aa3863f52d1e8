"""The autonomy side, end to end: `examples/autonomy_loop.py` (estop.can over python-can's
socketcand client) drives the car through the real gateway binary in SIL, publishing its
SafePath at 20 Hz and its DBW commands at 50 Hz, then falls silent; the gateway stops the car
along that path. `estop monitor` watches the autonomy bus the whole time.

Real time on loopback, about 10 s: the only test that runs the client, the monitor and the
gateway together. It writes the monitor's output, the example's summary, the figures and the
gateway's candump log to out/sil/.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import estop
from tests.sil.binary import ROOT, gateway_binary
from tests.sil.can_io import decode
from tests.sil.emulators import BRAKE, COMMANDS, DbwEmulator
from tests.sil.gateway import Gateway, wait_for
from tests.sil.plant import EstopPlant
from tests.sil.records import OUT, save_gateway_records
from tests.sil.test_gateway_sil import (
    COMMAND_TIMEOUT,
    CONTROL_PERIOD,
    MAX_DISTANCE_TO_PATH,
    SCHEDULING_ALLOWANCE,
    distance_to_path,
    read_candump,
)

pytestmark = pytest.mark.sil

EXAMPLE = ROOT / "examples" / "autonomy_loop.py"
SPEED = 8.0  # m/s: a short stop keeps the test short


def iter_lines(process: subprocess.Popen[str]) -> Iterator[str]:
    assert process.stdout is not None
    for line in process.stdout:
        yield line.rstrip("\n")


def test_the_autonomy_example_drives_then_the_gateway_stops_along_its_safe_path(
    tmp_path: Path,
) -> None:
    config = tmp_path / "gateway.toml"
    config.write_text(f'[log]\nlevel = "info"\ncandump = "{tmp_path / "frames.log"}"\n')
    plant = EstopPlant(speed=SPEED)
    summary_path = tmp_path / "autonomy.json"
    with Gateway([str(gateway_binary())], config) as gw:
        dbw = DbwEmulator(gw.port, plant)
        time.sleep(0.1)
        dbw.start()
        bus = ["--interface", "socketcand", "--host", "127.0.0.1", "--port", str(gw.port)]
        monitor = subprocess.Popen(
            [sys.executable, "-m", "estop.cli", "monitor", *bus, "--channel", "autonomy"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(iter_lines(monitor)), daemon=True)
        reader.start()
        try:
            # The monitor is up (it prints every heartbeat, PASSIVE before the autonomy starts).
            assert wait_for(lambda: len(lines) > 0, 30.0), "estop monitor printed nothing"
            example = subprocess.run(
                [
                    sys.executable,
                    str(EXAMPLE),
                    *bus,
                    "--channel",
                    "autonomy",
                    "--lead",
                    "10",
                    "--silence-after",
                    "1.2",
                    "--duration",
                    "20",
                    "--summary",
                    str(summary_path),
                ],
                capture_output=True,
                text=True,
                timeout=60,
                cwd=ROOT,
                check=False,
            )
            assert example.returncode == 0, example.stderr
            stopped = wait_for(
                lambda: (
                    plant.state().speed == 0.0
                    and bool(dbw.statuses)
                    and int(dbw.statuses[-1]["STATE"]) == 2
                ),
                20.0,
            )
            time.sleep(0.3)  # a few STOPPED heartbeats for the monitor
        finally:
            monitor.send_signal(signal.SIGINT)
            monitor.wait(timeout=20)
            reader.join(timeout=5)
            assert monitor.stdout is not None
            assert monitor.stderr is not None
            monitor_err = monitor.stderr.read()
            monitor.stdout.close()
            monitor.stderr.close()
            dbw.close()
    assert dbw.error is None, dbw.error
    assert monitor.returncode == 0, monitor_err
    assert stopped, (dbw.statuses[-1:], gw.log[-20:])

    summary = json.loads(summary_path.read_text())
    events = [line for line in gw.log if " event=" in line and "sample" not in line]
    # 20 Hz SafePaths and 50 Hz commands (3 IDs) until the autonomy fell silent.
    assert summary["fell_silent"], (summary["last_status"], events[-10:])
    assert summary["paths_published"] >= 5
    rate = summary["commands_sent"] / summary["run_s"]
    assert 100.0 < rate < 170.0, rate

    # The gateway took over on the silence, along the SafePath, and stopped.
    with dbw.lock:
        statuses = list(dbw.statuses)
        states = list(dbw.states)
    active = [s for s in statuses if int(s["STATE"]) == 1]
    assert active, "the gateway never took over"
    assert int(active[0]["CAUSE"]) == 2  # COMMAND_TIMEOUT
    sources = {int(s["PLAN_SOURCE"]) for s in active}
    assert sources == {1}, (sources, events[-30:])  # SAFE_PATH, no fallback
    assert int(statuses[-1]["STATE"]) == 2

    # It drove the path: within the paper's 15 cm of it, at rest near its end.
    path = np.asarray(summary["path_world"])
    first_own = next(
        r.timestamp
        for r in dbw.commands
        if r.id == BRAKE and int(decode("BrakeCmd", r.data)["CMD_TYPE"]) == 4  # the gateway's
    )
    driven = np.array([[s.x, s.y] for t, s in states if t >= first_own])
    # What the gateway plans along: from the car at its first command, the path still ahead.
    s0 = next(s for t, s in states if t >= first_own)
    ahead = (path - driven[0]) @ np.array([math.cos(s0.heading), math.sin(s0.heading)]) > 0.5
    # (extended past the end along its last direction: running past the end is the stop
    # error's business, not the path deviation's).
    beyond = path[-1] + 5.0 * (path[-1] - path[-2]) / np.linalg.norm(path[-1] - path[-2])
    reference = np.vstack([driven[0], path[ahead], beyond])
    deviation = float(np.max(np.abs(distance_to_path(driven, reference))))
    final = plant.state()
    stop_error = math.hypot(final.x - path[-1, 0], final.y - path[-1, 1])
    assert deviation < MAX_DISTANCE_TO_PATH, deviation
    assert stop_error < 1.0, stop_error

    # The monitor saw the whole story on the autonomy bus, one line per heartbeat.
    monitor_out = "".join(line + "\n" for line in lines)
    words = [line.split() for line in lines]
    order = [w[1] for w in words if len(w) > 1]
    assert order[0] == "PASSIVE", order
    assert order[-1] == "STOPPED", order
    assert order.index("ACTIVE") < order.index("STOPPED")
    # (time, state, MRM state, armed, ...: see estop.monitor.StatusMonitor.line)
    passive = [w for w in words if len(w) > 3 and w[1] == "PASSIVE" and w[3] == "armed"]
    rates = [float(w[w.index("commands") + 1].removesuffix("/s")) for w in passive]
    assert max(rates) > 100.0, rates  # the autonomy's 3 x 50 Hz while it was alive
    stopped_lines = [line for line in lines if " STOPPED " in line]
    assert all("cause COMMAND_TIMEOUT" in line for line in stopped_lines)
    assert " commands   0.0/s" in stopped_lines[-1]  # the autonomy is silent

    # The gateway's own record: its first command within command_timeout (+ one control
    # period and the scheduling allowance of the other SIL tests) of the autonomy's last.
    log = read_candump(tmp_path / "frames.log")
    own = [
        e
        for e in log
        if e.bus == "vehicle"
        and e.direction == "tx"
        and e.id == BRAKE
        and int(decode("BrakeCmd", e.data)["CMD_TYPE"]) == 4
    ]
    last_autonomy = max(
        e.time
        for e in log
        if e.bus == "autonomy" and e.direction == "rx" and e.id in COMMANDS and e.time < own[0].time
    )
    reaction = own[0].time - last_autonomy
    assert reaction <= COMMAND_TIMEOUT + CONTROL_PERIOD + SCHEDULING_ALLOWANCE, reaction
    gateway_commands = sum(
        1
        for e in log
        if e.bus == "vehicle" and e.direction == "tx" and e.id in COMMANDS and e.time >= own[0].time
    )

    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "monitor_x86_64.txt").write_text(monitor_out)
    records = save_gateway_records(config, "autonomy_example_x86_64")
    (OUT / "autonomy_example_x86_64.json").write_text(
        json.dumps(
            {
                "variant": "x86_64",
                "law": str(estop.DEFAULTS["law"]),  # the example's gateway runs the defaults
                **{k: v for k, v in summary.items() if k != "path_world"},
                "reaction_s": reaction,
                "gateway_commands": gateway_commands,
                "deadline_misses": int(statuses[-1]["DEADLINE_MISSES"]),
                "replans": int(statuses[-1]["REPLANS"]),
                "max_abs_e1_m": deviation,
                "stop_position_error_m": stop_error,
                "monitor_lines": len(lines),
                **records,
            },
            indent=2,
        )
        + "\n"
    )
