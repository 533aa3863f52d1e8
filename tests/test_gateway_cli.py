"""The gateway's command line, configuration errors and local triggers (SIGUSR1, GPIO)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from tests.sil import can_io
from tests.sil.binary import ROOT, gateway_binary
from tests.sil.gateway import Gateway, wait_for

STATUS = can_io.frame_id("EstopStatus")
BRAKE = can_io.frame_id("BrakeCmd")


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(gateway_binary()), *args], capture_output=True, text=True, timeout=60, check=False
    )


def test_check_config_accepts_the_shipped_file() -> None:
    shipped = ROOT / "deploy" / "estop-gateway.toml"
    r = run("--check-config", str(shipped))
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"{shipped}: ok\n")
    # A summary for people, not a dump of the settings.
    for line in ("buses ", "triggers ", "timing ", "stop ", "reset ", "logs "):
        assert f"\n{line}" in r.stdout, r.stdout
    assert "autonomy can0, vehicle can1" in r.stdout
    assert "for 50 ms once armed" in r.stdout
    assert "Settings {" not in r.stdout
    # The shipped token is a warning, an error only with --strict.
    assert "reset.token is the shipped default" in r.stderr
    strict = run("--check-config", str(shipped), "--strict")
    assert strict.returncode == 1
    assert "1 warning(s) with --strict" in strict.stderr


def test_check_config_warns_about_an_unreadable_gpio_input(tmp_path: Path) -> None:
    value = tmp_path / "value"
    value.write_text("1\n")
    config = tmp_path / "gateway.toml"
    config.write_text(f'[reset]\ntoken = 0x1234\n[trigger]\ngpio_path = "{value}"\n')
    r = run("--check-config", str(config), "--strict")
    assert r.returncode == 0, r.stderr
    assert f"GPIO {value} (active low" in r.stdout
    assert r.stderr == ""
    missing = tmp_path / "gpio17" / "value"
    config.write_text(f'[reset]\ntoken = 0x1234\n[trigger]\ngpio_path = "{missing}"\n')
    r = run("--check-config", str(config))
    assert r.returncode == 0
    assert f"trigger.gpio_path {missing}: the gateway cannot read it" in r.stderr
    assert run("--check-config", str(config), "--strict").returncode == 1
    assert run("--check-config", str(config), "--loose").returncode == 2


def test_the_systemd_unit_grants_the_gpio_group() -> None:
    unit = (ROOT / "deploy" / "estop-gateway.service").read_text().splitlines()
    groups = [
        line.split("=", 1)[1].split() for line in unit if line.startswith("SupplementaryGroups=")
    ]
    assert ["gpio"] in groups


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[timing]\ncommand_timeout_s = 0.15\n", "timing.command_timeout"),
        ("[timing]\ncontrol_rate_hz = 200\n", "timing.control_rate"),
        ("[timing]\ncommand_rate_hz = 20\n", "timing.command_rate"),
        ("[stop]\nmax_brake_torque_nm = 5000.0\n", "stop.max_brake_torque"),
        ("[active]\nforward_ids = [0x64]\n", "active.forward_ids"),
        ("[timming]\n", "unknown field"),
        ("[timing\n", "TOML parse error"),
        ('[reset]\ntoken = "secret"\n', "invalid type"),
    ],
)
def test_bad_files_are_clear_errors(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    r = run("--check-config", str(path))
    assert r.returncode == 2
    assert str(path) in r.stderr
    assert message in r.stderr, r.stderr


def test_usage_errors() -> None:
    assert run("--check-config", "/nonexistent/estop.toml").returncode == 2
    r = run("--sil", "0.0.0.0:29536")
    assert r.returncode == 2
    assert "loopback" in r.stderr
    assert run("--frobnicate").returncode == 2
    assert run().returncode == 2
    version = run("--version")
    assert version.returncode == 0
    assert version.stdout.startswith("estop-gateway ")


def statuses(bus: Any, timeout: float) -> list[dict[str, Any]]:
    out = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        f = can_io.recv(bus, 0.05)
        if f is not None and f.id == STATUS and not f.extended:
            out.append(can_io.decode("EstopStatus", f.data))
    return out


def test_sigusr1_is_a_local_trigger(tmp_path: Path) -> None:
    config = tmp_path / "gateway.toml"
    config.write_text("")
    with Gateway([str(gateway_binary())], config) as gw:
        bus = can_io.connect(gw.port, "vehicle")
        try:
            before = statuses(bus, 0.3)
            assert before
            assert all(int(s["STATE"]) == 0 for s in before)
            os.kill(gw.process.pid, signal.SIGUSR1)
            seen: list[dict[str, Any]] = []
            brakes: list[bytes] = []

            def active() -> bool:
                f = can_io.recv(bus, 0.05)
                if f is not None and f.id == STATUS:
                    seen.append(can_io.decode("EstopStatus", f.data))
                if f is not None and f.id == BRAKE:
                    brakes.append(f.data)
                return bool(seen) and int(seen[-1]["STATE"]) == 1 and bool(brakes)

            assert wait_for(active, 10.0, interval=0.0)
            assert int(seen[-1]["CAUSE"]) == 3  # LOCAL_SIGNAL
            assert int(seen[-1]["PLAN_SOURCE"]) == 2  # fallback, no SafePath
            brake = can_io.decode("BrakeCmd", brakes[0])
            assert (brake["EN"], brake["IGNORE"]) == (1, 0)
        finally:
            bus.shutdown()
        assert gw.events("triggered")


def test_gpio_hook_triggers_on_its_active_level(tmp_path: Path) -> None:
    pin = tmp_path / "value"
    pin.write_text("1\n")  # active low: idle
    config = tmp_path / "gateway.toml"
    config.write_text(f'[trigger]\ngpio_path = "{pin}"\ngpio_active_low = true\n')
    with Gateway([str(gateway_binary())], config) as gw:
        bus = can_io.connect(gw.port, "autonomy")
        try:
            assert all(int(s["STATE"]) == 0 for s in statuses(bus, 0.3))
            pin.write_text("0\n")
            assert wait_for(lambda: any(int(s["STATE"]) == 1 for s in statuses(bus, 0.1)), 10.0)
            assert [s for s in statuses(bus, 0.3) if int(s["CAUSE"]) == 4]  # GPIO
        finally:
            bus.shutdown()
