"""The gateway's supervisor from Python (estop.gateway) and the replay of a CAN log (estop.replay,
``estop replay``).

The run replayed here is made in the test itself: a small world (the autonomy's commands that
stop at 0.4 s, wheel speeds that fall while the gateway brakes) drives a Supervisor exactly as
the gateway's shell does and records what the shell records (the candump log with the
supervisor's times and the journal). The replay of the real binary's SIL run is checked in
tests/sil/test_gateway_sil.py.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import estop
import estop.can as codec
from estop import cli, replay
from estop._core import GatewayError
from estop.gateway import Supervisor

ORIGIN_US = 1_797_000_000_123_456
WHEEL_RADIUS = estop.Vehicle.mkz().wheel_radius
CONFIG = "[reset]\ntoken = 0x12345678\n"


def _command(name: str, count: int) -> bytes:
    if name == "SteeringCmd":
        values = {"SCMD": 0, "EN": 1, "CLEAR": 0, "IGNORE": 0, "QUIET": 0, "SVEL": 0}
    else:
        values = {"PCMD": 0, "CMD_TYPE": 0, "EN": 1, "CLEAR": 0, "IGNORE": 0, "RES1": 0}
        if name == "BrakeCmd":
            values |= {"BCMD": 0, "ABOO": 0}
    return codec.encode(name, {**values, "COUNT": count})


class World:
    """A shell around a Supervisor that records like the gateway (candump log and journal)."""

    def __init__(self, config: str = CONFIG) -> None:
        self.sup = Supervisor(config)
        self.log: list[str] = []
        self.journal: list[str] = [f"start {ORIGIN_US}"]
        self.rx = 0
        self.speed = 10.0
        self.events: list[tuple[int, str]] = []

    def stamp(self, t_us: int) -> str:
        t = ORIGIN_US + t_us
        return f"({t // 1_000_000}.{t % 1_000_000:06d})"

    def drain(self, t_us: int) -> None:
        while (out := self.sup.poll_output()) is not None:
            if out[0] in ("forward", "transmit"):
                _, bus, ident, data, _, _ = out
                self.log.append(
                    f"{self.stamp(t_us)} {bus}-tx {ident:03X}#{bytes(data).hex().upper()}"
                )
            elif out[0] == "event":
                self.events.append((t_us, str(out[1])))

    def frame(self, t_us: int, bus: str, name: str, data: bytes) -> None:
        ident = codec.frame_id(name)
        self.log.append(f"{self.stamp(t_us)} {bus}-rx {ident:03X}#{data.hex().upper()}")
        self.rx += 1
        self.sup.handle_frame(t_us / 1e6, bus, ident, data)
        self.drain(t_us)

    def run(self, until_us: int = 4_500_000, silence_at_us: int = 400_000) -> None:
        count = 0
        for t_us in range(0, until_us, 1000):
            if t_us % 20_000 == 0 and t_us < silence_at_us:
                for name in ("BrakeCmd", "ThrottleCmd", "SteeringCmd"):
                    self.frame(t_us, "autonomy", name, _command(name, count))
                count = (count + 1) % 256
            if t_us % 10_000 == 5_000:
                w = self.speed / WHEEL_RADIUS
                data = codec.encode("WheelSpeed", {"FL": w, "FR": w, "RL": w, "RR": w})
                self.frame(t_us, "vehicle", "WheelSpeed", data)
            # The shell ticks late by a varying few hundred µs, as a real run loop wakes.
            late = (t_us // 1000 * 37) % 400
            due = round(self.sup.poll_timeout() * 1e6)
            if due <= t_us:
                tick = t_us + late
                self.journal.append(f"{tick} {self.rx} tick")
                self.sup.handle_tick(tick / 1e6)
                self.drain(tick)
            if self.sup.state == "active":
                self.speed = max(0.0, self.speed - 4.0e-3)

    def write(self, directory: Path) -> Path:
        log = directory / "frames.log"
        log.write_text("\n".join(self.log) + "\n")
        (directory / "frames.log.journal").write_text("\n".join(self.journal) + "\n")
        (directory / "gateway.toml").write_text(CONFIG)
        return log


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[World, Path]:
    world = World()
    world.run()
    return world, world.write(tmp_path_factory.mktemp("run"))


def test_the_supervisor_drives_a_stop_from_python(recorded: tuple[World, Path]) -> None:
    world, _ = recorded
    names = [n for _, n in world.events]
    assert names[:3] == ["armed", "triggered", "stopped"], names
    triggered = dict((n, t) for t, n in world.events)["triggered"]
    # Silence of the commands for command_timeout (50 ms) after the last at 0.38 s.
    assert 430_000 <= triggered <= 433_000
    assert world.sup.state == "stopped"
    assert world.sup.cause == "command_timeout"
    assert world.sup.speed == pytest.approx(0.0, abs=0.02)


def test_the_supervisor_rejects_bad_calls() -> None:
    sup = Supervisor("")
    sup.handle_tick(0.5)
    while sup.poll_output() is not None:  # the first heartbeat
        pass
    with pytest.raises(GatewayError, match=r"`t`.*earlier"):
        sup.handle_tick(0.4)
    with pytest.raises(GatewayError, match="`bus`"):
        sup.handle_frame(0.6, "chassis", 0x60, b"")
    with pytest.raises(GatewayError, match="`id`"):
        sup.handle_frame(0.6, "autonomy", 0x800, b"")
    with pytest.raises(GatewayError, match="`data`"):
        sup.handle_frame(0.6, "autonomy", 0x100, bytes(9))
    with pytest.raises(GatewayError, match="`id`"):
        sup.deliver_plan(0.6, 7)
    with pytest.raises(GatewayError, match="`trigger`"):
        sup.handle_local_trigger(0.6, "button")
    with pytest.raises(GatewayError, match=r"`config`.*planning\.profile"):
        Supervisor('[planning]\nprofile = "aggressive"\n')
    # A frame passed through keeps its identity, remote and extended alike.
    sup.handle_frame(0.7, "autonomy", 0x1ABCDEF, b"\x01", extended=True)
    sup.handle_frame(0.7, "vehicle", 0x123, bytes(3), remote=True)
    outputs = [sup.poll_output(), sup.poll_output()]
    assert outputs == [
        ("forward", "vehicle", 0x1ABCDEF, b"\x01", True, False),
        ("forward", "autonomy", 0x123, bytes(3), False, True),
    ]


def test_the_replay_with_the_journal_matches_frame_for_frame(
    recorded: tuple[World, Path],
) -> None:
    world, log = recorded
    result = replay.replay(log, log.with_name("gateway.toml"))
    match = result.compare()
    assert result.problems == []
    assert match.logged == len([line for line in world.log if "-tx " in line])
    assert match.logged > 1000
    assert match.identical, match.first_difference
    assert match.same_times
    m = result.measure()
    assert m["cause"] == "command_timeout"
    assert m["plan_source"] == "fallback_no_path"
    assert m["triggered_at"] == pytest.approx(
        dict((n, t) for t, n in world.events)["triggered"] / 1e6, abs=1e-6
    )
    # The last command at 0.38 s, its silence due at 0.43 s, the first own command when noticed.
    assert 0.0 <= m["reaction_time"] < 0.004
    # What the DBW modules saw: the 50 ms silence timeout, then the gateway's first command.
    assert m["command_gap"] == pytest.approx(0.05 + m["reaction_time"], abs=1e-6)
    assert m["max_lateral_error"] is None
    assert "fallback" in m["reasons"]["max_lateral_error"]


def test_a_changed_frame_is_the_first_difference(
    recorded: tuple[World, Path], tmp_path: Path
) -> None:
    world, _ = recorded
    lines = list(world.log)
    # Corrupt the 500th output frame: the replay names it.
    tx = [i for i, line in enumerate(lines) if "-tx " in line]
    i = tx[500]
    head, _, body = lines[i].partition("#")
    lines[i] = head + "#" + ("00" if body[:2] != "00" else "11") + body[2:]
    bad = World()
    bad.log, bad.journal = lines, world.journal
    log = bad.write(tmp_path)
    match = replay.replay(log, CONFIG).compare()
    assert not match.identical
    assert match.first_difference is not None
    assert match.first_difference["index"] == 500


def test_bad_logs_are_clear_errors(tmp_path: Path, recorded: tuple[World, Path]) -> None:
    _, log = recorded
    with pytest.raises(replay.ReplayError, match=r"missing\.log"):
        replay.replay(tmp_path / "missing.log", CONFIG)
    text = tmp_path / "broken.log"
    text.write_text(log.read_text().splitlines()[0] + "\nnot a frame\n")
    with pytest.raises(replay.ReplayError, match=r"broken.log:2"):
        replay.replay(text, CONFIG)
    journal = tmp_path / "j"
    journal.write_text("12 0 tick\n")
    with pytest.raises(replay.ReplayError, match="no `start` line"):
        replay.replay(log, CONFIG, journal=journal)
    with pytest.raises(replay.ReplayError, match="`config`"):
        replay.replay(log, "[timing]\ncommand_timeout_s = 5.0\n")


def test_cli_replay_writes_the_summary_and_exits_by_the_limits(
    recorded: tuple[World, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, log = recorded
    config = str(log.with_name("gateway.toml"))
    out = tmp_path / "out"
    code = cli.main(["replay", str(log), "--config", config, "--out", str(out)])
    printed = capsys.readouterr().out
    # A fallback stop has no path deviation to judge: that limit fails, in words.
    assert code == 1, printed
    assert "identical to the log's" in printed
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "armed_at",
        "triggered_at",
        "cause",
        "reaction_time",
        "command_gap",
        "plan_source",
        "max_lateral_error",
        "stop_error",
        "stopped_at",
        "frames_in",
        "frames_out",
        "verdict",
    ):
        assert key in summary, key
    assert summary["max_lateral_error"] is None
    assert "max_lateral_error" in summary["null_reasons"]
    assert summary["match"]["identical"] is True
    header = (out / "timeline.csv").read_text().splitlines()[0].split(",")
    assert {"t_s", "speed_mps", "brake_cmd_nm", "steering_cmd_deg", "x_m"} <= set(header)
    assert "<img" in (out / "report.html").read_text()
    assert cli.main(["replay", str(log), "--config", "/nonexistent.toml", "--out", str(out)]) == 2
    assert "--config" in capsys.readouterr().err
    assert (
        cli.main(["replay", str(tmp_path / "nope.log"), "--config", config, "--out", str(out)]) == 2
    )
    assert "nope.log" in capsys.readouterr().err
    assert math.isfinite(summary["reaction_time"])
