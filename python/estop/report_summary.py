"""The report's first section: which configuration ran, and three answers with their numbers —
does it reproduce the paper, is the stop safe on the paper's plant, is it safe on the realistic
plant — and what to do when an answer is no.

The safety answers are the campaigns' failure probabilities against
:data:`estop.verdicts.FAILURE_PROBABILITY_TARGET` (the upper end of the 95 % Clopper-Pearson
interval, :func:`estop.verdicts.failure_probability_check`), never one nominal draw. When a
campaign fails, the same campaign (trials, seed, plant, speed) is run again with the other
profiles and laws, strongest first, and the first that passes is named: the advice comes from
the campaign itself, not from a rule of thumb.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

from estop import tails, verdicts
from estop._core import DEFAULTS, Vehicle
from estop.campaign import run_campaign
from estop.inputs import Scenario
from estop.report import Row, Section
from estop.simulation import MonteCarloResult

TITLE = "Summary: is it safe?"

#: The configurations a failing campaign is run again with, in the order the gateway loop's
#: evidence ranks them (RELIABILITY.md, "The shipped configuration through the gateway loop").
ALTERNATIVES: tuple[tuple[str, str], ...] = (
    ("friction_aware", "mpc"),
    ("optimal", "mpc"),
    ("friction_aware", "lag_lqr"),
    ("friction_aware", "lqr"),
    ("optimal", "lag_lqr"),
    ("constant", "mpc"),
)

COLUMNS = ["question", "answer", "evidence", "configuration", "what to do"]


def configuration(mc: MonteCarloResult, plant: str) -> str:
    """The configuration a campaign ran, in words."""
    s = mc.scenario
    law = s.law or str(DEFAULTS["law"])
    default = (
        " (estop's defaults)" if s.profile == DEFAULTS["profile"] and law == DEFAULTS["law"] else ""
    )
    return (
        f"{plant}; {vehicle_words(s.vehicle)}; {s.speed:g} m/s; "
        f"{s.profile.replace('_', '-')} profile, the {law} law{default}; {mc.trials} trials, "
        f"seed {s.seed}"
    )


def vehicle_words(vehicle: Vehicle) -> str:
    """The controller's vehicle in words: the paper's design vehicle, the MKZ, or another."""
    known = (("the paper's design vehicle", Vehicle.paper()), ("the MKZ", Vehicle.mkz()))
    name = next((n for n, v in known if v.as_dict() == vehicle.as_dict()), "a vehicle of its own")
    return f"{name} (brake efficiency {vehicle.brake_efficiency:g})"


def _failure(mc: MonteCarloResult) -> tuple[verdicts.Check, dict[str, Any]]:
    f = mc.failure_probability()
    return verdicts.failure_probability_check(f, verdicts.FAILURE_PROBABILITY_TARGET), f


def _evidence(mc: MonteCarloResult) -> str:
    f = mc.failure_probability()
    low, high = f["clopper_pearson"]
    worst = float(mc.summary()["worst_lateral_error"])
    return (
        f"{f['failures']} of {f['trials']} stops failed: P(fail) {f['estimate']:.3g} "
        f"(95 % CI {low:.3g}-{high:.3g}); worst peak |e1| "
        + (f"{100 * worst:.2f} cm" if worst < 1.0 else f"{worst:.1f} m")  # as the report's tables
    )


def trials_to_show(target: float | None = None) -> int:
    """The fewest trials that, all passing, show P(fail) ≤ ``target`` (the upper end of the
    95 % Clopper-Pearson interval of 0 failures; default the verdicts' target)."""
    target = verdicts.FAILURE_PROBABILITY_TARGET if target is None else target
    n = 1
    while tails.clopper_pearson_interval(0, n)[1] > target:
        n = max(n + 1, int(n * 1.05))
    while n > 1 and tails.clopper_pearson_interval(0, n - 1)[1] <= target:
        n -= 1
    return n


def _advice(
    mc: MonteCarloResult,
    setup: Scenario | None,
    run: Callable[[Scenario, int], MonteCarloResult],
) -> str:
    """What to do when ``mc`` fails: more trials if none failed, else the first other profile
    and law whose campaign passes (or the best of them)."""
    check, f = _failure(mc)
    if check.passed:
        return "—"
    if f["failures"] == 0:
        return (
            f"none failed, but {mc.trials} trials cannot show P(fail) ≤ "
            f"{verdicts.FAILURE_PROBABILITY_TARGET:g}: run at least {trials_to_show()} "
            "(--trials)"
        )
    if setup is None:
        return "see the tail statistics below"
    ran = (mc.scenario.profile, mc.scenario.law or str(DEFAULTS["law"]))
    tried: list[tuple[int, str, bool]] = []
    for profile, law in ALTERNATIVES:
        if (profile, law) == ran:
            continue
        other = run(dataclasses.replace(setup, profile=profile, law=law), mc.trials)
        passed, g = _failure(other)
        name = f"--profile {profile} --law {law}"
        tried.append((g["failures"], name, passed.passed))
        if passed.passed:
            return (
                f"the same campaign passes with {name}: {g['failures']} of {g['trials']} "
                f"failed (95 % CI up to {g['clopper_pearson'][1]:.3g})"
            )
    fewest, name, _ = min(tried)
    more = f" (none failed: run at least {trials_to_show()} trials)" if not fewest else ""
    return (
        f"no other profile and law passes this campaign; the fewest failures: {name}, "
        f"{fewest} of {mc.trials}{more}"
    )


def _word(reproduces: str) -> str:
    """The judgement a "reproduces the paper?" cell starts with: yes, partly, no, or other."""
    return reproduces.split(" ", 1)[0].rstrip(",:;").lower()


def _reproduction(rows: Sequence[Row]) -> tuple[str, str, str]:
    """The rows that compare with a paper's value: the answer, its count, and which differ."""
    judged = [r for r in rows if _word(r.reproduces) in {"yes", "partly", "no"}]
    word = {r.quantity: _word(r.reproduces) for r in judged}
    counts = {w: sum(1 for v in word.values() if v == w) for w in ("yes", "partly", "no")}
    differing = [q for q, w in word.items() if w != "yes"]
    if not judged:
        return "n/a", "no row compares with a value of the paper", "—"
    answer = "yes" if not differing else ("partly" if counts["yes"] else "no")
    evidence = (
        f"{counts['yes']} of {len(judged)} compared rows yes, {counts['partly']} partly, "
        f"{counts['no']} no"
    )
    todo = (
        "—"
        if not differing
        else "read the rows marked partly or no ("
        + "; ".join(differing)
        + ") and 'Why our tracking errors are far below the paper's'"
    )
    return answer, evidence, todo


def summary_section(
    rows: Sequence[Row],
    campaigns: Sequence[tuple[str, MonteCarloResult, Scenario | None]],
    *,
    run: Callable[[Scenario, int], MonteCarloResult] | None = None,
) -> Section:
    """The first section of the report. ``rows`` are every other section's rows;
    ``campaigns`` are (plant in words, campaign, the setup that ran it) for the paper's plant
    and the realistic one; ``run`` runs a setup for the advice (default
    :func:`estop.campaign.run_campaign`)."""
    runner = run or (lambda setup, trials: run_campaign(setup, trials))
    answer, evidence, todo = _reproduction(rows)
    cells = [
        [
            "Reproduces the paper?",
            answer,
            evidence,
            "the paper's configuration: its plant and design vehicle, constant braking (or "
            "the profile a row names), the LQR of eq. 15 at 500 Hz",
            todo,
        ]
    ]
    target = verdicts.FAILURE_PROBABILITY_TARGET
    limit = float(DEFAULTS["utilization_limit"])
    for plant, mc, setup in campaigns:
        check, _ = _failure(mc)
        cells.append(
            [
                f"Safe on the {plant.split(' (')[0]}?",
                f"{'pass' if check.passed else 'fail'}: P(fail) "
                f"{'≤' if check.passed else 'not shown ≤'} {target:g} at 95 % confidence",
                _evidence(mc),
                configuration(mc, plant),
                _advice(mc, setup, runner),
            ]
        )
    return Section(
        TITLE,
        "Three answers first, each with the numbers behind it. A stop fails when it leaves the "
        f"path by more than its tolerance ({100 * float(DEFAULTS['path_tolerance']):g} cm), an "
        f"axle comes within {100 * (1 - limit):g} % of its friction circle (utilisation ≥ "
        f"{limit:g}) or it is still moving at the timeout; a "
        f"campaign is safe when the upper end of its 95 % interval is at most {target:g}. "
        "Reproducing the paper is not a safety verdict: the paper's configuration is shown "
        "as the paper ran it, and estop's defaults are what the realistic campaign judges.",
        columns=COLUMNS,
        cells=cells,
    )


def summary_rows(section: Section) -> list[dict[str, str]]:
    """The summary's answers as rows of report.json."""
    return [
        {
            "section": section.title,
            "quantity": question,
            "ours": evidence,
            "paper": "—",
            "reproduces": answer if question.startswith("Reproduces") else "",
            "safe": "" if question.startswith("Reproduces") else answer,
            "configuration": config,
            "what_to_do": todo,
        }
        for question, answer, evidence, config, todo in section.cells
    ]


__all__ = [
    "ALTERNATIVES",
    "TITLE",
    "summary_rows",
    "summary_section",
    "trials_to_show",
    "vehicle_words",
]
