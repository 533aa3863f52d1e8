"""The ``estop`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from estop import figures, scenarios
from estop._core import EstopError, plan_stop

#: The paper's speeds: the live test (30 mph), the simulation, and the high-speed case.
PAPER_SPEEDS = (13.4, 15.0, 20.0)


def _plan_summary(speeds: Sequence[float], mu: float) -> list[dict[str, object]]:
    waypoints = scenarios.lane_change()
    rows: list[dict[str, object]] = []
    for speed in speeds:
        for profile in ("constant", "friction_aware"):
            plan = plan_stop(waypoints, speed, profile=profile, mu=mu)
            details = plan.friction_aware
            rows.append(
                {
                    "speed": speed,
                    "profile": profile,
                    "outcome": details.outcome if details else None,
                    "peak_lateral_acceleration": plan.peak_lateral_acceleration,
                    "peak_acceleration": plan.peak_acceleration,
                    "peak_friction_utilization": plan.peak_friction_utilization,
                    "peak_front_utilization": plan.peak_front_utilization,
                    "peak_rear_utilization": plan.peak_rear_utilization,
                    "exceeds_friction": plan.exceeds_friction,
                    "duration": plan.trajectory.duration,
                    "transition_speed": details.transition_speed if details else None,
                }
            )
    return rows


def _format_summary(rows: list[dict[str, object]], mu: float) -> str:
    lines = [
        f"Planned e-stop on the paper's 4 m single lane change (mu = {mu:g})",
        "",
        f"{'speed':>6} {'profile':<15} {'outcome':<10} {'peak a_lat':>10} {'peak |a|':>9} "
        f"{'|a|/mu g':>9} {'front':>6} {'rear':>6}  inside?",
    ]
    for r in rows:
        lines.append(
            f"{r['speed']:>6} {r['profile']!s:<15} {r['outcome'] or '-'!s:<10} "
            f"{r['peak_lateral_acceleration']:>10.3f} {r['peak_acceleration']:>9.3f} "
            f"{r['peak_friction_utilization']:>9.3f} {r['peak_front_utilization']:>6.3f} "
            f"{r['peak_rear_utilization']:>6.3f}  {'no' if r['exceeds_friction'] else 'yes'}"
        )
    lines.append("")
    lines.append("Accelerations in m/s^2; front/rear: per-axle utilisation with static loads.")
    return "\n".join(lines) + "\n"


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan the canonical lane change and write Figure 5, speed profiles and a summary."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    speeds = tuple(args.speeds)
    waypoints = scenarios.lane_change()
    figures.min_jerk_vs_cubic(waypoints, speeds, mu=args.mu).savefig(
        out / "fig5_min_jerk_vs_cubic.png", dpi=110
    )
    plans = [
        plan_stop(waypoints, s, profile=p, mu=args.mu)
        for s in speeds
        for p in ("constant", "friction_aware")
    ]
    figures.speed_profiles(plans).savefig(out / "speed_profiles.png", dpi=110)
    rows = _plan_summary(speeds, args.mu)
    (out / "summary.json").write_text(json.dumps(rows, indent=2) + "\n")
    text = _format_summary(rows, args.mu)
    (out / "summary.txt").write_text(text)
    sys.stdout.write(text)
    sys.stdout.write(f"\nwrote {out}/fig5_min_jerk_vs_cubic.png, speed_profiles.png, summary.*\n")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``estop`` command."""
    parser = argparse.ArgumentParser(
        prog="estop", description="Plan, simulate and verify an intelligent emergency stop."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="plan the canonical lane change, write figures and a summary")
    p.add_argument("--speeds", type=float, nargs="+", default=list(PAPER_SPEEDS))
    p.add_argument("--mu", type=float, default=scenarios.DRY_ASPHALT_MU)
    p.add_argument("--out", default="out/plan")
    p.set_defaults(func=cmd_plan)
    d = sub.add_parser("demo", help="the main job: plan the paper's e-stop lane change")
    d.add_argument("--out", default="out/demo")
    d.set_defaults(func=cmd_plan, speeds=list(PAPER_SPEEDS), mu=scenarios.DRY_ASPHALT_MU)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``estop`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
    except EstopError as e:
        print(f"estop: error: {e}", file=sys.stderr)
        return 2
    return code


if __name__ == "__main__":
    sys.exit(main())
