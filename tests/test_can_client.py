"""estop.can, the autonomy side of the gateway: every frame it builds or decodes agrees with
cantools reading the DBC (the independent reference; estop.can itself runs the gateway's Rust
codec through the bindings, checked against cantools in tests/test_gateway_codec.py), values
outside the DBC are typed errors naming the argument, and the client and the monitor work over a
python-can bus (the virtual interface here; the SIL test runs them on the gateway's socketcand
server)."""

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
import cantools
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import estop.can
from estop.can import CanCodecError, decode_status, reset_frame, safe_path_frames, trigger_frame
from estop.monitor import StatusMonitor, run_monitor
from tests.sil.binary import DBC

MM = 0.001
LIMIT = 8388.607


@pytest.fixture(scope="module")
def db() -> Any:
    return cantools.database.load_file(str(DBC))


def cantools_encode(db: Any, requests: list[tuple[str, dict[str, float]]]) -> list[str]:
    """cantools' payloads, as ``ok HEX`` (``err`` where it refuses the values)."""
    out = []
    for name, values in requests:
        try:
            out.append("ok " + db.get_message_by_name(name).encode(values, strict=True).hex())
        except cantools.database.EncodeError as e:
            out.append(f"err {e}")
    return out


def cantools_decode(db: Any, name: str, data: bytes) -> dict[str, int] | None:
    """cantools' raw values of a payload, or None when one is outside the DBC's range or
    table (what the gateway rejects)."""
    m = db.get_message_by_name(name)
    raw = m.decode(data, decode_choices=False, scaling=False)
    for s in m.signals:
        if s.choices is not None and raw[s.name] not in s.choices:
            return None
        if not s.minimum <= raw[s.name] <= s.maximum:
            return None
    return {k: int(v) for k, v in raw.items()}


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


def test_safe_path_frames_match_cantools(db: Any) -> None:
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
            # Raw millimetres rounded half away from zero (the gateway's f64::round): cantools
            # itself rounds halves to even, so it is given the raw values.
            raw = [int(Decimal(v / MM).to_integral_value(rounding=ROUND_HALF_UP)) for v in (x, y)]
            requests.append(("SafePath", {"SEQ": seq, "INDEX": i, "X": raw[0], "Y": raw[1]}))
        ours += [bytes(f.data) for f in frames]
        ids += [f.arbitration_id for f in frames]
        assert not any(f.is_extended_id for f in frames)
    expected = []
    for name, values in requests:
        m = db.get_message_by_name(name)
        expected.append(m.encode(values, scaling=False, strict=False))
    assert [d.hex() for d in ours] == [bytes(d).hex() for d in expected]
    assert set(ids) == {0x0B0, 0x0B1}


def test_trigger_and_reset_frames_match_cantools(db: Any) -> None:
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
    assert cantools_encode(db, requests) == ["ok " + d.hex() for d in ours]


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


def test_status_decoding_agrees_with_cantools(db: Any) -> None:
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
    encoded = cantools_encode(db, [("EstopStatus", dict(v)) for v in valid])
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
    accepted = 0
    for data in payloads:
        rust = cantools_decode(db, "EstopStatus", data)
        if rust is None:
            with pytest.raises(CanCodecError, match="`data`: EstopStatus"):
                decode_status(data)
            continue
        accepted += 1
        s = decode_status(data)
        assert s.state == STATUS_NAMES["STATE"][int(rust["STATE"])]
        assert s.cause == STATUS_NAMES["CAUSE"][int(rust["CAUSE"])]
        assert s.plan_source == STATUS_NAMES["PLAN_SOURCE"][int(rust["PLAN_SOURCE"])]
        assert s.counter == int(rust["COUNTER"])
        assert s.deadline_misses == int(rust["DEADLINE_MISSES"])
    assert 50 < accepted < 550  # both kinds were exercised
    for length in (0, 7):
        with pytest.raises(CanCodecError, match="`data`: EstopStatus: expected DLC 8"):
            decode_status(bytes(length))
    with pytest.raises(CanCodecError, match=r"`data`: EstopStatus: .* at most 8 bytes, got 9"):
        decode_status(bytes(9))


@given(
    x=st.floats(-LIMIT, LIMIT, allow_nan=False),
    y=st.one_of(
        st.floats(-LIMIT, LIMIT, allow_nan=False),
        st.integers(-8_388_000, 8_388_000).map(lambda k: (k + 0.5) * MM),
    ),
)
def test_points_round_to_the_millimetre_half_away_from_zero(x: float, y: float) -> None:
    frames = safe_path_frames([[0.0, 0.0], [x, y]], seq=1, pose_stamp=2)
    db: Any = cantools.database.load_file(str(DBC))
    raw = db.get_message_by_name("SafePath").decode(bytes(frames[2].data), scaling=False)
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
            "`points`: SafePath.X: 8388.61 is outside",
        ),
        (
            lambda: safe_path_frames(bad([[0, 0], [0, -9000]]), seq=0, pose_stamp=0),
            CanCodecError,
            "`points`: SafePath.Y: -9000 is outside",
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


def test_the_client_publishes_triggers_resets_and_reads_status_over_a_bus(
    buses: Any, db: Any
) -> None:
    gateway_side, autonomy_side = buses
    client = estop.can.GatewayClient(autonomy_side)
    path = np.column_stack([np.linspace(0.0, 30.0, 7), np.linspace(0.0, 1.5, 7)])
    assert client.publish_safe_path(path, pose_stamp=9) == 0
    assert client.publish_safe_path(path, pose_stamp=10) == 1  # the sequence id rolls on
    client.trigger("OPERATOR", 3)
    client.reset(0x5AFE57A2)
    got = [gateway_side.recv(1.0) for _ in range(2 * 8 + 2)]
    assert [m.arbitration_id for m in got] == ([0x0B0] + [0x0B1] * 7) * 2 + [0x050, 0x051]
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


def test_the_dbc_is_package_data_and_the_codec_its_one_table(db: Any) -> None:
    from importlib import resources

    packaged = estop.can.dbc_path()
    assert packaged == Path(str(resources.files("estop") / estop.can.PACKAGE_DBC))
    assert packaged.read_bytes() == DBC.read_bytes()  # one file: the tree's is the package's
    assert estop.can.frame_id("EstopStatus") == 0x058
    # estop.can's table is the Rust codec's (checked against this DBC in test_gateway_codec).
    assert set(estop.can.MESSAGES) == {m.name for m in db.messages}
    for m in db.messages:
        assert estop.can.frame_id(m.name) == m.frame_id
    assert estop.can.TRIGGER_SOURCES == ("UNSPECIFIED", "AUTONOMY", "REMOTE", "OPERATOR")
    with pytest.raises(CanCodecError, match=r"`name`: no message 'Nope'"):
        estop.can.frame_id("Nope")


def test_decode_frame_finds_the_message_by_its_id(db: Any) -> None:
    data = db.get_message_by_name("Pose").encode({"X": 12.34, "Y": -5.0, "STAMP": 7, "VALID": 1})
    assert estop.can.decode_frame(0x0A0, data) == (
        "Pose",
        {"X": pytest.approx(12.34), "Y": pytest.approx(-5.0), "STAMP": 7, "VALID": 1},
    )
    assert estop.can.decode_frame(0x123, data) is None  # not one of the DBC's
    assert estop.can.decode_frame(0x0A0, data, extended=True) is None
    with pytest.raises(CanCodecError, match="`data`: Pose: expected DLC 8"):
        estop.can.decode_frame(0x0A0, data[:5])
    # SteeringReport's invalid angle decodes as None, and encodes back from None.
    report = estop.can.MESSAGES["SteeringReport"]
    values: dict[str, float | None] = {s["name"]: 0 for s in report["signals"]}
    values["ANGLE"] = None
    payload = estop.can.encode("SteeringReport", values)  # type: ignore[arg-type]
    assert db.get_message_by_name("SteeringReport").decode(payload)["ANGLE"] == "INVALID"
    assert estop.can.decode("SteeringReport", payload)["ANGLE"] is None


def test_the_status_maps_onto_autoware_mrm_states() -> None:
    for state, mrm, behavior in (
        ("PASSIVE", "NORMAL", "NONE"),
        ("ACTIVE", "MRM_OPERATING", "EMERGENCY_STOP"),
        ("STOPPED", "MRM_SUCCEEDED", "EMERGENCY_STOP"),
    ):
        code = estop.can.MESSAGES["EstopStatus"]["signals"][0]["choices"]
        raw = next(k for k, v in code.items() if v == state)
        s = decode_status(bytes(status_message(STATE=raw).data))
        assert (s.mrm_state, s.mrm_behavior) == (mrm, behavior)
        assert s.as_dict()["mrm_state"] == mrm
    assert estop.can.MRM_STATE_CODES["MRM_SUCCEEDED"] == 3  # Autoware's MrmState constants
    assert estop.can.MRM_BEHAVIOR_CODES["EMERGENCY_STOP"] == 2


def test_safe_path_to_world_is_the_gateways_rotation() -> None:
    from estop import _core

    rng = np.random.default_rng(3)
    body = rng.uniform(-50, 50, (20, 2))
    x, y, heading = 120.0, -40.0, 2.4
    c, s = math.cos(heading), math.sin(heading)
    want = np.column_stack(
        (x + c * body[:, 0] - s * body[:, 1], y + s * body[:, 0] + c * body[:, 1])
    )
    np.testing.assert_allclose(_core.safe_path_to_world(body, x, y, heading), want, atol=1e-12)
    with pytest.raises(CanCodecError, match="`heading`: must be finite"):
        _core.safe_path_to_world(body, x, y, math.nan)
    with pytest.raises(CanCodecError, match=r"`points`: must have shape \(n, 2\)"):
        _core.safe_path_to_world(np.zeros((3, 3)), x, y, heading)
    # The assembler completes a path from its frames, in any order, as the gateway does.
    frames = safe_path_frames(body[:5], seq=9, pose_stamp=4)
    assembler = _core.SafePathAssembler()
    assert assembler.feed(frames[0].arbitration_id, bytes(frames[0].data)) is None
    done = [assembler.feed(f.arbitration_id, bytes(f.data)) for f in reversed(frames[1:])]
    assert done[:-1] == [None] * 4
    assert done[-1] is not None
    seq, stamp, points = done[-1]
    assert (seq, stamp) == (9, 4)
    np.testing.assert_allclose(points, body[:5], atol=MM / 2)
