"""The gateway's command line, configuration errors and local triggers (SIGUSR1, GPIO)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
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
    for line in (
        "buses ",
        "triggers ",
        "timing ",
        "stop ",
        "control ",
        "vehicle ",
        "reset ",
        "logs ",
    ):
        assert f"\n{line}" in r.stdout, r.stdout
    assert "autonomy can0, vehicle can1" in r.stdout
    assert "for 50 ms once armed" in r.stdout
    # Every setting that changes the stop: profile, mu, the law and its weights, the vehicle.
    assert "stop       profile friction_aware, mu 1," in r.stdout
    assert "control    law mpc (" in r.stdout
    assert "Q diag(0.3, 0, 1, 0.5), R 1" in r.stdout
    assert "vehicle    MKZ (Table 3), no overrides; brake efficiency 0.85" in r.stdout
    assert "Settings {" not in r.stdout
    # The shipped token is a warning, an error only with --strict.
    assert "reset.token is the shipped default" in r.stderr
    strict = run("--check-config", str(shipped), "--strict")
    assert strict.returncode == 1
    assert "1 warning(s) with --strict" in strict.stderr


def test_the_defaults_agree_everywhere(tmp_path: Path) -> None:
    """One configuration: the gateway's built-in defaults (an empty file), the shipped file,
    the core's defaults as Python sees them (estop.DEFAULTS) and the CLI's."""
    import tomllib

    import estop

    empty = tmp_path / "empty.toml"
    empty.write_text("")
    shipped_path = ROOT / "deploy" / "estop-gateway.toml"
    built_in = run("--check-config", str(empty))
    shipped = run("--check-config", str(shipped_path))
    assert built_in.returncode == shipped.returncode == 0, built_in.stderr + shipped.stderr

    # Field by field: the summary of every setting, after its first line (the file's name),
    # but for where the installation keeps its logs (paths on the Pi, not a setting of a stop).
    def settings(stdout: str) -> list[str]:
        return [line for line in stdout.splitlines()[1:] if not line.startswith("logs ")]

    assert settings(built_in.stdout) == settings(shipped.stdout)
    d = estop.DEFAULTS
    assert f"stop       profile {d['profile']}, mu {d['mu']:g}," in built_in.stdout
    assert f"control    law {d['law']} (" in built_in.stdout
    toml = tomllib.loads(shipped_path.read_text())
    assert toml["planning"]["profile"] == d["profile"]
    assert toml["planning"]["mu"] == d["mu"]
    assert toml["control"]["law"] == d["law"]
    assert toml["timing"]["control_rate_hz"] == d["control_rate"]
    # The CLI's defaults are estop.DEFAULTS' (its help says so, and a run reports them).
    cli = Path(sys.executable).parent / "estop"
    help_text = subprocess.run(
        [str(cli), "simulate", "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert f"default {d['law']};" in " ".join(help_text.split())
    assert f"default: {d['profile']}," in " ".join(help_text.split())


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
        ("[control]\nlqr_q = [0.0, 0.0, 0.0, 0.0]\n", "invalid `control`: CARE"),
    ],
)
def test_bad_files_are_clear_errors(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    r = run("--check-config", str(path))
    assert r.returncode == 2
    assert str(path) in r.stderr
    assert message in r.stderr, r.stderr
    # The gateway itself rejects what the check rejects, with the same exit status 2, which
    # the systemd unit never restarts (RestartPreventExitStatus=2): no loop.
    started = run("--config", str(path), "--sil", "127.0.0.1:0")
    assert started.returncode == 2, started.stderr
    assert message in started.stderr, started.stderr


def unit_settings() -> dict[str, list[str]]:
    """The shipped systemd unit's KEY=VALUE lines (every value of a repeated key)."""
    settings: dict[str, list[str]] = {}
    for line in (ROOT / "deploy" / "estop-gateway.service").read_text().splitlines():
        if "=" in line and not line.startswith("#"):
            key, value = line.split("=", 1)
            settings.setdefault(key, []).append(value)
    return settings


def test_the_systemd_unit_restarts_a_crash_but_not_a_rejected_configuration() -> None:
    unit = unit_settings()
    assert unit["Restart"] == ["always"]
    assert "2" in unit["RestartPreventExitStatus"][0].split()
    # A start-pre check that fails would itself be restarted: it reports, the gateway decides.
    (check,) = unit["ExecStartPre"]
    assert check.startswith("-")
    assert "--check-config" in check
    assert float(unit["RestartSec"][0].removesuffix("ms")) > 0
    # A bounded start rate (0 would disable the limit: a tight loop forever).
    assert int(unit["StartLimitBurst"][0]) > 0
    assert int(unit["StartLimitIntervalSec"][0]) > 0


def test_the_systemd_unit_verifies(tmp_path: Path) -> None:
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed")
    text = (ROOT / "deploy" / "estop-gateway.service").read_text()
    unit = tmp_path / "estop-gateway.service"
    unit.write_text(text.replace("/usr/local/bin/estop-gateway", str(gateway_binary())))
    done = subprocess.run(
        [analyze, "verify", str(unit)], capture_output=True, text=True, timeout=60, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr == "", done.stderr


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
