"""The HTML report is self-contained: figures embedded, no external resources; reproducing the
paper and being safe are separate columns, and only safety is green or red."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.figure import Figure

import estop
from estop import report_reliability, report_summary
from estop.campaign import run_campaign
from estop.inputs import Scenario
from estop.paper_report import _optimal_planning, _sil_section
from estop.report import Row, Section, render
from estop.report_reliability import reliability_section
from estop.simulation import MonteCarloResult


def test_render_embeds_figures_and_escapes_text() -> None:
    fig = Figure()
    fig.add_subplot().plot([0, 1], [1, 0])
    page = render(
        "t <x>",
        [
            Section(
                "s & t",
                "a < b\n\nsecond paragraph",
                [
                    Row("peak |e1|", "1.2 cm", "5 cm", "no: 4× smaller", "pass (≤ 15 cm)"),
                    Row("20 m/s constant", "1.57", "outside", "yes", "fail: utilisation"),
                ],
                [("c", fig)],
                preformatted="$ estop monitor\nPASSIVE <armed>",
            )
        ],
        command="estop report --out r",
    )
    assert page.startswith("<!DOCTYPE html>")
    assert "t &lt;x&gt;" in page
    assert "s &amp; t" in page
    assert "<p>a &lt; b</p>" in page
    assert "<p>second paragraph</p>" in page
    assert "<th>reproduces the paper?</th><th>safe (limits)?</th>" in page
    # A reproduced result is never green; a failed limit is red even when reproduced.
    assert '<td class="repro">yes</td><td class="fail">fail: utilisation</td>' in page
    assert '<td class="differs">no: 4× smaller</td><td class="pass">pass (≤ 15 cm)</td>' in page
    assert "<pre>$ estop monitor\nPASSIVE &lt;armed&gt;</pre>" in page
    assert re.search(r'src="data:image/png;base64,[A-Za-z0-9+/=]{100,}"', page)
    assert not re.search(r'(src|href)="(http|//)', page)


def test_the_sil_section_shows_what_the_sil_tests_wrote(tmp_path: Path) -> None:
    missing = _sil_section(tmp_path / "none")
    assert "No SIL result in" in missing.text
    assert not missing.cells
    (tmp_path / "lane_change_stop_x86_64.json").write_text(
        json.dumps(
            {
                "variant": "x86_64",
                "law": "mpc",
                "max_abs_e1_m": 0.0349,
                "reaction_s": 0.0504,
                "trigger_to_first_command_s": 0.0004,
                "stop_position_error_m": 0.038,
                "gateway_commands": 1234,
                "deadline_misses": 2,
                "replans": 0,
            }
        )
    )
    (tmp_path / "lane_change_stop_aarch64.json").write_text(
        json.dumps(
            {
                "variant": "aarch64",
                "max_abs_e1_m": 0.2,  # over the 15 cm limit
                "reaction_s": 0.06,
                "trigger_to_first_command_s": 0.01,
                "stop_position_error_m": 0.1,
            }
        )
    )
    monitor = [
        f"12:00:00.{k}00 PASSIVE  NORMAL        unarmed cause NONE plan FALLBACK_NO_PATH"
        for k in range(5)
    ]
    monitor += [
        f"12:00:01.{k}00 PASSIVE  NORMAL        armed   cause NONE plan SAFE_PATH ready"
        for k in range(9)
    ]
    monitor += ["12:00:02.000 ACTIVE   MRM_OPERATING unarmed cause COMMAND_TIMEOUT plan SAFE_PATH"]
    (tmp_path / "monitor_x86_64.txt").write_text("\n".join(monitor) + "\n")
    (tmp_path / "fallback_stop_x86_64.json").write_text(
        json.dumps(
            {"variant": "x86_64", "reaction_s": 0.0503, "max_lateral_m": 0.0, "deadline_misses": 0}
        )
    )
    section = _sil_section(tmp_path)
    lane = "lane change along the SafePath, 13.4 m/s"
    assert section.cells == [
        [
            lane,
            "aarch64",
            "not recorded",
            "20.00 cm",
            "60.0 ms",
            "10.0 ms",
            "0.100 m",
            "—",
            "— / —",
            "fail",
        ],
        [lane, "x86_64", "mpc", "3.49 cm", "50.4 ms", "0.4 ms", "0.038 m", "1234", "2 / 0", "pass"],
        [
            "straight fallback (no SafePath), 13.4 m/s",
            "x86_64",
            "none (straight)",
            "0.00 cm",
            "50.3 ms",
            "—",
            "—",
            "—",
            "0 / —",
            "pass",
        ],
    ]
    pre = section.preformatted.splitlines()
    assert pre[1:] == [
        *monitor[0:3],
        "   ... 2 more lines like these",
        *monitor[5:8],
        "   ... 6 more lines like these",
        monitor[-1],
    ]


def test_the_optimal_planning_section_shows_every_profile_and_the_bound_for_both_vehicles() -> None:
    lane = estop.scenarios.lane_change()
    section = _optimal_planning(lane)
    assert [row[0] for row in section.cells] == ["paper"] * 4 + ["MKZ"] * 4
    assert all(len(row) == len(section.columns) == 6 for row in section.cells)
    mkz_20 = section.cells[-1]
    bound, _ = estop.utilization_bound(lane, 20.0, vehicle=estop.Vehicle.mkz())
    plan = estop.plan_stop(lane, 20.0, profile="optimal", vehicle=estop.Vehicle.mkz())
    assert mkz_20[2] == f"{bound:.3f}"
    assert mkz_20[5] == (
        f"{plan.peak_worse_axle_utilization:.3f}, {plan.peak_steering_rate:.2f} rad/s, "
        f"{plan.verdict}"
    )
    assert plan.verdict != "infeasible"
    assert len(section.figures) == 1


def test_the_summary_counts_what_reproduces_the_paper() -> None:
    rows = [
        Row("a", "1", "1", "yes"),
        Row("b", "2", "1", "partly: smaller"),
        Row("c", "3", "1", "no: 4× smaller"),
        Row("d", "4", "—", "n/a (not given)"),
        Row("e", "5", "—", ""),
    ]
    answer, evidence, todo = report_summary._reproduction(rows)
    assert answer == "partly"
    assert evidence == "1 of 3 compared rows yes, 1 partly, 1 no"
    assert "(b; c)" in todo
    assert report_summary._reproduction(rows[:1] + rows[3:]) == (
        "yes",
        "1 of 1 compared rows yes, 0 partly, 0 no",
        "—",
    )


def test_the_trials_that_show_a_failure_probability_match_the_closed_form() -> None:
    # 0 failures in n: the 95 % Clopper-Pearson upper end is 1 - 0.025^(1/n).
    for target in (0.01, 0.001, 0.2):
        n = report_summary.trials_to_show(target)
        assert n == math.ceil(math.log(0.025) / math.log(1.0 - target)), target


def _campaign(profile: str, law: str, trials: int) -> tuple[Scenario, MonteCarloResult]:
    setup = Scenario(
        name="lane change",
        waypoints=estop.scenarios.lane_change(),
        speed=15.0,
        profile=profile,
        mu=1.0,
        vehicle=estop.Vehicle.mkz(),
        seed=1,
        noise=True,
        plant="realistic",
        law=law,
    )
    return setup, run_campaign(setup, trials)


def test_a_failing_campaign_is_answered_with_the_configuration_that_passes_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A target that 30 trials can show (0 of 30: upper end 0.116), so that the advice's own
    # campaigns can pass; the paper's LQR with constant braking loses about a quarter of its
    # realistic stops at 15 m/s.
    monkeypatch.setattr(estop.verdicts, "FAILURE_PROBABILITY_TARGET", 0.2)
    setup, failing = _campaign("constant", "lqr", 30)
    assert failing.failure_probability()["failures"] >= 6
    ran: list[tuple[str, str | None, int]] = []

    def run(s: Scenario, trials: int) -> MonteCarloResult:
        ran.append((s.profile, s.law, trials))
        return run_campaign(s, trials)

    plant = "realistic plant (Fiala tyres, DBW actuators, η 0.85)"
    section = report_summary.summary_section([], [(plant, failing, setup)], run=run)
    assert section.title == report_summary.TITLE
    (question, answer, evidence, config, todo) = section.cells[1]
    assert question == "Safe on the realistic plant?"
    assert answer.startswith("fail")
    k = failing.failure_probability()["failures"]
    assert evidence.startswith(f"{k} of 30 stops failed")
    assert evidence.endswith(f"{float(failing.summary()['worst_lateral_error']):.1f} m")  # > 1 m
    assert config == (
        f"{plant}; the MKZ (brake efficiency 0.85); 15 m/s; constant profile, the lqr law; "
        "30 trials, seed 1"
    )
    # The strongest alternative first, on the same trials; it passes, so nothing else runs.
    assert ran == [("friction_aware", "mpc", 30)]
    assert todo.startswith(
        "the same campaign passes with --profile friction_aware --law mpc: 0 of 30"
    )
    rows = report_summary.summary_rows(section)
    assert rows[1]["safe"] == answer
    assert rows[1]["what_to_do"] == todo
    assert rows[0]["reproduces"] == "n/a"  # no row compared with the paper
    assert rows[0]["safe"] == ""


def test_a_passing_or_too_small_campaign_runs_nothing_more() -> None:
    setup, small = _campaign("friction_aware", "mpc", 5)
    ran: list[Scenario] = []

    def run(s: Scenario, trials: int) -> MonteCarloResult:
        ran.append(s)
        return run_campaign(s, trials)

    section = report_summary.summary_section([], [("realistic plant", small, setup)], run=run)
    _, answer, _, config, todo = section.cells[1]
    assert answer.startswith("fail: P(fail) not shown ≤ 0.01")
    assert "(estop's defaults)" in config
    assert todo == (
        "none failed, but 5 trials cannot show P(fail) ≤ 0.01: run at least "
        f"{report_summary.trials_to_show()} (--trials)"
    )
    assert ran == []


def test_the_reliability_section_shows_what_make_reliability_wrote(tmp_path: Path) -> None:
    from bench.reliability import _summary

    missing = reliability_section(tmp_path / "none.json")
    assert "No rare-event result in" in missing.text
    assert not missing.cells
    assert not missing.figures
    # A record in bench/reliability.py's own format: subset simulation on a linear limit state
    # in 10 dimensions with P = Φ(-3) = 1.35e-3, beside crude sampling of it.
    beta = 3.0

    def g(u: Any) -> Any:
        return beta - u.sum(axis=1) / math.sqrt(10)

    subset = estop.failure_probability(limit_state=g, dimension=10, method="subset", seed=1)
    crude = estop.failure_probability(
        limit_state=g, dimension=10, method="crude", seed=2, max_simulations=2000, target_cov=1e-3
    )
    row: dict[str, Any] = {"law": "mpc", "profile": "friction_aware", "speed": 17.0}
    row |= {"subset": _summary(subset), "crude": _summary(crude)}
    falsified = {"law": "mpc", "speed": 17.0, "margin": -0.25, "simulations": 600}
    falsified["point"] = {"norm": 3.1, "margin": -0.25, "inputs": {"mu": 0.81}, "u": []}
    path = tmp_path / "reliability.json"
    path.write_text(json.dumps({"campaign": [row], "falsify": [falsified]}, default=float))

    section = reliability_section(path)
    assert section.columns == report_reliability.COLUMNS
    first, second = section.cells
    assert first[:4] == ["mpc", "friction-aware", "17 m/s", "subset"]
    assert first[4] == f"{subset.probability:.3g}"
    assert first[7] == str(subset.simulations)
    low, high = subset.interval
    assert low <= 1.35e-3 <= high
    assert second[3] == "crude"
    assert (
        "mpc at 17 m/s: margin -0.250 (fails; 600 simulations), ‖u‖ 3.10: mu 0.81" in section.text
    )
    # The exceedance curve read back is the estimate's own.
    curve = report_reliability.RecordedEstimate.of(row["subset"])
    b, p = curve.exceedance()
    b0, p0 = subset.exceedance()
    np.testing.assert_allclose(b, b0, rtol=1e-12)
    np.testing.assert_allclose(p, p0, rtol=1e-12)
    assert len(section.figures) == 1
