"""Running the real gateway binary in `--sil` mode on a free loopback port."""

from __future__ import annotations

import re
import signal
import subprocess
import threading
import time
from pathlib import Path
from types import TracebackType


class Gateway:
    """`estop-gateway --sil 127.0.0.1:0 --config FILE`; the port is read from its log."""

    def __init__(self, command: list[str], config: Path, timeout: float = 60.0) -> None:
        self.process = subprocess.Popen(
            [*command, "--config", str(config), "--sil", "127.0.0.1:0"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.log: list[str] = []
        self._ready = threading.Event()
        self.port = 0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if not self._ready.wait(timeout):
            self.close()
            raise RuntimeError("gateway did not start:\n" + "\n".join(self.log))

    def _read(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.log.append(line.rstrip("\n"))
            m = re.search(r"event=listening .*addr=127\.0\.0\.1:(\d+)", line)
            if m:
                self.port = int(m.group(1))
                self._ready.set()

    def events(self, name: str) -> list[str]:
        return [line for line in self.log if f" event={name}" in line]

    def close(self) -> int:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=20)
        self._reader.join(timeout=5)
        if self.process.stderr is not None:
            self.process.stderr.close()
        return int(self.process.returncode)

    def __enter__(self) -> Gateway:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def wait_for(predicate: object, timeout: float, interval: float = 0.01) -> bool:
    """Polls `predicate()` until it is true or `timeout` s pass."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if callable(predicate) and predicate():
            return True
        time.sleep(interval)
    return bool(callable(predicate) and predicate())
