"""The report's rare-event section: how likely is a stop to leave the path?

Rare-event estimates take thousands of closed-loop runs per speed (tens of minutes on two
cores), so the report does not run them: ``make reliability`` (``bench/reliability.py``) writes
them to ``out/bench/reliability.json`` and the report shows what is there, as it shows the SIL
tests' results — the estimate per law and speed (subset simulation beside independent crude
sampling), the most likely failure's inputs, the falsification's worst case and the margin's
exceedance curve from the subset levels.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from estop.reliability import exceedance_figure
from estop.report import Section

TITLE = "How likely is a stop to leave the path?"

#: Where ``make reliability`` writes its result.
DEFAULT_PATH = Path("out/bench/reliability.json")

COLUMNS = [
    "law",
    "profile",
    "speed",
    "method",
    "P(fail)",
    "CoV",
    "95 % interval",
    "simulations",
    "wall time",
    "most likely failure",
]


@dataclass(frozen=True)
class RecordedEstimate:
    """An estimate as ``bench/reliability.py`` records it: enough of
    :class:`estop.FailureProbability` for :func:`estop.reliability.exceedance_figure`."""

    probability: float
    interval: tuple[float, float]
    #: (threshold b_j, conditional probability P(g ≤ b_j | g ≤ b_{j-1})) per subset level.
    levels: tuple[tuple[float, float], ...]

    @classmethod
    def of(cls, record: dict[str, Any]) -> RecordedEstimate:
        low, high = record["interval"]
        levels = tuple((float(b), float(p)) for b, p in record.get("levels", []))
        return cls(float(record["probability"]), (float(low), float(high)), levels)

    def exceedance(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """P(g ≤ b_j) at each level's threshold (the conditional probabilities' products)."""
        if not self.levels:
            return np.zeros(0), np.zeros(0)
        b = np.array([t for t, _ in self.levels], dtype=float)
        p = np.cumprod(np.array([q for _, q in self.levels], dtype=float))
        return b, p


def _g(x: float) -> str:
    return f"{x:.3g}"


def _inputs(point: dict[str, Any] | None) -> str:
    if point is None:
        return "none found"
    shown = ", ".join(f"{k} {float(v):.4g}" for k, v in point.get("inputs", {}).items())
    return f"‖u‖ {float(point['norm']):.2f}: {shown}"


def _estimate_row(row: dict[str, Any], method: str, e: dict[str, Any]) -> list[str]:
    low, high = e["interval"]
    p = _g(e["probability"]) if e["converged"] else f"≤ {_g(high)} (not converged)"
    cov = e.get("cov")
    return [
        str(row["law"]),
        str(row.get("profile", "?")).replace("_", "-"),
        f"{float(row['speed']):g} m/s",
        method,
        p,
        "—" if cov is None or not math.isfinite(float(cov)) else f"{float(cov):.2f}",
        f"{_g(low)} – {_g(high)}",
        str(e["simulations"]),
        f"{float(e['wall_time_s']):.0f} s",
        _inputs(e.get("most_likely_failure")),
    ]


def _worst_case_text(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    parts = [
        f"{r['law']} at {float(r['speed']):g} m/s: margin {float(r['margin']):+.3f} "
        f"({'fails' if float(r['margin']) <= 0 else 'holds'}; {r['simulations']} simulations), "
        f"{_inputs(r.get('point'))}"
        for r in rows
    ]
    return (
        "\n\nThe worst case within ‖u‖ ≤ 4 (CMA-ES, estop.worst_case; a margin ≤ 0 fails): "
        + "; ".join(parts)
        + "."
    )


def reliability_section(path: Path) -> Section:
    """The rare-event estimates ``make reliability`` wrote to ``path``, if any."""
    if not path.is_file():
        return Section(
            TITLE,
            f"No rare-event result in {path}. `make reliability` (about 40 minutes on two "
            "cores) estimates the failure probability of the realistic campaign per law and "
            "speed by subset simulation, checks it against crude sampling, searches the worst "
            "case and writes it there; `estop report --reliability FILE` reads another. "
            "RELIABILITY.md holds the last measured tables.",
        )
    result = json.loads(path.read_text())
    cells: list[list[str]] = []
    curves: list[tuple[str, RecordedEstimate]] = []
    for row in result.get("campaign", []):
        for method in ("subset", "crude"):
            e = row.get(method)
            if e is None:
                continue
            cells.append(_estimate_row(row, method, e))
            if method == "subset":
                curves.append((f"{row['law']} {float(row['speed']):g} m/s", RecordedEstimate.of(e)))
    text = (
        "The probability that a stop of the realistic campaign fails (off the path by more "
        "than 30 cm, an axle within 1 % of its circle, or a timeout), estimated in the "
        "campaign's standard-normal input space (estop.campaign_inputs) by subset simulation "
        "(CoV target 0.2) and by independent crude sampling; every interval at 95 %. A "
        "non-converged estimate shows the upper end its method supports. "
        f"From {path}." + _worst_case_text(result.get("falsify", []))
    )
    return Section(
        TITLE,
        text,
        columns=COLUMNS,
        cells=cells,
        figures=[("The margin's exceedance from the subset levels", exceedance_figure(curves))]
        if curves
        else [],
    )


__all__ = ["DEFAULT_PATH", "TITLE", "RecordedEstimate", "reliability_section"]
