"""Every figure renders headless (Agg, no pyplot) with the expected content."""

from __future__ import annotations

import io
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

import estop
from estop import figures


@pytest.fixture(scope="module")
def runs() -> dict[str, object]:
    lane = estop.scenarios.lane_change()
    # The paper's figures, in the paper's configuration (asked for by name).
    return {
        "lane": lane,
        "base": estop.simulate(
            lane, 15.0, noise=False, record_every=5, profile="constant", law="lqr"
        ),
        "constant20": estop.simulate(
            lane, 20.0, noise=False, record_every=5, profile="constant", law="lqr"
        ),
        "aware20": estop.simulate(lane, 20.0, profile="friction_aware", noise=False, law="lqr"),
        "mc": estop.monte_carlo(
            lane, 15.0, trials=12, seed=1, traces=True, profile="friction_aware", law="lqr"
        ),
    }


def _render(fig: Figure) -> int:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=40)
    return len(buffer.getvalue())


def test_every_figure_renders_headless(runs: dict[str, object]) -> None:
    base, c20, a20, mc = runs["base"], runs["constant20"], runs["aware20"], runs["mc"]
    assert isinstance(base, estop.SimResult)
    assert isinstance(c20, estop.SimResult)
    assert isinstance(a20, estop.SimResult)
    assert isinstance(mc, estop.MonteCarloResult)
    lane = np.asarray(runs["lane"])
    made = [
        figures.min_jerk_vs_cubic(lane, (15.0, 20.0)),
        figures.speed_profiles([base.plan, a20.plan]),
        figures.lane_change_stop(base),
        figures.tracking_errors(base),
        figures.friction_circles(c20),
        figures.friction_circles(a20),
        figures.velocity_profile([c20, a20]),
        figures.monte_carlo_paths(mc),
        figures.monte_carlo_lateral_errors(mc),
        figures.monte_carlo_tire_forces(mc),
        figures.actuator_comparison([("ideal", base), ("other", c20)]),
        figures.path_over_plan(base).figure,
        figures.path_over_plan(mc).figure,
    ]
    for fig in made:
        assert isinstance(fig, Figure)
        assert _render(fig) > 1000


def test_figures_never_import_pyplot() -> None:
    """In a fresh interpreter (other tests' libraries may import pyplot here): the figures and
    the report use the Figure API only."""
    code = (
        "import sys, estop, estop.figures as f, estop.paper_report\n"
        "w = estop.scenarios.lane_change()\n"
        "r = estop.simulate(w, 8.0, noise=False, record_every=20)\n"
        "f.lane_change_stop(r).savefig(__import__('io').BytesIO(), format='png')\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=120
    )
    assert done.returncode == 0, done.stderr


def test_friction_figure_draws_both_axles_and_marks_the_excursion(
    runs: dict[str, object],
) -> None:
    c20 = runs["constant20"]
    assert isinstance(c20, estop.SimResult)
    fig = figures.friction_circles(c20)
    front, rear = fig.axes
    assert "Front" in front.get_title()
    assert "Rear" in rear.get_title()
    labels = [str(line.get_label()) for line in front.get_lines()]
    assert any(label.startswith("outside") for label in labels)
    # The force trajectory is the recorded (F_y, F_x).
    force = next(line for line in front.get_lines() if line.get_label() == "force")
    assert np.array_equal(force.get_xdata(), c20.front.fy)
    assert np.array_equal(force.get_ydata(), c20.front.fx)


def test_monte_carlo_figures_use_one_collection_per_layer(runs: dict[str, object]) -> None:
    mc = runs["mc"]
    assert isinstance(mc, estop.MonteCarloResult)
    fig = figures.monte_carlo_tire_forces(mc)
    raw_front = fig.axes[0]
    collections = [c for c in raw_front.collections if isinstance(c, LineCollection)]
    # Each trial's own friction circle, then each trial's forces.
    assert [len(c.get_segments()) for c in collections] == [mc.trials, mc.trials]
    radii = [np.hypot(*s[0]) for s in collections[0].get_segments()]
    p = mc.parameters
    expected = p["mu"] * p["m"] * 9.80665 * p["b"] / (p["a"] + p["b"])
    assert np.allclose(radii, expected)
    paths = figures.monte_carlo_paths(mc).axes[0]
    (lines,) = [c for c in paths.collections if isinstance(c, LineCollection)]
    assert len(lines.get_segments()) == mc.trials


def test_plan_comparison_shows_the_three_profiles_and_the_bound_for_each_vehicle() -> None:
    lane = estop.scenarios.lane_change()
    vehicles = [("paper", estop.Vehicle.paper()), ("MKZ", estop.Vehicle.mkz())]
    fig = figures.plan_comparison(lane, 20.0, vehicles)
    assert _render(fig) > 1000
    # Row-major: the speed row, then the utilisation row.
    speed_axes, utilisation_axes = fig.axes[:2], fig.axes[2:]
    assert len(speed_axes) == len(utilisation_axes) == 2
    for (_, vehicle), ax in zip(vehicles, utilisation_axes, strict=True):
        bound, _ = estop.utilization_bound(lane, 20.0, vehicle=vehicle)
        labels = [line.get_label() for line in ax.get_lines()]
        for profile in figures.PROFILES:
            plan = estop.plan_stop(lane, 20.0, profile=profile, vehicle=vehicle)
            # Each curve's peak is the plan's (to the figure's sampling) and says its verdict.
            (line,) = [x for x in ax.get_lines() if str(x.get_label()).startswith(f"{profile}:")]
            assert np.max(line.get_ydata()) == pytest.approx(
                plan.peak_worse_axle_utilization, rel=2e-2
            )
            assert str(line.get_label()).endswith(plan.verdict)
        assert f"bound {bound:.3f}" in labels
    with pytest.raises(ValueError, match="vehicles"):
        figures.plan_comparison(lane, 20.0, [])
