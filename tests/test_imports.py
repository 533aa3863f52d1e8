"""The package's import graph: no cycles, result classes free of matplotlib, the report built on
``estop.campaign`` rather than on the command line's internals, and one definition of what the
core exports (schema, gravity, scenarios) instead of Python copies."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np

import estop
from estop import simulation

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "estop"


def _is_type_checking(node: ast.stmt) -> bool:
    return (
        isinstance(node, ast.If)
        and isinstance(node.test, ast.Name)
        and node.test.id == "TYPE_CHECKING"
    )


def _imports(path: Path, modules: set[str], *, annotations: bool = False) -> set[str]:
    """The estop modules `path` imports anywhere (functions included), except under
    ``if TYPE_CHECKING:`` (annotations only, never executed) unless `annotations`."""
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if not annotations and isinstance(node, ast.stmt) and _is_type_checking(node):
            return
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in modules)
        elif isinstance(node, ast.ImportFrom) and node.module is not None:
            if node.module in modules:
                found.add(node.module)
            for a in node.names:
                if f"{node.module}.{a.name}" in modules:
                    found.add(f"{node.module}.{a.name}")
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8")))
    return found


def import_graph(*, annotations: bool = False) -> dict[str, set[str]]:
    """Module → the estop modules it imports (the package itself counts as its __init__);
    with `annotations`, those imported for type annotations only too."""
    files = {f"estop.{p.stem}": p for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    files["estop"] = PACKAGE / "__init__.py"
    modules = set(files) | {"estop._core"}
    graph = {
        name: _imports(path, modules, annotations=annotations) - {name}
        for name, path in files.items()
    }
    # `import estop.x` runs estop/__init__ first, which every module does through `from estop
    # import …`; the package's own imports are its __init__'s, not a cycle through it.
    return {name: deps - {"estop"} for name, deps in graph.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of `graph` as a list of nodes (first = last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)) is not None:
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)) is not None:
            return cycle
    return None


def test_the_cycle_finder_finds_cycles() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"a"}}) == ["a", "a"]


def test_the_package_has_no_import_cycle() -> None:
    graph = import_graph()
    assert "estop.simulation" in graph
    assert "estop.campaign" in graph
    assert find_cycle(graph) is None, find_cycle(graph)


def test_the_package_has_no_import_cycle_even_through_annotations() -> None:
    """A cycle that only annotations close is still two modules that know each other."""
    graph = import_graph(annotations=True)
    assert find_cycle(graph) is None, find_cycle(graph)


#: The modules that run and describe stops, and those that show them.
MODELS = ("simulation", "campaign", "inputs", "scenarios", "tails", "executor", "reliability")
VIEWS = ("figures", "report", "report_summary", "report_reliability", "paper_report", "cli")


def test_the_views_know_the_model_not_the_reverse() -> None:
    graph = import_graph(annotations=True)
    assert "estop.simulation" in graph["estop.figures"]
    for model in MODELS:
        shown = {f"estop.{view}" for view in VIEWS} & graph[f"estop.{model}"]
        assert not shown, (model, shown)
    # A result draws itself through the figures, never by a method of its own.
    assert not hasattr(simulation.SimResult, "plot")
    assert not hasattr(simulation.MonteCarloResult, "plot")


def test_the_report_uses_the_campaign_module_not_the_command_line() -> None:
    graph = import_graph()
    assert "estop.cli" not in graph["estop.paper_report"]
    assert "estop.campaign" in graph["estop.paper_report"]
    assert "estop.cli" not in graph["estop.campaign"]


def test_result_classes_do_not_import_matplotlib() -> None:
    for name in ("simulation", "campaign", "tails", "executor", "scenarios"):
        text = (PACKAGE / f"{name}.py").read_text(encoding="utf-8")
        imports = [
            line
            for line in text.splitlines()
            if re.match(r"\s*(from|import)\s+matplotlib", line) and "TYPE_CHECKING" not in line
        ]
        tree = ast.parse(text)
        runtime = [
            n
            for n in ast.walk(tree)
            if isinstance(n, ast.Import | ast.ImportFrom)
            and any(
                (a.name if isinstance(n, ast.Import) else (n.module or "")).startswith("matplotlib")
                for a in n.names
            )
        ]
        under_type_checking = [
            n
            for top in tree.body
            if _is_type_checking(top)
            for n in ast.walk(top)
            if isinstance(n, ast.ImportFrom | ast.Import)
        ]
        assert all(n in under_type_checking for n in runtime), (name, imports)


def test_python_does_not_retype_the_cores_constants() -> None:
    """Gravity, the lane change, the columns and the trial fields come from the core."""
    for path in PACKAGE.glob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert "9.80665" not in text, path.name
        assert "9.806_65" not in text, path.name
    assert estop.GRAVITY == 9.80665
    assert tuple(name for name, _ in estop._core.TRACE_COLUMNS) == simulation.COLUMNS
    assert tuple(f[0] for f in estop._core.TRIAL_FIELDS) == simulation.TRIAL_FIELDS
    # The scenario is estop_core::scenario's, and it is the paper's formula.
    w = estop.scenarios.lane_change()
    x = np.arange(0.0, 72.5, 5.0)
    s = np.clip((x - 15.0) / 25.0, 0.0, 1.0)
    assert np.allclose(w, np.column_stack([x, 4.0 * (s - np.sin(2 * np.pi * s) / (2 * np.pi))]))
    assert np.array_equal(w[:, 0], x)
    assert estop.DEFAULTS["lane_change"] == {
        "offset": 4.0,
        "start": 15.0,
        "length": 25.0,
        "end": 70.0,
        "spacing": 5.0,
    }


def test_results_carry_every_exported_column_and_field() -> None:
    lane = estop.scenarios.lane_change()
    r = estop.simulate(lane, 8.0, noise=False, record_every=100)
    for name, unit in estop._core.TRACE_COLUMNS:
        if name == "status":  # the attribute is the names, the column their codes
            names = np.asarray(estop._core.STATUS_NAMES)[r.columns()[name].astype(int)]
            assert np.array_equal(r.status, names)
        else:
            # NaN where a column has no value (the friction bounds): equal as NaN.
            assert np.array_equal(getattr(r, name), r.columns()[name], equal_nan=True)
        assert simulation.COLUMN_UNITS[name] == unit
    mc = estop.monte_carlo(lane, 8.0, trials=2, sample_traces=0, worst=0)
    for name, _, kind, _ in estop._core.TRIAL_FIELDS:
        values = getattr(mc, name)
        assert len(values) == 2
        assert values.dtype.kind == {"float": "f", "uint": "u", "bool": "b"}[kind]
        assert name in r.summary


def test_defaults_live_in_the_core() -> None:
    """The Python signatures leave the settings the core defines at None (one layer), and the
    core's defaults are what a run gets."""
    import inspect
    from collections.abc import Callable

    core_defaults: dict[Callable[..., object], tuple[str, ...]] = {
        estop.simulate: (
            "profile",
            "mu",
            "noise",
            "control_rate",
            "timeout",
            "record_every",
            "path_tolerance",
        ),
        estop.monte_carlo: (
            "trials",
            "profile",
            "mu",
            "noise",
            "control_rate",
            "timeout",
            "record_every",
            "worst",
            "sample_traces",
            "path_tolerance",
        ),
        estop.scenarios.lane_change: ("offset", "start", "length", "end", "spacing"),
    }
    for function, names in core_defaults.items():
        parameters = inspect.signature(function).parameters
        for name in names:
            assert parameters[name].default is None, (function.__name__, name)
    d = estop.DEFAULTS
    lane = estop.scenarios.lane_change()
    r = estop.simulate(lane, 8.0, noise=False)
    assert (r.profile, r.mu) == (d["profile"], d["mu"])
    assert r.t[1] == 1 / d["control_rate"]
    mc = estop.monte_carlo(lane, 8.0, trials=1, worst=0, sample_traces=0)
    assert mc.scenario.profile == d["profile"] == "friction_aware"
    assert mc.scenario.path_tolerance == d["path_tolerance"]
