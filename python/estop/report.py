"""One self-contained HTML page: figures embedded as PNG data URIs and tables of results."""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime

from matplotlib.figure import Figure

from estop._core import __version__


@dataclass
class Row:
    """One line of a results table: a quantity, our value, the paper's value, and two separate
    judgements: whether it reproduces the paper (``reproduces``: "yes", "no", "partly", with
    a reason) and whether the stop is safe by the limits of ``estop simulate`` (``safe``:
    "pass" or "fail", with the limit). A reproduced result can be unsafe."""

    quantity: str
    ours: str
    paper: str = "—"
    reproduces: str = ""
    safe: str = ""


@dataclass
class Section:
    """A titled part of the report: paragraphs (separated by blank lines), optional table rows,
    figures and a preformatted block (a captured console output)."""

    title: str
    text: str = ""
    rows: list[Row] = field(default_factory=list)
    figures: list[tuple[str, Figure]] = field(default_factory=list)
    preformatted: str = ""
    #: Column headings of a table of plain cells (instead of rows), and its cells.
    columns: list[str] = field(default_factory=list)
    cells: list[list[str]] = field(default_factory=list)


def figure_data_uri(fig: Figure, dpi: int = 100) -> str:
    """The figure as a ``data:image/png;base64,…`` URI."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
h1 { border-bottom: 2px solid #444; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 4px 10px; text-align: left; }
th { background: #eee; } td.pass { color: #075; font-weight: bold; }
td.fail { color: #b00; font-weight: bold; } td.repro { color: #246; }
td.differs { color: #964; } pre { background: #f6f6f6; padding: 8px; font-size: 80%;
overflow-x: auto; } .note { background: #fff8e0; border-left: 4px solid #d9a400;
padding: 4px 10px; }
figure { margin: 1em 0; } figcaption { font-size: 90%; color: #555; }
img { max-width: 100%; } .meta { color: #666; font-size: 90%; }
"""


def _safe_class(text: str) -> str:
    """Green only for a safety pass, red for a failure."""
    word = text.split(" ", 1)[0].lower().rstrip(",;:")
    return {"pass": "pass", "fail": "fail"}.get(word, "")


def _reproduces_class(text: str) -> str:
    """Never green: reproducing the paper is not a safety verdict."""
    word = text.split(" ", 1)[0].lower().rstrip(",;:")
    return {"yes": "repro", "no": "differs", "partly": "differs"}.get(word, "")


def render(title: str, sections: Sequence[Section], *, command: str = "") -> str:
    """Render the sections as one HTML page with no external resources."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="meta">estop {html.escape(__version__)} · generated '
        f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}"
        + (f" · <code>{html.escape(command)}</code>" if command else "")
        + "</p>",
    ]
    for section in sections:
        parts.append(f"<h2>{html.escape(section.title)}</h2>")
        for paragraph in section.text.split("\n\n"):
            if paragraph.strip():
                parts.append(f"<p>{html.escape(paragraph.strip())}</p>")
        if section.rows:
            parts.append(
                "<table><tr><th>quantity</th><th>estop</th><th>paper</th>"
                "<th>reproduces the paper?</th><th>safe (limits)?</th></tr>"
            )
            for row in section.rows:
                parts.append(
                    f"<tr><td>{html.escape(row.quantity)}</td><td>{html.escape(row.ours)}</td>"
                    f"<td>{html.escape(row.paper)}</td>"
                    f'<td class="{_reproduces_class(row.reproduces)}">'
                    f"{html.escape(row.reproduces)}</td>"
                    f'<td class="{_safe_class(row.safe)}">{html.escape(row.safe)}</td></tr>'
                )
            parts.append("</table>")
        if section.columns:
            head = "".join(f"<th>{html.escape(c)}</th>" for c in section.columns)
            parts.append(f"<table><tr>{head}</tr>")
            for line in section.cells:
                tds = "".join(f'<td class="{_safe_class(c)}">{html.escape(c)}</td>' for c in line)
                parts.append(f"<tr>{tds}</tr>")
            parts.append("</table>")
        if section.preformatted:
            parts.append(f"<pre>{html.escape(section.preformatted)}</pre>")
        for caption, fig in section.figures:
            parts.append(
                f'<figure><img alt="{html.escape(caption)}" src="{figure_data_uri(fig)}">'
                f"<figcaption>{html.escape(caption)}</figcaption></figure>"
            )
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
