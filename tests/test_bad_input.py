"""Every public Python entry point meets every bad input with a typed error naming the argument.

The catalogue is `tests/test_bad_input_catalog.py`. Its cases run in worker processes: a case
that kills its worker (a segfault, an abort, a Rust panic with panic=abort) is recorded as a
crash and fails its entry, and a new worker carries on with the next case. Huge inputs run one
per process under an address-space limit.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest

from tests import test_bad_input_catalog as catalog

ROOT = Path(__file__).resolve().parents[1]
#: A hung case (an unbounded loop) fails after this long; the cases take milliseconds.
TIMEOUT = 120.0


def _run_worker(ids: list[str], timeout: float = TIMEOUT) -> dict[str, dict[str, Any]]:
    """Runs `ids` in worker processes; a crash fails the case it happened in and a new worker
    resumes after it."""
    results: dict[str, dict[str, Any]] = {}
    pending = list(ids)
    while pending:
        try:
            proc = subprocess.run(
                [sys.executable, "-m", "tests.test_bad_input_catalog"],
                input=json.dumps(pending),
                capture_output=True,
                text=True,
                cwd=ROOT,
                timeout=timeout,
                check=False,
            )
            stdout, code, stderr = proc.stdout, proc.returncode, proc.stderr
        except subprocess.TimeoutExpired as e:
            out = e.stdout
            stdout = out.decode() if isinstance(out, bytes) else (out or "")
            code, stderr = None, f"timed out after {timeout} s"
        started = None
        for line in stdout.splitlines():
            record = json.loads(line)
            if "start" in record:
                started = record["start"]
            else:
                results[record["id"]] = record
                started = None
        if code == 0 and started is None:
            missing = [i for i in pending if i not in results]
            for i in missing:
                results[i] = {"outcome": "crashed", "message": "the worker never ran it"}
            break
        culprit = started if started is not None else next(i for i in pending if i not in results)
        results[culprit] = {
            "outcome": "crashed",
            "message": f"worker exit {code}: {stderr.strip()[-1500:]}",
        }
        pending = [i for i in pending if i not in results]
    return results


@pytest.fixture(scope="module")
def outcomes() -> dict[str, dict[str, Any]]:
    ids = [case_id for case_id, _, _, case in catalog.all_cases() if not case.isolated]
    return _run_worker(ids)


def _by_entry() -> dict[str, list[tuple[str, str, catalog.Case]]]:
    groups: dict[str, list[tuple[str, str, catalog.Case]]] = defaultdict(list)
    for case_id, entry, arg, case in catalog.all_cases():
        if not case.isolated:
            groups[entry.name].append((case_id, arg, case))
    return groups


@pytest.mark.parametrize("entry", sorted(_by_entry()))
def test_bad_inputs_are_typed_errors_naming_the_argument(
    entry: str, outcomes: dict[str, dict[str, Any]]
) -> None:
    failures = []
    for case_id, arg, case in _by_entry()[entry]:
        problem = catalog.judge(entry, arg, case, outcomes[case_id])
        if problem:
            failures.append(f"{case_id}: {problem}")
    assert not failures, "\n".join(failures)


ISOLATED = [
    pytest.param(case_id, id=case_id)
    for case_id, _, _, case in catalog.all_cases()
    if case.isolated
]


@pytest.mark.parametrize("case_id", ISOLATED)
def test_huge_inputs_are_clear_errors_or_bounded(case_id: str) -> None:
    """10^6 waypoints, sample times or steps: a clear error or a result, in bounded memory."""
    result = _run_worker([case_id])[case_id]
    entry, arg, _ = case_id.split(":", 2)
    case = next(c for i, _, _, c in catalog.all_cases() if i == case_id)
    problem = catalog.judge(entry, arg, case, result)
    assert problem is None, problem
    assert result["maxrss_mib"] < catalog.MEMORY_LIMIT / 2**20


def test_every_public_name_has_an_entry() -> None:
    # An entry may check one way of calling a name ("simulate(loop=gateway)").
    covered = {e.name.split("(", 1)[0] for e in catalog.ENTRIES}
    missing = [n for n in catalog.public_names() if n not in covered]
    assert not missing, f"public names without bad-input coverage: {missing}"
    stale = sorted(covered - set(catalog.public_names()))
    assert not stale, f"catalogue entries for names that are not public: {stale}"


def test_result_classes_take_no_input_from_users() -> None:
    import estop

    for name in catalog.RESULT_CLASSES:
        cls = getattr(estop, name)
        if cls.__module__ == "estop._core":
            with pytest.raises(TypeError):
                cls()


def test_the_judge_fails_what_it_must() -> None:
    """The checker itself: a panic, a crash, an untyped or unnamed error, a silent acceptance."""
    reject = catalog.Case("nan", float("nan"), "reject")
    ok = {"outcome": "raised", "type": "PlanningError", "mro": ["PlanningError", "EstopError"]}
    assert catalog.judge("plan_stop", "speed", reject, {**ok, "message": "`speed`: nan"}) is None
    bad: list[dict[str, Any]] = [
        {**ok, "message": "`mu`: nan"},
        {"outcome": "raised", "type": "ValueError", "mro": ["ValueError"], "message": "`speed`"},
        {"outcome": "raised", "type": "PanicException", "mro": ["PanicException"], "message": ""},
        {"outcome": "returned", "problem": None},
        {"outcome": "crashed", "message": "signal 11"},
    ]
    for result in bad:
        assert catalog.judge("plan_stop", "speed", reject, result) is not None, result
    accept = catalog.Case("list", [1.0], "accept")
    assert catalog.judge("plan_stop", "speed", accept, {**ok, "message": "`speed`"}) is not None


def test_a_crash_fails_its_case_and_the_rest_still_run() -> None:
    """A worker killed mid-case blames that case, and a new worker runs the rest."""
    ids = ["constant_acceleration:speed:nan", catalog.ABORT, "constant_acceleration:speed:inf"]
    results = _run_worker(ids)
    assert results[catalog.ABORT]["outcome"] == "crashed"
    assert results[ids[0]]["outcome"] == results[ids[2]]["outcome"] == "raised"
