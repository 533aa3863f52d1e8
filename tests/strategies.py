"""Hypothesis strategies shared by the property tests."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from hypothesis import strategies as st


@st.composite
def paths(
    draw: st.DrawFn, min_points: int = 2, max_points: int = 25, max_turn: float = 0.6
) -> npt.NDArray[np.float64]:
    """Random smooth-ish waypoint chains starting at the origin heading +x."""
    n = draw(st.integers(min_points, max_points))
    lengths = draw(st.lists(st.floats(0.5, 10.0), min_size=n - 1, max_size=n - 1))
    turns = draw(st.lists(st.floats(-max_turn, max_turn), min_size=n - 1, max_size=n - 1))
    heading = np.concatenate([[0.0], np.cumsum(turns[1:])]) if n > 1 else np.zeros(0)
    steps = np.column_stack([np.cos(heading), np.sin(heading)]) * np.asarray(lengths)[:, None]
    return np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])


speeds = st.floats(1.0, 35.0)
