"""Pass/fail limits of a stop, the verdict of a run, and the strict JSON every summary is written
in.

One module decides what "passed" means for every command that judges a stop (``estop
simulate``, ``estop monte-carlo``, later ``estop replay``): the :data:`LIMITS` with their
documented defaults, one :class:`Check` per limit, the :class:`Finding` s that are always
reported in words (an infeasible plan, a stop past the end of the path) and the exit code.

Exit codes of the ``estop`` command (:data:`EXIT_PASS` ...): 0 every limit passed, 1 a limit
failed (or the vehicle did not stop), 2 bad input (arguments, files), 3 an internal error.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from estop._core import Plan

if TYPE_CHECKING:
    from estop.simulation import MonteCarloResult, SimResult

#: Every limit passed.
EXIT_PASS = 0
#: A limit failed, or the vehicle did not stop.
EXIT_FAIL = 1
#: Bad input: a command line, a scenario or a waypoint file that cannot be used.
EXIT_BAD_INPUT = 2
#: An internal error (a bug, or a numerical solver that failed).
EXIT_INTERNAL = 3

EXIT_CODES_TEXT = """exit codes:
  0  every limit passed
  1  a limit failed, or the vehicle did not stop
  2  bad input (arguments, scenario or waypoint files, --out)
  3  internal error"""


@dataclass(frozen=True)
class Limit:
    """A bound on one measured quantity of a stop; ``measured <= bound`` passes."""

    key: str
    label: str
    quantity: str
    unit: str
    default: float
    source: str

    @property
    def option(self) -> str:
        """The command-line option that sets it."""
        return "--" + self.key.replace("_", "-")

    def format(self, value: float, digits: int = 3) -> str:
        """``value`` in the limit's display unit (cm below a metre)."""
        if self.unit == "m" and abs(value) < 1.0:
            return f"{100 * value:.{max(digits - 1, 0)}f} cm"
        if self.unit:
            return f"{value:.{digits}f} {self.unit}"
        return f"{value:.{digits}f}"

    def format_pair(self, measured: float, bound: float) -> tuple[str, str]:
        """Both values with enough digits to tell them apart (1.0000004 > 1 shows as such)."""
        for digits in (3, 5, 7):
            a, b = self.format(measured, digits), self.format(bound, digits)
            if a != b:
                return a, b
        return self.format(measured, 3), self.format(bound, 3)


#: Peak true |e₁|: the paper's live-test bound (section 5, "less than 15 cm").
LATERAL_ERROR = Limit(
    "max_lateral_error",
    "peak |e1|",
    "peak |e1| (distance to the planned path)",
    "m",
    0.15,
    "the paper's live-test bound, section 5",
)
#: Distance of the rest position from the path's last waypoint.
STOP_ERROR = Limit(
    "max_stop_error",
    "stop error",
    "stop error (rest position to the path's end)",
    "m",
    0.5,
    "the stop belongs at the end of the safe path",
)
#: Peak per-axle friction utilisation of eq. (20): the friction circle itself.
UTILIZATION = Limit(
    "max_utilization",
    "peak utilisation",
    "peak axle friction utilisation, eq. (20)",
    "",
    1.0,
    "the friction circle",
)
#: Trigger to the gateway's first own command (replay of a gateway log).
REACTION_TIME = Limit(
    "max_reaction_time",
    "reaction time",
    "reaction time (trigger to the gateway's first command)",
    "s",
    0.1,
    "the DBW modules' 100 ms command timeout: they must never time out",
)

#: Every limit, by key.
LIMITS: dict[str, Limit] = {
    lim.key: lim for lim in (LATERAL_ERROR, STOP_ERROR, UTILIZATION, REACTION_TIME)
}
#: The limits a simulated stop (and a Monte Carlo campaign) is judged by.
SIMULATION_LIMITS = (LATERAL_ERROR, STOP_ERROR, UTILIZATION)

#: A vehicle at rest further than this beyond the path's end (along its last direction) has
#: overshot the path, m (the INS pose resolution is 1 cm; a few cm is the end of the path).
OVERSHOOT_TOLERANCE = 0.05


@dataclass(frozen=True)
class Check:
    """One limit (or the vehicle-stopped condition) applied to one run."""

    key: str
    quantity: str
    measured: float | None
    bound: float | None
    unit: str
    passed: bool
    detail: str = ""
    option: str = ""

    def line(self) -> str:
        """``PASS  peak |e1| 0.73 cm <= 15.00 cm (--max-lateral-error)``."""
        word = "PASS" if self.passed else "FAIL"
        lim = LIMITS.get(self.key)
        if lim is not None and self.measured is not None and self.bound is not None:
            relation = "<=" if self.passed else ">"
            measured, bound = lim.format_pair(self.measured, self.bound)
            text = f"{self.quantity} {measured} {relation} {bound} ({self.option})"
        else:
            text = self.quantity
        if self.detail:
            text += f": {self.detail}"
        return f"{word}  {text}"

    def as_dict(self) -> dict[str, Any]:
        return {
            "limit": self.key,
            "quantity": self.quantity,
            "measured": self.measured,
            "bound": self.bound,
            "unit": self.unit,
            "passed": self.passed,
            "detail": self.detail or None,
            "option": self.option or None,
        }


@dataclass(frozen=True)
class Finding:
    """Something about a run that is always reported in words, whatever the limits."""

    code: str
    text: str

    def as_dict(self) -> dict[str, str]:
        return {"code": self.code, "text": self.text}


@dataclass(frozen=True)
class Verdict:
    """The checks and findings of one run; passed when every check passed."""

    checks: tuple[Check, ...]
    findings: tuple[Finding, ...] = ()

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def exit_code(self) -> int:
        return EXIT_PASS if self.passed else EXIT_FAIL

    def lines(self) -> list[str]:
        """The printed verdict: one line per check, the findings, then the result."""
        out = ["limits:"] + [f"  {c.line()}" for c in self.checks]
        for f in self.findings:
            out.append(f"  NOTE  {f.text} [{f.code}]")
        failed = sum(not c.passed for c in self.checks)
        result = (
            "PASS"
            if not failed
            else f"FAIL ({failed} of {len(self.checks)} checks failed, exit code 1)"
        )
        out.append(f"verdict: {result}")
        return out

    def as_dict(self) -> dict[str, Any]:
        return {
            "passed": self.passed,
            "exit_code": self.exit_code,
            "checks": [c.as_dict() for c in self.checks],
            "findings": [f.as_dict() for f in self.findings],
        }


#: Relative tolerance of a check, as the core's own limit checks use: a saturating tyre that
#: sits at utilisation 1 + 1e-15 is on the friction circle, not beyond it.
TOLERANCE = 1e-9


def check_limit(limit: Limit, measured: float | None, bound: float, *, detail: str = "") -> Check:
    """``measured <= bound`` (to :data:`TOLERANCE`); a measurement that is missing or not
    finite fails."""
    ok = (
        measured is not None
        and math.isfinite(measured)
        and measured <= bound * (1.0 + TOLERANCE) + TOLERANCE * 1e-3
    )
    if measured is not None and not math.isfinite(measured):
        detail = detail or f"not measurable ({measured})"
        measured = None
    elif measured is None:
        detail = detail or "not measured"
    return Check(
        key=limit.key,
        quantity=limit.label,
        measured=measured,
        bound=bound,
        unit=limit.unit,
        passed=ok,
        detail=detail,
        option=limit.option,
    )


def stopped_check(timeouts: int, runs: int = 1) -> Check:
    """The vehicle came to rest before the simulation's timeout (in every run)."""
    if runs == 1:
        detail = "" if timeouts == 0 else "still moving at the timeout"
    else:
        detail = f"{timeouts} of {runs} trials still moving at the timeout" if timeouts else ""
    return Check(
        key="stopped",
        quantity="vehicle at rest before the timeout",
        measured=float(timeouts),
        bound=0.0,
        unit="runs",
        passed=timeouts == 0,
        detail=detail,
    )


def resolve_limits(
    values: Mapping[str, float | None], limits: Iterable[Limit] = SIMULATION_LIMITS
) -> dict[str, float]:
    """The bound of each of ``limits``: ``values[key]`` where given (not None), else its
    default."""
    out: dict[str, float] = {}
    for lim in limits:
        v = values.get(lim.key)
        out[lim.key] = lim.default if v is None else float(v)
    return out


def plan_findings(plan: Plan) -> list[Finding]:
    """What makes a plan infeasible, in words: more than μ g, or more than the brakes give."""
    out: list[Finding] = []
    if plan.exceeds_friction:
        out.append(
            Finding(
                "exceeds_friction",
                f"infeasible plan: it asks {plan.peak_friction_utilization:.2f} of the road's "
                f"friction (mu = {plan.mu:g}) at its peak; the tyres cannot give it",
            )
        )
    if plan.exceeds_brake_limit:
        out.append(
            Finding(
                "exceeds_brake_limit",
                "infeasible plan: a braking phase needs more deceleration than the brakes can "
                "be commanded to give (Vehicle.max_deceleration): the path is too short for "
                "the speed and the vehicle will run past its end",
            )
        )
    return out


def overshoot(waypoints: npt.ArrayLike, stop_position: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """How far beyond the path's last waypoint each rest position lies along the path's last
    direction, m (negative: short of it). ``stop_position`` is (2,) or (n, 2)."""
    w = np.asarray(waypoints, dtype=float)
    p = np.atleast_2d(np.asarray(stop_position, dtype=float))
    direction = w[-1] - w[-2]
    norm = float(np.hypot(*direction))
    if norm == 0.0:
        return np.zeros(len(p))
    result: npt.NDArray[np.float64] = (p - w[-1]) @ (direction / norm)
    return result


def _overshoot_findings(amounts: npt.NDArray[np.float64], runs: int) -> list[Finding]:
    over = amounts[amounts > OVERSHOOT_TOLERANCE]
    if not len(over):
        return []
    if runs == 1:
        text = (
            f"the vehicle came to rest {float(over.max()):.2f} m beyond the end of the path "
            f"(along its last direction)"
        )
    else:
        text = (
            f"{len(over)} of {runs} trials came to rest beyond the end of the path (by up to "
            f"{float(over.max()):.2f} m)"
        )
    return [Finding("overshoots_path", text)]


def simulation_verdict(
    result: SimResult, waypoints: npt.ArrayLike, limits: Mapping[str, float]
) -> Verdict:
    """The verdict of one simulated stop against ``limits`` (keys of :data:`LIMITS`)."""
    utilization = max(result.max_front_utilization, result.max_rear_utilization)
    checks = (
        check_limit(LATERAL_ERROR, result.max_lateral_error, limits[LATERAL_ERROR.key]),
        check_limit(STOP_ERROR, result.stop_error, limits[STOP_ERROR.key]),
        check_limit(
            UTILIZATION,
            utilization,
            limits[UTILIZATION.key],
            detail=f"front {result.max_front_utilization:.3f}, rear "
            f"{result.max_rear_utilization:.3f}",
        ),
        stopped_check(int(result.timed_out)),
    )
    findings = plan_findings(result.plan)
    findings += _overshoot_findings(overshoot(waypoints, result.stop_position), 1)
    return Verdict(checks, tuple(findings))


def campaign_verdict(mc: MonteCarloResult, limits: Mapping[str, float]) -> Verdict:
    """The verdict of a Monte Carlo campaign: every limit on its worst trial."""
    n = mc.trials
    utilization = np.maximum(mc.max_front_utilization, mc.max_rear_utilization)
    per_trial = (
        (LATERAL_ERROR, mc.max_lateral_error),
        (STOP_ERROR, mc.stop_error),
        (UTILIZATION, utilization),
    )
    checks: list[Check] = []
    for lim, values in per_trial:
        bound = limits[lim.key]
        worst = float(np.max(values)) if n else None
        failing = int(np.count_nonzero(~(values <= bound)))
        detail = f"worst of {n} trials" + (f"; {failing} trials over the limit" if failing else "")
        checks.append(check_limit(lim, worst, bound, detail=detail))
    checks.append(stopped_check(int(np.count_nonzero(mc.timed_out)), n))
    findings = plan_findings(mc.plan)
    findings += _overshoot_findings(overshoot(mc.scenario.waypoints, mc.stop_position), n)
    return Verdict(tuple(checks), tuple(findings))


# --- Strict JSON ---------------------------------------------------------------------------------


def _strict(value: Any, path: str, reasons: Mapping[str, str], nulls: dict[str, str]) -> Any:
    if isinstance(value, bool | str) or value is None:
        return value
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isfinite(v):
            return v
        nulls[path] = reasons.get(path, f"not a finite number ({v})")
        return None
    if isinstance(value, Mapping):
        return {
            str(k): _strict(v, f"{path}.{k}" if path else str(k), reasons, nulls)
            for k, v in value.items()
        }
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, Iterable):
        return [_strict(v, f"{path}[{i}]", reasons, nulls) for i, v in enumerate(value)]
    raise TypeError(f"`value`: {type(value).__name__} at {path or 'the top'} is not JSON")


def strict_json(document: Mapping[str, Any], reasons: Mapping[str, str] | None = None) -> str:
    """``document`` as strict JSON (RFC 8259: no NaN or Infinity).

    A number that is not finite becomes ``null``, and ``"null_reasons"`` maps its path
    (``results.stop_time``, ``settings.steering_actuator.rate_limit``) to why: ``reasons[path]``
    where given, else what the value was.
    """
    nulls: dict[str, str] = {}
    body = _strict(document, "", reasons or {}, nulls)
    if nulls:
        body["null_reasons"] = nulls
    return json.dumps(body, indent=2, allow_nan=False) + "\n"


__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_CODES_TEXT",
    "EXIT_FAIL",
    "EXIT_INTERNAL",
    "EXIT_PASS",
    "LATERAL_ERROR",
    "LIMITS",
    "OVERSHOOT_TOLERANCE",
    "REACTION_TIME",
    "SIMULATION_LIMITS",
    "STOP_ERROR",
    "TOLERANCE",
    "UTILIZATION",
    "Check",
    "Finding",
    "Limit",
    "Verdict",
    "campaign_verdict",
    "check_limit",
    "overshoot",
    "plan_findings",
    "resolve_limits",
    "simulation_verdict",
    "stopped_check",
    "strict_json",
]
