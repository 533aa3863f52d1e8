"""The `estop` command line: exit codes, files written, bad files rejected clearly."""

from __future__ import annotations

import io
import json
import shlex
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import estop
from estop import campaign, cli, verdicts


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """A CSV the CLI wrote: headers ``name [unit]``, one column per name."""
    names = [h.split(" [")[0] for h in path.read_text().splitlines()[0].split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return dict(zip(names, data.T, strict=True))


def test_demo_writes_the_plan_summary_and_the_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sil = tmp_path / "no-sil"
    argv = ["demo", "--out", str(tmp_path), "--trials", "6", "--sil", str(sil)]
    assert cli.main([*argv, "--reliability", str(tmp_path / "none.json")]) == 0
    for name in ("fig5_min_jerk_vs_cubic.png", "speed_profiles.png", "summary.txt"):
        assert (tmp_path / name).stat().st_size > 0
    rows = json.loads((tmp_path / "summary.json").read_text())
    assert {(r["speed"], r["profile"]) for r in rows} == {
        (s, p) for s in (13.4, 15.0, 20.0) for p in ("constant", "friction_aware", "optimal")
    }
    # With brake efficiency 0.85 the friction-aware plan's rear axle is beyond its loaded
    # circle at 20 m/s (its |a| stays below mu g); the optimal plan's axles stay inside.
    exceeding = {(r["speed"], r["profile"]) for r in rows if r["exceeds_friction"]}
    assert exceeding == {(20.0, "constant"), (20.0, "friction_aware")}
    verdict = {(r["speed"], r["profile"]): r["verdict"] for r in rows}
    assert verdict[(15.0, "optimal")] == "feasible"
    assert verdict[(20.0, "friction_aware")] == "infeasible"
    page = (tmp_path / "report.html").read_text(encoding="utf-8")
    # One self-contained page: every figure embedded, nothing fetched.
    assert page.count("data:image/png;base64,") == 13
    assert 'src="http' not in page
    assert "<script" not in page
    for fig in ("Figure 5", "Figure 7", "Figure 8", "Figure 10", "Figure 11", "Figure 12"):
        assert fig in page
    for fig in ("Figure 13", "Figure 14", "Figure 18", "≈ 5 cm", "≈ 10 cm", "700 Hz", "0.5 s"):
        assert fig in page
    results = json.loads((tmp_path / "report.json").read_text())["rows"]
    safe = {r["quantity"]: r["safe"] for r in results}
    reproduces = {r["quantity"]: r["reproduces"] for r in results}
    assert safe["Peak |e1|, 15 m/s, constant, exact parameters, no noise"].startswith("pass")
    assert safe["Peak front utilisation, 20 m/s, friction-aware profile"] == "pass"
    # The paper's 20 m/s constant stop leaves the circle: reproduced, and not safe.
    const20 = "Peak front utilisation, 20 m/s, constant profile"
    assert reproduces[const20] == "yes"
    assert safe[const20].startswith("fail: max_utilization")
    # Every row with a limit has a verdict: only the reproduction question, the tails'
    # quantiles (distributions; the failure rows beside them judge) and the times have none.
    unjudged = {r["quantity"] for r in results if not r["safe"]}
    assert all(
        q == "Reproduces the paper?"
        or q.startswith(("Wall time", "Trajectory QP", "Closed-loop step"))
        or q.endswith("(paper / realistic plant)")
        for q in unjudged
    ), unjudged
    assert "No SIL result in" in page
    assert "No rare-event result in" in page
    assert "Summary: is it safe?" in page
    assert "reproduces the paper?" in page
    assert "Why our tracking errors are far below the paper" in page
    assert "Why the drive-by-wire actuator model changes the tracking error" in page
    shown = capsys.readouterr()
    assert "13.4" in shown.out
    # Each of the report's two campaigns counts its own --trials (not 12 for both).
    progress = [line.split(",")[0] for line in shown.err.splitlines() if " campaign: " in line]
    assert progress == ["paper campaign: 6/6 trials", "realistic campaign: 6/6 trials"]


def test_simulate_writes_figures_summary_and_time_series(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    code = cli.main(["simulate", "--speed", "15", "--no-noise", "--out", str(out)])
    assert code == 0
    for name in (
        "fig7_lane_change_stop.png",
        "fig8_tracking_errors.png",
        "fig10_11_tire_forces.png",
        "velocity.png",
        "summary.txt",
    ):
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["profile"] == estop.DEFAULTS["profile"] == "friction_aware"
    assert summary["settings"]["law"] == estop.DEFAULTS["law"] == "mpc"
    assert not summary["settings"]["noise"]
    assert summary["results"]["max_lateral_error"] <= 0.02
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["t [s]", "x [m]", "y [m]", "heading [rad]", "vx [m/s]"]
    data = read_csv(out / "timeseries.csv")
    assert data["t"][0] == 0.0
    assert data["vx"][-1] == 0.0
    assert np.abs(data["lateral_error"]).max() == pytest.approx(
        summary["results"]["max_lateral_error"], rel=1e-8
    )


def test_simulate_from_files_and_options(tmp_path: Path) -> None:
    csv = tmp_path / "path.csv"
    csv.write_text("x,y\n" + "\n".join(f"{5 * i},0" for i in range(9)) + "\n")
    out = tmp_path / "a"
    args = ["simulate", "--waypoints", str(csv), "--speed", "10", "--format", "npz"]
    assert cli.main([*args, "--profile", "friction-aware", "--out", str(out)]) == 0
    with np.load(out / "timeseries.npz") as z:
        assert abs(z["y"]).max() < 0.01
    toml = tmp_path / "s.toml"
    toml.write_text(
        '[scenario]\nname = "straight"\nspeed = 12.0\nmu = 0.8\nnoise = false\n'
        'waypoints = "path.csv"\n'
    )
    out = tmp_path / "b"
    assert (
        cli.main(["simulate", "--scenario", str(toml), "--actuators", "dbw", "--out", str(out)])
        == 0
    )
    settings = json.loads((out / "summary.json").read_text())["settings"]
    assert settings["scenario"] == "straight"
    assert settings["speed"] == 12.0
    assert settings["mu"] == 0.8
    assert settings["steering_actuator"]["time_constant_s"] == 0.05


def test_monte_carlo_writes_trials_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "mc"
    args = ["monte-carlo", "--trials", "7", "--seed", "1", "--chunk", "3", "--plant", "paper"]
    args += ["--out", str(out)]
    assert cli.main(args) == 0
    for name in (
        "fig12_monte_carlo_paths.png",
        "fig13_monte_carlo_lateral_errors.png",
        "fig14_monte_carlo_tire_forces.png",
        "exceedance.png",
    ):
        assert (out / name).stat().st_size > 0
    trials = read_csv(out / "trials.csv")
    assert np.array_equal(trials["trial"], np.arange(7))
    assert (trials["brake_efficiency"] == 0.85).all()
    s = json.loads((out / "summary.json").read_text())["results"]
    assert s["trials"] == 7
    assert s["violated"] == 0
    # One name per quantity: the worst of the per-trial field, under the field's name.
    assert s["worst"]["max_lateral_error"] == pytest.approx(
        trials["max_lateral_error"].max(), rel=1e-8
    )
    # Chunked or not, the same trials (the CLI's chunks are one campaign).
    out2 = tmp_path / "mc2"
    assert cli.main([*args[:-2], "--chunk", "100", "--no-figures", "--out", str(out2)]) == 0
    again = read_csv(out2 / "trials.csv")
    assert again.keys() == trials.keys()
    assert all(np.array_equal(again[k], trials[k]) for k in trials)


def test_the_realistic_campaign_reports_tails_and_re_runnable_worst_trials(
    tmp_path: Path,
) -> None:
    out = tmp_path / "real"
    args = ["monte-carlo", "--trials", "12", "--seed", "3", "--speed", "13.4", "--mu-range"]
    args += ["0.85", "1.0", "--chunk", "5", "--no-figures", "--out", str(out)]  # figures: above
    code = cli.main(args)
    summary = json.loads((out / "summary.json").read_text())
    # Today's LQR loses some of these stops: the verdict says so in its exit code.
    assert code == summary["verdict"]["exit_code"] == (0 if summary["verdict"]["passed"] else 1)
    assert summary["settings"]["plant"] == "realistic"
    assert summary["settings"]["realistic"]["mu_range"] == [0.85, 1.0]
    q = summary["quantiles"]["max_lateral_error"]
    assert set(q) == {"unit", "p50", "p90", "p99", "p99.9", "max"}
    assert q["p50"]["low"] <= q["p50"]["value"] <= q["p50"]["high"]
    f = summary["failure_probability"]
    assert f["trials"] == 12
    assert f["clopper_pearson"][0] <= f["estimate"] <= f["clopper_pearson"][1]
    trials = read_csv(out / "trials.csv")
    assert ((trials["mu"] >= 0.85) & (trials["mu"] <= 1.0)).all()
    worst = summary["worst_trials"][0]
    assert worst["max_lateral_error"] == trials["max_lateral_error"].max()
    # Its command re-runs it alone, to the same numbers.
    argv = shlex.split(worst["command"])
    assert argv[:4] == ["estop", "simulate", "--trial", worst["trial"]]
    argv[argv.index("--out") + 1] = str(tmp_path / "alone")
    code = cli.main([*argv[1:], "--no-figures"])
    alone = json.loads((tmp_path / "alone" / "summary.json").read_text())
    assert code == alone["verdict"]["exit_code"]
    assert alone["trial"] == worst["trial"]
    assert alone["results"]["max_lateral_error"] == worst["max_lateral_error"]
    assert alone["drawn"]["mu"] == worst["drawn"]["mu"]
    assert alone["drawn"]["tire"] == worst["drawn"]["tire"] == "fiala"  # by name, not 1.0
    series = read_csv(tmp_path / "alone" / "timeseries.csv")
    assert np.abs(series["lateral_error"]).max() == pytest.approx(
        worst["max_lateral_error"], rel=1e-8
    )


def test_a_rare_event_estimate_writes_its_most_likely_failure_and_re_runs_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`estop monte-carlo --method`: the estimate, the failing point nearest the nominal trial
    and the line that re-runs it alone, to the same margin; on the paper's plant too (its
    input space has 7 coordinates, the realistic plant's 19)."""
    base = ["monte-carlo", "--method", "crude", "--max-simulations", "60", "--seed", "2"]
    base += ["--law", "lqr"]
    # No failure in 60 stops on the paper's plant at 16 m/s: a bound, and no point.
    out = tmp_path / "bound"
    assert cli.main([*base, "--speed", "16", "--plant", "paper", "--out", str(out)]) == 0
    estimate = json.loads((out / "summary.json").read_text())["estimate"]
    assert not estimate["converged"]
    assert estimate["failures"] == 0
    assert estimate["interval"] == [0.0, estimate["probability"]]
    assert "p_fail <= (no failure reached: a bound)" in capsys.readouterr().out
    assert not (out / "most_likely_failure.json").exists()
    for plant, speed, d in (("realistic", "16", 19), ("paper", "20", 7)):
        out = tmp_path / plant
        args = [*base, "--speed", speed, "--plant", plant, "--out", str(out)]
        assert cli.main(args) == 0
        text = capsys.readouterr().out
        estimate = json.loads((out / "summary.json").read_text())["estimate"]
        assert estimate["method"] == "crude"
        assert estimate["simulations"] == 60
        assert estimate["dimension"] == d
        low, high = estimate["interval"]
        assert low <= estimate["probability"] <= high
        assert f"p_fail {estimate['probability']:.3g}" in text
        # The LQR leaves the path in some of these stops (on the paper's plant at 20 m/s,
        # in all).
        assert estimate["failures"] > 0
        point = json.loads((out / "most_likely_failure.json").read_text())
        assert len(point["u"]) == len(point["names"]) == d
        assert point["margin"] <= 0.0
        line = estimate["most_likely_failure"]["command"]
        assert line in text
        argv = shlex.split(line)
        assert argv[:2] == ["estop", "simulate"]
        assert argv[argv.index("--u") + 1] == str(out / "most_likely_failure.json")
        argv[argv.index("--out") + 1] = str(tmp_path / f"{plant}-alone")
        assert cli.main([*argv[1:], "--no-figures"]) == 1  # the run fails, as estimated
        alone = json.loads((tmp_path / f"{plant}-alone" / "summary.json").read_text())
        assert alone["point"]["margin"] == point["margin"]
        capsys.readouterr()


def test_falsify_writes_the_worst_case_and_its_exit_code_says_whether_it_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "f"
    args = ["falsify", "--speed", "16", "--law", "lqr", "--radius", "3", "--budget", "40"]
    code = cli.main([*args, "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())["worst_case"]
    assert code == (1 if summary["margin"] <= 0 else 0)
    assert summary["simulations"] <= 40
    assert summary["radius"] == 3.0
    worst = json.loads((out / "worst_case.json").read_text())
    assert np.linalg.norm(worst["u"]) <= 3.0 + 1e-9
    assert worst["margin"] == summary["margin"]
    assert summary["command"] in capsys.readouterr().out
    # --u and --trial each name a run: both is a usage error.
    bad = ["simulate", "--speed", "16", "--u", str(out / "worst_case.json"), "--trial", "0:1"]
    assert cli.main([*bad, "--out", str(tmp_path / "both")]) == 2
    assert not (tmp_path / "both").exists()


def test_an_unreachable_scheduler_fails_fast_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("distributed")
    import socket
    import time

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "never"
    start = time.perf_counter()
    code = cli.main(
        [
            "monte-carlo",
            "--trials",
            "4",
            "--scheduler",
            f"tcp://127.0.0.1:{port}",
            "--scheduler-timeout",
            "2",
            "--out",
            str(out),
        ]
    )
    assert code == 2
    assert time.perf_counter() - start < 30
    err = capsys.readouterr().err
    assert "invalid --scheduler: cannot reach the Dask scheduler" in err
    assert f"127.0.0.1:{port}" in err
    assert not out.exists()  # --out is checked first, created only once the campaign ran


def test_progress_bar_on_a_terminal_a_line_per_chunk_elsewhere(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["monte-carlo", "--trials", "5", "--chunk", "2", "--no-figures", "--plant", "paper"]
    args += ["--out", str(tmp_path)]
    assert cli.main(args) == 0
    err = capsys.readouterr().err  # not a terminal here: one line per chunk, no bar
    lines = [line for line in err.splitlines() if line.startswith("monte-carlo:")]
    assert [line.split(",")[0] for line in lines] == [
        "monte-carlo: 2/5 trials",
        "monte-carlo: 4/5 trials",
        "monte-carlo: 5/5 trials",
    ]
    assert "\r" not in err
    assert "[" not in err
    assert cli.main([*args, "--no-progress"]) == 0
    assert capsys.readouterr().err == ""
    shown: list[str] = []

    class Tty:
        def write(self, s: str) -> int:
            shown.append(s)
            return len(s)

        def flush(self) -> None:
            pass

    bar = campaign.Progress(10, Tty(), enabled=True)  # type: ignore[arg-type]
    bar.update(5)
    bar.close()
    assert "5/10" in "".join(shown)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("x,y\n0,0\n1,a\n", ":3: not a number"),
        ("x,y\n0,0\n", "at least 2 waypoints"),
        ("0,0,0\n1,1,1\n", "expected 'x,y'"),
    ],
)
def test_bad_waypoint_files_are_rejected_clearly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, message: str
) -> None:
    csv = tmp_path / "bad.csv"
    csv.write_text(content)
    code = cli.main(["simulate", "--waypoints", str(csv), "--speed", "10", "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err
    assert message in err
    assert not (tmp_path / "summary.json").exists()


def test_bad_scenarios_and_missing_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    toml = tmp_path / "s.toml"
    toml.write_text("[scenario]\nspeed = 'fast'\npoints = [[0, 0], [10, 0]]\n")
    assert cli.main(["simulate", "--scenario", str(toml), "--out", str(tmp_path)]) == 2
    assert "s.toml:2: [scenario] speed: must be a number, got 'fast'" in capsys.readouterr().err
    toml.write_text("[scenario\n")
    assert cli.main(["monte-carlo", "--scenario", str(toml), "--out", str(tmp_path)]) == 2
    assert "invalid TOML" in capsys.readouterr().err
    missing = tmp_path / "nope.csv"
    assert cli.main(["simulate", "--waypoints", str(missing), "--speed", "5", "--out", "x"]) == 2
    assert "nope.csv" in capsys.readouterr().err


def test_bad_arguments_exit_with_two(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Each message names the option typed, not the Python argument behind it.
    assert cli.main(["plan", "--speeds", "-3", "--out", str(tmp_path)]) == 2
    assert "estop plan: error: invalid --speeds: " in capsys.readouterr().err
    assert cli.main(["simulate", "--out", str(tmp_path)]) == 2
    assert "--speed is required" in capsys.readouterr().err
    assert cli.main(["simulate", "--speed", "10", "--mu", "-1", "--out", str(tmp_path)]) == 2
    assert "invalid --mu: " in capsys.readouterr().err
    assert cli.main(["monte-carlo", "--trials", "0", "--out", str(tmp_path)]) == 2
    assert "--trials" in capsys.readouterr().err
    assert cli.main(["simulate", "--speed", "10", "--profile", "x", "--out", str(tmp_path)]) == 2
    assert "invalid --profile: " in capsys.readouterr().err
    bad = ["monte-carlo", "--trials", "2", "--chunk", "0", "--out", str(tmp_path)]
    assert cli.main(bad) == 2
    err = capsys.readouterr().err
    assert "estop monte-carlo: error: invalid --chunk: must be at least 1" in err
    mixed = ["monte-carlo", "--trials", "2", "--actuators", "dbw", "--out", str(tmp_path)]
    assert cli.main(mixed) == 2
    assert "--plant paper" in capsys.readouterr().err
    mixed = ["monte-carlo", "--plant", "paper", "--mu-range", "0.5", "1", "--out", str(tmp_path)]
    assert cli.main(mixed) == 2
    assert "--plant realistic" in capsys.readouterr().err
    bad = ["monte-carlo", "--trials", "2", "--mu-range", "0", "1", "--out", str(tmp_path)]
    assert cli.main(bad) == 2
    err = capsys.readouterr().err
    assert "invalid --mu-range: must lie in (0, 2]" in err
    assert "mu_range" not in err
    out = str(tmp_path)
    for argv in (
        ["fly"],
        ["simulate", "--speed", "10"],
        ["simulate", "--speed", "10", "--waypoints", "a.csv", "--scenario", "b.toml", "--out", out],
    ):
        with pytest.raises(SystemExit) as info:
            cli.main(argv)
        assert info.value.code == 2


def test_console_script_runs(tmp_path: Path) -> None:
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("estop")
    done = subprocess.run(
        [str(exe), "simulate", "--speed", "8", "--no-noise", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "max_lateral_error" in done.stdout
    bad = subprocess.run(
        [
            str(exe),
            "simulate",
            "--waypoints",
            str(tmp_path / "none.csv"),
            "--speed",
            "8",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert bad.returncode == 2
    assert "none.csv" in bad.stderr


# --- Verdicts and exit codes -------------------------------------------------------------------


def strict_load(path: Path) -> Any:
    """json.loads that refuses NaN and Infinity (strict RFC 8259)."""

    def refuse(name: str) -> None:
        raise AssertionError(f"{path}: {name} is not JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_a_stop_outside_the_friction_circle_fails_with_exit_code_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The paper's 20 m/s constant stop, asked for by name: it leaves the friction circle
    # (Figure 10).
    paper = ["--profile", "constant", "--law", "lqr"]
    args = [
        "simulate",
        "--speed",
        "20",
        *paper,
        "--no-noise",
        "--no-figures",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(args) == 1
    out = capsys.readouterr().out
    assert "FAIL  max_utilization" in out
    assert "PASS  max_lateral_error" in out
    assert "infeasible plan" in out
    assert "verdict: FAIL (1 of 4 checks failed, exit code 1)" in out
    summary = strict_load(tmp_path / "summary.json")
    verdict = summary["verdict"]
    assert not verdict["passed"]
    assert verdict["exit_code"] == 1
    failed = [c["limit"] for c in verdict["checks"] if not c["passed"]]
    assert failed == ["max_utilization"]
    util = next(c for c in verdict["checks"] if c["limit"] == "max_utilization")
    assert util["measured"] == pytest.approx(
        max(summary["results"]["max_front_utilization"], summary["results"]["max_rear_utilization"])
    )
    assert util["bound"] == estop.DEFAULTS["utilization_limit"]
    assert next(f["code"] for f in verdict["findings"]) == "exceeds_friction"
    assert summary["plan"]["exceeds_friction"]
    assert not summary["plan"]["feasible"]
    assert "Infinity" not in (tmp_path / "summary.json").read_text()
    assert summary["null_reasons"]["settings.steering_actuator.rate_limit"].startswith("unlimited")


def test_limits_are_options_with_defaults(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["simulate", "--speed", "15", "--no-noise", "--no-figures"]
    assert cli.main([*base, "--out", str(tmp_path / "a")]) == 0
    summary = strict_load(tmp_path / "a" / "summary.json")
    assert summary["limits"] == {
        "max_lateral_error": 0.15,
        "max_stop_error": 0.5,
        "max_utilization": estop.DEFAULTS["utilization_limit"],
    }
    assert summary["limits"]["max_utilization"] < 1.0  # a saturated tyre fails
    assert summary["verdict"]["passed"]
    capsys.readouterr()
    # A tighter lateral limit than the run's 0.46 cm fails, the others still pass.
    args = [*base, "--max-lateral-error", "0.002", "--max-utilization", "0.9"]
    assert cli.main([*args, "--out", str(tmp_path / "b")]) == 1
    out = capsys.readouterr().out
    assert "FAIL  max_lateral_error 0.005 m > 0.002 m (--max-lateral-error)" in out
    assert "PASS  max_utilization" in out
    checks = strict_load(tmp_path / "b" / "summary.json")["verdict"]["checks"]
    assert [c["passed"] for c in checks] == [False, True, True, True]
    for bad in ("0", "-1", "nan", "inf", "tiny"):
        with pytest.raises(SystemExit) as info:
            cli.main([*base, "--max-stop-error", bad, "--out", str(tmp_path / "c")])
        assert info.value.code == 2
        assert "--max-stop-error" in capsys.readouterr().err


def test_a_path_too_short_for_the_speed_is_reported_as_infeasible(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = tmp_path / "short.csv"
    csv.write_text("\n".join(f"{5 * i},0" for i in range(6)) + "\n")  # 25 m
    args = ["simulate", "--waypoints", str(csv), "--speed", "20", "--no-noise", "--no-figures"]
    assert cli.main([*args, "--out", str(tmp_path / "o")]) == 1
    out = capsys.readouterr().out
    assert "the brakes can be commanded to give" in out
    assert "beyond the end of the path" in out
    summary = strict_load(tmp_path / "o" / "summary.json")
    codes = [f["code"] for f in summary["verdict"]["findings"]]
    assert codes == ["exceeds_friction", "exceeds_brake_limit", "overshoots_path"]
    assert summary["plan"]["exceeds_brake_limit"]
    # 25 m at 20 m/s needs 8 m/s²; the MKZ's brakes give 4.45: it runs ≈ 20 m past the end.
    assert summary["results"]["overshoot"] == pytest.approx(
        summary["results"]["stop_error"], rel=1e-9
    )
    assert summary["results"]["overshoot"] > 15.0


def test_monte_carlo_judges_its_worst_trial(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["monte-carlo", "--trials", "6", "--seed", "1", "--no-figures", "--no-progress"]
    base += ["--plant", "paper"]
    assert cli.main([*base, "--out", str(tmp_path / "a")]) == 0
    summary = strict_load(tmp_path / "a" / "summary.json")
    trials = read_csv(tmp_path / "a" / "trials.csv")
    lateral = next(c for c in summary["verdict"]["checks"] if c["limit"] == "max_lateral_error")
    assert lateral["measured"] == pytest.approx(trials["max_lateral_error"].max(), rel=1e-8)
    capsys.readouterr()
    # Between the best and the worst trial: the campaign fails, naming how many trials did.
    cut = float(np.median(trials["max_lateral_error"]))
    assert cli.main([*base, "--max-lateral-error", repr(cut), "--out", str(tmp_path / "b")]) == 1
    over = int(np.count_nonzero(trials["max_lateral_error"] > cut))
    assert f"worst of 6 trials; {over} trials over the limit" in capsys.readouterr().out
    # The same campaign on the realistic plant (the default) is judged the same way: its
    # failed stops (off the path by more than path_tolerance) are over the 15 cm limit.
    code = cli.main([*base[:-2], "--out", str(tmp_path / "c")])
    real = strict_load(tmp_path / "c" / "summary.json")
    failures = real["failure_probability"]["failures"]
    assert code == real["verdict"]["exit_code"]
    assert code == 1 or failures == 0
    lateral = next(c for c in real["verdict"]["checks"] if c["limit"] == "max_lateral_error")
    assert lateral["passed"] == (lateral["measured"] <= lateral["bound"] * (1 + 1e-9))


def test_internal_errors_exit_with_three(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "simulate", broken)
    assert cli.main(["simulate", "--speed", "10", "--out", str(tmp_path)]) == 3
    err = capsys.readouterr().err
    assert "estop: internal error: RuntimeError: a bug" in err

    def solver(*args: object, **kwargs: object) -> None:
        raise estop.SolverError("`clarabel`: AlmostSolved")

    monkeypatch.setattr(cli, "simulate", solver)
    assert cli.main(["simulate", "--speed", "10", "--out", str(tmp_path)]) == 3
    assert "a numerical solver failed" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["simulate", "monte-carlo", "plan", "report"])
def test_out_that_is_a_file_or_cannot_be_created_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("")
    extra = {"simulate": ["--speed", "10"], "monte-carlo": ["--trials", "1"]}.get(command, [])
    for out, message in (
        (afile, "exists and is not a directory"),
        (afile / "sub", f"{afile} is not a directory"),
    ):
        assert cli.main([command, *extra, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"estop {command}: error: --out {out}: {message}" in err
        assert "Traceback" not in err


def test_version_and_help_say_units_and_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"estop {estop.__version__}"
    with pytest.raises(SystemExit):
        cli.main(["plan", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "speeds at the trigger, m/s (default: 13.4 15 20" in text
    assert "road friction coefficient μ, dimensionless" in text
    assert "output directory (default out/plan)" in text
    for command in ("simulate", "monte-carlo"):
        with pytest.raises(SystemExit):
            cli.main([command, "--help"])
        text = capsys.readouterr().out
        flat = " ".join(text.split())
        assert "1  a limit failed, or the vehicle did not stop" in text
        assert "3  internal error" in text
        assert "--max-lateral-error M" in text
        assert "(default 0.15 m: the paper's live-test bound" in flat
        assert "--max-reaction-time" not in text  # replay only


def test_estop_monitor_command_line_errors(capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(
        ["monitor", "--interface", "no-such-interface", "--channel", "x", "--count", "1"]
    )
    assert code == 2
    assert "cannot open the no-such-interface bus" in capsys.readouterr().err
    code = cli.main(["monitor", "--interface", "virtual", "--channel", "x", "--count", "0"])
    assert code == 2
    assert "--count must be at least 1" in capsys.readouterr().err
    code = cli.main(
        ["monitor", "--interface", "virtual", "--channel", "quiet", "--duration", "0.2"]
    )
    assert code == 1
    assert "no EstopStatus received" in capsys.readouterr().err


def test_the_model_predictive_law_keeps_a_hard_realistic_stop_on_the_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 18 m/s friction-aware on the realistic plant (Fiala tyres, drive-by-wire actuators): the
    # plan is feasible (0.74 of the worse axle's circle) but the LQR, which knows nothing of
    # the steering lag and delay, spins off the path; the MPC stays on it and stops.
    base = ["simulate", "--speed", "18", "--plant", "realistic", "--profile", "friction-aware"]
    base += ["--no-noise", "--no-figures"]
    assert cli.main([*base, "--law", "lqr", "--out", str(tmp_path / "lqr")]) == 1
    lqr = strict_load(tmp_path / "lqr" / "summary.json")
    assert lqr["settings"]["law"] == "lqr"
    assert lqr["results"]["max_lateral_error"] > 1.0
    assert cli.main([*base, "--law", "mpc", "--out", str(tmp_path / "mpc")]) == 0
    mpc = strict_load(tmp_path / "mpc" / "summary.json")
    assert mpc["settings"]["law"] == "mpc"
    assert mpc["results"]["max_lateral_error"] < 0.15
    assert mpc["results"]["stop_error"] < 0.1
    assert "verdict: PASS" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--speed", "-5"],
        ["simulate", "--speed", "10", "--mu", "0"],
        ["monte-carlo", "--trials", "2", "--mu-range", "0", "1"],
        ["monte-carlo", "--trials", "2", "--chunk", "0"],
        ["plan", "--speeds", "-3"],
        ["report", "--trials", "0"],
    ],
)
def test_nothing_is_created_under_out_before_the_inputs_are_valid(
    tmp_path: Path, argv: list[str]
) -> None:
    out = tmp_path / "a" / "o1"
    assert cli.main([*argv, "--out", str(out)]) == 2
    assert not (tmp_path / "a").exists()


def test_duplicate_waypoints_name_the_file_and_its_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = tmp_path / "path.csv"
    csv.write_text("x,y\n# a comment\n0,0\n5,0\n5,0.0000001\n10,0\n")
    code = cli.main(["simulate", "--waypoints", str(csv), "--speed", "5", "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err
    # Lines of the file, from 1: the header and the comment count.
    assert f"{csv}:5: the waypoint repeats the one on line 4 (0.0001 mm apart; " in err
    assert "at least 1 mm apart" in err
    toml = tmp_path / "s.toml"
    toml.write_text("[scenario]\nspeed = 5.0\npoints = [[0, 0], [5, 0], [5, 0], [9, 0]]\n")
    assert cli.main(["simulate", "--scenario", str(toml), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{toml}:3: [scenario] points: point 3 repeats point 2 (counted from 1; 0 mm" in err


def test_ctrl_c_exits_130_with_one_line(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "mc"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "estop.cli",
            "monte-carlo",
            "--trials",
            "100000",
            "--chunk",
            "5",
            "--no-figures",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stderr is not None
    first = proc.stderr.readline()  # the first chunk's progress line: the campaign runs
    assert first.startswith("monte-carlo: 5/100000 trials"), first
    proc.send_signal(signal.SIGINT)
    start = time.monotonic()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    lines = [line for line in err.splitlines() if not line.startswith("monte-carlo: ")]
    assert lines == ["estop monte-carlo: interrupted (nothing written)"], err
    assert time.monotonic() - start < 60
    assert not out.exists()


def test_every_subcommand_has_a_description_and_shows_its_defaults() -> None:
    import argparse

    parser = cli.build_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert set(commands.choices) == {
        "plan", "simulate", "monte-carlo", "falsify", "report", "demo", "monitor", "replay",
    }  # fmt: skip
    for name, sub in commands.choices.items():
        assert sub.description, name
        for action in sub._actions:
            if not action.option_strings or action.default in (None, False, argparse.SUPPRESS):
                continue
            assert "default" in (action.help or ""), (name, action.option_strings)


def test_one_vocabulary_and_one_unit_on_every_screen(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from estop.simulation import FIELD_UNITS, TRIAL_FIELDS

    # The names the CLI prints are the names it accepts: lag_lqr and lag-lqr alike.
    for law in ("lag_lqr", "lag-lqr"):
        argv = ["simulate", "--speed", "17", "--plant", "realistic", "--law", law]
        assert cli.main([*argv, "--no-figures", "--out", str(tmp_path / law)]) in (0, 1)
    text = capsys.readouterr().out
    header = text.splitlines()[0]
    assert header.startswith("e-stop 'lane change' at 17 m/s: realistic (nominal) plant, law")
    assert " law lag_lqr, profile friction_aware, mu 1" in header
    summary = json.loads((tmp_path / "lag_lqr" / "summary.json").read_text())
    results = summary["results"]
    # summary.json's results are the schema's fields, under their names, with their units.
    assert set(results) - {"overshoot", "planned_duration"} <= set(TRIAL_FIELDS)
    assert {k: summary["units"][k] for k in FIELD_UNITS if k in results} == {
        k: u for k, u in FIELD_UNITS.items() if k in results
    }
    # Lengths in m on this screen, never cm; no "inf".
    assert " cm" not in text
    assert "inf" not in text
    # The words about the friction circle and the verdict come from one rule.
    assert "OUTSIDE" not in text
    u = max(results["max_front_utilization"], results["max_rear_utilization"])
    utilization = next(line for line in text.splitlines() if "  max_utilization " in line)
    passed = utilization.startswith("  PASS")
    assert passed == bool(verdicts.within(u, summary["limits"]["max_utilization"]))
    assert verdicts.circle(u) in text
    if verdicts.circle(u) == "outside the friction circle":
        assert not passed
    mc = ["monte-carlo", "--trials", "8", "--speed", "17", "--law", "lag-lqr", "--no-figures"]
    assert cli.main([*mc, "--out", str(tmp_path / "mc")]) in (0, 1)
    text = capsys.readouterr().out
    assert " cm" not in text
    assert "inf" not in text
    s = json.loads((tmp_path / "mc" / "summary.json").read_text())
    assert s["settings"]["law"] == "lag_lqr"
    assert set(s["results"]["worst"]) <= set(TRIAL_FIELDS)
    # Two criteria, each named with its rule, each counted: failed trials and trials over a limit.
    assert "failed: off the path by more than 0.300 m" in text
    over = s["over_limits"]
    assert f"  over a limit           {over['any']} of 8" in text
    for check in s["verdict"]["checks"][:3]:
        counted = over[check["limit"]]
        assert check["passed"] == (counted == 0), (check, counted)
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--speed", "10", "--law", "pid", "--out", str(tmp_path / "x")])
    assert "unknown law 'pid'; expected one of lqr, lag_lqr, mpc" in capsys.readouterr().err


def test_a_closed_output_pipe_exits_141_with_one_line(tmp_path: Path) -> None:
    import subprocess
    import sys

    out = tmp_path / "sim"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "estop.cli",
            "simulate",
            "--speed",
            "10",
            "--no-noise",
            "--no-figures",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    proc.stdout.close()  # the reader is gone before the first line (as `| head -0`)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == cli.EXIT_BROKEN_PIPE == 141
    assert err.splitlines() == ["estop simulate: output closed by its reader; stopped"], err


def test_a_ctrl_c_python_dropped_still_ends_the_campaign_at_its_next_chunk(tmp_path: Path) -> None:
    # A KeyboardInterrupt raised inside a finaliser is printed and dropped by Python; the flag
    # the command line's handler sets still ends the campaign, exit 130, nothing written.
    from estop import campaign

    bar = campaign.ChunkLog(10, io.StringIO())
    bar.update(5)
    campaign.INTERRUPTED.set()
    try:
        with pytest.raises(KeyboardInterrupt):
            bar.update(10)
    finally:
        campaign.INTERRUPTED.clear()
    real = campaign.ChunkLog.update
    calls = {"n": 0}

    def update(self: campaign.ChunkLog, done: int) -> None:
        calls["n"] += 1
        if calls["n"] == 1:
            campaign.INTERRUPTED.set()  # as the handler does when its raise is dropped
        real(self, done)

    out = tmp_path / "mc"
    try:
        campaign.ChunkLog.update = update  # type: ignore[method-assign]
        code = cli.main(["monte-carlo", "--trials", "40", "--chunk", "5", "--no-figures",
                         "--out", str(out)])  # fmt: skip
    finally:
        campaign.ChunkLog.update = real  # type: ignore[method-assign]
    assert code == 130
    assert not out.exists()
    assert calls["n"] == 1
    assert not campaign.INTERRUPTED.is_set()
