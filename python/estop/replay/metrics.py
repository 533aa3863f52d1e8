"""What a replay measured: the frame-for-frame match with the log's output, the stop's
measurements (summary.json) and its verdict against the limits."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from estop import can as codec
from estop import verdicts
from estop.replay.drive import Trace

#: The limits a replayed stop is judged by (utilisation is not measurable from a CAN log).
REPLAY_LIMITS = (
    verdicts.LATERAL_ERROR,
    verdicts.STOP_ERROR,
    verdicts.REACTION_TIME,
    verdicts.COMMAND_GAP,
)

#: The DBW commands (BrakeCmd, ThrottleCmd, SteeringCmd) whose silence and takeover are timed.
DBW_COMMANDS = tuple(codec.frame_id(n) for n in ("BrakeCmd", "ThrottleCmd", "SteeringCmd"))

#: What a replay without the gateway's journal cannot prove (summary.json's ``cannot_prove``).
WITHOUT_JOURNAL = (
    "that the gateway sent these commands bit for bit: the run's tick times and plan "
    "arrivals are not in the log, so the replay ticks at the deadlines and delivers each plan "
    "at once",
    "the run's reaction time and command gap: they are measured from ideal ticks, not from "
    "when the gateway's loop woke",
    "that the log's timestamps are the gateway's clock: another logger's clock may be offset "
    "or drift from it",
)


@dataclass(frozen=True)
class Match:
    """The replayed output frames against the log's."""

    compared: int
    logged: int
    replayed: int
    identical: bool
    same_times: bool
    first_difference: dict[str, Any] | None

    def as_dict(self) -> dict[str, Any]:
        return {
            "logged_frames_out": self.logged,
            "replayed_frames_out": self.replayed,
            "compared": self.compared,
            "identical": self.identical,
            "same_times": self.same_times,
            "first_difference": self.first_difference,
        }

    def line(self) -> str:
        if self.logged == 0:
            return "the log holds no output frames of the gateway: nothing to compare"
        if self.identical:
            timing = "at the same microsecond" if self.same_times else "(times differ)"
            return f"all {self.logged} output frames identical to the log's, {timing}"
        fd = self.first_difference or {}
        return (
            f"output frame {fd.get('index')} differs: log {fd.get('logged')}, "
            f"replay {fd.get('replayed')}"
        )


def compare(result: Trace) -> Match:
    """Frame by frame, in order: the log's sent frames against the replay's outputs."""
    logged = result.recording.sent
    origin = result.recording.origin_us
    replayed = result.outputs
    n = min(len(logged), len(replayed))
    first: dict[str, Any] | None = None
    same_times = True
    for i in range(n):
        a, b = logged[i], replayed[i].frame
        if a.key() != b.key():
            first = {
                "index": i,
                "t_s": (a.t_us - origin) / 1e6,
                "logged": a.text(),
                "replayed": b.text(),
                "replayed_t_s": b.t_us / 1e6,
            }
            break
        if a.t_us - origin != b.t_us:
            same_times = False
    if first is None and len(logged) != len(replayed) and logged:
        i = n
        first = {
            "index": i,
            "t_s": None,
            "logged": logged[i].text() if i < len(logged) else "(end of log)",
            "replayed": replayed[i].frame.text() if i < len(replayed) else "(end of replay)",
            "replayed_t_s": None,
        }
    identical = bool(logged) and first is None
    return Match(n, len(logged), len(replayed), identical, same_times and identical, first)


def distance_to_polyline(
    points: npt.NDArray[np.float64], line: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Distance of each point (n, 2) to the polyline (m, 2), m. The first segment goes on
    behind the polyline's start, along its heading: a plan starts where the car will be when
    it takes effect (its start time is the plan's), so the car reaches its start along that
    line, and a pose short of the start is as far from the path as it is to the side of it."""
    a, b = line[:-1], line[1:]
    ab = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    low = np.zeros(len(a))
    low[:1] = -np.inf
    out = np.empty(len(points))
    for k, p in enumerate(points):
        s = np.clip(np.einsum("ij,ij->i", p - a, ab) / length2, low, 1.0)
        closest = a + s[:, None] * ab
        out[k] = float(np.min(np.hypot(*(p - closest).T)))
    return out


def followed_plan(result: Trace) -> tuple[int | None, npt.NDArray[np.float64] | None]:
    """The plan the stop followed: the last plan ready before the trigger (None for a
    fallback stop)."""
    triggered = result.event_time("triggered")
    fields = result.event("triggered") or {}
    if triggered is None or fields.get("source") != "safe_path":
        return None, None
    ready = [int(f["id"]) for t, n, f in result.events if n == "plan_ready" and t <= triggered]
    for ident in reversed(ready):
        if ident in result.plans:
            return ident, result.plans[ident]
    return None, None


def mrm_state(result: Trace, reaction_time: float | None) -> str:
    """Autoware's MRM state at the end of the log (:data:`estop.can.MRM_STATES`): NORMAL
    without a trigger, MRM_OPERATING while the stop is under way when the log ends,
    MRM_SUCCEEDED at standstill (STOPPED), and MRM_FAILED when the gateway triggered but sent no
    command of its own after it (it never took the vehicle over)."""
    if result.event_time("triggered") is None:
        return codec.MRM_STATES["PASSIVE"][0]
    if reaction_time is None:
        return "MRM_FAILED"
    if result.event_time("stopped") is not None:
        return codec.MRM_STATES["STOPPED"][0]
    return codec.MRM_STATES["ACTIVE"][0]


def measure(result: Trace) -> dict[str, Any]:
    """summary.json's measurements of the stop (None where not measurable, with the reason in
    ``reasons``)."""
    rec = result.recording
    armed_at = result.event_time("armed")
    triggered_at = result.event_time("triggered")
    stopped_at = result.event_time("stopped")
    trig = result.event("triggered") or {}
    reasons: dict[str, str] = {}
    reaction: float | None = None
    gap: float | None = None
    if triggered_at is not None:
        first = next(
            (
                o.t_us / 1e6
                for o in result.outputs
                if o.kind == "transmit"
                and o.frame.id in DBW_COMMANDS
                and o.t_us / 1e6 >= triggered_at
            ),
            None,
        )
        # The autonomy's last DBW command of each kind before the trigger.
        before = [
            [
                (f.t_us - rec.origin_us) / 1e6
                for f in rec.received
                if f.id == ident
                and f.bus == "autonomy"
                and (f.t_us - rec.origin_us) / 1e6 <= triggered_at
            ]
            for ident in DBW_COMMANDS
        ]
        last = [max(times) for times in before if times]
        start = triggered_at
        if trig.get("cause") == "command_timeout" and last:
            # The stop is owed from the silence deadline, not from when it was noticed.
            start = min(last) + result.command_timeout
        reaction = None if first is None else first - start
        if first is None:
            reasons["reaction_time"] = "no command of the gateway after the trigger"
            reasons["command_gap"] = reasons["reaction_time"]
        elif last:
            # What the DBW modules see: from the oldest of those last commands to the first
            # of the gateway's own.
            gap = first - min(last)
        else:
            reasons["command_gap"] = "no autonomy DBW command before the trigger"
    else:
        reasons["reaction_time"] = reasons["command_gap"] = "no trigger in the log"
    rows = result.rows
    t = np.array([r["t_s"] for r in rows]) if rows else np.zeros(0)
    xy = np.array([(r["x_m"], r["y_m"]) for r in rows]) if rows else np.zeros((0, 2))
    plan_id, plan = followed_plan(result)
    deviation: float | None = None
    stop_error: float | None = None
    if triggered_at is not None and len(t):
        end = stopped_at if stopped_at is not None else float(t[-1])
        during = (t >= triggered_at) & (t <= end) & np.isfinite(xy).all(axis=1)
        if plan is not None and during.any():
            deviation = float(np.max(distance_to_polyline(xy[during], plan[:, 1:3])))
        else:
            reasons["max_lateral_error"] = (
                "a fallback stop follows no planned path"
                if plan is None
                else "no pose during the stop"
            )
        if stopped_at is not None:
            rest = xy[(t >= stopped_at) & np.isfinite(xy).all(axis=1)]
            goal = (
                result.safe_paths[-1][-1]
                if result.safe_paths
                else (plan[-1, 1:3] if plan is not None else None)
            )
            if len(rest) and goal is not None:
                stop_error = float(np.hypot(*(rest[0] - goal)))
            else:
                reasons["stop_error"] = "no SafePath end or no pose at rest"
        else:
            reasons["stop_error"] = "the vehicle did not stop in the log"
    else:
        reasons["max_lateral_error"] = reasons["stop_error"] = "no trigger in the log"
    if stopped_at is None:
        reasons["stopped_at"] = "the vehicle did not stop in the log"
    return {
        "mrm_state": mrm_state(result, reaction),
        "armed_at": armed_at,
        "triggered_at": triggered_at,
        "cause": trig.get("cause"),
        "reaction_time": reaction,
        "command_gap": gap,
        "plan_source": trig.get("source"),
        "plan_id": plan_id,
        "replans": sum(1 for _, n, _ in result.events if n == "replanned"),
        "max_lateral_error": deviation,
        "stop_error": stop_error,
        "stopped_at": stopped_at,
        "frames_in": len(rec.received),
        "frames_out": len(rec.sent),
        "reasons": reasons,
    }


def judge(
    measured: Mapping[str, Any], match: Match, limits: Mapping[str, float], *, exact: bool = True
) -> verdicts.Verdict:
    """The replayed stop against ``limits``, plus the frame-for-frame match where the log holds
    the gateway's output and the replay is ``exact`` (made with the run's journal); without the
    journal the comparison is reported as a finding, as the commands are not expected to match
    to the bit."""
    reasons = measured["reasons"]
    checks = [
        verdicts.check_limit(
            verdicts.LATERAL_ERROR,
            measured["max_lateral_error"],
            limits[verdicts.LATERAL_ERROR.key],
            detail=reasons.get("max_lateral_error", ""),
        ),
        verdicts.check_limit(
            verdicts.STOP_ERROR,
            measured["stop_error"],
            limits[verdicts.STOP_ERROR.key],
            detail=reasons.get("stop_error", ""),
        ),
        verdicts.check_limit(
            verdicts.REACTION_TIME,
            measured["reaction_time"],
            limits[verdicts.REACTION_TIME.key],
            detail=reasons.get(
                "reaction_time",
                ""
                if measured["reaction_time"] is None
                else "from "
                + (
                    "the silence deadline"
                    if measured["cause"] == "command_timeout"
                    else "the trigger"
                ),
            ),
        ),
        verdicts.check_limit(
            verdicts.COMMAND_GAP,
            measured["command_gap"],
            limits[verdicts.COMMAND_GAP.key],
            detail=reasons.get("command_gap", ""),
        ),
        verdicts.Check(
            key="stopped",
            quantity="vehicle stopped (STOPPED) in the log",
            measured=None,
            bound=None,
            unit="",
            passed=measured["stopped_at"] is not None,
            detail=reasons.get("stopped_at", ""),
        ),
    ]
    findings: list[verdicts.Finding] = []
    if match.logged and not exact:
        findings.append(
            verdicts.Finding(
                "inexact_replay",
                "replayed without the gateway's journal (ticks at the deadlines, plans at "
                f"once): {match.line()}",
            )
        )
    elif match.logged:
        checks.append(
            verdicts.Check(
                key="replay_match",
                quantity="the supervisor reproduces the logged output frames",
                measured=None,
                bound=None,
                unit="",
                passed=match.identical,
                detail=match.line(),
            )
        )
    if measured["plan_source"] not in (None, "safe_path"):
        findings.append(
            verdicts.Finding(
                "fallback_stop",
                f"the stop was the straight fallback ({measured['plan_source']}), not along "
                "the SafePath",
            )
        )
    return verdicts.Verdict(tuple(checks), tuple(findings))
