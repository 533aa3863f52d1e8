"""Waypoint CSV and scenario TOML files: good files load, bad files give clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import estop
from estop.inputs import InputFileError, load_scenario, load_waypoints


def test_csv_round_trip(tmp_path: Path) -> None:
    w = estop.scenarios.lane_change()
    f = tmp_path / "path.csv"
    f.write_text("x,y\n# the paper's lane change\n\n" + "\n".join(f"{x},{y}" for x, y in w))
    np.testing.assert_array_equal(load_waypoints(f), w)


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("0,0\n1,2,3\n", ":2: expected 'x,y'"),
        ("0,0\n1,abc\n", ":2: not a number"),
        ("0,0\n1,nan\n", ":2: waypoint is not finite"),
        ("0,0\n", "at least 2 waypoints"),
        ("", "at least 2 waypoints"),
    ],
)
def test_bad_csv(tmp_path: Path, content: str, fragment: str) -> None:
    f = tmp_path / "bad.csv"
    f.write_text(content)
    with pytest.raises(InputFileError, match=fragment) as info:
        load_waypoints(f)
    assert isinstance(info.value, estop.EstopError)
    assert str(f) in str(info.value)


def test_missing_and_binary_files(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="cannot read"):
        load_waypoints(tmp_path / "absent.csv")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputFileError, match="cannot read"):
        load_waypoints(tmp_path / "bin.csv")


def test_scenario_with_csv_and_vehicle(tmp_path: Path) -> None:
    (tmp_path / "p.csv").write_text("0,0\n10,0\n20,1\n")
    f = tmp_path / "s.toml"
    f.write_text(
        '[scenario]\nspeed = 12\nprofile = "friction_aware"\nmu = 0.8\nwaypoints = "p.csv"\n'
        "[vehicle]\nm = 1950\n"
    )
    s = load_scenario(f)
    assert (s.speed, s.profile, s.mu, s.name) == (12.0, "friction_aware", 0.8, "s")
    assert s.vehicle.m == 1950.0
    assert s.vehicle.a == estop.Vehicle.mkz().a
    assert s.waypoints.shape == (3, 2)


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("[vehicle]\nm = 1900\n", "missing \\[scenario\\]"),
        ("[scenario\n", "invalid TOML"),
        ("[scenario]\npoints = [[0,0],[1,0]]\n", "'speed' is required"),
        ("[scenario]\nspeed = 10\n", "exactly one of"),
        ("[scenario]\nspeed = 'fast'\npoints = [[0,0],[1,0]]\n", "'speed' must be"),
        ("[scenario]\nspeed = 10\npoints = [[0,0]]\n", "at least two"),
        ("[scenario]\nspeed = 10\npoints = [[0,0],[1,0]]\ncolour = 1\n", "unknown key"),
        ("[scenario]\nspeed = 10\npoints = [[0,0],[1,0]]\n[vehicle]\nwings = 2\n", "unknown"),
        ("[scenario]\nspeed = 10\npoints = [[0,0],[1,0]]\n[vehicle]\nm = -1\n", "`m`"),
        ("[scenario]\nspeed = 10\npoints = [[0,0],[1,0]]\n[extra]\n", "unknown table"),
    ],
)
def test_bad_scenarios(tmp_path: Path, content: str, fragment: str) -> None:
    f = tmp_path / "s.toml"
    f.write_text(content)
    with pytest.raises(InputFileError, match=fragment):
        load_scenario(f)
