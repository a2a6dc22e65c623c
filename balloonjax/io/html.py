"""The frame of report.html (docs/model.md §23): one self-contained page, Plotly's own script inline
once, every figure a Plotly figure built in Python, tables as HTML. The only script written here is
the glue Plotly has no option for: a click on a risk-map cell shows that scenario's histories, and
a click on a table header sorts the table. Strings in, strings out; reads no file."""

from __future__ import annotations

import dataclasses
import html
import json
from collections.abc import Sequence

import numpy as np
import plotly.io as pio
import plotly.offline

PAGE_NAME = "report.html"
SIZE_BUDGET_MB = 10  # the page of sweeps/turbulence.toml (1000 scenarios) stays under it (tests/test_page.py)
FIGURE_CONFIG = {"displaylogo": False, "responsive": True}
# how the tests and benchmarks/report_page.py start headless Chromium on the page (as root in a closed
# network: no sandbox, no background connections, which would be refused many at a time)
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)

# one colour per risk class, in risk.CLASSES order (safe, caution, unsafe, unknown)
CLASS_COLOURS = ("#2e7d32", "#f9a825", "#c62828", "#9e9e9e")

_STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1200px;color:#222}
h1{font-size:1.5em}h2{font-size:1.25em;border-bottom:1px solid #ccc;margin-top:2em}
table{border-collapse:collapse;font-size:0.85em;margin:0.5em 0}
th,td{border:1px solid #ddd;padding:2px 6px;text-align:right}th{background:#f3f3f3}
table.bj-sortable th{cursor:pointer}table.bj-sortable th:after{content:" \\2195";color:#999}
.bj-note{color:#555;font-size:0.9em}.bj-kv td{text-align:left}.bj-kv td:first-child{font-weight:600}
.bj-scroll{overflow-x:auto;max-height:32em;overflow-y:auto}th{position:sticky;top:0;white-space:nowrap}
"""

# the glue: a click on a map cell shows the scenario's histories (the figure's traces get the scenario's
# y arrays from the page's JSON), a header click sorts its table (numbers numerically)
_SCRIPT = """
(function(){
  var blob = document.getElementById('bj-histories');
  var H = blob ? JSON.parse(blob.textContent) : null;
  function show(i){
    var plot = document.getElementById('bj-history'), note = document.getElementById('bj-history-note');
    var h = H.scenarios[String(i)];
    if(!h){ note.textContent = H.missing.replace('{i}', i); plot.dataset.scenario = ''; return; }
    Plotly.restyle(plot, {y: h.y}, H.traces);
    Plotly.relayout(plot, {'title.text': h.title});
    note.textContent = h.title; plot.dataset.scenario = String(i);
  }
  if(H){
    document.querySelectorAll('.bj-map').forEach(function(gd){
      gd.on('plotly_click', function(ev){ show(ev.points[0].customdata[0]); });
    });
    show(H.first);
  }
  document.querySelectorAll('table.bj-sortable').forEach(function(t){
    t.querySelectorAll('th').forEach(function(th, c){
      th.addEventListener('click', function(){
        var body = t.tBodies[0], rows = Array.prototype.slice.call(body.rows);
        var up = th.dataset.dir !== 'up'; th.dataset.dir = up ? 'up' : 'down';
        function key(r){  // numbers as numbers, nan after every number, text as text
          var s = r.cells[c].textContent, x = parseFloat(s);
          return s === 'nan' ? Infinity : isNaN(x) ? s : x;
        }
        rows.sort(function(a, b){ var x = key(a), y = key(b); return (x > y ? 1 : x < y ? -1 : 0) * (up ? 1 : -1); });
        rows.forEach(function(r){ body.appendChild(r); });
      });
    });
  });
  document.body.dataset.ready = '1';  // for the browser tests: every figure drawn, the glue attached
})();
"""


@dataclasses.dataclass(frozen=True)
class Section:
    """One study's part of the page: a heading and its HTML blocks in order."""

    title: str
    blocks: tuple[str, ...]


def escape(text) -> str:
    return html.escape(str(text))


def paragraph(text: str, note: bool = False) -> str:
    return f'<p class="bj-note">{escape(text)}</p>' if note else f"<p>{escape(text)}</p>"


def heading(text: str) -> str:
    return f"<h3>{escape(text)}</h3>"


def cell(value) -> str:
    """A table cell's text: numbers with 6 significant digits (what results.nc holds, rounded), NaN as
    'nan', anything else as its string."""
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value)).lower()
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6g}"
    return str(value)


def table(header: Sequence[str], rows: Sequence[Sequence], *, sortable: bool = False, table_id: str = "") -> str:
    """An HTML table; ``sortable`` tables sort by a column when its header is clicked."""
    attrs = (' class="bj-sortable"' if sortable else "") + (f' id="{escape(table_id)}"' if table_id else "")
    head = "".join(f"<th>{escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{escape(cell(v))}</td>" for v in r) + "</tr>" for r in rows)
    return f'<div class="bj-scroll"><table{attrs}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'


def key_values(pairs: Sequence[tuple[str, object]]) -> str:
    """A two-column table of names and values (a header block)."""
    body = "".join(f"<tr><td>{escape(k)}</td><td>{escape(cell(v))}</td></tr>" for k, v in pairs)
    return f'<table class="bj-kv"><tbody>{body}</tbody></table>'


def figure(fig, div_id: str, css_class: str = "") -> str:
    """A Plotly figure as a div and the call that draws it (Plotly's script is in the page head)."""
    text = pio.to_html(
        fig, full_html=False, include_plotlyjs=False, div_id=div_id, config=FIGURE_CONFIG, validate=False
    )
    if css_class:  # the glue finds the maps by their class (beside Plotly's own)
        text = text.replace('class="plotly-graph-div"', f'class="plotly-graph-div {css_class}"', 1)
    return text


def menu(names: Sequence[str], per_name: int, y: float = 1.2) -> list[dict]:
    """A figure's updatemenus: one dropdown showing the k-th block of ``per_name`` traces for its k-th
    name (none for a single name)."""
    if len(names) < 2:
        return []
    n = len(names) * per_name
    buttons = [
        {"label": name, "method": "update", "args": [{"visible": [k // per_name == j for k in range(n)]}]}
        for j, name in enumerate(names)
    ]
    return [{"buttons": buttons, "x": 0.0, "xanchor": "left", "y": y, "yanchor": "top", "showactive": True}]


def json_block(block_id: str, data) -> str:
    """Data for the glue script, as JSON in a non-executed script element ('</' escaped)."""
    text = json.dumps(data, allow_nan=False, separators=(",", ":")).replace("</", "<\\/")
    return f'<script type="application/json" id="{escape(block_id)}">{text}</script>'


def page(title: str, sections: Sequence[Section]) -> str:
    """The whole page: every script and style inline, nothing fetched when it opens."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{escape(title)}</title>",
        f"<style>{_STYLE}</style>",
        f'<script type="text/javascript">{plotly.offline.get_plotlyjs()}</script>',
        "</head><body>",
        f"<h1>{escape(title)}</h1>",
    ]
    for s in sections:
        parts.append(f"<section><h2>{escape(s.title)}</h2>")
        parts.extend(s.blocks)
        parts.append("</section>")
    parts.append(f"<script>{_SCRIPT}</script></body></html>")
    return "\n".join(parts)
