"""Instruction counts of one plan and one control step, for the Pi Zero 2 estimate.

Runs `examples/one_plan_one_step` in its modes (see its documentation) and takes
differences: plan = `plan` − `setup`, step = (`steps N` − `measurements N`) / N, and the
model-predictive law's step (one QP solve at 50 Hz) = (`mpc_steps M` − `mpc_measurements M`) / M.

* x86-64 (the release build): valgrind's callgrind, instructions retired (Ir);
* aarch64 (the Cortex-A53 cross build, `make`'s cross toolchain): Debian's qemu-user 7.2 is
  built without TCG plugins (no `-plugin`, no libinsn.so), so the count is qemu's own trace:
  `-singlestep` makes every translation block one guest instruction and `-d nochain,exec`
  logs every block executed, so the number of trace lines is the number of guest
  instructions executed.

Writes JSON to the path given (default: stdout).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from bench.timing import write_result

ROOT = Path(__file__).resolve().parents[1]
X86 = ROOT / "target" / "release" / "examples" / "one_plan_one_step"
CROSS = ROOT / "target" / "cross" / "aarch64-unknown-linux-gnu" / "release"
AARCH64 = CROSS / "examples" / "one_plan_one_step"
STEPS = 500
MODES = (["setup"], ["plan"], ["measurements", str(STEPS)], ["steps", str(STEPS)])
#: MPC steps (20 ms apart: the first 2 s of the stop, each one solve).
MPC_STEPS = 100
MPC_MODES = (["mpc_measurements", str(MPC_STEPS)], ["mpc_steps", str(MPC_STEPS)])
SIZES = (5, 10, 30, 100)


def plan_breakdown() -> dict[str, float]:
    """Inclusive instructions of one plan's parts (callgrind, x86-64): the eq. (13) solves and
    the friction checks of the friction-aware profile."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "plan.callgrind"
        subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(X86), "plan"],
            capture_output=True,
            check=True,
        )
        text = subprocess.run(
            ["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    parts: dict[str, float] = {}
    for name, pattern in (
        ("plan_stop", "planning::stop::plan_stop"),
        ("min_jerk", "planning::min_jerk::min_jerk_with"),
        ("friction_report", "planning::friction::FrictionReport::of"),
    ):
        # Inclusive-cost lines: "1,234 (5.6%)  file:function [object]" (not the "=>" call lines).
        counts = [
            int(line.split()[0].replace(",", ""))
            for line in text.splitlines()
            if re.search(re.escape(pattern) + r"(\s|$)", line)
            and "=>" not in line
            and line.strip()[:1].isdigit()
        ]
        if counts:
            parts[name] = float(max(counts))
    return parts


def callgrind(args: list[str]) -> int:
    out = subprocess.run(
        ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", str(X86), *args],
        capture_output=True,
        text=True,
        check=True,
    )
    m = re.search(r"Collected : (\d+)", out.stderr)
    if m is None:
        raise RuntimeError(out.stderr)
    return int(m.group(1))


def qemu(args: list[str]) -> int:
    emulator = shutil.which("qemu-aarch64-static")
    if emulator is None:
        raise RuntimeError("qemu-aarch64-static is missing (make cross-deps)")
    proc = subprocess.Popen(
        [emulator, "-singlestep", "-d", "nochain,exec", str(AARCH64), *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    assert proc.stderr is not None
    count = sum(1 for line in proc.stderr if line.startswith(b"Trace "))
    if proc.wait() != 0:
        raise RuntimeError(f"qemu run failed: {args}")
    return count


def differences(counts: list[int]) -> dict[str, float]:
    setup, plan, measurements, steps = counts
    return {
        "plan": float(plan - setup),
        "step": (steps - measurements) / STEPS,
        "raw": counts,  # type: ignore[dict-item]
    }


def mpc_step(counts: list[int]) -> float:
    measurements, steps = counts
    return (steps - measurements) / MPC_STEPS


def main() -> None:
    out: dict[str, object] = {"steps": STEPS, "mpc_steps": MPC_STEPS}
    if shutil.which("valgrind") and X86.exists():
        out["x86_64_callgrind"] = differences([callgrind(m) for m in MODES])
        out["x86_64_mpc_step"] = mpc_step([callgrind(m) for m in MPC_MODES])
        out["x86_64_plan_parts"] = plan_breakdown()
        out["x86_64_min_jerk"] = {
            str(n): float(callgrind(["min_jerk", str(n)]) - callgrind(["timing", str(n)]))
            for n in SIZES
        }
    if AARCH64.exists():
        out["aarch64_qemu"] = differences([qemu(m) for m in MODES])
        out["aarch64_mpc_step"] = mpc_step([qemu(m) for m in MPC_MODES])
    write_result(out)


if __name__ == "__main__":
    main()
