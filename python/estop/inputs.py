"""Reading waypoints (CSV) and scenarios (TOML) with errors that say what is wrong and where."""

from __future__ import annotations

import csv
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from estop._core import DEFAULTS, EstopError, Vehicle


class InputFileError(EstopError, ValueError):
    """A waypoint or scenario file cannot be used; the message names the file and the place."""


def _path(path: object) -> Path:
    """A file-system path argument: TypeError naming `path` for anything else."""
    try:
        return Path(os.fspath(path))  # type: ignore[call-overload]
    except TypeError as e:
        raise TypeError(f"`path`: {e}") from None


def _number(table: dict[str, Any], key: str, where: str) -> float:
    """A finite number (TOML allows nan and inf)."""
    value = float(_require(table, key, (int, float), where))
    if not math.isfinite(value):
        raise InputFileError(f"{where}: '{key}' must be finite, got {value}")
    return value


def load_waypoints(path: str | Path) -> npt.NDArray[np.float64]:
    """Read waypoints from a CSV file with one ``x,y`` pair per line, in metres.

    Blank lines and lines starting with ``#`` are skipped; a first line ``x,y`` is a header.

    Returns
    -------
    ndarray, shape (n, 2)

    Raises
    ------
    InputFileError
        If the file is missing or unreadable, a line does not hold exactly two finite numbers, or
        there are fewer than two points.
    """
    p = _path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputFileError(f"{p}: cannot read waypoints: {e}") from e
    points: list[tuple[float, float]] = []
    for number, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        if not points and [c.lower() for c in cells] == ["x", "y"]:
            continue
        if len(cells) != 2:
            raise InputFileError(f"{p}:{number}: expected 'x,y', got {len(cells)} fields: {row}")
        try:
            x, y = float(cells[0]), float(cells[1])
        except ValueError as e:
            raise InputFileError(f"{p}:{number}: not a number: {row}") from e
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InputFileError(f"{p}:{number}: waypoint is not finite: {row}")
        points.append((x, y))
    if len(points) < 2:
        raise InputFileError(f"{p}: need at least 2 waypoints, found {len(points)}")
    return np.array(points, dtype=float)


@dataclass(frozen=True)
class Scenario:
    """An e-stop scenario: the safe path, the speed at the trigger and the road."""

    waypoints: npt.NDArray[np.float64]
    speed: float
    profile: str = str(DEFAULTS["profile"])
    mu: float = float(DEFAULTS["mu"])
    name: str = "scenario"
    vehicle: Vehicle = field(default_factory=Vehicle.mkz)
    seed: int = 0
    noise: bool = True


_SCENARIO_KEYS = {"name", "speed", "profile", "mu", "waypoints", "points", "seed", "noise"}


def _require(table: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    value = table[key]
    if isinstance(value, bool) and kind is not bool:
        raise InputFileError(f"{where}: '{key}' must be {kind}, got a boolean")
    if not isinstance(value, kind):
        raise InputFileError(f"{where}: '{key}' must be {kind}, got {type(value).__name__}")
    return value


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a TOML file.

    The file holds a ``[scenario]`` table with ``speed`` (m/s) and either ``waypoints`` (a CSV
    path, relative to the TOML file) or ``points`` (an inline list of ``[x, y]``), and optionally
    ``name``, ``profile``, ``mu``, ``seed`` and ``noise``; and an optional ``[vehicle]`` table
    overriding any :class:`estop.Vehicle` keyword::

        [scenario]
        name = "lane change"
        speed = 15.0
        profile = "friction_aware"
        mu = 1.0
        waypoints = "lane_change.csv"

        [vehicle]
        m = 1950.0

    Raises
    ------
    InputFileError
        For a missing file, invalid TOML, an unknown key, a value of the wrong type, or invalid
        vehicle parameters.
    """
    p = _path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise InputFileError(f"{p}: cannot read scenario: {e}") from e
    except tomllib.TOMLDecodeError as e:
        raise InputFileError(f"{p}: invalid TOML: {e}") from e
    unknown_tables = set(data) - {"scenario", "vehicle"}
    if unknown_tables:
        raise InputFileError(f"{p}: unknown table(s) {sorted(unknown_tables)}")
    table = data.get("scenario")
    if not isinstance(table, dict):
        raise InputFileError(f"{p}: missing [scenario] table")
    where = f"{p} [scenario]"
    unknown = set(table) - _SCENARIO_KEYS
    if unknown:
        raise InputFileError(f"{where}: unknown key(s) {sorted(unknown)}")
    if "speed" not in table:
        raise InputFileError(f"{where}: 'speed' is required")
    speed = _number(table, "speed", where)
    if ("waypoints" in table) == ("points" in table):
        raise InputFileError(f"{where}: give exactly one of 'waypoints' (CSV path) or 'points'")
    if "waypoints" in table:
        csv_path = Path(_require(table, "waypoints", str, where))
        waypoints = load_waypoints(csv_path if csv_path.is_absolute() else p.parent / csv_path)
    else:
        raw = _require(table, "points", list, where)
        try:
            waypoints = np.array(raw, dtype=float)
        except (TypeError, ValueError) as e:
            raise InputFileError(f"{where}: 'points' must be a list of [x, y]: {e}") from e
        if waypoints.ndim != 2 or waypoints.shape[1] != 2 or len(waypoints) < 2:
            raise InputFileError(f"{where}: 'points' must be at least two [x, y] pairs")
        if not np.isfinite(waypoints).all():
            raise InputFileError(f"{where}: 'points' must be finite")
    vehicle = Vehicle.mkz()
    if "vehicle" in data:
        overrides = data["vehicle"]
        if not isinstance(overrides, dict):
            raise InputFileError(f"{p}: [vehicle] must be a table")
        known = dict(Vehicle.mkz().as_dict())
        bad = set(overrides) - set(known)
        if bad:
            raise InputFileError(f"{p} [vehicle]: unknown parameter(s) {sorted(bad)}")
        try:
            vehicle = Vehicle(**{**known, **{k: float(v) for k, v in overrides.items()}})
        except (EstopError, TypeError, ValueError) as e:
            raise InputFileError(f"{p} [vehicle]: {e}") from e
    return Scenario(
        waypoints=waypoints,
        speed=speed,
        profile=str(_require(table, "profile", str, where))
        if "profile" in table
        else Scenario.profile,
        mu=_number(table, "mu", where) if "mu" in table else Scenario.mu,
        name=str(_require(table, "name", str, where)) if "name" in table else p.stem,
        vehicle=vehicle,
        seed=int(_require(table, "seed", int, where)) if "seed" in table else 0,
        noise=bool(_require(table, "noise", bool, where)) if "noise" in table else True,
    )
