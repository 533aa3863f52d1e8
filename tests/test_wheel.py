"""The built wheel, installed into a fresh virtual environment outside the source tree, has
everything it needs: its codec and DBC (package data) for `estop.can`, `estop monitor` and
`examples/autonomy_loop.py`, Autoware's message definitions for `estop simulate --path` on a
ROS 2 bag, and the replay of a gateway's candump log and of a foreign (BLF) log.

The wheel is `$ESTOP_WHEEL` (`make test` passes the one `make wheel` wrote into dist/), or else
`maturin build --release` of this tree (reusing `make build`'s Cargo artefacts, seconds). It is
abi3 (CPython's stable ABI, from 3.11, the package's `requires-python`) and carries every file
of python/estop. The environment gets the wheel alone (`pip install --no-deps --no-index`); its
third-party dependencies (numpy, matplotlib, python-can, rosbags, asammdf, pinned in
requirements-dev.txt) come from the test's own environment through a path file, so the test
needs no network and what it checks is the wheel's own content. Every command runs from a
temporary directory, with no PYTHONPATH and no ESTOP_DBC, and the test's environment's own
`estop` (`maturin develop`'s path file into the tree) is not on the installed one's path.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import socket
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "python" / "estop"

pytest.importorskip("can")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    given = os.environ.get("ESTOP_WHEEL")
    if given:
        return Path(given)
    out = tmp_path_factory.mktemp("wheel")
    maturin = Path(sys.executable).with_name("maturin")
    subprocess.run(
        [
            str(maturin),
            "build",
            "--release",
            "--quiet",
            "--interpreter",
            sys.executable,
            "--out",
            str(out),
        ],
        cwd=ROOT,
        check=True,
        capture_output=True,
        timeout=1800,
    )
    (built,) = out.glob("estop-*.whl")
    return built


@pytest.fixture(scope="module")
def venv(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh virtual environment in a temporary directory with the wheel installed."""
    env = tmp_path_factory.mktemp("venv") / "env"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env)], check=True)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(env / "bin" / "python"),
            "install",
            "--quiet",
            "--no-deps",
            "--no-index",
            "--disable-pip-version-check",
            str(wheel),
        ],
        check=True,
        timeout=300,
    )
    (packages,) = env.glob("lib/python*/site-packages")
    (packages / "test-dependencies.pth").write_text(
        "".join(f"{p}\n" for p in site.getsitepackages())
    )
    return env


def test_the_wheel_is_abi3_and_carries_every_file_of_the_package(wheel: Path) -> None:
    """One wheel for every CPython from 3.11 on, with the sources and every data file of
    python/estop (the DBC, py.typed, the stub, Autoware's message definitions) and one
    extension module, built for the stable ABI."""
    assert "-cp311-abi3-" in wheel.name, wheel.name
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        (metadata,) = (n for n in names if n.endswith(".dist-info/METADATA"))
        meta = archive.read(metadata).decode()
    tree = {
        f"estop/{p.relative_to(PACKAGE).as_posix()}"
        for p in PACKAGE.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".so", ".pyc")
    }
    assert {"estop/estop.dbc", "estop/py.typed", "estop/_core.pyi"} <= tree
    assert any(n.startswith("estop/ros_msgs/") and n.endswith(".msg") for n in tree)
    assert tree <= names, sorted(tree - names)
    packaged = {n for n in names if n.startswith("estop/")}
    assert packaged - tree == {"estop/_core.abi3.so"}, sorted(packaged - tree)
    assert "Requires-Python: >=3.11" in meta
    for extra in ("can", "mf4", "ros"):
        assert f"Provides-Extra: {extra}" in meta


def run(venv: Path, cwd: Path, *argv: str) -> subprocess.CompletedProcess[str]:
    """A command of the environment, from a directory outside the tree, with no ESTOP_DBC and
    no PYTHONPATH."""
    environ = {k: v for k, v in os.environ.items() if k not in ("ESTOP_DBC", "PYTHONPATH")}
    environ["PATH"] = f"{venv / 'bin'}{os.pathsep}{environ.get('PATH', '')}"
    return subprocess.run(
        list(argv), cwd=cwd, env=environ, capture_output=True, text=True, timeout=120, check=False
    )


def test_the_installed_package_reads_its_own_dbc(venv: Path, tmp_path: Path) -> None:
    script = (
        "import json, sys, estop, estop.can\n"
        "print(json.dumps([estop._core.__file__, *sys.path]))\n"
        "frame = estop.can.encode('EstopStatus', {'STATE': 1, 'ARMED': 1, 'PLAN_READY': 1,\n"
        "    'CAUSE': 2, 'PLAN_SOURCE': 1, 'DEADLINE_MISSES': 3, 'BLOCKED': 4, 'REPLANS': 5,\n"
        "    'COUNTER': 6})\n"
        "s = estop.can.decode_status(frame)\n"
        "print(estop.__file__)\n"
        "print(estop.can.dbc_path())\n"
        "print(s.state, s.cause, s.plan_source, s.replans, s.counter)\n"
        "print(len(estop.can.safe_path_frames([[0, 0], [10, 0]], seq=1, pose_stamp=2)))\n"
        # The shipped DBC, read by another tool, decodes the frame like the compiled codec.
        "import cantools\n"
        "db = cantools.database.load_file(str(estop.can.dbc_path()))\n"
        "name, ours = estop.can.decode_frame(estop.can.frame_id('EstopStatus'), frame)\n"
        "theirs = db.decode_message(name, frame, decode_choices=False)\n"
        "print(name, ours == {k: int(v) for k, v in theirs.items()})\n"
    )
    done = run(venv, tmp_path, str(venv / "bin" / "python"), "-c", script)
    assert done.returncode == 0, done.stderr
    paths, package, dbc, status, frames, decoded = done.stdout.splitlines()
    core, *path = json.loads(paths)
    assert Path(core).is_relative_to(venv), core
    assert Path(core).name == "_core.abi3.so"
    # Neither the tree nor its python/ (where `maturin develop` points) is on the path ("" is
    # the working directory, the temporary one).
    assert not {str(ROOT), str(ROOT / "python")} & set(path), path
    assert Path(package).is_relative_to(venv)  # the wheel's package, not the tree's
    assert Path(dbc).is_relative_to(venv)
    assert Path(dbc).name == "estop.dbc"
    assert status == "ACTIVE COMMAND_TIMEOUT SAFE_PATH 5 6"
    assert frames == "3"  # header and two points
    assert decoded == "EstopStatus True"


def test_the_installed_monitor_loads_the_dbc_and_gives_up_on_a_closed_port(
    venv: Path, tmp_path: Path
) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    done = run(
        venv,
        tmp_path,
        str(venv / "bin" / "estop"),
        *["monitor", "--interface", "socketcand", "--channel", "autonomy"],
        *["--host", "127.0.0.1", "--port", str(port), "--duration", "1"],
    )
    assert done.returncode == 2, done.stderr
    assert "did not open within 1.0 s" in done.stderr  # the DBC loaded: the bus was tried
    assert "DBC" not in done.stderr


def test_the_installed_package_replays_a_gateway_candump_log(venv: Path, tmp_path: Path) -> None:
    """`estop replay` of a gateway's candump log with its journal (tests/test_replay.py's small
    run: the autonomy falls silent, the gateway stops the car) reproduces it frame by frame."""
    from tests.test_replay import World

    world = World()
    world.run()
    log = world.write(tmp_path)  # frames.log, frames.log.journal, gateway.toml
    out = tmp_path / "replay"
    done = run(
        venv,
        tmp_path,
        str(venv / "bin" / "estop"),
        *["replay", log.name, "--config", "gateway.toml", "--out", out.name],
    )
    # A fallback stop has no path deviation to judge: that limit fails (exit 1), in words.
    assert done.returncode == 1, done.stderr
    assert "identical to the log's" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["match"]["identical"] is True
    assert summary["cause"] == "command_timeout"
    assert summary["mrm_state"] == "MRM_SUCCEEDED"
    assert "<img" in (out / "report.html").read_text()


def test_the_autonomy_example_runs_on_the_installed_package(venv: Path, tmp_path: Path) -> None:
    example = shutil.copy(ROOT / "examples" / "autonomy_loop.py", tmp_path)
    done = run(
        venv,
        tmp_path,
        str(venv / "bin" / "python"),
        str(example),
        *["--interface", "virtual", "--channel", "wheel-test", "--duration", "0.3"],
    )
    assert done.returncode == 0, done.stderr
    # No INS on this bus, so no SafePath; its DBW commands went out at 50 Hz (three frames).
    assert done.stdout.startswith("published 0 SafePaths and "), done.stdout
    sent = int(done.stdout.split(" and ")[1].split()[0])
    assert sent >= 9


def test_the_installed_package_simulates_a_ros_bag_and_replays_a_blf(
    venv: Path, tmp_path: Path
) -> None:
    """Autoware's message definitions (package data) read a bag, and a foreign log replays."""
    import numpy as np

    import estop.scenarios
    from estop import replay
    from tests import bags
    from tests.test_log_formats import BUS_MAP, write_with_python_can
    from tests.test_replay import CONFIG, World

    bag = bags.drive(tmp_path / "drive", estop.scenarios.lane_change(), 15.0)
    estop_cli = str(venv / "bin" / "estop")
    out = tmp_path / "sim"
    done = run(venv, tmp_path, estop_cli, "simulate", "--path", f"{bag}@1.2", "--out", str(out))
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["speed"] == 15.0  # the trajectory's own speed at 1 s
    assert np.isfinite(summary["results"]["max_lateral_error"])
    world = World()
    world.run()
    (tmp_path / "run").mkdir()
    exact = replay.replay(world.write(tmp_path / "run"), CONFIG)
    blf = write_with_python_can(exact, tmp_path / "drive.blf")
    config = tmp_path / "gateway.toml"
    config.write_text(CONFIG)
    out = tmp_path / "replay"
    done = run(
        venv,
        tmp_path,
        *[estop_cli, "replay", str(blf), "--config", str(config), "--bus-map", BUS_MAP],
        *["--out", str(out)],
    )
    assert done.returncode in (0, 1), done.stderr
    assert json.loads((out / "summary.json").read_text())["mrm_state"] == "MRM_SUCCEEDED"
