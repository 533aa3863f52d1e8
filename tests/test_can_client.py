"""estop.can, the autonomy side of the gateway: every frame it builds or decodes agrees with the
gateway's Rust codec (through the hidden `estop-gateway codec` line protocol of
tests/test_gateway_codec.py), values outside the DBC are typed errors naming the argument, and
the client and the monitor work over a python-can bus (the virtual interface here; the SIL test
runs them on the gateway's socketcand server)."""

from __future__ import annotations

import io
import json
import math
import random
import threading
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import estop.can
from estop.can import CanCodecError, decode_status, reset_frame, safe_path_frames, trigger_frame
from estop.monitor import StatusMonitor, run_monitor
from tests.sil.binary import gateway_binary
from tests.test_gateway_codec import run_codec

MM = 0.001
LIMIT = 8388.607


@pytest.fixture(scope="module")
def binary() -> Path:
    return gateway_binary()


def rust_encode(binary: Path, requests: list[tuple[str, dict[str, float]]]) -> list[str]:
    lines = [
        f"encode {name} " + " ".join(f"{k}={float(v)!r}" for k, v in values.items())
        for name, values in requests
    ]
    return run_codec(binary, lines)


def random_points(rng: random.Random, n: int) -> np.ndarray[Any, np.dtype[np.float64]]:
    """Points on and off the millimetre grid: exact halves (where rounding rules differ), the
    ends of the range and arbitrary values."""
    out = []
    for _ in range(n):
        kind = rng.random()
        if kind < 0.3:
            v = (rng.randint(-8_388_000, 8_388_000) + 0.5) * MM  # a half millimetre
        elif kind < 0.4:
            v = rng.choice([LIMIT, -8388.608, 0.0, -0.0, 0.0005, -0.0005, 0.0015])
        else:
            v = rng.uniform(-100.0, 100.0)
        out.append(v)
    return np.array(out).reshape(-1, 2)


def test_safe_path_frames_match_the_rust_codec(binary: Path) -> None:
    rng = random.Random(11)
    requests: list[tuple[str, dict[str, float]]] = []
    ours: list[bytes] = []
    ids: list[int] = []
    for trial in range(12):
        n = rng.choice([2, 3, 17, 255]) if trial else 255
        points = random_points(rng, 2 * n)
        seq, stamp = rng.randrange(256), rng.randrange(256)
        frames = safe_path_frames(points, seq=seq, pose_stamp=stamp)
        assert len(frames) == n + 1
        requests.append(("SafePathHeader", {"SEQ": seq, "POINTS": n, "POSE_STAMP": stamp}))
        for i, (x, y) in enumerate(points):
            requests.append(("SafePath", {"SEQ": seq, "INDEX": i, "X": x, "Y": y}))
        ours += [bytes(f.data) for f in frames]
        ids += [f.arbitration_id for f in frames]
        assert not any(f.is_extended_id for f in frames)
    answers = rust_encode(binary, requests)
    assert answers == ["ok " + data.hex() for data in ours]
    assert set(ids) == {0x0B0, 0x0B1}


def test_trigger_and_reset_frames_match_the_rust_codec(binary: Path) -> None:
    rng = random.Random(5)
    requests: list[tuple[str, dict[str, float]]] = []
    ours = []
    for source in estop.can.TRIGGER_SOURCES:
        for reason in (0, 1, 255, rng.randrange(256)):
            f = trigger_frame(source, reason)
            assert (f.arbitration_id, len(f.data)) == (0x050, 2)
            ours.append(bytes(f.data))
            requests.append(
                (
                    "EstopTrigger",
                    {"SOURCE": estop.can.TRIGGER_SOURCES.index(source), "REASON": reason},
                )
            )
    for token in (0, 1, 0x5AFE57A2, 2**32 - 1, rng.randrange(2**32)):
        f = reset_frame(token)
        assert (f.arbitration_id, len(f.data)) == (0x051, 4)
        ours.append(bytes(f.data))
        requests.append(("EstopReset", {"TOKEN": token}))
    assert rust_encode(binary, requests) == ["ok " + d.hex() for d in ours]


STATUS_NAMES = {
    "STATE": ("PASSIVE", "ACTIVE", "STOPPED"),
    "CAUSE": ("NONE", "TRIGGER_FRAME", "COMMAND_TIMEOUT", "LOCAL_SIGNAL", "GPIO", "RESUMED"),
    "PLAN_SOURCE": (
        "NONE",
        "SAFE_PATH",
        "FALLBACK_NO_PATH",
        "FALLBACK_STALE_PATH",
        "FALLBACK_PLAN_ERROR",
        "FALLBACK_NO_TRACKER",
        "FALLBACK_TRACKER",
    ),
}


def test_status_decoding_agrees_with_the_rust_codec(binary: Path) -> None:
    rng = random.Random(9)
    # Statuses the gateway encodes: every state, cause and plan source, counters at both ends.
    valid = []
    for state in range(3):
        for cause in range(6):
            for source in range(7):
                valid.append(
                    {
                        "STATE": state,
                        "ARMED": rng.randrange(2),
                        "PLAN_READY": rng.randrange(2),
                        "CAUSE": cause,
                        "PLAN_SOURCE": source,
                        "DEADLINE_MISSES": rng.choice([0, 65535, rng.randrange(65536)]),
                        "BLOCKED": rng.choice([0, 65535, rng.randrange(65536)]),
                        "REPLANS": rng.choice([0, 255, rng.randrange(256)]),
                        "COUNTER": rng.randrange(256),
                    }
                )
    encoded = rust_encode(
        binary, [("EstopStatus", {k: float(x) for k, x in v.items()}) for v in valid]
    )
    for values, answer in zip(valid, encoded, strict=True):
        assert answer.startswith("ok "), answer
        s = decode_status(bytes.fromhex(answer[3:]))
        assert s.state == STATUS_NAMES["STATE"][values["STATE"]]
        assert s.cause == STATUS_NAMES["CAUSE"][values["CAUSE"]]
        assert s.plan_source == STATUS_NAMES["PLAN_SOURCE"][values["PLAN_SOURCE"]]
        assert (s.armed, s.plan_ready) == (bool(values["ARMED"]), bool(values["PLAN_READY"]))
        assert (s.deadline_misses, s.blocked, s.replans, s.counter) == (
            values["DEADLINE_MISSES"],
            values["BLOCKED"],
            values["REPLANS"],
            values["COUNTER"],
        )
    # Arbitrary payloads: we reject exactly what the gateway rejects (a STATE of 3, a CAUSE or a
    # PLAN_SOURCE beyond the DBC's) and agree on what both accept.
    payloads = [bytes(rng.getrandbits(8) for _ in range(8)) for _ in range(600)]
    answers = run_codec(binary, [f"decode EstopStatus {p.hex()}" for p in payloads])
    accepted = 0
    for data, answer in zip(payloads, answers, strict=True):
        if answer.startswith("err "):
            with pytest.raises(CanCodecError, match="`data`: EstopStatus"):
                decode_status(data)
            continue
        accepted += 1
        rust = {k: float(v) for k, v in (p.split("=") for p in answer[3:].split())}
        s = decode_status(data)
        assert s.state == STATUS_NAMES["STATE"][int(rust["STATE"])]
        assert s.cause == STATUS_NAMES["CAUSE"][int(rust["CAUSE"])]
        assert s.plan_source == STATUS_NAMES["PLAN_SOURCE"][int(rust["PLAN_SOURCE"])]
        assert s.counter == int(rust["COUNTER"])
        assert s.deadline_misses == int(rust["DEADLINE_MISSES"])
    assert 50 < accepted < 550  # both kinds were exercised
    for length in (0, 7, 9):
        with pytest.raises(CanCodecError, match="EstopStatus has 8 bytes"):
            decode_status(bytes(length))


@given(
    x=st.floats(-LIMIT, LIMIT, allow_nan=False),
    y=st.one_of(
        st.floats(-LIMIT, LIMIT, allow_nan=False),
        st.integers(-8_388_000, 8_388_000).map(lambda k: (k + 0.5) * MM),
    ),
)
def test_points_round_to_the_millimetre_half_away_from_zero(x: float, y: float) -> None:
    frames = safe_path_frames([[0.0, 0.0], [x, y]], seq=1, pose_stamp=2)
    raw = (
        estop.can.database()
        .get_message_by_name("SafePath")
        .decode(bytes(frames[2].data), scaling=False)
    )
    for value, got in ((x, raw["X"]), (y, raw["Y"])):
        # Exact decimal rounding of the same quotient the Rust codec rounds (f64::round).
        want = int(Decimal(value / MM).to_integral_value(rounding=ROUND_HALF_UP))
        assert got == want


def bad(value: object) -> Any:
    """A badly typed argument, passed on purpose."""
    return value


@pytest.mark.parametrize(
    ("call", "error", "fragment"),
    [
        (
            lambda: safe_path_frames([[0, 0]], seq=0, pose_stamp=0),
            CanCodecError,
            "`points`: a SafePath has 2 to 255",
        ),
        (
            lambda: safe_path_frames(np.zeros((256, 2)), seq=0, pose_stamp=0),
            CanCodecError,
            "got 256",
        ),
        (
            lambda: safe_path_frames(np.zeros((3, 3)), seq=0, pose_stamp=0),
            CanCodecError,
            "`points`: must have shape (n, 2)",
        ),
        (
            lambda: safe_path_frames(bad([[0, 0], [math.nan, 0]]), seq=0, pose_stamp=0),
            CanCodecError,
            "`points`: must be finite",
        ),
        (
            lambda: safe_path_frames(bad([[0, 0], [8388.61, 0]]), seq=0, pose_stamp=0),
            CanCodecError,
            "`points`: X must lie in",
        ),
        (
            lambda: safe_path_frames(bad([[0, 0], [0, -9000]]), seq=0, pose_stamp=0),
            CanCodecError,
            "`points`: Y must lie in",
        ),
        (lambda: safe_path_frames(bad("0,0"), seq=0, pose_stamp=0), TypeError, "`points`"),
        (
            lambda: safe_path_frames(bad([["a", 0], [0, 0]]), seq=0, pose_stamp=0),
            TypeError,
            "`points`",
        ),
        (
            lambda: safe_path_frames([[0, 0], [1, 0]], seq=256, pose_stamp=0),
            CanCodecError,
            "`seq`: must lie in [0, 255]",
        ),
        (
            lambda: safe_path_frames([[0, 0], [1, 0]], seq=0, pose_stamp=-1),
            CanCodecError,
            "`pose_stamp`",
        ),
        (
            lambda: safe_path_frames([[0, 0], [1, 0]], seq=bad(1.0), pose_stamp=0),
            TypeError,
            "`seq`: expected an integer",
        ),
        (lambda: reset_frame(2**32), CanCodecError, "`token`: must lie in [0, 4294967295]"),
        (lambda: reset_frame(-1), CanCodecError, "`token`"),
        (lambda: reset_frame(bad("0x5AFE57A2")), TypeError, "`token`: expected an integer"),
        (lambda: trigger_frame("PANIC"), CanCodecError, "`source`: expected one of"),
        (lambda: trigger_frame(bad(1)), TypeError, "`source`"),
        (lambda: trigger_frame("AUTONOMY", 256), CanCodecError, "`reason`"),
        (lambda: decode_status(bad("00" * 8)), TypeError, "`data`: expected bytes"),
    ],
)
def test_values_outside_the_dbc_are_typed_errors_naming_the_argument(
    call: Any, error: type[Exception], fragment: str
) -> None:
    with pytest.raises(error) as info:
        call()
    assert fragment in str(info.value)
    if error is CanCodecError:
        assert isinstance(info.value, estop.EstopError)
        assert isinstance(info.value, ValueError)


@pytest.fixture
def buses() -> Any:
    """Two python-can virtual buses on one channel: the gateway's side and the autonomy's."""
    channel = f"estop-test-{random.randrange(1 << 30)}"
    a = can.Bus(interface="virtual", channel=channel)
    b = can.Bus(interface="virtual", channel=channel)
    yield a, b
    a.shutdown()
    b.shutdown()


def status_message(**values: int) -> can.Message:
    fields = {
        "STATE": 0,
        "ARMED": 1,
        "PLAN_READY": 1,
        "CAUSE": 0,
        "PLAN_SOURCE": 1,
        "DEADLINE_MISSES": 0,
        "BLOCKED": 0,
        "REPLANS": 0,
        "COUNTER": 0,
    } | values
    data = estop.can.encode("EstopStatus", {k: float(v) for k, v in fields.items()})
    return can.Message(arbitration_id=0x058, data=data, is_extended_id=False)


def test_the_client_publishes_triggers_resets_and_reads_status_over_a_bus(buses: Any) -> None:
    gateway_side, autonomy_side = buses
    client = estop.can.GatewayClient(autonomy_side)
    path = np.column_stack([np.linspace(0.0, 30.0, 7), np.linspace(0.0, 1.5, 7)])
    assert client.publish_safe_path(path, pose_stamp=9) == 0
    assert client.publish_safe_path(path, pose_stamp=10) == 1  # the sequence id rolls on
    client.trigger("OPERATOR", 3)
    client.reset(0x5AFE57A2)
    got = [gateway_side.recv(1.0) for _ in range(2 * 8 + 2)]
    assert [m.arbitration_id for m in got] == ([0x0B0] + [0x0B1] * 7) * 2 + [0x050, 0x051]
    db = estop.can.database()
    header = db.get_message_by_name("SafePathHeader").decode(bytes(got[8].data))
    assert (header["SEQ"], header["POINTS"], header["POSE_STAMP"]) == (1, 7, 10)
    points = [db.get_message_by_name("SafePath").decode(bytes(m.data)) for m in got[1:8]]
    np.testing.assert_allclose([[p["X"], p["Y"]] for p in points], path, atol=MM / 2)
    assert db.get_message_by_name("EstopReset").decode(bytes(got[-1].data))["TOKEN"] == 0x5AFE57A2
    # read_status skips other frames and returns the next status.
    gateway_side.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
    gateway_side.send(can.Message(arbitration_id=0x058, data=b"\x00", is_extended_id=True))
    gateway_side.send(status_message(STATE=1, CAUSE=2, COUNTER=7))
    status = client.read_status(timeout=1.0)
    assert status is not None
    assert (status.state, status.cause, status.plan_source, status.counter) == (
        "ACTIVE",
        "COMMAND_TIMEOUT",
        "SAFE_PATH",
        7,
    )
    assert client.read_status(timeout=0.05) is None
    with pytest.raises(TypeError, match="`bus`"):
        estop.can.GatewayClient("can0")  # type: ignore[arg-type]
    with pytest.raises(CanCodecError, match="`timeout`"):
        client.read_status(timeout=-1.0)


def test_the_monitor_reports_plan_age_command_rate_and_status() -> None:
    m = StatusMonitor()
    path = safe_path_frames([[0.0, 0.0], [10.0, 0.0], [20.0, 1.0]], seq=4, pose_stamp=0)
    t = 100.0
    for f in path[:-1]:
        m.feed(f.arbitration_id, bytes(f.data), t)
    assert m.plan_age(t) is None  # a path is complete only with all its points
    m.feed(path[-1].arbitration_id, bytes(path[-1].data), t)
    for k in range(150):  # three commands at 50 Hz for one second
        m.feed((0x060, 0x062, 0x064)[k % 3], bytes(8), t + k / 150)
    assert m.commands_per_second(t + 1.0) == pytest.approx(150.0, abs=1.0)
    assert m.commands_per_second(t + 3.0) == 0.0
    status = status_message(STATE=2, CAUSE=1, PLAN_SOURCE=6, REPLANS=2)
    assert m.feed(0x058, bytes(status.data), t + 1.25)
    record = m.record(t + 1.25)
    assert record["state"] == "STOPPED"
    assert record["cause"] == "TRIGGER_FRAME"
    assert record["plan_source"] == "FALLBACK_TRACKER"
    assert record["plan_age_s"] == pytest.approx(1.25)
    line = m.line(t + 1.25)
    assert " STOPPED " in line
    assert "cause TRIGGER_FRAME" in line
    assert "age  1.25 s" in line
    assert "replans 2" in line
    assert not m.feed(0x058, bytes([3] + [0] * 7), t + 2.0)  # STATE 3: not a status
    assert m.bad_status_frames == 1


def test_run_monitor_prints_one_json_line_per_status(buses: Any) -> None:
    gateway_side, monitor_side = buses
    out = io.StringIO()

    def heartbeat() -> None:
        for k in range(3):
            gateway_side.send(status_message(COUNTER=k))

    sender = threading.Timer(0.05, heartbeat)
    sender.start()
    assert run_monitor(monitor_side, out, as_json=True, count=3, duration=5.0) == 3
    sender.join()
    records = [json.loads(line) for line in out.getvalue().splitlines()]
    assert [r["counter"] for r in records] == [0, 1, 2]
    assert {r["state"] for r in records} == {"PASSIVE"}
    assert all(r["plan_age_s"] is None for r in records)


def test_the_dbc_is_package_data_and_estop_dbc_overrides_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from importlib import resources

    from tests.sil.binary import DBC

    monkeypatch.delenv("ESTOP_DBC", raising=False)
    packaged = estop.can.dbc_path()
    assert packaged == Path(str(resources.files("estop") / estop.can.PACKAGE_DBC))
    assert packaged.read_bytes() == DBC.read_bytes()  # one file: the tree's is the package's
    assert estop.can.frame_id("EstopStatus") == 0x058
    # Another copy, with EstopStatus moved to 0x059.
    other = tmp_path / "other.dbc"
    text = DBC.read_text()
    assert text.count("BO_ 88 EstopStatus") == 1
    assert "BO_ 89 " not in text
    other.write_text(text.replace("BO_ 88 ", "BO_ 89 ").replace("VAL_ 88 ", "VAL_ 89 "))
    monkeypatch.setenv("ESTOP_DBC", str(other))
    assert estop.can.dbc_path() == other
    assert estop.can.frame_id("EstopStatus") == 0x059
    monkeypatch.setenv("ESTOP_DBC", str(tmp_path / "missing.dbc"))
    with pytest.raises(CanCodecError, match=r"missing\.dbc \(\$ESTOP_DBC\) does not exist"):
        estop.can.database()
