"""Locating (and if needed building) the gateway binaries the tests run."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: The DBC of every frame (package data of estop; the one copy in the repository).
DBC = ROOT / "python" / "estop" / "estop.dbc"


def gateway_binary() -> Path:
    """The x86-64 binary: `$ESTOP_GATEWAY` (`make test`: its optimised-test build), else the
    release build in target/release (built if missing)."""
    env = os.environ.get("ESTOP_GATEWAY")
    if env:
        return Path(env)
    path = ROOT / "target" / "release" / "estop-gateway"
    if not path.exists():
        subprocess.run(
            ["cargo", "build", "--release", "--locked", "-p", "estop-gateway"],
            cwd=ROOT,
            check=True,
        )
    return path


def aarch64_binary() -> Path | None:
    """The aarch64 release binary (`make gateway-aarch64`) if it exists."""
    env = os.environ.get("ESTOP_GATEWAY_AARCH64")
    path = (
        Path(env)
        if env
        else ROOT / "target" / "cross" / "aarch64-unknown-linux-gnu" / "release" / "estop-gateway"
    )
    return path if path.exists() else None


def qemu() -> str | None:
    """qemu-aarch64-static, if installed."""
    return shutil.which("qemu-aarch64-static")


def aarch64_command() -> list[str] | None:
    """The command prefix that runs the aarch64 binary under qemu, or None."""
    binary, emulator = aarch64_binary(), qemu()
    if binary is None or emulator is None:
        return None
    # The arm64 multiarch glibc (libc6:arm64); see .cargo/config.toml for why not `-L`.
    return [emulator, str(binary)]
