"""Reading waypoints (CSV), scenarios (TOML) and recorded paths (ROS 2 bags, :mod:`estop.ros`)
with errors that say what is wrong and where."""

from __future__ import annotations

import csv
import difflib
import json
import math
import os
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from estop._core import DEFAULTS, EstopError, PlanningError, Vehicle, arrival_times, plan_stop
from estop.ros import AUTOWARE_TRAJECTORY_TOPIC, BAG_SUFFIXES, RecordedPath, load_bag_path

if TYPE_CHECKING:
    from estop.simulation import PlantArgument


class InputFileError(EstopError, ValueError):
    """A waypoint or scenario file cannot be used; the message names the file and the place."""


def _path(path: object) -> Path:
    """A file-system path argument: TypeError naming `path` for anything else."""
    try:
        return Path(os.fspath(path))  # type: ignore[call-overload]
    except TypeError as e:
        raise TypeError(f"`path`: {e}") from None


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
    lines: list[int] = []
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
        lines.append(number)
    if len(points) < 2:
        raise InputFileError(f"{p}: need at least 2 waypoints, found {len(points)}")
    array = np.array(points, dtype=float)
    bad = _spacing_error(array)
    if bad is not None:
        i, j, reason = bad
        raise InputFileError(
            f"{p}:{lines[j]}: the waypoint repeats the one on line {lines[i]} ({reason})"
        )
    return array


def load_path(
    path: str | Path, *, topic: str = AUTOWARE_TRAJECTORY_TOPIC, at: float | None = None
) -> RecordedPath:
    """A safe path from a file: a waypoint CSV (:func:`load_waypoints`) or a ROS bag (a rosbag2
    directory, ``.mcap``, ``.db3`` or ``.bag``; see :func:`estop.ros.load_bag_path`): the
    ``autoware_planning_msgs/msg/Trajectory`` or ``nav_msgs/msg/Path`` on ``topic`` (by default
    Autoware's trajectory), the last message at or before ``at`` s after the recording's start
    (the last of all without ``at``).

    Returns
    -------
    RecordedPath
        Waypoints in the path's frame, and the recorded speed at its first point (None for a
        CSV or a ``nav_msgs/msg/Path``).

    Raises
    ------
    estop.ros.BagError
        For a bag that holds no usable path (naming the file and what is missing).
    InputFileError
        For a CSV that cannot be used, or consecutive points closer than the planner accepts.
    """
    p = _path(path)
    if p.is_dir() or p.suffix in BAG_SUFFIXES:
        recorded = load_bag_path(p, topic=topic, at=at)
        bad = _spacing_error(recorded.waypoints)
        if bad is not None:
            i, j, reason = bad
            raise InputFileError(
                f"{p}: the {recorded.message_type} on {recorded.topic} at {recorded.time:.3f} s: "
                f"point {j} repeats point {i} (counted from 0; {reason})"
            )
        return recorded
    return RecordedPath(
        waypoints=load_waypoints(p),
        speed=None,
        frame_id="",
        time=0.0,
        topic="",
        message_type="waypoint CSV",
        source=p,
    )


def _spacing_error(waypoints: npt.NDArray[np.float64]) -> tuple[int, int, str] | None:
    """The first two consecutive waypoints the planner rejects as too close (0-based indices,
    and why: how far apart, the planner's minimum), or None. The planner's own rule, so that a
    file is judged as the plan will judge it."""
    try:
        arrival_times(waypoints, 1.0, 0.0)
    except PlanningError as e:
        found = re.search(
            r"waypoints (\d+) and (\d+) are (\S+) m apart; .* at least (\S+) m apart", str(e)
        )
        if found:
            i, j, gap, least = found.groups()
            return (
                int(i),
                int(j),
                f"{1e3 * float(gap):.3g} mm apart; consecutive waypoints must be at least "
                f"{1e3 * float(least):g} mm apart",
            )
    return None


@dataclass(frozen=True)
class Scenario:
    """An e-stop scenario: the safe path, the speed at the trigger and the road; the vehicle
    the controller plans for, the seed and the sensor noise; and what simulates it: the plant
    (``plant=`` of ``estop.simulate``), the tracking law and the loop. A scenario file gives
    the first part (:func:`load_scenario`); the command line and the report resolve the rest."""

    waypoints: npt.NDArray[np.float64]
    speed: float
    profile: str = str(DEFAULTS["profile"])
    mu: float = float(DEFAULTS["mu"])
    #: The bottom of the road's friction interval [mu_min, mu] (None: the road is exactly
    #: ``mu``); plans are judged at it.
    mu_min: float | None = None
    name: str = "scenario"
    vehicle: Vehicle = field(default_factory=Vehicle.mkz)
    seed: int = 0
    noise: bool = True
    #: The simulated plant (None: the paper's plant around ``vehicle``).
    plant: PlantArgument = None
    #: The path-tracking law (None: ``estop.DEFAULTS["law"]``).
    law: str | None = None
    #: The loop that runs the stop: "core" (estop's controller) or "gateway" (the gateway's own
    #: supervisor, configured by ``gateway_config``: a TOML file, None the shipped defaults),
    #: with the gateway loop's ``fault`` and ``fault_duration`` (None: their defaults).
    loop: str = "core"
    gateway_config: str | None = None
    fault: str | None = None
    fault_duration: float | None = None

    @property
    def friction(self) -> float | tuple[float, float]:
        """The ``mu=`` argument of ``estop.plan_stop``, ``simulate`` and ``monte_carlo``: ``mu``,
        or the interval ``(mu_min, mu)``."""
        return self.mu if self.mu_min is None else (self.mu_min, self.mu)

    def loop_arguments(self) -> dict[str, Any]:
        """The loop's keyword arguments of ``estop.simulate`` and ``estop.monte_carlo``."""
        return {
            "loop": self.loop,
            "gateway_config": self.gateway_config,
            "fault": self.fault,
            "fault_duration": self.fault_duration,
        }


_TABLES = ("scenario", "vehicle")
_SCENARIO_KEYS = (
    "name",
    "speed",
    "profile",
    "mu",
    "mu_min",
    "waypoints",
    "points",
    "seed",
    "noise",
)


class _Toml:
    """A TOML text and where its keys are, for messages that name the file, line and key."""

    def __init__(self, path: Path, text: str):
        self.path = path
        self.lines = text.splitlines()

    def line_of(self, table: str | None, key: str | None = None) -> int | None:
        """The 1-based line of ``[table]`` (``key`` None) or of ``key = ...`` in it; None when
        it is not written plainly (a dotted key or an inline table)."""
        current: str | None = None
        for number, raw in enumerate(self.lines, start=1):
            line = raw.split("#", 1)[0].strip()
            if line.startswith("["):
                current = line.strip("[]").strip().strip('"')
                if key is None and current == table:
                    return number
                continue
            name, sep, _ = line.partition("=")
            if sep and current == table and name.strip().strip("\"'") == key:
                return number
        return None

    def where(self, table: str | None, key: str | None = None, value: Any = None) -> str:
        """``file:line: [table] key = value`` (the parts that are known)."""
        line = self.line_of(table, key)
        place = f"{self.path}:{line}" if line is not None else str(self.path)
        if table is not None:
            place += f": [{table}]"
        if key is not None:
            place += f" {key}"
            if value is not None:
                place += f" = {json.dumps(value)}"
        return place

    def error(
        self, table: str | None, key: str | None, message: str, value: Any = None
    ) -> InputFileError:
        return InputFileError(f"{self.where(table, key, value)}: {message}")


def _suggest(key: str, valid: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    hint = f"did you mean '{close[0]}'? " if close else ""
    return f"{hint}(valid: {', '.join(valid)})"


def _require(
    toml: _Toml, table: dict[str, Any], key: str, kind: type | tuple[type, ...], what: str
) -> Any:
    value = table[key]
    if (isinstance(value, bool) and kind is not bool) or not isinstance(value, kind):
        raise toml.error("scenario", key, f"must be {what}, got {value!r}")
    return value


def _finite(toml: _Toml, table: dict[str, Any], key: str) -> float:
    """A finite number (TOML allows nan and inf)."""
    value = float(_require(toml, table, key, (int, float), "a number"))
    if not math.isfinite(value):
        raise toml.error("scenario", key, f"must be finite, got {value}")
    return value


#: A straight path long enough for any speed the planner accepts: the scenario's speed, profile
#: and μ are checked by planning on it (the core's own rules, whatever profiles it knows).
_PROBE_PATH = np.array([[0.0, 0.0], [200.0, 0.0]])


def _check_plan_values(
    toml: _Toml, table: dict[str, Any], speed: float, profile: str, mu: float, vehicle: Vehicle
) -> None:
    """Values that parse but are invalid (a negative speed, an unknown profile): the core's
    error, located at the key it names."""
    try:
        plan_stop(_PROBE_PATH, speed, profile=profile, mu=mu, vehicle=vehicle)
    except PlanningError as e:
        named = re.match(r"invalid `(\w+)`: (.*)", str(e), re.DOTALL)
        if named and named.group(1) in table:
            key = named.group(1)
            raise toml.error("scenario", key, named.group(2), table[key]) from None
        raise toml.error("scenario", None, str(e)) from None


def _mu_min(toml: _Toml, table: dict[str, Any], mu: float) -> float | None:
    """``mu_min``, the bottom of the road's friction interval: a μ (the planner's rules) not
    above ``mu``; None when absent."""
    if "mu_min" not in table:
        return None
    mu_min = _finite(toml, table, "mu_min")
    try:
        plan_stop(_PROBE_PATH, 10.0, mu=mu_min)
    except PlanningError as e:
        reason = re.sub(r"^invalid `mu`: ", "", str(e))
        raise toml.error("scenario", "mu_min", reason, table["mu_min"]) from None
    if mu_min > mu:
        raise toml.error("scenario", "mu_min", f"must not exceed mu ({mu:g})", table["mu_min"])
    return mu_min


def _vehicle(toml: _Toml, data: dict[str, Any]) -> Vehicle:
    if "vehicle" not in data:
        return Vehicle.mkz()
    overrides = data["vehicle"]
    if not isinstance(overrides, dict):
        raise toml.error(None, "vehicle", "must be a table ([vehicle])")
    known = dict(Vehicle.mkz().as_dict())
    for key, value in overrides.items():
        if key not in known:
            raise toml.error(
                "vehicle", key, f"unknown vehicle parameter; {_suggest(key, sorted(known))}"
            )
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise toml.error("vehicle", key, f"must be a number, got {value!r}")
    try:
        return Vehicle(**{**known, **{k: float(v) for k, v in overrides.items()}})
    except (EstopError, TypeError, ValueError) as e:
        named = re.search(r"`(\w+)`", str(e))
        key = named.group(1) if named and named.group(1) in overrides else None
        raise toml.error("vehicle", key, str(e)) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a TOML file.

    The file holds a ``[scenario]`` table with ``speed`` (m/s) and either ``waypoints`` (a CSV
    path, relative to the TOML file) or ``points`` (an inline list of ``[x, y]``), and optionally
    ``name``, ``profile``, ``mu``, ``mu_min`` (the road's friction interval is
    [``mu_min``, ``mu``]: plans are judged at ``mu_min``), ``seed`` and ``noise``; and
    an optional ``[vehicle]`` table overriding any :class:`estop.Vehicle` keyword::

        [scenario]
        name = "lane change"
        speed = 15.0
        profile = "friction_aware"
        mu = 1.0
        waypoints = "lane_change.csv"

        [vehicle]
        m = 1950.0

    ``examples/scenarios/`` has one file per canonical scenario.

    Raises
    ------
    InputFileError
        For a missing file, invalid TOML, an unknown table or key (with the nearest valid one),
        a value of the wrong type, or a value the planner rejects (a speed that is not > 0, an
        unknown profile, μ ≤ 0, invalid vehicle parameters). The message starts with
        ``file:line: [table] key``.
    """
    p = _path(path)
    try:
        text = p.read_text(encoding="utf-8")
        data = tomllib.loads(text)
    except (OSError, UnicodeDecodeError) as e:
        raise InputFileError(f"{p}: cannot read scenario: {e}") from e
    except tomllib.TOMLDecodeError as e:
        raise InputFileError(f"{p}: invalid TOML: {e}") from e
    toml = _Toml(p, text)
    for name in data:
        if name not in _TABLES:
            raise toml.error(name, None, f"unknown table; {_suggest(name, _TABLES)}")
    table = data.get("scenario")
    if not isinstance(table, dict):
        raise InputFileError(f"{p}: missing [scenario] table (with speed and waypoints or points)")
    for key in table:
        if key not in _SCENARIO_KEYS:
            raise toml.error("scenario", key, f"unknown key; {_suggest(key, _SCENARIO_KEYS)}")
    if "speed" not in table:
        raise toml.error("scenario", None, "'speed' is required (m/s at the trigger)")
    speed = _finite(toml, table, "speed")
    if ("waypoints" in table) == ("points" in table):
        raise toml.error("scenario", None, "give exactly one of 'waypoints' (CSV path) or 'points'")
    if "waypoints" in table:
        csv_path = Path(_require(toml, table, "waypoints", str, "a CSV path"))
        waypoints = load_waypoints(csv_path if csv_path.is_absolute() else p.parent / csv_path)
    else:
        raw = _require(toml, table, "points", list, "a list of [x, y]")
        try:
            waypoints = np.array(raw, dtype=float)
        except (TypeError, ValueError) as e:
            raise toml.error("scenario", "points", f"must be a list of [x, y]: {e}") from e
        if waypoints.ndim != 2 or waypoints.shape[1] != 2 or len(waypoints) < 2:
            raise toml.error("scenario", "points", "must be at least two [x, y] pairs")
        if not np.isfinite(waypoints).all():
            raise toml.error("scenario", "points", "must be finite")
        bad = _spacing_error(waypoints)
        if bad is not None:
            i, j, reason = bad
            raise toml.error(
                "scenario",
                "points",
                f"point {j + 1} repeats point {i + 1} (counted from 1; {reason})",
            )
    profile = Scenario.profile
    if "profile" in table:
        profile = str(_require(toml, table, "profile", str, "a string")).replace("-", "_")
    mu = _finite(toml, table, "mu") if "mu" in table else Scenario.mu
    seed = 0
    if "seed" in table:
        seed = int(_require(toml, table, "seed", int, "an integer"))
        if not 0 <= seed < 2**64:
            raise toml.error("scenario", "seed", f"must lie in [0, 2**64), got {seed}")
    vehicle = _vehicle(toml, data)
    _check_plan_values(toml, table, speed, profile, mu, vehicle)
    mu_min = _mu_min(toml, table, mu)
    return Scenario(
        waypoints=waypoints,
        speed=speed,
        profile=profile,
        mu=mu,
        mu_min=mu_min,
        name=str(_require(toml, table, "name", str, "a string")) if "name" in table else p.stem,
        vehicle=vehicle,
        seed=seed,
        noise=bool(_require(toml, table, "noise", bool, "true or false"))
        if "noise" in table
        else True,
    )
