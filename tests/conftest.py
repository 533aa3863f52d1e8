"""Shared test configuration: hypothesis profiles and common fixtures."""

from __future__ import annotations

import os

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import HealthCheck, settings

# `HYPOTHESIS_PROFILE=thorough make test` runs many more examples.
settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True)
settings.register_profile("dev", max_examples=25, deadline=None)
settings.register_profile(
    "thorough", max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# The gateway refuses a configuration file that group or others can write; the configs the
# tests write must not be, even under a umask of 002 (common with per-user groups).
os.umask(os.umask(0o022) | 0o022)


@pytest.fixture(scope="session")
def lane_change() -> npt.NDArray[np.float64]:
    """The paper's canonical 4 m single lane change."""
    import estop

    return estop.scenarios.lane_change()
