"""Figures in the style of the specification paper, built on matplotlib's ``Figure`` API.

Every function returns a :class:`matplotlib.figure.Figure` and never touches ``pyplot`` state, so
figures can be made headless, in threads, and inside reports.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from estop import tails
from estop._core import (
    GRAVITY,
    Plan,
    Trajectory,
    Vehicle,
    cubic_spline,
    plan_stop,
    utilization_bound,
)
from estop.simulation import MonteCarloResult, SimResult

if TYPE_CHECKING:
    from matplotlib.axes import Axes

#: Samples per second used to draw trajectories.
SAMPLE_RATE = 200.0


def axes(ax: object = None) -> Axes:
    """A new Axes for None, else `ax` if it is a matplotlib Axes (TypeError naming `ax`)."""
    from matplotlib.axes import Axes

    if ax is None:
        return Figure(figsize=(8, 3.5), layout="constrained").add_subplot()
    if not isinstance(ax, Axes):
        raise TypeError(f"`ax`: expected a matplotlib Axes or None, got {type(ax).__name__}")
    return ax


def _title(name: str) -> str:
    """A scenario's name as the start of a title ("lane change" -> "Lane change")."""
    return name[:1].upper() + name[1:]


def _prefix(name: str | None) -> str:
    """``"<Name>: "`` before a figure's title, or nothing."""
    return f"{_title(name)}: " if name else ""


def _times(trajectory: Trajectory) -> npt.NDArray[np.float64]:
    n = max(2, int(trajectory.duration * SAMPLE_RATE) + 1)
    return np.linspace(trajectory.start_time, trajectory.end_time, n)


def min_jerk_vs_cubic(
    waypoints: npt.ArrayLike, speeds: Sequence[float], *, mu: float | tuple[float, float] = 1.0
) -> Figure:
    """Figure 5: minimum-jerk vs natural cubic spline at the same knot times.

    Top row: planned paths with the waypoints. Bottom row: lateral acceleration over time, with
    the friction limit :math:`\\mu g` for reference (of the μ planned at: ``mu_min`` for an
    interval ``(mu_min, mu)``). One column per speed.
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
        g = GRAVITY * plan.mu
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
        ax_a.plot(t, plan.friction_utilization(t), label=label)
    ax_a.axhline(1.0, color="r", lw=0.8, ls=":", label="friction limit")
    ax_v.set(ylabel="speed (m/s)", title="Planned speed")
    ax_a.set(xlabel="time (s)", ylabel=r"$|a| / \mu g$", title="Friction utilisation (eq. 20)")
    ax_v.legend(fontsize="small")
    ax_a.legend(fontsize="small")
    return fig


#: The three stop profiles, in the order the planning figures show them.
PROFILES = ("constant", "friction_aware", "optimal")


def plan_comparison(
    waypoints: npt.ArrayLike,
    speed: float,
    vehicles: Sequence[tuple[str, Vehicle]],
    *,
    mu: float = 1.0,
) -> Figure:
    """The three profiles side by side, one column per vehicle: planned speed (top) and the worse
    axle's loaded utilisation (bottom) over time, with the lowest peak any profile can reach
    (:func:`estop.utilization_bound`, dashed) and each plan's peak, steering-rate peak and verdict
    in its label.
    """
    if not vehicles:
        raise ValueError("`vehicles`: expected at least one (name, Vehicle) pair")
    fig = Figure(figsize=(5.5 * len(vehicles), 6.0), layout="constrained")
    grid = fig.subplots(2, len(vehicles), sharex="col", squeeze=False)
    for column, (name, vehicle) in enumerate(vehicles):
        ax_v, ax_u = grid[0][column], grid[1][column]
        bound, _ = utilization_bound(waypoints, speed, mu=mu, vehicle=vehicle)
        for profile in PROFILES:
            plan = plan_stop(waypoints, speed, profile=profile, mu=mu, vehicle=vehicle)
            t = _times(plan.trajectory)
            front, rear = plan.axle_utilization(t, load_transfer=True)
            label = (
                f"{profile}: {plan.peak_worse_axle_utilization:.3f}, "
                f"{plan.peak_steering_rate:.2f} rad/s, {plan.verdict}"
            )
            ax_v.plot(t, plan.trajectory.speed(t), label=profile)
            ax_u.plot(t, np.maximum(front, rear), label=label)
        ax_u.axhline(bound, color="k", lw=0.9, ls="--", label=f"bound {bound:.3f}")
        ax_u.axhline(1.0, color="r", lw=0.8, ls=":")
        ax_v.set(
            ylabel="speed (m/s)",
            title=f"{name} (brake efficiency {vehicle.brake_efficiency:g}), {speed:g} m/s",
        )
        ax_u.set(xlabel="time (s)", ylabel="worse axle, loaded")
        ax_v.legend(fontsize="small")
        ax_u.legend(fontsize="x-small", loc="upper right")
    fig.suptitle(f"Stop profiles against the bound (μ = {mu:g}; peak, steering-rate peak, verdict)")
    return fig


# --- Closed-loop figures (section 4) -------------------------------------------------------------


def _planned(plan: Plan) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    t = _times(plan.trajectory)
    return t, plan.trajectory.sample(t).position


def draw_path(ax: Axes, result: SimResult) -> None:
    """The driven path over the planned one, the waypoints and the stop (onto ``ax``)."""
    _, p = _planned(result.plan)
    ax.plot(p[:, 0], p[:, 1], "k--", lw=1.0, label="planned (minimum jerk)")
    ax.plot(result.position[:, 0], result.position[:, 1], "C0", lw=1.4, label="vehicle")
    ax.plot(*result.end, "kx", ms=8, label="path end")
    ax.plot(*result.stop_position, "C3o", ms=5, label=f"stop ({result.stop_error:.3f} m off)")
    ax.set(xlabel="x (m)", ylabel="y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize="small", loc="upper left")


def lane_change_stop(result: SimResult, *, name: str = "Single lane change") -> Figure:
    """Figure 7: the single lane change e-stop — path, speed and steering (``name``: the
    scenario's, in the title)."""
    fig = Figure(figsize=(9, 7), layout="constrained")
    top, mid, bottom = fig.subplots(3, 1, height_ratios=[1.4, 1, 1])
    draw_path(top, result)
    top.set_title(f"{_title(name)} e-stop ({result.speed_at_trigger:g} m/s, {result.profile})")
    mid.plot(result.t, result.speed, label="vehicle")
    mid.plot(result.t, result.reference_speed, "k--", lw=1.0, label="planned at closest point")
    mid.set(ylabel="speed (m/s)")
    mid.legend(fontsize="small")
    bottom.plot(result.t, np.degrees(result.steering_command), "k--", lw=1.0, label="command")
    bottom.plot(result.t, np.degrees(result.steering), label="road-wheel angle")
    bottom.set(xlabel="time (s)", ylabel="steering (deg)")
    bottom.legend(fontsize="small")
    return fig


def tracking_errors(result: SimResult, *, name: str | None = None) -> Figure:
    """Figure 8: the path-tracking error states e1, ė1, e2, ė2 over time."""
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    panels = (
        (axes[0, 0], 100 * result.lateral_error, 100 * result.e1, "$e_1$ (cm)"),
        (axes[0, 1], None, 100 * result.e1_rate, r"$\dot e_1$ (cm/s)"),
        (axes[1, 0], np.degrees(result.heading_error), np.degrees(result.e2), "$e_2$ (deg)"),
        (axes[1, 1], None, np.degrees(result.e2_rate), r"$\dot e_2$ (deg/s)"),
    )
    for ax, true, controller, label in panels:
        if true is not None:
            ax.plot(result.t, true, lw=1.4, label="true")
        ax.plot(result.t, controller, lw=0.9, alpha=0.8, label="controller (estimated)")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set(ylabel=label)
        ax.legend(fontsize="small")
    for ax in axes[1]:
        ax.set(xlabel="time (s)")
    fig.suptitle(
        f"{_prefix(name)}Tracking error states ({result.speed_at_trigger:g} m/s): peak |e1| = "
        f"{100 * result.max_lateral_error:.2f} cm"
    )
    return fig


def _circle(radius: float, n: int = 181) -> npt.NDArray[np.float64]:
    a = np.linspace(0.0, 2 * np.pi, n)
    return np.column_stack([radius * np.cos(a), radius * np.sin(a)])


def _draw_axle(ax: Axes, fx: Any, fy: Any, fz: Any, util: Any, mu: float, name: str) -> None:
    fz = np.asarray(fz)
    moving = fz > 0
    lo, hi = mu * float(fz[moving].min()), mu * float(fz[moving].max())
    ax.plot(*_circle(hi).T, color="0.6", lw=0.8, ls=":", label=rf"$\mu F_z$ max {hi / 1e3:.1f} kN")
    ax.plot(*_circle(lo).T, color="r", lw=1.2, label=rf"$\mu F_z$ min {lo / 1e3:.1f} kN")
    ax.plot(np.asarray(fy), np.asarray(fx), color="C0", lw=1.2, label="force")
    out = np.asarray(util) > 1.0
    if out.any():
        ax.plot(
            np.asarray(fy)[out],
            np.asarray(fx)[out],
            "r.",
            ms=2,
            label=f"outside ({100 * out.mean():.1f} % of samples)",
        )
    ax.set(
        xlabel="$F_y$ (N)",
        ylabel="$F_x$ (N)",
        title=f"{name} axle: peak utilisation {float(np.max(util)):.2f}",
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize="x-small", loc="lower left")


def friction_circles(result: SimResult, *, name: str | None = None) -> Figure:
    """Figures 10-11: each axle's force trajectory (F_y, F_x) and its friction circle.

    The circle's radius μF_z changes with the longitudinal load transfer; the red circle is the
    smallest (the binding one), the dotted the largest. Samples where eq. (20) exceeds 1 are
    marked.
    """
    fig = Figure(figsize=(10, 5), layout="constrained")
    left, right = fig.subplots(1, 2)
    mu = float(result.plant["mu"])
    for ax, axle, label in ((left, result.front, "Front"), (right, result.rear, "Rear")):
        _draw_axle(ax, axle.fx, axle.fy, axle.fz, axle.utilization, mu, label)
    fig.suptitle(
        f"{_prefix(name)}Tyre forces, {result.speed_at_trigger:g} m/s, "
        f"{result.profile.replace('_', '-')} profile (paper Figures 10-11)"
    )
    return fig


def velocity_profile(results: Sequence[SimResult]) -> Figure:
    """Speed over time against the plan (cf. Figure 18), marking the friction-aware split."""
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax = fig.add_subplot()
    for i, r in enumerate(results):
        color = f"C{i}"
        t, _ = _planned(r.plan)
        label = f"{r.speed_at_trigger:g} m/s {r.profile.replace('_', '-')}"
        ax.plot(t, r.plan.trajectory.speed(t), "--", color=color, lw=1.0, label=f"{label}: plan")
        ax.plot(r.t, r.speed, color=color, lw=1.5, label=f"{label}: vehicle")
        details = r.plan.friction_aware
        if details is not None and details.outcome != "constant_fallback":
            # The split is at the critical point (found on the constant plan): mark where this
            # plan passes it.
            p = r.plan.trajectory.sample(t).position
            k = int(np.argmin(np.linalg.norm(p - np.asarray(details.critical_point), axis=1)))
            ax.plot(
                t[k],
                float(r.plan.trajectory.speed([t[k]])[0]),
                "o",
                color=color,
                label=f"split at x = {details.critical_point[0]:.1f} m "
                f"({details.transition_speed:.1f} m/s)",
            )
    ax.set(xlabel="time since trigger (s)", ylabel="speed (m/s)", title="Velocity response")
    ax.legend(fontsize="small")
    return fig


def _segments(
    mc: MonteCarloResult, xkey: str, ykey: str, xscale: float = 1.0, yscale: float = 1.0
) -> list[npt.NDArray[np.float64]]:
    return [np.column_stack([tr[xkey] * xscale, tr[ykey] * yscale]) for tr in mc.traces()]


def _shown(mc: MonteCarloResult) -> str:
    """How many of the campaign's runs the traced layers show."""
    n = len(mc.traced)
    return f"{mc.trials} runs" if n == mc.trials else f"{n} of {mc.trials} runs traced"


def draw_monte_carlo_paths(ax: Axes, mc: MonteCarloResult) -> None:
    """Every trial's path (one LineCollection) over the plan (onto ``ax``)."""
    from matplotlib.collections import LineCollection

    _, p = _planned(mc.plan)
    if mc.has_traces:
        ax.add_collection(
            LineCollection(_segments(mc, "x", "y"), colors="C0", linewidths=0.5, alpha=0.15)
        )
    ax.plot(p[:, 0], p[:, 1], "k--", lw=1.0, label="planned")
    ax.plot(mc.stop_position[:, 0], mc.stop_position[:, 1], "C3.", ms=2, label="stops")
    ax.autoscale_view()
    ax.set(xlabel="x (m)", ylabel="y (m)")
    ax.legend(fontsize="small", loc="upper left")


def path_over_plan(result: SimResult | MonteCarloResult, ax: Axes | None = None) -> Axes:
    """A result's paths over its plan onto ``ax`` (None: a new Axes), which it returns: a run's
    driven path (Figure 7's top view) or every kept trace of a campaign (Figure 12)."""
    target = axes(ax)
    if isinstance(result, MonteCarloResult):
        draw_monte_carlo_paths(target, result)
    elif isinstance(result, SimResult):
        draw_path(target, result)
    else:
        raise TypeError(
            f"`result`: expected a SimResult or a MonteCarloResult, got {type(result).__name__}"
        )
    return target


def monte_carlo_paths(mc: MonteCarloResult, *, name: str | None = None) -> Figure:
    """Figure 12: the paths of every Monte Carlo trial."""
    fig = Figure(figsize=(9, 4), layout="constrained")
    ax = fig.add_subplot()
    draw_monte_carlo_paths(ax, mc)
    ax.set_title(
        f"{_prefix(name)}Monte Carlo path tracking ({_shown(mc)}, {mc.scenario.speed:g} m/s)"
    )
    return fig


def monte_carlo_lateral_errors(mc: MonteCarloResult, *, name: str | None = None) -> Figure:
    """Figure 13: every trial's lateral error over time, and the distribution of the peaks."""
    from matplotlib.collections import LineCollection

    fig = Figure(figsize=(10, 4.5), layout="constrained")
    left, right = fig.subplots(1, 2, width_ratios=[2.2, 1])
    if mc.has_traces:
        left.add_collection(
            LineCollection(
                _segments(mc, "t", "lateral_error", yscale=100.0),
                colors="C0",
                linewidths=0.5,
                alpha=0.15,
            )
        )
        left.autoscale_view()
    left.axhline(0.0, color="k", lw=0.5)
    left.set(xlabel="time (s)", ylabel="$e_1$ (cm)", title="Lateral error, every run")
    right.hist(100 * mc.max_lateral_error, bins=40, color="C0")
    worst = 100 * float(mc.max_lateral_error.max(initial=0.0))
    right.axvline(worst, color="r", lw=1.0, label=f"worst {worst:.1f} cm")
    right.axvline(10.0, color="k", ls=":", lw=1.0, label="paper's worst ≈ 10 cm")
    right.set(xlabel="peak |$e_1$| (cm)", ylabel="runs", title="Peak per run")
    right.legend(fontsize="small")
    fig.suptitle(
        f"{_prefix(name)}Monte Carlo lateral errors ({_shown(mc)}; histogram of all {mc.trials})"
    )
    return fig


def _unit_forces(trace: dict[str, npt.NDArray[np.float64]], axle: str) -> npt.NDArray[np.float64]:
    """An axle's force direction (F_y, F_x) at the length of its eq. (20) utilisation (the
    core's, in the trace): on the unit circle where the tyre reaches μF_z."""
    fx, fy = trace[f"{axle}_fx"], trace[f"{axle}_fy"]
    norm = np.hypot(fx, fy)
    u = np.where(np.isfinite(trace[f"{axle}_utilization"]), trace[f"{axle}_utilization"], 0.0)
    scale = np.divide(u, norm, out=np.zeros_like(norm), where=norm > 0)
    return np.column_stack([fy * scale, fx * scale])


def monte_carlo_tire_forces(mc: MonteCarloResult, *, name: str | None = None) -> Figure:
    """Figure 14: every trial's axle forces with its own friction circle.

    Each trial's circle is μF_z at its own (drawn) static load: grey for the front axle's
    m g b / L, and the forces of the run in blue. The right panels show the same forces scaled by
    each sample's μF_z (instantaneous load, with load transfer), so eq. (20) is the unit circle.
    """
    from matplotlib.collections import LineCollection

    fig = Figure(figsize=(11, 9), layout="constrained")
    axes_ = fig.subplots(2, 2)
    params = mc.parameters
    for row, axle in enumerate(("front", "rear")):
        raw_ax, unit_ax = axes_[row]
        radii = params["mu"] * getattr(mc, f"{axle}_static_load")
        circles = [_circle(float(r), 73) for r in radii]
        raw_ax.add_collection(LineCollection(circles, colors="0.5", linewidths=0.4, alpha=0.25))
        worst = mc.max_front_utilization if axle == "front" else mc.max_rear_utilization
        if mc.has_traces:
            raw_ax.add_collection(
                LineCollection(
                    _segments(mc, f"{axle}_fy", f"{axle}_fx"),
                    colors="C0",
                    linewidths=0.4,
                    alpha=0.2,
                )
            )
            unit = [_unit_forces(tr, axle) for tr in mc.traces()]
            unit_ax.add_collection(LineCollection(unit, colors="C0", linewidths=0.4, alpha=0.2))
        unit_ax.plot(*_circle(1.0).T, "r", lw=1.2, label="eq. (20) = 1")
        raw_ax.autoscale_view()
        raw_ax.set(
            xlabel="$F_y$ (N)",
            ylabel="$F_x$ (N)",
            title=f"{axle.title()} forces and each run's static friction circle",
        )
        unit_ax.set(
            xlabel=r"$F_y / \mu F_z$",
            ylabel=r"$F_x / \mu F_z$",
            title=f"{axle.title()}: worst utilisation {float(worst.max(initial=0.0)):.2f}, "
            f"{int(np.count_nonzero(worst > 1))} runs outside",
        )
        unit_ax.set_xlim(-1.15, 1.15)
        unit_ax.set_ylim(-1.15, 1.15)
        unit_ax.set_aspect("equal", adjustable="box")
        raw_ax.set_aspect("equal", adjustable="datalim")
        unit_ax.legend(fontsize="small", loc="lower left")
    fig.suptitle(f"{_prefix(name)}Monte Carlo tyre forces ({_shown(mc)}, paper Figure 14)")
    return fig


def exceedance(
    campaigns: Sequence[tuple[str, MonteCarloResult]],
    metric: str = "max_lateral_error",
    *,
    limit: float | None = None,
    scale: float = 100.0,
    unit: str = "cm",
) -> Figure:
    """The exceedance curve P(metric ≥ x) of each labelled campaign on a logarithmic axis,
    down to 1/n, with each campaign's worst trial marked, and ``limit`` (the path tolerance
    beyond which a trial has failed; not the verdict's limit).

    ``scale`` and ``unit`` convert the metric for the axis (default: peak |e1| in cm).
    """
    fig = Figure(figsize=(9, 5), layout="constrained")
    ax = fig.add_subplot()
    for i, (label, mc) in enumerate(campaigns):
        x, p = tails.exceedance(getattr(mc, metric))
        ax.step(scale * x, p, where="post", color=f"C{i}", label=f"{label} ({mc.trials} runs)")
        ax.plot(scale * x[-1], p[-1], "o", color=f"C{i}", ms=4)
    if limit is not None:
        ax.axvline(
            scale * limit,
            color="r",
            ls=":",
            lw=1.2,
            label=f"failed beyond {scale * limit:g} {unit} (the path tolerance)",
        )
    ax.set_yscale("log")
    ax.set(
        xlabel=f"{metric} ({unit})",
        ylabel="P(value ≥ x)",
        title="Exceedance: the probability that a stop does at least this badly",
    )
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize="small")
    return fig


def actuator_comparison(results: Sequence[tuple[str, SimResult]]) -> Figure:
    """Lateral error and steering of the same stop with different actuators (labelled runs)."""
    fig = Figure(figsize=(9, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    for i, (label, r) in enumerate(results):
        color = f"C{i}"
        top.plot(r.t, 100 * r.lateral_error, color=color, label=label)
        bottom.plot(r.t, np.degrees(r.steering), color=color, label=f"{label}: road wheels")
        bottom.plot(
            r.t,
            np.degrees(r.steering_command),
            "--",
            color=color,
            lw=0.8,
            label=f"{label}: command",
        )
    top.axhline(0.0, color="k", lw=0.5)
    top.set(ylabel="$e_1$ (cm)", title="Effect of the steering actuator's bandwidth")
    bottom.set(xlabel="time (s)", ylabel="steering (deg)")
    top.legend(fontsize="small")
    bottom.legend(fontsize="small", ncol=2)
    return fig
