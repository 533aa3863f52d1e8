"""The formats `estop replay` reads, each written by the library its users write it with: the
run of tests/test_replay.py (a gateway candump log with its journal) rewritten by python-can's
own writers (candump, Vector ASC and BLF with two channels, ASAM MDF 4 through asammdf, PCAN
TRC, CSV), then replayed without the journal through `--bus-map`; and the bad inputs (a channel
map that leaves a bus out, a truncated MF4), each a clear error naming the file, exit 2 and
nothing written under --out."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import can
import pytest

from estop import cli, replay
from tests.test_replay import CONFIG, World

#: python-can's channel of each bus, per writer, so that every file numbers them 1 and 2 as the
#: logging tool does (the BLF, ASC and TRC writers add 1 to python-can's channel; MF4's writes
#: it as it is).
CHANNELS: dict[str, dict[str, int | str]] = {
    ".asc": {"autonomy": 0, "vehicle": 1},
    ".blf": {"autonomy": 0, "vehicle": 1},
    ".mf4": {"autonomy": 1, "vehicle": 2},
    ".trc": {"autonomy": 0, "vehicle": 1},
    ".log": {"autonomy": "can0", "vehicle": "can1"},
    ".csv": {"autonomy": 0, "vehicle": 1},
}
BUS_MAP = "1=autonomy,2=vehicle"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, replay.Replay]:
    world = World()
    world.run()
    log = world.write(tmp_path_factory.mktemp("run"))
    return log, replay.replay(log, CONFIG)


def write_with_python_can(exact: replay.Replay, path: Path) -> Path:
    """The log's frames written by python-can's writer for ``path``'s suffix."""
    channels = CHANNELS[path.suffix]
    with can.Logger(str(path)) as writer:
        for f in exact.recording.frames:
            writer.on_message_received(
                can.Message(
                    timestamp=f.t_us / 1e6,
                    arbitration_id=f.id,
                    data=f.data,
                    is_extended_id=f.extended,
                    is_rx=f.rx,
                    channel=channels[f.bus],
                )
            )
    return path


def assert_same_stop(result: replay.Replay, exact: replay.Replay) -> None:
    m, e = result.measure(), exact.measure()
    assert not result.exact
    assert result.problems == []
    assert m["frames_in"] == e["frames_in"]
    assert m["frames_out"] == e["frames_out"]
    assert (m["cause"], m["plan_source"], m["mrm_state"]) == (
        e["cause"],
        e["plan_source"],
        "MRM_SUCCEEDED",
    )
    # Ticks at the deadlines rather than when the shell woke: the same stop within a tick.
    assert m["triggered_at"] == pytest.approx(e["triggered_at"], abs=0.003)
    assert m["stopped_at"] == pytest.approx(e["stopped_at"], abs=0.01)


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".mf4", ".trc"])
def test_a_two_channel_log_replays_through_the_bus_map(
    run: tuple[Path, replay.Replay], tmp_path: Path, suffix: str
) -> None:
    _, exact = run
    path = write_with_python_can(exact, tmp_path / f"drive{suffix}")
    result = replay.replay(path, CONFIG, bus_map=BUS_MAP)
    assert_same_stop(result, exact)
    assert result.recording.format.endswith("(python-can)")


def test_a_python_can_candump_log_names_its_interfaces(
    run: tuple[Path, replay.Replay], tmp_path: Path
) -> None:
    _, exact = run
    path = write_with_python_can(exact, tmp_path / "candump.log")
    # can0 and can1 are the [buses] interfaces of the gateway's default configuration.
    assert_same_stop(replay.replay(path, CONFIG), exact)
    # A channel that is not a bus is left out when mapped to `ignore`, refused when not mapped.
    assert_same_stop(replay.replay(path, CONFIG, bus_map="can0=autonomy,can1=vehicle"), exact)
    with pytest.raises(replay.ReplayError, match=r"channel can1, which the map leaves out"):
        replay.replay(path, CONFIG, bus_map="can0=autonomy,can9=vehicle")


def test_python_can_csv_holds_one_bus_and_says_so(
    run: tuple[Path, replay.Replay], tmp_path: Path
) -> None:
    _, exact = run
    path = write_with_python_can(exact, tmp_path / "drive.csv")
    with pytest.raises(replay.ReplayError) as e:
        replay.replay(path, CONFIG, bus_map="-=autonomy")
    assert "drive.csv: no channel is mapped to the vehicle bus" in str(e.value)
    assert "the format records no channel: its log holds one bus" in str(e.value)


def cli_replay(log: Path, out: Path, *extra: str) -> int:
    config = log.parent / "gateway.toml"
    config.write_text(CONFIG)
    return cli.main(["replay", str(log), "--config", str(config), "--out", str(out), *extra])


def test_a_channel_map_that_leaves_a_bus_out_is_exit_2_and_writes_nothing(
    run: tuple[Path, replay.Replay], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, exact = run
    blf = write_with_python_can(exact, tmp_path / "drive.blf")
    out = tmp_path / "out"
    assert cli_replay(blf, out, "--bus-map", "1=autonomy") == 2
    err = capsys.readouterr().err
    assert "--bus-map" in err
    assert "drive.blf" in err
    assert "no channel is mapped to the vehicle bus (the log's channels: 1, 2" in err
    assert not out.exists()
    assert cli_replay(blf, out, "--bus-map", "1=autonomy,2=vehicel") == 2
    assert "'vehicel' is not a bus" in capsys.readouterr().err
    assert not out.exists()


def test_a_truncated_mf4_is_exit_2_naming_the_file_and_writes_nothing(
    run: tuple[Path, replay.Replay], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, exact = run
    whole = write_with_python_can(exact, tmp_path / "whole.mf4").read_bytes()
    cut = tmp_path / "cut.mf4"
    cut.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(replay.ReplayError, match=r"cut\.mf4: not a complete ASAM MDF 4 file"):
        replay.replay(cut, CONFIG, bus_map=BUS_MAP)
    out = tmp_path / "out"
    assert cli_replay(cut, out, "--bus-map", BUS_MAP) == 2
    assert "cut.mf4: not a complete ASAM MDF 4 file" in capsys.readouterr().err
    assert not out.exists()


def test_the_summary_says_what_a_replay_without_the_journal_cannot_prove(
    run: tuple[Path, replay.Replay], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, exact = run
    blf = write_with_python_can(exact, tmp_path / "drive.blf")
    out = tmp_path / "out"
    cli_replay(blf, out, "--bus-map", BUS_MAP)
    printed = capsys.readouterr().out
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    assert summary["journal"] is False
    assert summary["mrm_state"] == "MRM_SUCCEEDED"
    assert any("bit for bit" in c for c in summary["cannot_prove"])
    assert "cannot prove: that the gateway sent these commands bit for bit" in printed
    assert "inexact_replay" in {f["code"] for f in summary["verdict"]["findings"]}
    # With the journal the replay proves it: nothing is left unproven.
    cli_replay(log, tmp_path / "exact")
    exact_summary = json.loads((tmp_path / "exact" / "summary.json").read_text())
    assert exact_summary["cannot_prove"] == []
    assert exact_summary["match"]["identical"] is True


@pytest.mark.parametrize("fmt", ["mf4", "mcap"])
def test_the_timeline_as_mf4_and_mcap_holds_the_csv_columns(
    run: tuple[Path, replay.Replay], tmp_path: Path, fmt: str
) -> None:
    import numpy as np

    from estop.replay import report
    from tests.test_ros_paths import read_mcap, read_mf4

    _, exact = run
    want = report.timeline(exact)
    path = report.write_timeline(exact, tmp_path / f"timeline.{fmt}", fmt)
    got = read_mf4(path) if fmt == "mf4" else read_mcap(path)
    if fmt == "mf4":
        got["t_s"] = got.pop("t")  # the master channel
    assert set(got) == set(want)
    for name, values in want.items():
        if values.dtype.kind in "USO":
            assert [v.decode() if isinstance(v, bytes) else v for v in got[name]] == list(values)
        else:
            np.testing.assert_array_equal(
                got[name].astype(float), values.astype(float), err_msg=name
            )
