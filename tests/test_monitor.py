"""`estop monitor` when the bus is not there yet, goes away or never comes: a bounded reconnect
with back-off, one line per change of state, --duration and --count always honoured, exit 2
when the bus never opens. Against a closed loopback port and the gateway binary's socketcand
server started late (and restarted)."""

from __future__ import annotations

import io
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from estop import monitor
from tests.sil.binary import gateway_binary


def free_port() -> int:
    """A loopback port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


#: `estop monitor` on the socketcand autonomy bus of a loopback server.
MONITOR = [sys.executable, "-m", "estop.cli", "monitor", "--interface", "socketcand"]


def estop_monitor(port: int, *options: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*MONITOR, "--channel", "autonomy", "--host", "127.0.0.1", "--port", str(port), *options],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


class Lines:
    """A process's stderr, read line by line as it comes (so a test can wait for a state)."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stderr is not None
        self.stream = proc.stderr
        self.lines: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        with self.stream:
            for line in self.stream:
                self.lines.append(line)

    def wait_for(self, kind: str, count: int = 1, timeout: float = 30.0) -> None:
        end = time.monotonic() + timeout
        while state_lines("".join(self.lines)).count(kind) < count:
            assert time.monotonic() < end, f"no {count}× {kind!r} in {self.lines}"
            time.sleep(0.02)

    def text(self) -> str:
        self.reader.join(timeout=10)
        return "".join(self.lines)


def finish(proc: subprocess.Popen[str]) -> str:
    """The stdout of a process whose stderr a :class:`Lines` reads, once it exited."""
    assert proc.stdout is not None
    with proc.stdout:
        out = proc.stdout.read()
    proc.wait(timeout=60)
    return out


def state_lines(err: str) -> list[str]:
    """What the monitor said about the bus: 'not open', 'open', 'lost', 'error'."""
    kinds = []
    for line in err.splitlines():
        for kind in ("not open", "lost", "error", "open"):
            if f": {kind}" in line:
                kinds.append(kind)
                break
    return kinds


@pytest.fixture
def gateway_config(tmp_path: Path) -> Path:
    config = tmp_path / "gateway.toml"
    config.write_text('[log]\nlevel = "info"\n')
    return config


def start_gateway(config: Path, port: int) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [str(gateway_binary()), "--config", str(config), "--sil", f"127.0.0.1:{port}"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def stop(process: subprocess.Popen[bytes]) -> None:
    process.send_signal(signal.SIGTERM)
    process.wait(timeout=20)


def test_a_closed_port_ends_at_the_duration_with_two_lines_and_exit_code_two() -> None:
    port = free_port()
    start = time.monotonic()
    proc = estop_monitor(port, "--duration", "2")
    out, err = proc.communicate(timeout=60)
    wall = time.monotonic() - start
    assert proc.returncode == 2, err
    assert out == ""
    # One line when the bus would not open, one when the monitor gave up: not one per attempt
    # (python-can's own loop printed about 15 000 lines a second here).
    assert state_lines(err) == ["not open", "error"], err
    assert "Connection refused" in err
    assert "did not open within 2.0 s" in err
    assert "Failed to connect" not in err
    assert wall < 2.0 + 15.0  # the duration, plus the interpreter's start on a loaded machine


def test_without_duration_the_open_timeout_bounds_the_wait() -> None:
    proc = estop_monitor(free_port(), "--count", "1", "--open-timeout", "0.5")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    assert "did not open within 0.5 s" in err


@pytest.mark.sil
def test_a_server_that_comes_late_and_restarts_is_opened_and_reopened(
    gateway_config: Path,
) -> None:
    port = free_port()
    proc = estop_monitor(port, "--duration", "8")
    err = Lines(proc)
    gateways = []
    try:
        err.wait_for("not open")  # the monitor is trying a closed port
        gateways.append(start_gateway(gateway_config, port))
        err.wait_for("open")
        time.sleep(2.0)  # EstopStatus heartbeats at 10 Hz
        stop(gateways[-1])  # the server goes away: the monitor reopens
        err.wait_for("not open", 2)
        gateways.append(start_gateway(gateway_config, port))
        out = finish(proc)
    finally:
        for g in gateways:
            if g.poll() is None:
                stop(g)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = err.text()
    assert proc.returncode == 0, text
    assert state_lines(text) == ["not open", "open", "lost", "not open", "open"], text
    status = [line for line in out.splitlines() if " PASSIVE " in line]
    assert len(status) >= 10, out  # heartbeats from both servers
    assert len(status) == len(out.splitlines())


@pytest.mark.sil
def test_count_and_ctrl_c_end_the_monitor_on_a_late_bus(
    gateway_config: Path,
) -> None:
    port = free_port()
    proc = estop_monitor(port, "--count", "3", "--json", "--open-timeout", "30")
    err = Lines(proc)
    gateway = None
    try:
        err.wait_for("not open")
        gateway = start_gateway(gateway_config, port)
        out = finish(proc)
        text = err.text()
        assert proc.returncode == 0, text
        assert len(out.splitlines()) == 3
        assert state_lines(text) == ["not open", "open"], text
        # Ctrl-C ends a monitor like --duration: exit 0 once it printed statuses, and python-can's
        # own warnings (a frame split across TCP reads) are not shown.
        interrupted = estop_monitor(port)
        assert interrupted.stdout is not None
        first = interrupted.stdout.readline()
        assert " PASSIVE " in first, first
        interrupted.send_signal(signal.SIGINT)
        _, err_text = interrupted.communicate(timeout=60)
        assert interrupted.returncode == 0, err_text
        assert state_lines(err_text) == ["open"], err_text
        assert "incomplete message" not in err_text
    finally:
        if gateway is not None:
            stop(gateway)


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0
        self.sleeps: list[float] = []

    def clock(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += s


def failing(reasons: Iterator[str]) -> object:
    def opener() -> object:
        raise ConnectionRefusedError(next(reasons))

    return opener


def test_the_back_off_doubles_to_its_longest_and_speaks_only_on_change() -> None:
    pytest.importorskip("can")
    fake = FakeClock()
    log = io.StringIO()
    reasons = iter(["refused"] * 6 + ["reset"] * 10)
    link = monitor.BusLink(
        failing(reasons),  # type: ignore[arg-type]
        "the bus",
        log,
        clock=fake.clock,
        sleep=fake.sleep,
    )
    assert link.open(until=20.0) is None
    first, longest = monitor.FIRST_RETRY, monitor.LONGEST_RETRY
    assert fake.sleeps[:6] == [first, 2 * first, 4 * first, 8 * first, longest, longest]
    assert max(fake.sleeps) == longest
    assert fake.now == pytest.approx(20.0)  # never sleeps past `until`
    assert link.attempts == len(fake.sleeps) + 1
    lines = log.getvalue().splitlines()
    assert len(lines) == 2  # one per reason, not one per attempt
    assert "not open (refused)" in lines[0]
    assert "not open (reset)" in lines[1]
    assert link.last_failure == "reset"


def test_ctrl_c_cuts_the_back_off_short() -> None:
    proc = estop_monitor(free_port(), "--open-timeout", "60")
    err = Lines(proc)
    err.wait_for("not open")
    start = time.monotonic()
    proc.send_signal(signal.SIGINT)
    finish(proc)
    assert time.monotonic() - start < 5.0  # not the 60 s of --open-timeout
    assert proc.returncode == 2
    assert "did not open" in err.text()
