"""The HTML report is self-contained: figures embedded, no external resources."""

from __future__ import annotations

import re

from matplotlib.figure import Figure

from estop.report import Row, Section, render


def test_render_embeds_figures_and_escapes_text() -> None:
    fig = Figure()
    fig.add_subplot().plot([0, 1], [1, 0])
    page = render(
        "t <x>",
        [Section("s & t", "a < b", [Row("peak |e1|", "1.2 cm", "5 cm", "pass")], [("c", fig)])],
        command="estop report --out r",
    )
    assert page.startswith("<!DOCTYPE html>")
    assert "t &lt;x&gt;" in page
    assert "s &amp; t" in page
    assert 'class="pass"' in page
    assert re.search(r'src="data:image/png;base64,[A-Za-z0-9+/=]{100,}"', page)
    assert not re.search(r'(src|href)="(http|//)', page)
