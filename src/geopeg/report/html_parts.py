"""Building blocks of the HTML report: the page shell with its inline CSS, tables, bar plots
as inline SVG images with alt text, heat-map colours and data URIs.

Everything returns a string of HTML; nothing here reads files or knows about evaluations.
Text is escaped where it enters (``esc``), so any label may hold ``<`` or ``&``.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence

from geopeg.report.tables import Table

CSS = """
:root { --fg: #1b1f24; --muted: #57606a; --line: #d0d7de; --bg: #ffffff; --alt: #f6f8fa;
        --ok: #1a7f37; --bad: #cf222e; --link: #0550ae; }
* { box-sizing: border-box; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
       color: var(--fg); background: var(--bg); margin: 0; }
main, header, nav, footer { max-width: 1180px; margin: 0 auto; padding: 0 20px; }
header { padding-top: 18px; }
h1 { font-size: 1.6rem; margin: 0.2em 0; }
h2 { font-size: 1.25rem; margin-top: 1.8em; border-bottom: 1px solid var(--line); }
h3 { font-size: 1.05rem; margin-top: 1.2em; }
a { color: var(--link); }
a:focus, video:focus, summary:focus { outline: 3px solid #fb8f44; outline-offset: 2px; }
.skip { position: absolute; left: -9999px; }
.skip:focus { left: 8px; top: 8px; background: #fff; padding: 4px 8px; z-index: 9; }
nav ul { list-style: none; padding: 0; display: flex; flex-wrap: wrap; gap: 4px 16px; }
.muted { color: var(--muted); }
.headline { font-size: 2rem; font-weight: 600; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-variant-numeric: tabular-nums; }
caption { text-align: left; font-weight: 600; padding: 4px 0; white-space: nowrap; }
th, td { border: 1px solid var(--line); padding: 4px 10px; }
thead th { background: var(--alt); }
th[scope=row] { text-align: left; font-weight: 500; }
td { text-align: right; }
td.text { text-align: left; }
tbody tr:nth-child(even) td { background: #fbfcfd; }
table.heat td { text-align: center; min-width: 7.5em; }
table.heat td a { color: inherit; display: block; text-decoration: underline dotted; }
table.heat td a:hover, table.heat td a:focus { text-decoration: underline; }
table.heat td small { display: block; opacity: 0.85; }
.plots { display: flex; flex-wrap: wrap; gap: 20px; align-items: flex-start; }
figure { margin: 0; }
figcaption { font-size: 0.9rem; color: var(--muted); max-width: 560px; }
.gallery { display: grid; grid-template-columns: repeat(auto-fill, minmax(380px, 1fr));
           gap: 18px; }
.gallery figure { border: 1px solid var(--line); border-radius: 6px; padding: 8px; }
.gallery video, .gallery img { width: 100%; height: auto; background: #000; }
.gallery figcaption { color: var(--fg); max-width: none; }
.tag { display: inline-block; padding: 0 6px; border-radius: 10px; color: #fff;
       font-size: 0.8rem; }
.tag.ok { background: var(--ok); } .tag.bad { background: var(--bad); }
dl.prov { display: grid; grid-template-columns: max-content 1fr; gap: 2px 16px; }
dl.prov dt { font-weight: 600; } dl.prov dd { margin: 0; overflow-wrap: anywhere; }
pre { background: var(--alt); padding: 8px; overflow-x: auto; font-size: 0.82rem; }
@media (prefers-color-scheme: dark) {
  :root { --fg: #e6edf3; --muted: #9da7b3; --line: #3d444d; --bg: #0d1117; --alt: #161b22;
          --link: #58a6ff; }
  tbody tr:nth-child(even) td { background: #11161d; }
}
"""


def esc(text: object) -> str:
    """``text`` as HTML text or attribute value (quotes escaped too)."""
    return html.escape(str(text), quote=True)


def data_uri(payload: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(payload).decode('ascii')}"


def page(title: str, nav: Sequence[tuple[str, str]], body: str, subtitle: str = "") -> str:
    """A whole self-contained document: ``nav`` is (anchor id, label) for each section."""
    links = "".join(f'<li><a href="#{esc(a)}">{esc(t)}</a></li>' for a, t in nav)
    sub = f'<p class="muted">{subtitle}</p>' if subtitle else ""
    return (
        '<!doctype html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{esc(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        '<a class="skip" href="#main">Skip to content</a>\n'
        f"<header><h1>{esc(title)}</h1>{sub}</header>\n"
        f'<nav aria-label="Sections"><ul>{links}</ul></nav>\n'
        f'<main id="main">\n{body}\n</main>\n'
        '<footer><p class="muted">Written by geopeg report; opens from disk, no network.</p>'
        "</footer>\n</body>\n</html>\n"
    )


def section(anchor: str, heading: str, inner: str) -> str:
    return f'<section id="{esc(anchor)}" aria-labelledby="{esc(anchor)}-h">\n' + (
        f'<h2 id="{esc(anchor)}-h">{esc(heading)}</h2>\n{inner}\n</section>'
    )


def table_html(table: Table, caption: str | None = None, table_id: str | None = None) -> str:
    """A report ``Table`` as an HTML table: the same cell text (and rounding) as its Markdown,
    column maxima in ``<strong>``, header cells scoped for screen readers."""
    best = {c: table.best(c) for c in table.columns}
    head = f'<th scope="col">{esc(table.row_header)}</th>' + "".join(
        f'<th scope="col">{esc(c)}</th>' for c in table.columns
    )
    rows = []
    for r in table.rows:
        cells = []
        for c in table.columns:
            text = esc(table.text(r, c))
            cells.append(
                f"<td><strong>{text}</strong></td>" if r in best[c] else f"<td>{text}</td>"
            )
        rows.append(f'<tr><th scope="row">{esc(r)}</th>{"".join(cells)}</tr>')
    ident = f' id="{esc(table_id)}"' if table_id else ""
    return (
        f"<table{ident}><caption>{esc(caption or table.title)}</caption>"
        f"<thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
    )


def simple_table(
    caption: str, header: Sequence[str], rows: Sequence[Sequence[str]], table_id: str = ""
) -> str:
    """Rows of pre-escaped HTML cells; the first cell of each row is its row header."""
    head = "".join(f'<th scope="col">{esc(h)}</th>' for h in header)
    body = "".join(
        f'<tr><th scope="row">{r[0]}</th>' + "".join(f"<td>{c}</td>" for c in r[1:]) + "</tr>"
        for r in rows
    )
    ident = f' id="{esc(table_id)}"' if table_id else ""
    return (
        f"<table{ident}><caption>{esc(caption)}</caption><thead><tr>{head}</tr></thead>"
        f"<tbody>{body}</tbody></table>"
    )


def bar_plot(
    labels: Sequence[str],
    means: Sequence[float],
    stds: Sequence[float],
    title: str,
    decimals: int = 2,
) -> str:
    """A success-rate bar plot (0..1, error bars = std) as an ``<img>`` of inline SVG whose alt
    text reads every bar's value, inside a ``<figure>`` with the title as caption."""
    w_bar, gap, left, top, height = 46, 14, 44, 34, 170
    width = max(left + len(labels) * (w_bar + gap) + 10, 300)  # room for the title
    total_h = top + height + 44
    y = lambda v: top + height * (1.0 - min(max(v, 0.0), 1.0))  # noqa: E731
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{total_h}" '
        f'viewBox="0 0 {width} {total_h}" font-family="sans-serif" font-size="11">',
        f'<rect width="{width}" height="{total_h}" fill="#ffffff"/>',
        f'<text x="{left}" y="15" font-size="12" font-weight="bold">{esc(title)}</text>',
    ]
    for tick in (0.0, 0.25, 0.5, 0.75, 1.0):
        parts.append(
            f'<line x1="{left}" x2="{width - 6}" y1="{y(tick):.1f}" y2="{y(tick):.1f}" '
            f'stroke="#d0d7de"/><text x="{left - 6}" y="{y(tick) + 4:.1f}" '
            f'text-anchor="end">{tick:.2f}</text>'
        )
    for k, (lab, m, s) in enumerate(zip(labels, means, stds, strict=True)):
        x = left + gap / 2 + k * (w_bar + gap)
        if not math.isnan(m):
            parts.append(
                f'<rect x="{x:.1f}" y="{y(m):.1f}" width="{w_bar}" '
                f'height="{top + height - y(m):.1f}" fill="#3b6ea8"/>'
            )
            if s and not math.isnan(s):
                cx = x + w_bar / 2
                parts.append(
                    f'<line x1="{cx:.1f}" x2="{cx:.1f}" y1="{y(m + s):.1f}" y2="{y(m - s):.1f}" '
                    'stroke="#1b1f24" stroke-width="1.5"/>'
                )
            inside = m > 0.15  # tall bars carry their value inside, clear of the error bar
            parts.append(
                f'<text x="{x + w_bar / 2:.1f}" y="{y(m) + 13 if inside else y(m) - 3:.1f}" '
                f'text-anchor="middle" fill="{"#ffffff" if inside else "#1b1f24"}">'
                f"{m:.{decimals}f}</text>"
            )
        parts.append(
            f'<text x="{x + w_bar / 2:.1f}" y="{top + height + 16}" text-anchor="middle">'
            f"{esc(lab)}</text>"
        )
    parts.append("</svg>")
    svg = "".join(parts).encode()
    values = "; ".join(
        f"{lab} {m:.{decimals}f} ± {s:.{decimals}f}"
        for lab, m, s in zip(labels, means, stds, strict=True)
    )
    alt = f"Bar chart, {title}, success rate from 0 to 1 with std over seed runs: {values}."
    return (
        f'<figure><img src="{data_uri(svg, "image/svg+xml")}" alt="{esc(alt)}" '
        f'width="{width}" height="{total_h}"><figcaption>{esc(title)}</figcaption></figure>'
    )


def heat_style(value: float) -> str:
    """Background for a success rate (white -> dark blue), with text colour that stays legible;
    the number is always printed too, so colour is never the only cue."""
    if math.isnan(value):
        return "background:#eeeeee;color:#1b1f24"
    v = min(max(value, 0.0), 1.0)
    lo, hi = (247, 251, 255), (8, 48, 107)
    rgb = tuple(round(a + (b - a) * v) for a, b in zip(lo, hi, strict=True))
    fg = "#ffffff" if v > 0.55 else "#1b1f24"
    return f"background:rgb{rgb};color:{fg}"
