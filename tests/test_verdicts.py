"""estop.verdicts: limits, checks, findings, the verdict of a run and strict JSON."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import estop
from estop import verdicts
from estop.verdicts import LATERAL_ERROR, STOP_ERROR, UTILIZATION, check_limit, strict_json


def test_limits_have_documented_defaults_and_options() -> None:
    assert {k: lim.default for k, lim in verdicts.LIMITS.items()} == {
        "max_lateral_error": 0.15,
        "max_stop_error": 0.5,
        "max_utilization": 0.99,
        "max_reaction_time": 0.1,
        "max_command_gap": 0.1,
    }
    # Each limit bounds one quantity of the schema (or of a replay), named as it is everywhere.
    assert [lim.name for lim in verdicts.LIMITS.values()] == [
        "max_lateral_error",
        "stop_error",
        "max_utilization",
        "reaction_time",
        "command_gap",
    ]
    schema = set(estop.simulation.TRIAL_FIELDS)
    assert {"max_lateral_error", "stop_error", "max_utilization"} <= schema
    assert [lim.option for lim in verdicts.SIMULATION_LIMITS] == [
        "--max-lateral-error",
        "--max-stop-error",
        "--max-utilization",
    ]
    assert verdicts.resolve_limits({"max_stop_error": 0.2, "max_utilization": None}) == {
        "max_lateral_error": 0.15,
        "max_stop_error": 0.2,
        "max_utilization": 0.99,
    }
    # Strictly inside the friction circle, the core's own failure limit.
    assert UTILIZATION.default == estop.DEFAULTS["utilization_limit"] < 1.0


@given(
    measured=st.floats(0.0, 10.0, allow_nan=False),
    bound=st.floats(1e-6, 10.0, allow_nan=False),
)
def test_a_limit_passes_exactly_when_the_measurement_is_within_it(
    measured: float, bound: float
) -> None:
    c = check_limit(STOP_ERROR, measured, bound)
    assert c.passed == (measured <= bound * (1 + verdicts.TOLERANCE) + 1e-12)
    line = c.line()
    assert line.startswith("PASS" if c.passed else "FAIL")
    assert (" <= " in line) == c.passed
    # The printed values tell a failure from a pass however close they are.
    shown, limit = STOP_ERROR.format_pair(measured, bound)
    assert f"{shown} {'<=' if c.passed else '>'} {limit}" in line
    if not c.passed:
        assert shown != limit


def test_a_measurement_that_is_missing_or_not_finite_fails() -> None:
    for value in (math.nan, math.inf, None):
        c = check_limit(LATERAL_ERROR, value, 0.15)
        assert not c.passed
        assert c.measured is None
        assert c.detail
    assert "not measurable (nan)" in check_limit(LATERAL_ERROR, math.nan, 0.15).line()


def test_near_equal_values_show_enough_digits() -> None:
    # "1.000 > 1.000" would read as a contradiction.
    line = check_limit(UTILIZATION, 1.0000004, 1.0).line()
    assert "1.0000004 > 1.0000000" in line
    # One unit per quantity: a length in m beside its bound in m, never cm beside m.
    assert "0.007 m <= 0.150 m" in check_limit(LATERAL_ERROR, 0.0073, 0.15).line()
    assert "23.262 m > 0.150 m" in check_limit(LATERAL_ERROR, 23.262, 0.15).line()
    # Equal to the last bit but one: every digit, and why it passes.
    line = check_limit(UTILIZATION, 1.0000000000000002, 1.0).line()
    assert "1.0000000000000002 <= 1 (within the checks' relative tolerance 1e-9)" in line
    assert verdicts.circle(1.0000000000000002) == "on the friction circle: the tyre saturates"
    assert verdicts.circle(1.054) == "outside the friction circle"
    assert verdicts.circle(0.9).startswith("inside the friction circle (10.0 % margin")
    assert "no load" in verdicts.circle(math.inf)
    assert "inf" not in verdicts.worse_axle(math.inf)
    # A saturating tyre at 1 + 1e-15 is on the circle (the core's limit checks allow 1e-9).
    assert check_limit(UTILIZATION, 1.0 + 1e-15, 1.0).passed
    assert not check_limit(UTILIZATION, 1.0 + 1e-6, 1.0).passed


@given(
    heading=st.floats(-math.pi, math.pi),
    beyond=st.floats(-20.0, 20.0),
    lateral=st.floats(-5.0, 5.0),
    length=st.floats(1.0, 100.0),
)
def test_overshoot_is_the_distance_past_the_end_along_the_last_direction(
    heading: float, beyond: float, lateral: float, length: float
) -> None:
    u = np.array([math.cos(heading), math.sin(heading)])
    n = np.array([-u[1], u[0]])
    path = np.array([[3.0, -2.0], [3.0, -2.0] + length * u])
    stop = path[-1] + beyond * u + lateral * n
    assert verdicts.overshoot(path, stop)[0] == pytest.approx(beyond, abs=1e-9)


def test_the_verdict_of_a_simulated_stop_matches_its_numbers() -> None:
    w = estop.scenarios.lane_change()
    limits = verdicts.resolve_limits({})
    good = estop.simulate(w, 15.0, noise=False)
    v = verdicts.simulation_verdict(good, w, limits)
    assert v.passed
    assert v.exit_code == verdicts.EXIT_PASS
    assert [c.measured for c in v.checks[:3]] == [
        good.max_lateral_error,
        good.stop_error,
        max(good.max_front_utilization, good.max_rear_utilization),
    ]
    assert v.findings == ()
    # The paper's Figure 10 (its configuration, asked for): outside the circle.
    bad = estop.simulate(w, 20.0, noise=False, profile="constant", law="lqr")
    v = verdicts.simulation_verdict(bad, w, limits)
    assert not v.passed
    assert v.exit_code == verdicts.EXIT_FAIL
    assert [c.key for c in v.checks if not c.passed] == ["max_utilization"]
    assert [f.code for f in v.findings] == ["exceeds_friction", "overshoots_path"]
    assert v.lines()[-1] == "verdict: FAIL (1 of 4 checks failed, exit code 1)"
    document = v.as_dict()
    assert json.loads(strict_json(document)) == json.loads(json.dumps(document))


def test_a_campaign_is_judged_by_its_worst_trial() -> None:
    w = estop.scenarios.lane_change()
    mc = estop.monte_carlo(w, 15.0, trials=4, seed=3)
    worst = float(mc.max_lateral_error.max())
    ok = verdicts.campaign_verdict(mc, verdicts.resolve_limits({"max_lateral_error": worst}))
    assert ok.passed
    tight = verdicts.campaign_verdict(
        mc, verdicts.resolve_limits({"max_lateral_error": 0.999999 * worst})
    )
    assert [c.key for c in tight.checks if not c.passed] == ["max_lateral_error"]
    assert "1 trials over the limit" in tight.checks[0].detail


def refuse(name: str) -> Any:
    raise AssertionError(f"{name} in strict JSON")


def test_strict_json_has_no_nan_or_infinity_and_says_why() -> None:
    doc = {
        "a": math.nan,
        "b": {"rate": math.inf, "ok": np.float64(2.5), "n": np.int64(3)},
        "c": [1.0, -math.inf, np.array([0.5, np.nan])],
        "d": (True, None, "x"),
    }
    text = strict_json(doc, {"b.rate": "unlimited"})
    parsed = json.loads(text, parse_constant=refuse)
    assert parsed["a"] is None
    assert parsed["b"] == {"rate": None, "ok": 2.5, "n": 3}
    assert parsed["c"] == [1.0, None, [0.5, None]]
    assert parsed["d"] == [True, None, "x"]
    assert parsed["null_reasons"] == {
        "a": "not a finite number (nan)",
        "b.rate": "unlimited",
        "c[1]": "not a finite number (-inf)",
        "c[2][1]": "not a finite number (nan)",
    }
    assert "null_reasons" not in json.loads(strict_json({"x": 1.0}))
    with pytest.raises(TypeError, match="`value`: object at y is not JSON"):
        strict_json({"y": object()})
