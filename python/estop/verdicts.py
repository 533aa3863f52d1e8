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

from estop import _core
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
  3  internal error
  130  interrupted (Ctrl-C)
  141  the output's reader closed it early (e.g. | head): the run was cut short"""


@dataclass(frozen=True)
class Limit:
    """A bound on one measured quantity of a stop; ``measured <= bound`` passes.

    ``name`` is the quantity's one name: the per-trial field of the core's schema
    (``estop.TRIAL_FIELDS``), the result attribute, the CSV column and the summary.json key.
    ``key`` is the limit's own name (its option ``--max-...`` and its key in summary.json's
    ``limits``). Values print in ``display`` (the one unit of the quantity on every screen of
    the command line: lengths in m, times in ms, ratios bare)."""

    key: str
    name: str
    quantity: str
    unit: str
    default: float
    source: str
    display: str = ""

    @property
    def option(self) -> str:
        """The command-line option that sets it."""
        return "--" + self.key.replace("_", "-")

    @property
    def label(self) -> str:
        """The name the checks print (the quantity's name)."""
        return self.name

    def format(self, value: float, digits: int = 3) -> str:
        """``value`` (in ``unit``) in the display unit, ``digits`` decimals."""
        return format_value(value, self.unit, self.display, digits)

    def format_pair(self, measured: float, bound: float) -> tuple[str, str]:
        """Both values with enough digits to tell them apart (1.0000004 > 1 shows as such),
        in the same unit."""
        for digits in range(3, 13):
            a, b = self.format(measured, digits), self.format(bound, digits)
            if a != b:
                return a, b
        if measured != bound:  # 1 + 2e-16: the full precision tells them apart
            return format_value(measured, self.unit, self.display, None), format_value(
                bound, self.unit, self.display, None
            )
        return self.format(measured, 3), self.format(bound, 3)


#: Display units: (SI unit, display unit) -> scale.
_SCALES = {("m", "m"): 1.0, ("m", "cm"): 100.0, ("s", "s"): 1.0, ("s", "ms"): 1000.0}


def format_value(value: float, unit: str, display: str = "", digits: int | None = 3) -> str:
    """``value`` in SI ``unit`` shown in ``display`` (its unit if empty) with ``digits``
    decimals (None: every significant digit), the unit after it; not finite values in words
    ("infinite", "not a number")."""
    shown = display or unit
    if not math.isfinite(value):
        return "not a number" if math.isnan(value) else ("infinite" if value > 0 else "-infinite")
    v = value * _SCALES.get((unit, shown), 1.0)
    text = f"{v:.17g}" if digits is None else f"{v:.{digits}f}"
    return f"{text} {shown}" if shown and shown != "1" else text


#: Peak true |e₁|: the paper's live-test bound (section 5, "less than 15 cm").
LATERAL_ERROR = Limit(
    "max_lateral_error",
    "max_lateral_error",
    "peak |e1|, the distance to the planned path",
    "m",
    0.15,
    "the paper's live-test bound, section 5",
    "m",
)
#: Distance of the rest position from the path's last waypoint.
STOP_ERROR = Limit(
    "max_stop_error",
    "stop_error",
    "stop error, the distance of the rest position from the path's end",
    "m",
    0.5,
    "the stop belongs at the end of the safe path",
    "m",
)
#: Peak per-axle friction utilisation of eq. (20), strictly inside the friction circle (1): a
#: saturated tyre fails (the core's ``UTILIZATION_LIMIT``, ``estop.DEFAULTS["utilization_limit"]``).
UTILIZATION = Limit(
    "max_utilization",
    "max_utilization",
    "peak friction utilisation of the worse axle, eq. (20) (1: the friction circle)",
    "1",
    float(_core.DEFAULTS["utilization_limit"]),
    "strictly inside the friction circle (a margin of 0.01)",
)
#: Trigger (or the silence deadline) to the gateway's first own command (replay of a log).
REACTION_TIME = Limit(
    "max_reaction_time",
    "reaction_time",
    "reaction time, from the trigger (for silence: its deadline) to the gateway's first command",
    "s",
    0.1,
    "the DBW modules' 100 ms command timeout: they must never time out",
    "ms",
)
#: The autonomy's last DBW command to the gateway's first: the silence the DBW modules see.
COMMAND_GAP = Limit(
    "max_command_gap",
    "command_gap",
    "command gap, from the autonomy's last DBW command to the gateway's first (the silence "
    "timeout included)",
    "s",
    0.1,
    "the DBW modules' 100 ms command timeout: they must never time out",
    "ms",
)

#: Every limit, by key.
LIMITS: dict[str, Limit] = {
    lim.key: lim for lim in (LATERAL_ERROR, STOP_ERROR, UTILIZATION, REACTION_TIME, COMMAND_GAP)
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
        """``PASS  max_lateral_error 0.007 m <= 0.150 m (--max-lateral-error)``."""
        word = "PASS" if self.passed else "FAIL"
        lim = LIMITS.get(self.key)
        if lim is not None and self.measured is not None and self.bound is not None:
            relation = "<=" if self.passed else ">"
            measured, bound = lim.format_pair(self.measured, self.bound)
            text = f"{self.quantity} {measured} {relation} {bound}"
            if self.passed and self.measured > self.bound:
                text += f" (within the checks' relative tolerance {_TOLERANCE_TEXT})"
            text += f" ({self.option})"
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
_TOLERANCE_TEXT = f"{TOLERANCE:.0e}".replace("e-0", "e-")


def within(measured: Any, bound: float) -> Any:
    """``measured <= bound`` to :data:`TOLERANCE` (a float, or element-wise for an array; NaN is
    never within)."""
    return measured <= bound * (1.0 + TOLERANCE) + TOLERANCE * 1e-3


def check_limit(limit: Limit, measured: float | None, bound: float, *, detail: str = "") -> Check:
    """``measured <= bound`` (to :data:`TOLERANCE`); a measurement that is missing or not
    finite fails."""
    ok = measured is not None and math.isfinite(measured) and bool(within(measured, bound))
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


def circle(utilization: float) -> str:
    """Where a peak friction utilisation (eq. 20) lies, in words, by the tolerance of the
    checks: inside the friction circle, on it (the tyre saturates: a saturating tyre model
    reaches 1 to rounding and no further), outside it (a linear tyre asks more than the road
    gives), or undefined (an axle with no normal load left)."""
    if math.isnan(utilization):
        return "not measurable"
    if math.isinf(utilization):
        return "beyond any friction circle: an axle carries no load"
    if utilization > 1.0 + TOLERANCE:
        return "outside the friction circle"
    if utilization >= 1.0 - TOLERANCE:
        return "on the friction circle: the tyre saturates"
    return f"inside the friction circle ({100.0 * (1.0 - utilization):.1f} % margin)"


def plan_findings(plan: Plan) -> list[Finding]:
    """What makes a plan infeasible, in words: more than μ g or more than the worse axle's
    loaded circle, or more than the brakes give."""
    out: list[Finding] = []
    if plan.exceeds_friction:
        out.append(
            Finding(
                "exceeds_friction",
                f"infeasible plan: it asks {plan.peak_friction_utilization:.2f} of the road's "
                f"friction (mu = {plan.mu:g}) at its peak and "
                + worse_axle(plan.peak_worse_axle_utilization, 2)
                + "; the tyres cannot give it",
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


def worse_axle(utilization: float, digits: int = 3) -> str:
    """What a plan asks of its worse axle (``peak_worse_axle_utilization``), in words: ``its
    worse axle 0.925 of its loaded circle``, or that the load transfer unloads it (where the
    number is infinite)."""
    if math.isinf(utilization):
        return "its worse axle unloaded by the load transfer (no circle left)"
    return f"its worse axle {utilization:.{digits}f} of its loaded circle"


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
    over = over_limits(mc, limits)  # by the checks' own rule, tolerance included
    for lim, values in per_trial:
        bound = limits[lim.key]
        worst = float(np.max(values)) if n else None
        failing = over[lim.key]
        detail = f"worst of {n} trials" + (f"; {failing} trials over the limit" if failing else "")
        checks.append(check_limit(lim, worst, bound, detail=detail))
    checks.append(stopped_check(int(np.count_nonzero(mc.timed_out)), n))
    findings = plan_findings(mc.plan)
    findings += _overshoot_findings(overshoot(mc.scenario.waypoints, mc.stop_position), n)
    return Verdict(tuple(checks), tuple(findings))


# --- A campaign's two criteria -------------------------------------------------------------------
#
# A campaign counts two things, each named once: a trial *fails* (the core's ``failed``, whose
# share is the failure probability) when it leaves the path by more than the path tolerance,
# comes within 1 % of a friction circle or is still moving at the timeout; a trial is *over a
# limit* when it exceeds one of the limits above (the verdict's). Both are reported, each with
# its criteria.


def failure_criteria(probability: Mapping[str, Any]) -> str:
    """What a failed trial is, in words, from ``MonteCarloResult.failure_probability()``'s
    ``criteria``."""
    c = probability["criteria"]
    return (
        f"off the path by more than {format_value(c['lateral_limit_m'], 'm')}, at a friction "
        f"circle (utilisation >= {c['utilization_limit']:.9g}) or still moving at the timeout"
    )


def over_limits(mc: MonteCarloResult, limits: Mapping[str, float]) -> dict[str, int]:
    """How many trials of a campaign are over each of the simulation limits (``limits``: keys
    of :data:`LIMITS`), and over any (``"any"``)."""
    values = {
        LATERAL_ERROR.key: np.asarray(mc.max_lateral_error),
        STOP_ERROR.key: np.asarray(mc.stop_error),
        UTILIZATION.key: np.maximum(mc.max_front_utilization, mc.max_rear_utilization),
    }
    over = {k: ~within(v, limits[k]) for k, v in values.items()}
    out = {k: int(np.count_nonzero(v)) for k, v in over.items()}
    anywhere = np.logical_or.reduce([*over.values(), np.asarray(mc.timed_out, dtype=bool)])
    out["any"] = int(np.count_nonzero(anywhere))
    return out


#: The largest failure probability a campaign may show, by the upper end of its 95 %
#: Clopper-Pearson interval: 1 in 100 stops (so 1000 trials pass with at most 3 failures, and a
#: campaign of fewer than 300 trials cannot pass at all).
FAILURE_PROBABILITY_TARGET = 0.01


def failure_probability_check(probability: Mapping[str, Any], target: float) -> Check:
    """The failure probability against ``target``: passes when the upper end of its 95 %
    Clopper-Pearson interval is at most ``target`` (a campaign too small to show it fails)."""
    if not (isinstance(target, int | float) and 0.0 < target < 1.0):
        raise ValueError(f"`target`: a probability in (0, 1), got {target!r}")
    low, high = probability["clopper_pearson"]
    k, n = probability["failures"], probability["trials"]
    passed = bool(n) and high <= target
    relation = "<=" if passed else ">"
    return Check(
        key="max_failure_probability",
        quantity="failure_probability",
        measured=float(probability["estimate"]),
        bound=float(target),
        unit="1",
        passed=passed,
        detail=f"{k} of {n} failed: {probability['estimate']:.3g}, 95 % Clopper-Pearson "
        f"{low:.3g} to {high:.3g} {relation} {target:g}",
    )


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
    "COMMAND_GAP",
    "EXIT_BAD_INPUT",
    "EXIT_CODES_TEXT",
    "EXIT_FAIL",
    "EXIT_INTERNAL",
    "EXIT_PASS",
    "FAILURE_PROBABILITY_TARGET",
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
    "circle",
    "failure_criteria",
    "failure_probability_check",
    "format_value",
    "over_limits",
    "overshoot",
    "plan_findings",
    "resolve_limits",
    "simulation_verdict",
    "stopped_check",
    "strict_json",
    "within",
    "worse_axle",
]
