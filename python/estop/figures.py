"""Figures in the style of the specification paper, built on matplotlib's ``Figure`` API.

Every function returns a :class:`matplotlib.figure.Figure` and never touches ``pyplot`` state, so
figures can be made headless, in threads, and inside reports.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from estop._core import Plan, Trajectory, cubic_spline, plan_stop

#: Samples per second used to draw trajectories.
SAMPLE_RATE = 200.0


def _times(trajectory: Trajectory) -> npt.NDArray[np.float64]:
    n = max(2, int(trajectory.duration * SAMPLE_RATE) + 1)
    return np.linspace(trajectory.start_time, trajectory.end_time, n)


def min_jerk_vs_cubic(
    waypoints: npt.ArrayLike, speeds: Sequence[float], *, mu: float = 1.0
) -> Figure:
    """Figure 5: minimum-jerk vs natural cubic spline at the same knot times.

    Top row: planned paths with the waypoints. Bottom row: lateral acceleration over time, with
    the friction limit :math:`\\mu g` for reference. One column per speed.
    """
    w = np.asarray(waypoints, dtype=float)
    fig = Figure(figsize=(4.2 * len(speeds), 6.4), layout="constrained")
    axes = fig.subplots(2, len(speeds), squeeze=False)
    for col, speed in enumerate(speeds):
        plan = plan_stop(w, speed, mu=mu)
        spline = cubic_spline(w, plan.knot_times)
        top, bottom = axes[0, col], axes[1, col]
        for trajectory, label, style in (
            (plan.trajectory, "minimum jerk", "-"),
            (spline, "cubic spline", "--"),
        ):
            t = _times(trajectory)
            p = trajectory.sample(t).position
            top.plot(p[:, 0], p[:, 1], style, label=label)
            bottom.plot(t, trajectory.lateral_acceleration(t), style, label=label)
        top.plot(w[:, 0], w[:, 1], "k.", label="waypoints")
        top.set(title=f"{speed:g} m/s", xlabel="x (m)", ylabel="y (m)")
        g = 9.80665 * mu
        bottom.axhline(g, color="r", lw=0.8, ls=":", label=r"$\mu g$")
        bottom.axhline(-g, color="r", lw=0.8, ls=":")
        bottom.set(xlabel="time (s)", ylabel="lateral acceleration (m/s²)")
        top.legend(fontsize="small")
        bottom.legend(fontsize="small")
    fig.suptitle("Minimum jerk vs cubic spline (paper Figure 5)")
    return fig


def speed_profiles(plans: Sequence[Plan]) -> Figure:
    """Planned speed and acceleration magnitude over time for several plans (cf. Figure 18)."""
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax_v, ax_a = fig.subplots(2, 1, sharex=True)
    for plan in plans:
        t = _times(plan.trajectory)
        label = f"{plan.speed:g} m/s {plan.profile}"
        ax_v.plot(t, plan.trajectory.speed(t), label=label)
        acc = np.linalg.norm(plan.trajectory.sample(t).acceleration, axis=1)
        ax_a.plot(t, acc / (9.80665 * plan.mu), label=label)
    ax_a.axhline(1.0, color="r", lw=0.8, ls=":", label="friction limit")
    ax_v.set(ylabel="speed (m/s)", title="Planned speed")
    ax_a.set(xlabel="time (s)", ylabel=r"$|a| / \mu g$", title="Friction utilisation (eq. 20)")
    ax_v.legend(fontsize="small")
    ax_a.legend(fontsize="small")
    return fig
