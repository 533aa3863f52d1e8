"""The scenarios shipped in examples/scenarios/: their geometry against closed forms, and each
one simulated through the command line on both plants, judged by the default limits."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

import estop
from estop import cli, figures
from estop.inputs import load_scenario, load_waypoints

SCENARIOS = Path(__file__).resolve().parents[1] / "examples" / "scenarios"


def lane_change_profile(
    x: npt.NDArray[np.float64], start: float, length: float
) -> npt.NDArray[np.float64]:
    """The paper's lateral profile s - sin(2πs)/(2π), s = clip((x - start)/length, 0, 1)."""
    s = np.clip((x - start) / length, 0.0, 1.0)
    return s - np.sin(2 * np.pi * s) / (2 * np.pi)


def test_the_lane_change_is_the_paper_s() -> None:
    w = load_waypoints(SCENARIOS / "lane_change.csv")
    np.testing.assert_allclose(w, estop.scenarios.lane_change(), atol=5e-7)


def test_the_double_lane_change_goes_out_and_back() -> None:
    w = load_waypoints(SCENARIOS / "double_lane_change.csv")
    x = np.arange(0.0, 91.0, 5.0)
    y = 3.5 * (lane_change_profile(x, 15.0, 20.0) - lane_change_profile(x, 45.0, 20.0))
    np.testing.assert_allclose(w, np.column_stack([x, y]), atol=5e-7)
    assert w[:, 1].max() == pytest.approx(3.5)
    assert w[-1, 1] == 0.0


def test_the_curve_is_a_straight_then_a_circular_arc() -> None:
    w = load_waypoints(SCENARIOS / "curve.csv")
    straight, arc = w[w[:, 0] <= 15.0], w[w[:, 0] > 15.0]
    assert (straight[:, 1] == 0.0).all()
    centre = np.array([15.0, 40.0])
    np.testing.assert_allclose(np.hypot(*(arc - centre).T), 40.0, atol=1e-5)
    end = math.degrees(math.atan2(arc[-1, 0] - 15.0, 40.0 - arc[-1, 1]))
    assert end == pytest.approx(60.0, abs=1e-4)


@pytest.mark.parametrize(
    ("name", "speed", "profile", "mu"),
    [
        ("lane_change", 15.0, "constant", 1.0),
        ("double_lane_change", 13.4, "friction_aware", 1.0),
        ("curve", 12.0, "friction_aware", 1.0),
        ("wet_road", 13.4, "friction_aware", 0.5),
    ],
)
def test_every_scenario_loads(name: str, speed: float, profile: str, mu: float) -> None:
    s = load_scenario(SCENARIOS / f"{name}.toml")
    assert (s.speed, s.profile, s.mu) == (speed, profile, mu)
    assert len(s.waypoints) >= 10


@pytest.mark.parametrize("name", ["lane_change", "double_lane_change", "curve", "wet_road"])
@pytest.mark.parametrize(
    "plant", [[], ["--actuators", "dbw", "--tire", "fiala"]], ids=["paper", "realistic"]
)
def test_every_scenario_stops_safely_on_both_plants(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, plant: list[str]
) -> None:
    argv = ["simulate", "--scenario", str(SCENARIOS / f"{name}.toml"), "--no-figures", *plant]
    assert cli.main([*argv, "--out", str(tmp_path)]) == 0, capsys.readouterr().out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["verdict"]["passed"]
    assert summary["plan"]["feasible"]
    assert summary["settings"]["scenario"] == load_scenario(SCENARIOS / f"{name}.toml").name
    assert summary["settings"]["tire"] == ("fiala" if plant else "linear")


def test_figure_titles_name_the_scenario() -> None:
    s = load_scenario(SCENARIOS / "curve.toml")
    r = estop.simulate(s.waypoints, s.speed, profile=s.profile, noise=False)
    assert figures.lane_change_stop(r, name=s.name).axes[0].get_title().startswith("Curve e-stop")
    assert figures.lane_change_stop(r).axes[0].get_title().startswith("Single lane change e-stop")
    tracking = figures.tracking_errors(r, name=s.name)
    assert tracking.get_suptitle().startswith("Curve: Tracking error states")
    circles = figures.friction_circles(r, name="wet road")
    assert circles.get_suptitle().startswith("Wet road: Tyre forces")
    mc = estop.monte_carlo(s.waypoints, s.speed, trials=2, traces=True)
    assert figures.monte_carlo_paths(mc, name=s.name).axes[0].get_title().startswith("Curve: ")
    assert figures.monte_carlo_lateral_errors(mc, name=s.name).get_suptitle().startswith("Curve: ")
    assert figures.monte_carlo_tire_forces(mc, name=s.name).get_suptitle().startswith("Curve: ")
