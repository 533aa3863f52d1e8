"""Vehicle parameters: Table 3, validation, pickling, signature defaults."""

from __future__ import annotations

import inspect
import math
import pickle

import pytest

import estop

TABLE_3 = {"a": 1.257, "b": 1.593, "m": 1857.0, "iz": 4292.0, "c_af": 120_000.0, "c_ar": 184_600.0}


def test_mkz_is_table_3() -> None:
    v = estop.Vehicle.mkz()
    for name, value in TABLE_3.items():
        assert getattr(v, name) == value
    assert v.steering_ratio == 14.8
    assert v.wheelbase == pytest.approx(2.85)
    assert estop.Vehicle() == v


def test_signature_defaults_are_the_mkz() -> None:
    sig = inspect.signature(estop.Vehicle)
    defaults = {k: p.default for k, p in sig.parameters.items()}
    assert defaults == dict(estop.Vehicle.mkz().as_dict())


def test_keywords_and_pickle() -> None:
    v = estop.Vehicle(a=1.2, b=1.6, m=1500.0, iz=3000.0, c_af=1e5, c_ar=1.5e5)
    assert (v.a, v.m, v.c_ar) == (1.2, 1500.0, 1.5e5)
    assert pickle.loads(pickle.dumps(v)) == v
    assert v != estop.Vehicle.mkz()
    assert "m=1500" in repr(v)


@pytest.mark.parametrize("field", [*TABLE_3, "wheel_radius", "steering_ratio", "cg_height"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_rejects_non_positive_or_non_finite(field: str, value: float) -> None:
    with pytest.raises(estop.VehicleError, match=f"`{field}`") as info:
        estop.Vehicle(**{field: value})
    assert isinstance(info.value, estop.EstopError)
    assert isinstance(info.value, ValueError)


def test_brake_share_must_be_a_fraction() -> None:
    with pytest.raises(estop.VehicleError, match="front_brake_share"):
        estop.Vehicle(front_brake_share=1.2)


def test_wrong_type_is_a_type_error() -> None:
    with pytest.raises(TypeError):
        estop.Vehicle(m="heavy")  # type: ignore[arg-type]
