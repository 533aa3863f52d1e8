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
        ("[scenario]\npoints = [[0,0],[1,0]]\n", ":1: \\[scenario\\]: 'speed' is required"),
        ("[scenario]\nspeed = 10\n", ":1: \\[scenario\\]: give exactly one of"),
        (
            "[scenario]\nspeed = 'fast'\npoints = [[0,0],[1,0]]\n",
            ":2: \\[scenario\\] speed: must be a number, got 'fast'",
        ),
        (
            "[scenario]\nspeed = 10\npoints = [[0,0]]\n",
            ":3: \\[scenario\\] points: must be at least two",
        ),
        (
            "[scenario]\nspeed = 10\npoints = [[0,0],[1,0]]\ncolour = 1\n",
            ":4: \\[scenario\\] colour: unknown key; \\(valid: name, speed",
        ),
        (
            "[scenario]\nspeed = 10\npoints = [[0,0],[1,0]]\n[vehicle]\nwings = 2\n",
            ":5: \\[vehicle\\] wings: unknown vehicle parameter",
        ),
        (
            "[scenario]\nspeed = 10\npoints = [[0,0],[1,0]]\n[vehicle]\n\nm = -1\n",
            ":6: \\[vehicle\\] m: .*`m`",
        ),
        (
            "[scenario]\nspeed = 10\npoints = [[0,0],[1,0]]\n[extra]\n",
            ":4: \\[extra\\]: unknown table",
        ),
    ],
)
def test_bad_scenarios(tmp_path: Path, content: str, fragment: str) -> None:
    f = tmp_path / "s.toml"
    f.write_text(content)
    with pytest.raises(InputFileError, match=fragment) as info:
        load_scenario(f)
    assert str(info.value).startswith(str(f))


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        # Values that parse but are invalid: the file, the line, the key and the planner's reason.
        (
            ["speed = 15", 'profile = "aggressive"'],
            ':3: [scenario] profile = "aggressive": unknown profile "aggressive"; expected',
        ),
        (["speed = -5"], ":2: [scenario] speed = -5: must be finite and > 0, got -5"),
        (["speed = 0.0"], ":2: [scenario] speed = 0.0: must be finite and > 0"),
        (["speed = 15", "mu = 0"], ":3: [scenario] mu = 0: must be finite and > 0"),
        (["speed = 15", "seed = -1"], ":3: [scenario] seed: must lie in [0, 2**64), got -1"),
        (["speed = 15", "noise = 1"], ":3: [scenario] noise: must be true or false, got 1"),
        # Unknown keys: the line and the nearest valid key.
        (["sped = 15"], ":2: [scenario] sped: unknown key; did you mean 'speed'?"),
        (
            ["speed = 15", "profle = 'constant'"],
            ":3: [scenario] profle: unknown key; did you mean 'profile'?",
        ),
        (
            ["speed = 15", "  mue = 0.5  # wet"],
            ":3: [scenario] mue: unknown key; did you mean 'mu'?",
        ),
    ],
)
def test_invalid_values_and_unknown_keys_name_the_file_line_and_key(
    tmp_path: Path, lines: list[str], message: str
) -> None:
    f = tmp_path / "bad.toml"
    f.write_text("\n".join(["[scenario]", *lines, "points = [[0, 0], [50, 0]]"]) + "\n")
    with pytest.raises(InputFileError) as info:
        load_scenario(f)
    assert str(info.value).startswith(f"{f}{message}"), str(info.value)


def test_a_misspelt_table_is_suggested(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text("# a comment\n[scenaro]\nspeed = 10\n")
    with pytest.raises(
        InputFileError, match=r"bad.toml:2: \[scenaro\]: unknown table; did you mean 'scenario'"
    ):
        load_scenario(f)


def test_hyphenated_profile_is_the_planner_s_name(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text('[scenario]\nspeed = 10\nprofile = "friction-aware"\npoints = [[0,0],[50,0]]\n')
    assert load_scenario(f).profile == "friction_aware"
