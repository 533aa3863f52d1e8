"""Canonical scenarios of the specification paper."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from estop._core import PlanningError

#: Dry asphalt (the paper's simulations).
DRY_ASPHALT_MU = 1.0
#: Most waypoints a canonical scenario generates.
MAX_POINTS = 100_000


def _length(argument: str, value: object, *, positive: bool) -> float:
    """A finite length in metres within ±1e6 (> 0 if `positive`), or PlanningError naming it."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise TypeError(f"`{argument}`: expected a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) or abs(v) > 1e6 or (positive and v <= 0.0):
        bound = "in (0, 1e6]" if positive else "finite and within ±1e6"
        raise PlanningError(f"invalid `{argument}`: must be {bound} m, got {value}")
    return v


def _count(end: float, spacing: float) -> None:
    if end / spacing > MAX_POINTS:
        raise PlanningError(
            f"invalid `spacing`: {spacing} m over {end} m gives more than {MAX_POINTS} waypoints"
        )


def lane_change(
    offset: float = 4.0,
    start: float = 15.0,
    length: float = 25.0,
    end: float = 70.0,
    spacing: float = 5.0,
) -> npt.NDArray[np.float64]:
    r"""The paper's single lane change: waypoints every ``spacing`` metres along x.

    .. math::

        y(x) = D \left(s - \frac{\sin 2\pi s}{2\pi}\right), \qquad
        s = \operatorname{clip}\!\left(\frac{x - x_0}{\ell}, 0, 1\right)

    with :math:`D` = ``offset``, :math:`x_0` = ``start`` and :math:`\ell` = ``length``. The
    vehicle starts at (0, 0) heading +x and stops at the last waypoint (x = ``end``).

    Returns
    -------
    ndarray, shape (n, 2)
        Waypoints in metres.
    """
    offset = _length("offset", offset, positive=False)
    start = _length("start", start, positive=False)
    length = _length("length", length, positive=True)
    end = _length("end", end, positive=True)
    spacing = _length("spacing", spacing, positive=True)
    _count(end, spacing)
    x = np.arange(0.0, end + 0.5 * spacing, spacing)
    s = np.clip((x - start) / length, 0.0, 1.0)
    y = offset * (s - np.sin(2 * np.pi * s) / (2 * np.pi))
    return np.column_stack([x, y])


def straight(length: float = 70.0, spacing: float = 5.0) -> npt.NDArray[np.float64]:
    """A straight path along +x, waypoints every ``spacing`` metres."""
    length = _length("length", length, positive=True)
    spacing = _length("spacing", spacing, positive=True)
    _count(length, spacing)
    x = np.arange(0.0, length + 0.5 * spacing, spacing)
    return np.column_stack([x, np.zeros_like(x)])
