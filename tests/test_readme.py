"""The README is tested: every shell and Python block runs, and what it claims is checked.

* A Python block runs statement by statement; a ``print(...)`` whose comment starts with
  numbers claims them (those before the comment's first "("): each is checked to the digits it
  is written with (half a unit of its last digit), or to 20 % after "≈".
* A shell block runs line by line (``estop`` in this process, anything else in bash, from a
  temporary directory that links ``examples/``, ``deploy/`` and ``out/sil/``); each line must
  exit 0, or the code its comment claims ("exits 1").
* Marked tables are checked against the code: the limits' defaults, the tracking laws' stops,
  the glossary's names and units.

Markers are HTML comments right above a block or a table (invisible on the rendered page):

    <!-- readme-test: skip REASON -->                 the block is not run (a reason is required)
    <!-- readme-test: skip-line PREFIX | REASON -->   its lines that start with PREFIX are not run
    <!-- readme-test: replace OLD => NEW -->          run with OLD replaced (small trial counts)
    <!-- readme-test: gateway PORT -->                a SIL gateway on a free port stands for PORT
    <!-- readme-test: needs PATH | REASON -->         run only where PATH (in the tree) exists
    <!-- readme-test: table NAME -->                  the next table is checked by its checker

So a number that changes is updated in the README alone: the test reads it from there.
"""

from __future__ import annotations

import ast
import contextlib
import io
import math
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

import estop
from estop import cli, verdicts
from estop.simulation import FIELD_UNITS, MonteCarloResult
from tests.sil.binary import gateway_binary

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
VERBS = ("skip", "skip-line", "replace", "gateway", "needs", "table")
MARKER = re.compile(r"<!-- readme-test: (\S+) ?(.*?) -->$")


@dataclass
class Block:
    """A fenced block (or a table) of the README and the markers above it."""

    kind: str
    line: int
    text: str
    markers: list[tuple[str, str]] = field(default_factory=list)

    @property
    def id(self) -> str:
        return f"{self.kind}@L{self.line}"

    def marked(self, verb: str) -> list[str]:
        return [arg for v, arg in self.markers if v == verb]

    def prepared(self) -> str:
        """The text as run: the ``skip-line`` lines left out, then every ``replace`` applied
        (each must match)."""
        skipped = [a.partition(" | ")[0] for a in self.marked("skip-line")]
        text = "\n".join(
            line for line in self.text.splitlines() if not any(line.startswith(p) for p in skipped)
        )
        for arg in self.marked("replace"):
            old, sep, new = arg.partition(" => ")
            assert sep, f"{self.id}: replace needs 'OLD => NEW', got {arg!r}"
            assert old in text, f"{self.id}: stale marker, {old!r} is not in the block"
            text = text.replace(old, new)
        return text


def parse(path: Path = README) -> list[Block]:
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks: list[Block] = []
    pending: list[tuple[str, str]] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        marker = MARKER.match(line.strip())
        if marker:
            verb, arg = marker.groups()
            assert verb in VERBS, f"README.md:{i + 1}: unknown marker {verb!r}"
            pending.append((verb, arg.strip()))
            i += 1
            continue
        if line.startswith("```"):
            kind = line[3:].strip()
            end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("```"))
            if kind in ("sh", "python"):
                blocks.append(Block(kind, i + 1, "\n".join(lines[i + 1 : end]), pending))
            else:
                assert not pending, f"README.md:{i + 1}: markers above a {kind or 'plain'} block"
            pending = []
            i = end + 1
            continue
        if line.startswith("|") and pending:
            end = i
            while end < len(lines) and lines[end].startswith("|"):
                end += 1
            blocks.append(Block("table", i + 1, "\n".join(lines[i:end]), pending))
            pending = []
            i = end
            continue
        assert not pending or not line.strip(), f"README.md:{i + 1}: markers above no block"
        i += 1
    return blocks


BLOCKS = parse()


def blocks(kind: str) -> list[Block]:
    return [b for b in BLOCKS if b.kind == kind]


def test_every_block_is_run_or_skipped_with_a_reason() -> None:
    assert len(blocks("python")) >= 3
    assert len(blocks("sh")) >= 5
    for b in BLOCKS:
        for reason in b.marked("skip"):
            assert len(reason.split()) >= 3, f"{b.id}: a skip needs its reason"
        for arg in b.marked("skip-line") + b.marked("needs"):
            prefix, sep, reason = arg.partition(" | ")
            assert sep, f"{b.id}: {arg!r} needs ' | REASON'"
            assert len(reason.split()) >= 3, f"{b.id}: {arg!r} needs a reason"
        for prefix in (a.partition(" | ")[0] for a in b.marked("skip-line")):
            assert any(line.startswith(prefix) for line in b.text.splitlines()), (
                f"{b.id}: stale skip-line, no line starts with {prefix!r}"
            )
        b.prepared()  # every replace matches
    names = {arg for b in blocks("table") for arg in b.marked("table")}
    assert names == set(TABLES), names


# --- Claims --------------------------------------------------------------------------------

NUMBER = re.compile(r"(≈\s*)?(-?\d+(?:\.\d+)?(?:[eE]-?\d+)?)")


@dataclass(frozen=True)
class Claim:
    value: float
    decimals: int
    approximate: bool

    def tolerance(self) -> float:
        digits = 0.5 * 10.0**-self.decimals
        return max(digits, 0.2 * abs(self.value)) if self.approximate else digits

    def holds(self, printed: float) -> bool:
        return abs(printed - self.value) <= self.tolerance() * (1 + 1e-9) + 1e-12


def claims(comment: str) -> list[Claim]:
    """The numbers a comment claims: those before its first "(", in order."""
    head = comment.split("(", 1)[0]
    out = []
    for approx, text in NUMBER.findall(head):
        decimals = len(text.split(".")[1]) if "." in text and "e" not in text.lower() else 0
        out.append(Claim(float(text), decimals, bool(approx)))
    return out


def printed_numbers(text: str) -> list[float]:
    return [float(m.group(2)) for m in NUMBER.finditer(text)]


def test_claims_are_read_to_the_digits_shown() -> None:
    (c,) = claims(" 0.44 of the friction circle (0.67 constant)")
    assert (c.value, c.decimals, c.approximate) == (0.44, 2, False)
    assert c.holds(0.4449)
    assert not c.holds(0.4451)
    a, b = claims(" ≈ 0.03 m, 0")
    assert a.approximate
    assert a.holds(0.0359)
    assert not a.holds(0.0361)
    assert b.holds(0.0)
    assert not b.holds(1.0)
    assert claims(" failures, Wilson and Clopper-Pearson") == []


# --- Python blocks -------------------------------------------------------------------------


@pytest.mark.parametrize("block", blocks("python"), ids=lambda b: b.id)
def test_python_block(block: Block) -> None:
    if block.marked("skip"):
        pytest.skip(block.marked("skip")[0])
    source = block.prepared()
    lines = source.splitlines()
    namespace: dict[str, object] = {"__name__": "__readme__"}
    checked = 0
    for statement in ast.parse(source).body:
        code = compile(ast.Module([statement], []), f"README.md:{block.line}", "exec")
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(code, namespace)
        line = lines[statement.lineno - 1]
        is_print = (
            isinstance(statement, ast.Expr)
            and isinstance(statement.value, ast.Call)
            and isinstance(statement.value.func, ast.Name)
            and statement.value.func.id == "print"
        )
        if not is_print or "#" not in line:
            continue
        claimed = claims(line.split("#", 1)[1])
        shown = printed_numbers(out.getvalue())
        where = f"README.md:{block.line + statement.lineno}"
        assert len(shown) >= len(claimed), f"{where}: printed {out.getvalue()!r}"
        for c, v in zip(claimed, shown, strict=False):
            assert c.holds(v), f"{where}: claims {c.value} (±{c.tolerance():g}), prints {v}"
            checked += 1
    if "print(" in source:
        assert checked or "#" not in source, f"{block.id}: nothing checked"


# --- Shell blocks --------------------------------------------------------------------------


def commands(text: str) -> Iterator[tuple[str, str]]:
    """The block's commands, continuation lines joined: (command, its comment)."""
    pending = ""
    for raw in text.splitlines():
        if raw.rstrip().endswith("\\"):
            pending += raw.rstrip()[:-1] + " "
            continue
        line = pending + raw
        pending = ""
        command, _, comment = line.partition(" #")
        if command.strip():
            yield command.strip(), comment.strip()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@contextlib.contextmanager
def sil_gateway(port: int) -> Iterator[None]:
    proc = subprocess.Popen(
        [str(gateway_binary()), "--sil", f"127.0.0.1:{port}"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        end = time.monotonic() + 30
        while True:
            assert proc.poll() is None, "the SIL gateway exited"
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                    break
            except OSError:
                assert time.monotonic() < end, "the SIL gateway does not listen"
                time.sleep(0.05)
        yield
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=20)


def run(command: str) -> tuple[int, str]:
    """One command line: ``estop ...`` through the CLI in this process, anything else in bash
    with the environment's and the gateway's binaries first on PATH."""
    idiom = command.endswith("|| exit 1")  # CI's "fail the job": the command must pass
    argv = shlex.split(command.removesuffix("|| exit 1"))
    if argv[0] == "estop" and not any(a in ("|", "&&", ";", ">") for a in argv):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli.main(argv[1:])
            except SystemExit as e:
                code = int(e.code or 0)
        return code, out.getvalue() + err.getvalue()
    path = os.pathsep.join(
        [str(Path(sys.executable).parent), str(gateway_binary().parent), os.environ["PATH"]]
    )
    done = subprocess.run(
        ["bash", "-c", command if not idiom else command.removesuffix("|| exit 1")],
        capture_output=True,
        text=True,
        env={**os.environ, "PATH": path},
        timeout=300,
        check=False,
    )
    return done.returncode, done.stdout + done.stderr


@pytest.mark.parametrize("block", blocks("sh"), ids=lambda b: b.id)
def test_shell_block(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if block.marked("skip"):
        pytest.skip(block.marked("skip")[0])
    for arg in block.marked("needs"):
        needed, _, reason = arg.partition(" | ")
        if not (ROOT / needed).exists():
            pytest.skip(f"{needed} is missing: {reason}")
    for name in ("examples", "deploy"):
        (tmp_path / name).symlink_to(ROOT / name)
    (tmp_path / "out").mkdir()
    if (ROOT / "out" / "sil").is_dir():
        (tmp_path / "out" / "sil").symlink_to(ROOT / "out" / "sil")
    monkeypatch.chdir(tmp_path)
    text = block.prepared()
    with contextlib.ExitStack() as stack:
        for port in block.marked("gateway"):
            free = free_port()
            stack.enter_context(sil_gateway(free))
            text = text.replace(port, str(free))
        ran = 0
        for command, comment in commands(text):
            expected = re.search(r"\bexits (\d+)", comment)
            code, output = run(command)
            want = int(expected.group(1)) if expected else 0
            assert code == want, f"{block.id}: {command!r} exited {code}, not {want}:\n{output}"
            ran += 1
    assert ran, f"{block.id}: no command ran"


# --- Tables --------------------------------------------------------------------------------


def rows(table: str) -> list[list[str]]:
    out = []
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]
        out.append(cells)
    return out


def check_limits(table: str) -> None:
    by_option = {lim.option: lim for lim in verdicts.SIMULATION_LIMITS}
    seen = set()
    for option, default, words in rows(table):
        flag = option.strip("`").split()[0]
        lim = by_option[flag]
        value = float(default.split()[0])
        unit = default.split()[1] if len(default.split()) > 1 else ""
        assert value == lim.default, (
            f"{flag}: the README says {value}, the default is {lim.default}"
        )
        assert unit == ("" if lim.unit == "1" else lim.unit), flag
        assert f"`{lim.name}`" in words, flag
        seen.add(flag)
    assert seen == set(by_option)


def check_laws(table: str) -> None:
    header = [c.strip().strip("`") for c in table.splitlines()[0].strip().strip("|").split("|")]
    laws = header[1:]
    assert laws == ["lqr", "lag_lqr", "mpc"]
    w = estop.scenarios.lane_change()
    for cells in rows(table):
        speed_text, unit, profile, *_ = cells[0].split()
        assert unit == "m/s", cells[0]
        speed = float(speed_text)
        infeasible = "(infeasible plan)" in cells[0]
        for law, cell in zip(laws, cells[1:], strict=True):
            r = estop.simulate(
                w,
                speed,
                profile=profile,
                noise=False,
                plant=estop.PlantSettings.dbw(tire="fiala"),
                law=law,
            )
            e1, stop = claims(cell)
            where = f"{cells[0]}, {law}"
            assert e1.holds(r.max_lateral_error), (
                f"{where}: max_lateral_error {r.max_lateral_error}"
            )
            assert stop.holds(r.stop_error), f"{where}: stop_error {r.stop_error}"
            assert bool(verdicts.plan_findings(r.plan)) == infeasible, where


def check_glossary(table: str) -> None:
    limits = {lim.name: lim for lim in verdicts.LIMITS.values()}
    names: set[str] = set()
    for cell, unit, _, limit in rows(table):
        for name in re.findall(r"`(\w+)`", cell):
            names.add(name)
            if name in FIELD_UNITS:
                assert unit == FIELD_UNITS[name], (
                    f"{name}: {unit!r}, the schema {FIELD_UNITS[name]!r}"
                )
            elif name in limits:
                assert unit == limits[name].unit, name
            else:
                assert (
                    hasattr(estop.Plan, name)
                    or hasattr(MonteCarloResult, name)
                    or hasattr(verdicts, name)
                    or name in estop.DEFAULTS
                ), f"{name}: no such quantity"
            if name in limits and limit:
                assert limit.strip("`") == limits[name].option, name
    assert set(limits) <= names, set(limits) - names
    assert "failed" in names


TABLES = {"limits": check_limits, "laws": check_laws, "glossary": check_glossary}


@pytest.mark.parametrize("block", blocks("table"), ids=lambda b: b.marked("table")[0])
def test_table(block: Block) -> None:
    (name,) = block.marked("table")
    TABLES[name](block.text)


def test_no_number_is_written_as_infinity() -> None:
    text = README.read_text(encoding="utf-8")
    assert not re.search(r"\binf\b", text)
    assert math.isfinite(verdicts.LATERAL_ERROR.default)
