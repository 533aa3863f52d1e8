"""Every argument of `plan_stop` and `simulate` names itself in the message of a wrong type's
TypeError (`str(error)`, not only pyo3's note): `plan_stop(w, 15, mu="1")` says `mu`."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import pytest

import estop

W = estop.scenarios.lane_change()
#: Arguments whose valid values are strings: "1" is a bad value there, not a bad type.
STRINGS = {"profile", "solver", "law", "plant", "loop", "gateway_config", "fault"}


def arguments(function: Callable[..., Any]) -> list[str]:
    return [n for n in inspect.signature(function).parameters if n != "waypoints"]


@pytest.mark.parametrize(
    ("function", "name"),
    [(f, n) for f in (estop.plan_stop, estop.simulate) for n in arguments(f)],
    ids=lambda v: v if isinstance(v, str) else v.__name__,
)
def test_a_wrong_type_names_its_argument(function: Callable[..., Any], name: str) -> None:
    bad: list[object] = [object(), b"1"] + ([] if name in STRINGS else ["1"])
    for value in bad:
        kwargs: dict[str, Any] = {"noise": False} if function is estop.simulate else {}
        if name == "speed":
            args: tuple[Any, ...] = (W, value)
        else:
            args = (W, 8.0)
            kwargs[name] = value
            if name == "trial":
                kwargs["plant"] = "realistic"
        with pytest.raises(TypeError) as info:
            function(*args, **kwargs)
        assert f"`{name}`" in str(info.value), (value, str(info.value))


def test_the_argument_list_is_complete() -> None:
    # A new scalar argument is covered above by its name; these are today's.
    assert arguments(estop.plan_stop) == [
        "speed", "heading", "acceleration", "profile", "mu", "vehicle", "solver", "margin",
    ]  # fmt: skip
    assert {"mu", "seed", "control_rate", "timeout", "record_every", "path_tolerance", "trial"} <= (
        set(arguments(estop.simulate))
    )
