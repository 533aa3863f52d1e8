"""The road's friction as an interval [mu_min, mu]: plans judged at mu_min.

References: eq. (20) divides the force demand by μ, so the constant plan (whose trajectory does
not depend on μ) uses u·μ_a/μ_b of the circle at μ_b when it uses u at μ_a (a closed form);
the interval's single-value case is today's planning, bit for bit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import estop
from estop import cli
from estop.inputs import InputFileError, load_scenario

W = estop.scenarios.lane_change()
PROFILES = ("constant", "friction_aware", "optimal")


def _same_plan(a: estop.Plan, b: estop.Plan) -> None:
    assert a.verdict == b.verdict
    assert a.peak_worse_axle_utilization == b.peak_worse_axle_utilization
    t = np.linspace(0.0, a.trajectory.duration, 50)
    assert np.array_equal(a.trajectory.sample(t).position, b.trajectory.sample(t).position)


@pytest.mark.parametrize("profile", PROFILES)
def test_a_single_value_interval_is_todays_plan(profile: str) -> None:
    # The paper's reproduction is unchanged: (mu, mu) and mu plan the same stop, bit for bit.
    for mu in (1.0, 0.7):
        _same_plan(
            estop.plan_stop(W, 15.0, profile=profile, mu=(mu, mu)),
            estop.plan_stop(W, 15.0, profile=profile, mu=mu),
        )
    default = estop.plan_stop(W, 15.0, profile=profile)
    assert default.mu_interval == (1.0, 1.0)
    assert default.mu == estop.DEFAULTS["mu"]
    _same_plan(default, estop.plan_stop(W, 15.0, profile=profile, mu=1.0))


@pytest.mark.parametrize("profile", PROFILES)
def test_an_interval_is_judged_at_its_bottom(profile: str) -> None:
    interval = estop.plan_stop(W, 18.0, profile=profile, mu=(0.5, 1.0))
    nominal = estop.plan_stop(W, 18.0, profile=profile, mu=1.0)
    # The nominal road's plan (eq. 20 scales every demand as 1/μ: the least demanding shape
    # is the same at μ_min), its demand judged at μ_min.
    t = np.linspace(0.0, nominal.trajectory.duration, 50)
    assert np.array_equal(
        interval.trajectory.sample(t).position, nominal.trajectory.sample(t).position
    )
    assert interval.mu == 0.5
    assert interval.mu_interval == (0.5, 1.0)
    assert interval.peak_worse_axle_utilization == pytest.approx(
        2.0 * nominal.peak_worse_axle_utilization, rel=1e-9
    )
    assert interval.worse_axle_at_nominal == pytest.approx(
        nominal.peak_worse_axle_utilization, rel=1e-9
    )
    # 18 m/s on the lane change asks more than any tyre at μ 0.5 gives (the bound says so
    # independently of the profiles), and the verdict says so before the trigger.
    assert min(estop.utilization_bound(W, 18.0, mu=0.5)) > 1.0
    assert interval.verdict == "infeasible"
    assert nominal.verdict != "infeasible" or profile == "constant"
    statement = interval.verdict_statement
    assert statement.startswith("infeasible at μ_min 0.5 (μ in [0.5, 1])"), statement
    assert f"μ ≥ {interval.feasible_down_to:.3f}" in statement


def test_feasible_down_to_is_the_lowest_mu_that_keeps_the_margin() -> None:
    # The constant plan does not depend on μ: just above the threshold it is feasible, just
    # below it marginal (eq. 20, closed form u μ / margin).
    plan = estop.plan_stop(W, 15.0, mu=(0.5, 1.0))
    threshold = plan.feasible_down_to
    assert threshold == pytest.approx(plan.peak_worse_axle_utilization * 0.5 / 0.9, rel=1e-12)
    assert estop.plan_stop(W, 15.0, mu=threshold * 1.001).verdict == "feasible"
    assert estop.plan_stop(W, 15.0, mu=threshold * 0.999).verdict == "marginal"
    exact = estop.plan_stop(W, 13.4, profile="friction_aware", mu=1.0)
    assert exact.verdict_statement.startswith("feasible at μ 1: the worse axle uses")


@given(
    low=st.floats(0.2, 2.0),
    high=st.floats(0.2, 2.0),
    speed=st.floats(8.0, 20.0),
)
def test_the_constant_plans_demand_scales_as_one_over_mu(
    low: float, high: float, speed: float
) -> None:
    low, high = min(low, high), max(low, high)
    plan = estop.plan_stop(W, speed, mu=(low, high))
    at_top = estop.plan_stop(W, speed, mu=high)
    assert plan.worse_axle_at_nominal == pytest.approx(at_top.peak_worse_axle_utilization, rel=1e-9)
    verdict_at_bottom = estop.plan_stop(W, speed, mu=low).verdict
    assert plan.verdict == verdict_at_bottom


BAD = [
    ((1.0, 0.8), "above its nominal"),
    ((0.8,), "got 1 value"),
    ((), "got 0 values"),
    ((0.5, 0.7, 1.0), "got 3 values"),
    ((math.nan, 1.0), "finite"),
    ((0.0, 1.0), "> 0"),
    ((-0.5, 1.0), "> 0"),
    ((0.5, 3.0), "above 2"),
]


@pytest.mark.parametrize(("mu", "words"), BAD, ids=[str(b[0]) for b in BAD])
@pytest.mark.parametrize(
    "call",
    [
        lambda mu: estop.plan_stop(W, 15.0, mu=mu),
        lambda mu: estop.utilization_bound(W, 15.0, mu=mu),
        lambda mu: estop.max_entry_speed(W, mu=mu),
        lambda mu: estop.simulate(W, 15.0, mu=mu),
        lambda mu: estop.monte_carlo(W, 15.0, trials=2, mu=mu),
    ],
    ids=["plan_stop", "utilization_bound", "max_entry_speed", "simulate", "monte_carlo"],
)
def test_a_bad_interval_is_a_planning_error_naming_mu(call, mu, words: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(estop.PlanningError, match="`mu`") as e:
        call(mu)
    assert words in str(e.value)


def test_a_string_is_a_type_error_naming_mu() -> None:
    for bad in ("0.8", b"1", (0.5, "1")):
        with pytest.raises(TypeError, match="`mu`"):
            estop.plan_stop(W, 15.0, mu=bad)  # type: ignore[arg-type]


def test_simulate_and_the_campaign_carry_the_interval() -> None:
    r = estop.simulate(W, 13.4, mu=(0.8, 1.0), profile="friction_aware")
    assert r.plan.mu_interval == (0.8, 1.0)
    assert r.plan.mu == 0.8
    # The paper's plant with no μ of its own runs on the worst road of the interval.
    assert r.plant["mu"] == 0.8
    mc = estop.monte_carlo(W, 13.4, trials=4, seed=3, mu=(0.8, 1.0), plant="realistic")
    assert mc.plan.mu_interval == (0.8, 1.0)
    assert mc.scenario.mu == (0.8, 1.0)
    again = mc.scenario.rerun(2)
    assert again.summary["max_lateral_error"] == mc.max_lateral_error[2]
    gateway = estop.monte_carlo(W, 13.4, trials=2, seed=3, mu=(0.8, 1.0), loop="gateway")
    assert gateway.plan.mu_interval == (0.8, 1.0)


def test_the_cli_plans_at_mu_min_and_names_the_entry_speeds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["plan", "--speeds", "18", "--mu-min", "0.5", "--out", str(tmp_path / "plan")]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "(mu in [0.5, 1], judged at mu_min 0.5)" in out
    assert "infeasible at mu_min" in out
    assert "largest entry speed whose plan keeps the" in out
    code = cli.main(
        [
            "plan",
            "--speeds",
            "13.4",
            "--mu",
            "0.8",
            "--mu-min",
            "0.9",
            "--out",
            str(tmp_path / "bad"),
        ]
    )
    assert code == 2


def test_a_scenario_file_gives_mu_min_checked_at_its_line(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text("[scenario]\nspeed = 15.0\npoints = [[0, 0], [50, 0]]\nmu_min = 0.6\n")
    s = load_scenario(path)
    assert s.mu_min == 0.6
    assert s.friction == (0.6, 1.0)
    for value, words in (("1.2", "must not exceed mu"), ("0.0", "> 0"), ("nan", "finite")):
        path.write_text(f"[scenario]\nspeed = 15.0\npoints = [[0, 0], [50, 0]]\nmu_min = {value}\n")
        with pytest.raises(InputFileError, match=r"s\.toml:4: \[scenario\] mu_min") as e:
            load_scenario(path)
        assert words in str(e.value)


def test_the_interval_changes_the_verdict_not_the_stop() -> None:
    # A stop judged for [0.8, 1.0] is the stop planned at 1.0: the same shape (eq. 20 scales
    # every demand by 1/μ) tracked by a law that assumes the nominal μ (the realistic
    # campaign's evidence, `StopOptions::nominal_mu`), whatever the plant.
    plant = estop.PlantSettings(mu=0.9)
    for law in ("mpc", "lqr"):
        interval = estop.simulate(W, 13.4, profile="constant", mu=(0.8, 1.0), plant=plant, law=law)
        exact = estop.simulate(W, 13.4, profile="constant", mu=1.0, plant=plant, law=law)
        assert interval.summary["max_lateral_error"] == exact.summary["max_lateral_error"], law
        assert np.array_equal(interval.position, exact.position), law
    for profile in PROFILES:
        for loop in ("core", "gateway"):
            runs = [
                estop.monte_carlo(
                    W, 15.0, trials=2, seed=5, profile=profile, mu=mu, plant="realistic", loop=loop
                )
                for mu in ((0.5, 1.0), 1.0)
            ]
            assert np.array_equal(runs[0].max_lateral_error, runs[1].max_lateral_error), (
                profile,
                loop,
            )
            assert " at μ_min 0.5 (μ in [0.5, 1])" in runs[0].plan.verdict_statement
