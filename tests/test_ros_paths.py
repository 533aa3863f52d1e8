"""Paths from ROS 2 recordings and time series for other tools: Autoware trajectories and
nav_msgs paths in bags written by rosbags' own writer (MCAP and SQLite), read at a chosen time
(`estop.inputs.load_path`) and simulated by `estop simulate --path` to the very numbers the same
path gives from a CSV, on both plants; the bad recordings (no such topic, a topic that is not a
path, no message by the time asked) are exit 2 naming the file and what is missing, with nothing
under --out; and `--format mf4|mcap` writes the time series that asammdf and the mcap reader
read back to the bit."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import estop.scenarios
from estop import cli, inputs, ros, timeseries
from tests import bags

W = estop.scenarios.lane_change()
SPEED = 15.0
TOPIC = bags.TOPIC


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return bags.drive(tmp_path_factory.mktemp("bag") / "drive", W, SPEED)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_the_trajectory_is_read_at_the_time_asked(tmp_path: Path, storage: str) -> None:
    bag = bags.drive(tmp_path / "drive", W, SPEED, storage=storage)
    assert bag.suffix == (".mcap" if storage == "mcap" else ".db3")
    # bags.drive: trajectories at 0, 1 and 2 s (W at 1 s, 0.5 m to the left at 0 and 2 s).
    for at, time, speed, dy in ((None, 2.0, 1.2 * SPEED, 0.5), (1.2, 1.0, SPEED, 0.0)):
        r = inputs.load_path(bag, at=at)
        assert (r.time, r.message_type, r.frame_id, r.topic) == (time, ros.TRAJECTORY, "map", TOPIC)
        assert r.speed == pytest.approx(speed, rel=1e-6)  # float32 on the wire
        np.testing.assert_array_equal(r.waypoints, W + np.array([0.0, dy]))
    assert inputs.load_path(bag, at=0.0).speed == pytest.approx(0.8 * SPEED, rel=1e-6)
    path = inputs.load_path(bag, topic="/planning/path")
    assert (path.message_type, path.speed, path.time) == (ros.PATH, None, 1.5)
    np.testing.assert_array_equal(path.waypoints, W)


@pytest.mark.parametrize("plant", ["paper", "realistic"])
def test_simulate_from_a_bag_is_the_same_stop_as_from_its_csv(
    bag: Path, tmp_path: Path, plant: str, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = tmp_path / "path.csv"
    np.savetxt(csv, W, delimiter=",")
    common = ["--plant", plant, "--no-figures", "--out"]
    # No --speed: the entry speed is the trajectory's at its first point.
    assert (
        cli.main(["simulate", "--path", f"{bag}:{TOPIC}@1.2", *common, str(tmp_path / "bag")]) == 0
    )
    printed = capsys.readouterr().out
    assert (
        cli.main(
            [
                "simulate",
                "--waypoints",
                str(csv),
                "--speed",
                str(SPEED),
                *common,
                str(tmp_path / "csv"),
            ]
        )
        == 0
    )
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("bag", "csv"))
    assert a["settings"]["speed"] == SPEED
    assert a["settings"]["scenario"] == f"{bag.name}:{TOPIC}@1.000"
    for key in ("max_lateral_error", "stop_error"):
        assert a["results"][key] == b["results"][key]
        assert f"{key:<22} {a['results'][key]:.3f} m" in printed
    # The paper's plant stays within 1 cm, the realistic one within 2 cm (measured 7.2 and 16 mm).
    assert a["results"]["max_lateral_error"] < (0.01 if plant == "paper" else 0.02)


def _store_string_topic(directory: Path) -> Path:
    store = ros._typestore()
    text = store.types["std_msgs/msg/String"](data="not a path")
    return bags.write_bag(directory, [(TOPIC, "std_msgs/msg/String", bags.START_NS, text)])


def test_a_recording_without_a_usable_path_is_exit_2_and_writes_nothing(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    strings = _store_string_topic(tmp_path / "strings")
    cases = [
        (f"{bag}:/no/such/topic", f"{bag}: no topic '/no/such/topic' (the recording has: "),
        (f"{strings}", f"{strings}: {TOPIC} carries std_msgs/msg/String, not a path"),
        (f"{bag}@-1", "argument --path: @-1: not a time in seconds at or after the start"),
        (f"{bag}:/planning/path", "carries no speed; give --speed"),
        (str(tmp_path / "missing.mcap"), "missing.mcap: no such file or directory"),
    ]
    for k, (arg, message) in enumerate(cases):
        out = tmp_path / f"out{k}"
        try:
            code = cli.main(["simulate", "--path", arg, "--no-figures", "--out", str(out)])
        except SystemExit as e:  # argparse's own refusal of the argument
            code = int(str(e.code))
        assert code == 2, arg
        err = capsys.readouterr().err
        assert message in err, (arg, err)
        assert not out.exists()
    # The recording starts with its first message, of another topic; the trajectory is 1 s on.
    store = ros._typestore()
    late = bags.write_bag(
        tmp_path / "late",
        [
            ("/planning/path", ros.PATH, bags.START_NS, bags.nav_path(store, W, bags.START_NS)),
            (TOPIC, ros.TRAJECTORY, bags.START_NS + 10**9, _trajectory(store)),
        ],
    )
    with pytest.raises(
        ros.BagError,
        match=r"late\.mcap: no message on \S+ by 0\.5 s after the start \(the first is at 1\.000 s",
    ):
        inputs.load_path(late, at=0.5)
    assert inputs.load_path(late, at=1.0).time == 1.0


def _trajectory(store: Any) -> Any:
    t = bags.START_NS + 10**9
    return bags.trajectory(store, W, np.full(len(W), SPEED), t)


@pytest.mark.parametrize("fmt", ["mf4", "mcap"])
def test_time_series_as_mf4_and_mcap_read_back_to_the_bit(tmp_path: Path, fmt: str) -> None:
    args = ["simulate", "--speed", "12", "--no-noise", "--no-figures"]
    assert cli.main([*args, "--format", "npz", "--out", str(tmp_path / "npz")]) == 0
    assert cli.main([*args, "--format", fmt, "--out", str(tmp_path / fmt)]) == 0
    with np.load(tmp_path / "npz" / "timeseries.npz") as z:
        want = {k: z[k] for k in z.files}
    path = tmp_path / fmt / f"timeseries.{fmt}"
    got = read_mf4(path) if fmt == "mf4" else read_mcap(path)
    assert set(got) == set(want)
    for name, values in want.items():
        np.testing.assert_array_equal(got[name], values, err_msg=name)
    assert not list((tmp_path / fmt).glob(".timeseries*"))  # the temporary file is gone


def read_mf4(path: Path) -> dict[str, Any]:
    from asammdf import MDF

    with MDF(path) as mdf:
        out = {c.name: mdf.get(c.name).samples for g in mdf.groups for c in g.channels}
    out["t"] = out.pop("time")  # the master channel, asammdf's name
    return out


def read_mcap(path: Path) -> dict[str, Any]:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        rows = [
            json.loads(m.data)
            for _, channel, m in make_reader(f).iter_messages()
            if channel.topic == timeseries.TOPIC
        ]
    return {k: np.array([np.nan if r[k] is None else r[k] for r in rows]) for k in rows[0]}
