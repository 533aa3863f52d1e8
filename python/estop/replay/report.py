"""The replay's files: the timeline (one row per control tick; CSV, MF4 or MCAP), the figures
and the HTML report."""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from estop import timeseries, verdicts
from estop.replay.drive import Trace
from estop.replay.metrics import (
    WITHOUT_JOURNAL,
    Match,
    compare,
    distance_to_polyline,
    followed_plan,
    judge,
    measure,
)

#: The timeline's columns and their units ("" for a name, a flag or a state).
TIMELINE_UNITS = {
    "t_s": "s",
    "state": "",
    "cause": "",
    "plan_source": "",
    "armed": "",
    "speed_mps": "m/s",
    "plan_speed_mps": "m/s",
    "brake_cmd_nm": "N·m",
    "throttle_cmd": "1",
    "steering_cmd_deg": "deg",
    "steering_report_deg": "deg",
    "x_m": "m",
    "y_m": "m",
    "heading_rad": "rad",
}


def _plan_speed(result: Trace, times: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """The speed of the plan being followed at each time (NaN outside a followed plan)."""
    out = np.full(len(times), np.nan)
    triggered = result.event_time("triggered")
    _, plan = followed_plan(result)
    if triggered is None or plan is None:
        return out
    segments: list[tuple[float, npt.NDArray[np.float64]]] = [(triggered, plan)]
    for t, n, f in result.events:
        if n == "replanned" and int(f["id"]) in result.plans:
            segments.append((t, result.plans[int(f["id"])]))
    for k, (start, p) in enumerate(segments):
        stop = segments[k + 1][0] if k + 1 < len(segments) else math.inf
        sel = (times >= start) & (times < stop) & (times <= p[-1, 0])
        out[sel] = np.interp(times[sel], p[:, 0], p[:, 3])
    return out


def timeline(result: Trace) -> dict[str, npt.NDArray[Any]]:
    """The timeline: one row per control tick, as named columns (:data:`TIMELINE_UNITS`)."""
    times = np.array([r["t_s"] for r in result.rows], dtype=float)
    planned = _plan_speed(result, times) if len(times) else np.zeros(0)
    out: dict[str, npt.NDArray[Any]] = {}
    for c in TIMELINE_UNITS:
        if c == "plan_speed_mps":
            out[c] = planned
        else:
            out[c] = np.array([r[c] for r in result.rows])
    return out


def write_timeline(result: Trace, path: Path, fmt: str = "csv") -> Path:
    """The timeline as ``path`` (CSV, units in the column names; or MF4/MCAP through
    :mod:`estop.timeseries`, timed from the log's own clock)."""
    columns = timeline(result)
    if fmt != "csv":
        origin = datetime.fromtimestamp(result.recording.origin_us / 1e6, UTC)
        return timeseries.write(
            path,
            columns,
            TIMELINE_UNITS,
            fmt=fmt,
            time="t_s",
            start=origin,
            comment=f"replay of {result.recording.path.name}",
        )
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(columns))
        for row in zip(*columns.values(), strict=True):
            w.writerow(
                [
                    ""
                    if isinstance(v, float) and not math.isfinite(v)
                    else (f"{v:.6f}" if isinstance(v, float) else v)
                    for v in (x.item() for x in row)
                ]
            )
    return path


def _events_table(result: Trace) -> Iterable[list[str]]:
    for t, n, f in result.events:
        if n in ("path_received", "plan_ready"):
            continue
        yield [f"{t:.6f}", n, ", ".join(f"{k}={v}" for k, v in f.items())]


# --- Report --------------------------------------------------------------------------------------

_STATES = {"passive": 0, "active": 1, "stopped": 2}


def _series(result: Trace, key: str) -> npt.NDArray[np.float64]:
    return np.array([float(r[key]) for r in result.rows], dtype=float)


def _mark(ax: Any, result: Trace) -> None:
    for name, colour in (("triggered", "tab:red"), ("stopped", "tab:green")):
        t = result.event_time(name)
        if t is not None:
            ax.axvline(t, color=colour, lw=0.8, ls="--", label=name)


def _figures(result: Trace, name: str) -> list[tuple[str, Any]]:
    """The report's figures: path vs SafePath, speed vs plan, steering, brake, states."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    t = _series(result, "t_s")
    out: list[tuple[str, Any]] = []
    triggered = result.event_time("triggered")
    stopped = result.event_time("stopped")

    fig = Figure(figsize=(10, 4.2), layout="constrained")
    ax = fig.add_subplot()
    x, y = _series(result, "x_m"), _series(result, "y_m")
    ax.plot(x, y, color="0.6", lw=1, label="pose (whole log)")
    if triggered is not None:
        end = stopped if stopped is not None else math.inf
        sel = (t >= triggered) & (t <= end)
        ax.plot(x[sel], y[sel], color="tab:blue", lw=2, label="pose during the stop")
    _, plan = followed_plan(result)
    if plan is not None:
        ax.plot(plan[:, 1], plan[:, 2], color="tab:orange", lw=1.2, ls="--", label="planned stop")
    if result.safe_paths:
        sp = result.safe_paths[-1]
        ax.plot(sp[:, 0], sp[:, 1], "o", ms=3, color="tab:purple", label="SafePath points (last)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{name}: path vs SafePath")
    ax.legend(loc="best", fontsize=8)
    out.append(("Path of the vehicle (INS pose) against the SafePath and the planned stop", fig))
    if plan is not None and triggered is not None:
        end = stopped if stopped is not None else math.inf
        sel = (t >= triggered) & (t <= end) & np.isfinite(x) & np.isfinite(y)
        fig = Figure(figsize=(10, 2.8), layout="constrained")
        ax = fig.add_subplot()
        deviation = distance_to_polyline(np.column_stack((x[sel], y[sel])), plan[:, 1:3])
        ax.plot(t[sel], 100 * deviation, color="tab:blue")
        ax.set_xlabel("supervisor time (s)")
        ax.set_ylabel("distance (cm)")
        ax.set_title(f"{name}: distance of the pose to the planned path during the stop")
        out.append(
            (
                "Distance of the INS pose (1 cm resolution) to the planned path, trigger to "
                "standstill: its peak is max_lateral_error",
                fig,
            )
        )

    fig = Figure(figsize=(10, 3.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(t, _series(result, "speed_mps"), label="measured speed")
    ax.plot(t, _plan_speed(result, t), ls="--", label="planned speed")
    _mark(ax, result)
    ax.set_xlabel("supervisor time (s)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title(f"{name}: speed vs plan")
    ax.legend(loc="best", fontsize=8)
    out.append(("Measured speed (wheel speeds) and the speed of the plan followed", fig))

    fig = Figure(figsize=(10, 3.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(t, _series(result, "steering_cmd_deg"), label="SteeringCmd to the vehicle")
    ax.plot(t, _series(result, "steering_report_deg"), ls="--", label="SteeringReport")
    _mark(ax, result)
    ax.set_xlabel("supervisor time (s)")
    ax.set_ylabel("steering-wheel angle (deg)")
    ax.set_title(f"{name}: steering")
    ax.legend(loc="upper right", fontsize=8)
    out.append(
        ("Steering-wheel angle commanded (forwarded or the gateway's own) and reported", fig)
    )

    fig = Figure(figsize=(10, 3.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(t, _series(result, "brake_cmd_nm"), color="tab:red", label="BrakeCmd torque")
    ax.set_ylabel("brake torque (N·m)")
    ax.set_ylim(bottom=0.0)
    twin = ax.twinx()
    twin.plot(t, _series(result, "throttle_cmd"), color="tab:gray", lw=0.8, label="ThrottleCmd")
    twin.set_ylabel("throttle (0-1)")
    twin.set_ylim(bottom=0.0)
    _mark(ax, result)
    ax.set_xlabel("supervisor time (s)")
    ax.set_title(f"{name}: brake and throttle commands")
    handles = ax.get_legend_handles_labels()
    extra = twin.get_legend_handles_labels()
    ax.legend(handles[0] + extra[0], handles[1] + extra[1], loc="center left", fontsize=8)
    out.append(("Brake torque and throttle sent to the vehicle bus", fig))

    fig = Figure(figsize=(10, 2.6), layout="constrained")
    ax = fig.add_subplot()
    state = np.array([_STATES.get(str(r["state"]), -1) for r in result.rows])
    ax.step(t, state, where="post", label="state")
    ax.step(t, _series(result, "armed") * 0.5, where="post", ls=":", label="armed (0.5)")
    ax.set_yticks([0, 1, 2], ["PASSIVE", "ACTIVE", "STOPPED"])
    _mark(ax, result)
    ax.set_xlabel("supervisor time (s)")
    ax.set_title(f"{name}: supervisor state")
    ax.legend(loc="upper left", fontsize=8)
    out.append(("State of the supervisor at every control tick", fig))
    return out


def _report_html(
    result: Trace,
    measured: Mapping[str, Any],
    match: Match,
    judged: verdicts.Verdict,
    *,
    command: str = "",
) -> str:
    """report.html: the summary, the verdict, the match and the figures."""
    from estop.report import Section, render

    rec = result.recording
    name = rec.path.name

    def fmt(key: str, unit: str, scale: float = 1.0) -> str:
        v = measured.get(key)
        if v is None:
            return "—  (" + str(measured["reasons"].get(key, "not measured")) + ")"
        return f"{scale * v:.3f} {unit}" if isinstance(v, float) else str(v)

    summary = Section(
        "Summary",
        text=(
            f"{len(rec.received)} frames received and {len(rec.sent)} sent in {rec.path} "
            f"({rec.format}); "
            + (
                "replayed with the run's journal: every call at its recorded microsecond."
                if rec.journal is not None
                else "no journal: the supervisor was ticked at its deadlines and each plan "
                "delivered at once, so commands may differ from the run's in their last bits. "
                "This replay cannot prove " + "; nor ".join(WITHOUT_JOURNAL) + "."
            )
        ),
        columns=["quantity", "value"],
        cells=[
            ["armed at", fmt("armed_at", "s")],
            ["triggered at", fmt("triggered_at", "s")],
            ["cause", fmt("cause", "")],
            ["stop", fmt("plan_source", "")],
            ["reaction_time", fmt("reaction_time", "ms", 1e3)],
            ["command_gap", fmt("command_gap", "ms", 1e3)],
            ["max_lateral_error", fmt("max_lateral_error", "m")],
            ["stop_error", fmt("stop_error", "m")],
            ["stopped at", fmt("stopped_at", "s")],
            ["Autoware MRM state", fmt("mrm_state", "")],
            ["replans", fmt("replans", "")],
        ],
    )
    checks = Section(
        "Verdict",
        columns=["result", "check"],
        cells=[
            [line.split("  ", 1)[0], line.split("  ", 1)[-1]]
            for line in (c.line() for c in judged.checks)
        ]
        + [["NOTE", f.text] for f in judged.findings],
    )
    fd = match.first_difference
    comparison = Section(
        "Frame-for-frame comparison with the log",
        text=match.line()
        + (
            f" First difference at output {fd['index']}: the log has {fd['logged']}, the "
            f"replay {fd['replayed']}."
            if fd
            else ""
        ),
    )
    problems = Section("Problems", text="\n\n".join(result.problems)) if result.problems else None
    events = Section(
        "Events", columns=["t (s)", "event", "fields"], cells=list(_events_table(result))
    )
    figs = Section("Figures", figures=_figures(result, name))
    sections = [summary, checks, comparison, *([problems] if problems else []), figs, events]
    return render(f"Replay of {name}", sections, command=command)


def write(
    result: Trace,
    out: Path,
    limits: Mapping[str, float],
    *,
    command: str = "",
    fmt: str = "csv",
) -> tuple[dict[str, Any], verdicts.Verdict]:
    """Writes out/summary.json, out/timeline.<fmt> and out/report.html; returns the summary
    and the verdict."""
    match = compare(result)
    measured = measure(result)
    judged = judge(measured, match, limits, exact=result.exact)
    reasons = dict(measured.pop("reasons"))
    summary = {
        **measured,
        "log": str(result.recording.path),
        "log_format": result.recording.format,
        "journal": result.exact,
        "cannot_prove": [] if result.exact else list(WITHOUT_JOURNAL),
        "match": match.as_dict(),
        "problems": result.problems,
        "limits": dict(limits),
        "verdict": judged.as_dict(),
    }
    # Written as null with its reason under "null_reasons" (estop.verdicts.strict_json).
    unmeasured = {k: math.nan for k in reasons if summary.get(k) is None}
    (out / "summary.json").write_text(verdicts.strict_json({**summary, **unmeasured}, reasons))
    write_timeline(result, out / f"timeline.{fmt}", fmt)
    page = _report_html(result, {**measured, "reasons": reasons}, match, judged, command=command)
    (out / "report.html").write_text(page, encoding="utf-8")
    return {**summary, "reasons": reasons}, judged


__all__ = ["TIMELINE_UNITS", "timeline", "write", "write_timeline"]
