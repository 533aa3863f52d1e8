"""The gateway's Rust codec against cantools, for every message and every signal of
python/estop/estop.dbc: the signal tables, encoding, decoding, edge values and out-of-range
rejection.

The Rust side is reached through the bindings (``estop._core``: ``CAN_MESSAGES``,
``encode_message``, ``decode_message``: the registry and the very encode/decode the gateway
runs); cantools loads the DBC independently. :func:`run_codec` answers requests of the form
``encode NAME SIG=VALUE ...`` (``ok HEX``) and ``decode NAME HEX`` (``ok SIG=VALUE ...``), or
``err MESSAGE``, so that thousands of cases are listed as text.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Any

import cantools
import pytest

from estop import _core
from tests.sil.binary import DBC

# Values are compared in DBC units; the Rust codec goes through SI and back.
REL_TOL = 1e-9


@pytest.fixture(scope="module")
def db() -> Any:
    return cantools.database.load_file(str(DBC))


def _answer(line: str) -> str:
    words = line.split()
    try:
        if len(words) >= 2 and words[0] == "encode":
            values: dict[str, float | None] = {}
            for pair in words[2:]:
                key, _, text = pair.partition("=")
                values[key] = None if text == "INVALID" else float(text)
            return "ok " + _core.encode_message(words[1], values).hex()
        if len(words) in (2, 3) and words[0] == "decode":
            data = bytes.fromhex(words[2] if len(words) == 3 else "")
            decoded = _core.decode_message(words[1], data)
            return "ok " + " ".join(
                f"{k}=INVALID" if v is None else f"{k}={float(v)!r}" for k, v in decoded.items()
            )
    except (_core.CanCodecError, ValueError, TypeError) as e:
        return f"err {e}"
    return f"err unknown command {line!r}"


def run_codec(lines: list[str]) -> list[str]:
    """The Rust codec's answer to each request line."""
    return [_answer(line) for line in lines]


@dataclass
class RustSignal:
    name: str
    start: int
    length: int
    signed: bool
    scale: float
    offset: float
    minimum: float
    maximum: float
    unit: str
    invalid: int | None
    choices: dict[int, str]


def rust_tables() -> dict[str, tuple[int, int, list[RustSignal]]]:
    return {
        m["name"]: (m["id"], m["dlc"], [RustSignal(**s) for s in m["signals"]])
        for m in _core.CAN_MESSAGES
    }


def test_signal_tables_match_the_dbc(db: Any) -> None:
    tables = rust_tables()
    assert set(tables) == {m.name for m in db.messages}
    for m in db.messages:
        frame_id, length, signals = tables[m.name]
        assert (frame_id, length) == (m.frame_id, m.length), m.name
        assert [s.name for s in signals] == [s.name for s in m.signals], m.name
        for r, s in zip(signals, m.signals, strict=True):
            where = f"{m.name}.{s.name}"
            assert s.byte_order == "little_endian", where
            assert (r.start, r.length, r.signed) == (s.start, s.length, s.is_signed), where
            assert (r.scale, r.offset) == (s.scale, s.offset), where
            assert (r.minimum, r.maximum) == (s.minimum, s.maximum), where
            assert r.unit == (s.unit or ""), where
            named = {raw: str(name) for raw, name in (s.choices or {}).items()}
            invalid = [raw for raw, name in named.items() if name == "INVALID"]
            assert r.invalid == (invalid[0] if invalid else None), where
            # The value tables (VAL_), the invalid marker apart.
            assert r.choices == {k: v for k, v in named.items() if v != "INVALID"}, where


def test_estop_ids_stay_out_of_the_dbw_range(db: Any) -> None:
    for m in db.messages:
        ours = m.name.startswith(("Estop", "Pose", "SafePath"))
        assert ours != (0x060 <= m.frame_id <= 0x07F), m.name
        assert not m.is_extended_frame


def raw_range(s: Any) -> tuple[int, int]:
    lo = math.ceil((s.minimum - s.offset) / s.scale - 1e-9)
    hi = math.floor((s.maximum - s.offset) / s.scale + 1e-9)
    return lo, hi


def physical(s: Any, raw: int) -> float:
    return float(raw * s.scale + s.offset)


def vectors(m: Any, rng: random.Random, count: int) -> list[dict[str, Any]]:
    """Random in-range vectors on the raw grid, plus every signal at its minimum and maximum."""
    out: list[dict[str, Any]] = []
    ranges = {s.name: raw_range(s) for s in m.signals}
    out.append({s.name: physical(s, ranges[s.name][0]) for s in m.signals})
    out.append({s.name: physical(s, ranges[s.name][1]) for s in m.signals})
    for _ in range(count):
        out.append({s.name: physical(s, rng.randint(*ranges[s.name])) for s in m.signals})
    for s in m.signals:
        if s.choices and "INVALID" in [str(c) for c in s.choices.values()]:
            v = dict(out[-1])
            v[s.name] = "INVALID"
            out.append(v)
    return out


def encode_line(name: str, values: dict[str, Any]) -> str:
    pairs = " ".join(
        f"{k}={v if isinstance(v, str) else repr(float(v))}" for k, v in values.items()
    )
    return f"encode {name} {pairs}"


def test_encode_matches_cantools(db: Any) -> None:
    rng = random.Random(20260101)
    lines: list[str] = []
    expected: list[str] = []
    for m in db.messages:
        for v in vectors(m, rng, 150):
            lines.append(encode_line(m.name, v))
            expected.append("ok " + m.encode(v, scaling=True, strict=True).hex())
    answers = run_codec(lines)
    assert len(answers) == len(lines)
    for line, want, got in zip(lines, expected, answers, strict=True):
        assert got == want, line


def decoded_values(m: Any, data: bytes) -> dict[str, Any]:
    values = m.decode(data, decode_choices=False, scaling=True)
    out: dict[str, Any] = {}
    for s in m.signals:
        raw = m.decode(data, decode_choices=False, scaling=False)[s.name]
        if s.choices and str(s.choices.get(raw, "")) == "INVALID":
            out[s.name] = "INVALID"
        else:
            out[s.name] = float(values[s.name])
    return out


def in_range(m: Any, values: dict[str, Any]) -> bool:
    for s in m.signals:
        v = values[s.name]
        if v == "INVALID":
            continue
        tol = abs(s.scale) * 1e-6
        if not (s.minimum - tol <= v <= s.maximum + tol):
            return False
    return True


def parse_ok(answer: str) -> dict[str, Any]:
    assert answer.startswith("ok "), answer
    out: dict[str, Any] = {}
    for pair in answer[3:].split():
        k, v = pair.split("=")
        out[k] = v if v == "INVALID" else float(v)
    return out


def test_decode_matches_cantools_and_rejects_out_of_range_raw_values(db: Any) -> None:
    rng = random.Random(7)
    cases: list[tuple[Any, bytes]] = []
    for m in db.messages:
        # Arbitrary payloads: many carry out-of-range enumerations and must be rejected.
        cases += [(m, bytes(rng.getrandbits(8) for _ in range(m.length))) for _ in range(150)]
        # Valid payloads, including both ends of every range.
        for v in vectors(m, rng, 50):
            cases.append((m, m.encode(v, scaling=True, strict=True)))
        cases.append((m, bytes(m.length)))
        cases.append((m, bytes([0xFF] * m.length)))
    answers = run_codec([f"decode {m.name} {data.hex()}" for m, data in cases])
    accepted = rejected = 0
    for (m, data), answer in zip(cases, answers, strict=True):
        want = decoded_values(m, data)
        if in_range(m, want):
            got = parse_ok(answer)
            assert list(got) == [s.name for s in m.signals]
            for name, value in want.items():
                if value == "INVALID":
                    assert got[name] == "INVALID", (m.name, data.hex())
                else:
                    assert math.isclose(got[name], value, rel_tol=REL_TOL, abs_tol=1e-12), (
                        m.name,
                        name,
                        data.hex(),
                    )
            accepted += 1
        else:
            assert answer.startswith("err "), (m.name, data.hex(), answer)
            rejected += 1
    assert accepted > 1000
    assert rejected > 100


def test_out_of_range_values_are_rejected_like_cantools(db: Any) -> None:
    rng = random.Random(3)
    lines: list[str] = []
    for m in db.messages:
        base = vectors(m, rng, 1)[-1]
        for s in m.signals:
            below = s.minimum - abs(s.scale)
            if s.choices and raw_range(s)[0] - 1 in s.choices:
                # Just below the range is the declared invalid marker: go one step further.
                below -= abs(s.scale)
            for bad in (s.maximum + abs(s.scale), below):
                v = dict(base)
                v[s.name] = bad
                with pytest.raises(cantools.database.EncodeError):
                    m.encode(v, scaling=True, strict=True)
                lines.append(encode_line(m.name, v))
            for bad_text in ("nan", "inf", "-inf"):
                v = dict(base)
                v[s.name] = bad_text
                lines.append(encode_line(m.name, v))
    answers = run_codec(lines)
    for line, answer in zip(lines, answers, strict=True):
        assert answer.startswith("err "), (line, answer)


def test_malformed_requests_are_errors(db: Any) -> None:
    gyro = db.get_message_by_name("Gyro")
    flags = db.get_message_by_name("EstopTrigger")
    answers = run_codec(
        [
            "decode Gyro 000000",  # DLC 3 instead of 4
            "decode Gyro 0000000000",  # DLC 5
            "decode Nope 00",
            "encode Gyro ROLL=0.0",  # a signal missing
            "encode Gyro ROLL=0.0 YAW=0.0 PITCH=1.0",
            "encode EstopTrigger SOURCE=1.5 REASON=0.0",  # not one of the integer values
            "decode Gyro zz00",
            "frobnicate",
        ],
    )
    assert all(a.startswith("err ") for a in answers), answers
    assert (gyro.length, flags.length) == (4, 2)
