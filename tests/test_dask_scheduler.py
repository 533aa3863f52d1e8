"""`estop monte-carlo --scheduler` against a Dask scheduler and a worker that are processes of
their own (as on a cluster: the client is not the default client of its process), on loopback:
the same campaign as one process for the same seed."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("distributed")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def wait_for_port(port: int, process: subprocess.Popen[bytes], timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert process.poll() is None, "the scheduler exited"
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.1)
    raise AssertionError(f"nothing listens on 127.0.0.1:{port} after {timeout} s")


def wait_for_registration(
    log: Path, process: subprocess.Popen[bytes], timeout: float = 60.0
) -> None:
    """Until the worker's log says it registered with the scheduler."""
    end = time.monotonic() + timeout
    while "Registered to" not in log.read_text(errors="replace"):
        assert process.poll() is None, f"the worker exited:\n{log.read_text()}"
        assert time.monotonic() < end, f"the worker did not register:\n{log.read_text()}"
        time.sleep(0.1)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """`dask scheduler` and one `dask worker` (one thread, no nanny), each its own process."""
    logs = tmp_path_factory.mktemp("dask")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "dask"]
    processes: list[subprocess.Popen[bytes]] = []
    with (logs / "scheduler.log").open("wb") as s_log, (logs / "worker.log").open("wb") as w_log:
        try:
            processes.append(
                subprocess.Popen(
                    [
                        *dask,
                        "scheduler",
                        "--host",
                        "127.0.0.1",
                        "--port",
                        str(port),
                        "--no-dashboard",
                        "--no-show",
                    ],
                    stdout=s_log,
                    stderr=subprocess.STDOUT,
                )
            )
            wait_for_port(port, processes[0])
            processes.append(
                subprocess.Popen(
                    [*dask, "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard"],
                    stdout=w_log,
                    stderr=subprocess.STDOUT,
                )
            )
            wait_for_registration(logs / "worker.log", processes[1])
            yield address
        finally:
            for p in reversed(processes):
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


def campaign(out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    argv = [sys.executable, "-m", "estop.cli", "monte-carlo", "--trials", "6", "--seed", "5"]
    argv += ["--chunk", "2", "--speed", "13.4", "--no-figures", "--out", str(out), *extra]
    return subprocess.run(argv, capture_output=True, text=True, timeout=120, check=False)


def test_a_separate_scheduler_and_worker_give_the_single_process_campaign(
    scheduler: str, tmp_path: Path
) -> None:
    remote = campaign(tmp_path / "remote", "--scheduler", scheduler, "--scheduler-timeout", "30")
    assert remote.returncode in (0, 1), remote.stderr
    assert "internal error" not in remote.stderr
    local = campaign(tmp_path / "local")
    assert local.returncode == remote.returncode, local.stderr
    # Every trial's fields, bit for bit (printed with 17 significant digits).
    trials = (tmp_path / "remote" / "trials.csv").read_text()
    assert trials == (tmp_path / "local" / "trials.csv").read_text()
    assert len(trials.splitlines()) == 7
    a = json.loads((tmp_path / "remote" / "summary.json").read_text())
    b = json.loads((tmp_path / "local" / "summary.json").read_text())
    for s in (a, b):
        del s["results"]["wall_time"]
    assert a == b
