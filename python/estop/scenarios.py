"""Canonical scenarios of the specification paper."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

#: Dry asphalt (the paper's simulations).
DRY_ASPHALT_MU = 1.0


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
    if not (spacing > 0 and end > 0 and length > 0):
        raise ValueError("spacing, end and length must be positive")
    x = np.arange(0.0, end + 0.5 * spacing, spacing)
    s = np.clip((x - start) / length, 0.0, 1.0)
    y = offset * (s - np.sin(2 * np.pi * s) / (2 * np.pi))
    return np.column_stack([x, y])


def straight(length: float = 70.0, spacing: float = 5.0) -> npt.NDArray[np.float64]:
    """A straight path along +x, waypoints every ``spacing`` metres."""
    if not (spacing > 0 and length > 0):
        raise ValueError("spacing and length must be positive")
    x = np.arange(0.0, length + 0.5 * spacing, spacing)
    return np.column_stack([x, np.zeros_like(x)])
