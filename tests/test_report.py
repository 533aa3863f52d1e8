"""The HTML report is self-contained: figures embedded, no external resources; reproducing the
paper and being safe are separate columns, and only safety is green or red."""

from __future__ import annotations

import json
import re
from pathlib import Path

from matplotlib.figure import Figure

import estop
from estop.paper_report import _optimal_planning, _sil_section
from estop.report import Row, Section, render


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
        f"12:00:00.{k}00 PASSIVE  unarmed cause NONE plan FALLBACK_NO_PATH" for k in range(5)
    ]
    monitor += [
        f"12:00:01.{k}00 PASSIVE  armed   cause NONE plan SAFE_PATH ready" for k in range(9)
    ]
    monitor += ["12:00:02.000 ACTIVE   unarmed cause COMMAND_TIMEOUT plan SAFE_PATH"]
    (tmp_path / "monitor_x86_64.txt").write_text("\n".join(monitor) + "\n")
    (tmp_path / "fallback_stop_x86_64.json").write_text(
        json.dumps(
            {"variant": "x86_64", "reaction_s": 0.0503, "max_lateral_m": 0.0, "deadline_misses": 0}
        )
    )
    section = _sil_section(tmp_path)
    lane = "lane change along the SafePath, 13.4 m/s"
    assert section.cells == [
        [lane, "aarch64", "20.00 cm", "60.0 ms", "10.0 ms", "0.100 m", "—", "— / —", "fail"],
        [lane, "x86_64", "3.49 cm", "50.4 ms", "0.4 ms", "0.038 m", "1234", "2 / 0", "pass"],
        [
            "straight fallback (no SafePath), 13.4 m/s",
            "x86_64",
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
