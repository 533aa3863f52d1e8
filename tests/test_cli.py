"""The `estop` command line: exit codes and files written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from estop import cli


def test_demo_writes_figures_and_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["demo", "--out", str(tmp_path)]) == 0
    for name in ("fig5_min_jerk_vs_cubic.png", "speed_profiles.png", "summary.txt"):
        assert (tmp_path / name).stat().st_size > 0
    rows = json.loads((tmp_path / "summary.json").read_text())
    assert {(r["speed"], r["profile"]) for r in rows} == {
        (s, p) for s in (13.4, 15.0, 20.0) for p in ("constant", "friction_aware")
    }
    exceeding = {(r["speed"], r["profile"]) for r in rows if r["exceeds_friction"]}
    assert exceeding == {(20.0, "constant")}
    assert "13.4" in capsys.readouterr().out


def test_bad_input_is_a_clear_error_and_exit_code(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["plan", "--speeds", "-3", "--out", str(tmp_path)]) == 2
    assert "`speed`" in capsys.readouterr().err


def test_unknown_command_exits_with_usage() -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["fly"])
    assert info.value.code == 2
