"""The `estop` command line: exit codes, files written, bad files rejected clearly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from estop import cli


def test_demo_writes_the_plan_summary_and_the_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["demo", "--out", str(tmp_path), "--trials", "6"]) == 0
    for name in ("fig5_min_jerk_vs_cubic.png", "speed_profiles.png", "summary.txt"):
        assert (tmp_path / name).stat().st_size > 0
    rows = json.loads((tmp_path / "summary.json").read_text())
    assert {(r["speed"], r["profile"]) for r in rows} == {
        (s, p) for s in (13.4, 15.0, 20.0) for p in ("constant", "friction_aware")
    }
    exceeding = {(r["speed"], r["profile"]) for r in rows if r["exceeds_friction"]}
    assert exceeding == {(20.0, "constant")}
    page = (tmp_path / "report.html").read_text(encoding="utf-8")
    # One self-contained page: every figure embedded, nothing fetched.
    assert page.count("data:image/png;base64,") == 11
    assert 'src="http' not in page
    assert "<script" not in page
    for fig in ("Figure 5", "Figure 7", "Figure 8", "Figure 10", "Figure 11", "Figure 12"):
        assert fig in page
    for fig in ("Figure 13", "Figure 14", "Figure 18", "≈ 5 cm", "≈ 10 cm", "700 Hz", "0.5 s"):
        assert fig in page
    results = json.loads((tmp_path / "report.json").read_text())
    verdicts = {r["quantity"]: r["verdict"] for r in results}
    assert verdicts["Peak |e1|, 15 m/s, constant, exact parameters, no noise"].startswith("pass")
    assert verdicts["Peak front utilisation, 20 m/s, friction-aware profile"] == "pass"
    assert "13.4" in capsys.readouterr().out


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
    assert summary["settings"]["profile"] == "constant"
    assert not summary["settings"]["noise"]
    assert summary["results"]["max_lateral_error_m"] <= 0.02
    data = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    assert data["t"][0] == 0.0
    assert data["vx"][-1] == 0.0
    assert np.abs(data["lateral_error"]).max() == pytest.approx(
        summary["results"]["max_lateral_error_m"], rel=1e-8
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
    assert settings["steering_actuator"][0] == 0.05


def test_monte_carlo_writes_trials_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "mc"
    args = ["monte-carlo", "--trials", "7", "--seed", "1", "--chunk", "3", "--out", str(out)]
    assert cli.main(args) == 0
    for name in (
        "fig12_monte_carlo_paths.png",
        "fig13_monte_carlo_lateral_errors.png",
        "fig14_monte_carlo_tire_forces.png",
    ):
        assert (out / name).stat().st_size > 0
    trials = np.genfromtxt(out / "trials.csv", delimiter=",", names=True)
    assert np.array_equal(trials["trial"], np.arange(7))
    assert (trials["brake_efficiency"] == 0.85).all()
    s = json.loads((out / "summary.json").read_text())["results"]
    assert s["trials"] == 7
    assert s["violations"] == 0
    assert s["worst_lateral_error"] == pytest.approx(trials["max_lateral_error"].max(), rel=1e-8)
    # Chunked or not, the same trials (the CLI's chunks are one campaign).
    out2 = tmp_path / "mc2"
    assert cli.main([*args[:-2], "--chunk", "100", "--no-figures", "--out", str(out2)]) == 0
    again = np.genfromtxt(out2 / "trials.csv", delimiter=",", names=True)
    assert np.array_equal(again, trials)


def test_progress_bar_only_on_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["monte-carlo", "--trials", "2", "--no-figures", "--out", str(tmp_path)]
    assert cli.main(args) == 0
    assert "[" not in capsys.readouterr().err  # not a terminal here
    shown: list[str] = []

    class Tty:
        def write(self, s: str) -> int:
            shown.append(s)
            return len(s)

        def flush(self) -> None:
            pass

    bar = cli._Progress(10, Tty(), enabled=True)  # type: ignore[arg-type]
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
    assert cli.main(["plan", "--speeds", "-3", "--out", str(tmp_path)]) == 2
    assert "`speed`" in capsys.readouterr().err
    assert cli.main(["simulate", "--out", str(tmp_path)]) == 2
    assert "--speed is required" in capsys.readouterr().err
    assert cli.main(["simulate", "--speed", "10", "--mu", "-1", "--out", str(tmp_path)]) == 2
    assert "`mu`" in capsys.readouterr().err
    assert cli.main(["monte-carlo", "--trials", "0", "--out", str(tmp_path)]) == 2
    assert "--trials" in capsys.readouterr().err
    out = str(tmp_path)
    for argv in (
        ["fly"],
        ["simulate", "--speed", "10"],
        ["simulate", "--speed", "10", "--profile", "x", "--out", out],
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
    assert "peak |e1|" in done.stdout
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
