"""One stop that replans for the road: speed, the worse axle's utilisation and the friction
interval over time, planned once and with replanning (the figure of RELIABILITY.md's
"Replanning for the road").

    cargo run --release -p estop-core --example friction_replan trace out/evidence/fr.csv 0.4 13.4
    python -m bench.friction_example out/evidence/fr.csv out/evidence/friction_replan.png 0.4
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("csv", type=Path)
    parser.add_argument("png", type=Path)
    parser.add_argument("mu", type=float, help="the road's true μ")
    args = parser.parse_args()
    data = np.genfromtxt(args.csv, delimiter=",", names=True)
    fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    for replan, style, label in ((0, "-", "planned once"), (1, "--", "replanning for the road")):
        d = data[data["replan"] == replan]
        axes[0].plot(d["t"], d["vx"], style, label=label)
        axes[1].plot(d["t"], d["utilization"], style, label=label)
        if replan == 0:
            axes[2].plot(d["t"], d["mu_lower"], "-", color="C2", label="lower bound")
            axes[2].plot(d["t"], d["mu_upper"], "-", color="C3", label="upper bound")
    axes[2].axhline(args.mu, color="k", lw=0.8, ls=":", label=f"true μ = {args.mu:g}")
    axes[0].set_ylabel("speed (m/s)")
    axes[1].set_ylabel("worse axle's utilisation")
    axes[1].axhline(1.0, color="k", lw=0.8, ls=":")
    axes[2].set_ylabel("μ interval")
    axes[2].set_xlabel("time since the trigger (s)")
    axes[2].set_ylim(0.0, 1.2)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle("A stop on a road of unknown friction: what the estimate learns, and a replan")
    fig.tight_layout()
    args.png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png, dpi=110)


if __name__ == "__main__":
    main()
