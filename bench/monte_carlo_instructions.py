"""Instructions per control step of a Monte Carlo campaign, on both plants (callgrind, x86-64):
deterministic, so comparable between runs on a loaded machine where wall times are not.

Runs `examples/monte_carlo_timing TRIALS 1 PLANT 15` under callgrind and divides the inclusive
count of `MonteCarlo::trial` (sensors, controller, plant, summary, per-trial set-up) by the
campaign's control steps. Writes JSON to the path given (default: stdout).
"""

from __future__ import annotations

import re
import subprocess
import tempfile
from pathlib import Path

from bench.timing import write_result

ROOT = Path(__file__).resolve().parents[1]
BINARY = ROOT / "target" / "release" / "examples" / "monte_carlo_timing"
TRIALS = 10


def per_step(plant: str) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "mc.callgrind"
        run = subprocess.run(
            [
                "valgrind",
                "--tool=callgrind",
                f"--callgrind-out-file={out}",
                str(BINARY),
                str(TRIALS),
                "1",
                plant,
                "15",
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        text = subprocess.run(
            ["callgrind_annotate", "--inclusive=yes", str(out)],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    steps = re.search(r"(\d+) steps, hash", run.stdout)
    counts = [
        int(line.split()[0].replace(",", ""))
        for line in text.splitlines()
        if re.search(r"MonteCarlo::trial \[", line) and line.strip()[:1].isdigit()
    ]
    if steps is None or not counts:
        raise RuntimeError(run.stdout + run.stderr)
    n = int(steps.group(1))
    return {"instructions": float(max(counts)), "steps": float(n), "per_step": max(counts) / n}


def main() -> None:
    write_result({plant: per_step(plant) for plant in ("paper", "realistic")})


if __name__ == "__main__":
    main()
