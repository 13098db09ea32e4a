"""Line charts for the HTML report as inline SVG images (no JavaScript, no network): the
training curves and success against training samples.

``line_plot(series, title, ...)`` returns a ``<figure>`` whose ``<img>`` is an SVG data URI
with alt text that reads each series (its points, or first / last / lowest value for long
ones), so the numbers are there for a screen reader and for the tests. Colour is never the
only cue: every series is named in a legend, dashed ones say so.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from geopeg.report.html_parts import data_uri, esc

COLOURS = ("#0b5394", "#b45f06", "#38761d", "#990000", "#674ea7", "#3d85c6", "#7f6000")
W, H = 460, 230  # plot area
LEFT, TOP, RIGHT, BOTTOM = 62, 30, 12, 44


@dataclasses.dataclass
class Series:
    """One line: ``xs`` and ``ys`` of equal length; ``errs`` (± per point) draws error bars."""

    label: str
    xs: Sequence[float]
    ys: Sequence[float]
    errs: Sequence[float] | None = None
    dashed: bool = False
    markers: bool = False
    colour: str | None = None


def _ticks(lo: float, hi: float, log: bool) -> list[float]:
    if log:  # exponents: one tick a decade
        return [float(k) for k in range(math.floor(lo), math.ceil(hi) + 1)]
    span = (hi - lo) or 1.0
    raw = span / 4
    step = 10 ** math.floor(math.log10(raw))
    step *= next(m for m in (1, 2, 2.5, 5, 10) if raw <= step * m)
    first = math.ceil(lo / step) * step
    return [first + k * step for k in range(int((hi - first) / step + 1e-9) + 1)]


def _fmt(v: float) -> str:
    if v == 0:
        return "0"
    if abs(v) >= 10_000 or abs(v) < 1e-3:
        return f"{v:.3g}"
    return f"{v:.4g}"


def _describe(s: Series) -> str:
    pts = [(x, y) for x, y in zip(s.xs, s.ys, strict=True) if math.isfinite(y)]
    if not pts:
        return f"{s.label}: no points"
    if len(pts) <= 8:
        errs = s.errs or [None] * len(pts)
        body = ", ".join(
            f"{_fmt(x)}: {_fmt(y)}" + (f" ± {_fmt(e)}" if e else "")
            for (x, y), e in zip(pts, errs, strict=False)
        )
        return f"{s.label}{' (dashed)' if s.dashed else ''}: {body}"
    low = min(pts, key=lambda p: p[1])
    return (
        f"{s.label}: {len(pts)} points, first {_fmt(pts[0][1])} at {_fmt(pts[0][0])}, last "
        f"{_fmt(pts[-1][1])} at {_fmt(pts[-1][0])}, lowest {_fmt(low[1])} at {_fmt(low[0])}"
    )


def line_plot(
    series: Sequence[Series],
    title: str,
    x_label: str,
    y_label: str,
    log_y: bool = False,
    y_range: tuple[float, float] | None = None,
) -> str:
    """A ``<figure>`` with the chart; non-finite points (and <= 0 on a log axis) are left out."""
    keep = lambda y: math.isfinite(y) and (y > 0 or not log_y)  # noqa: E731
    xs = [x for s in series for x, y in zip(s.xs, s.ys, strict=True) if keep(y)]
    ys = [y for s in series for y in s.ys if keep(y)]
    if not xs:
        return f"<p>{esc(title)}: nothing to plot.</p>"
    tr = (lambda v: math.log10(v)) if log_y else (lambda v: v)  # noqa: E731
    x0, x1 = min(0.0, min(xs)), max(xs) or 1.0
    y0, y1 = y_range or (tr(min(ys)), tr(max(ys)))
    if y1 - y0 < 1e-12:
        y0, y1 = y0 - 0.5, y1 + 0.5
    px = lambda x: LEFT + W * (x - x0) / ((x1 - x0) or 1.0)  # noqa: E731
    py = lambda v: TOP + H * (1 - (tr(v) - y0) / (y1 - y0))  # noqa: E731
    width, height = LEFT + W + RIGHT, TOP + H + BOTTOM + 18 * len(series)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="11">',
           f'<rect width="{width}" height="{height}" fill="#ffffff"/>',
           f'<text x="{LEFT}" y="16" font-size="12" font-weight="bold">{esc(title)}</text>']  # fmt: skip
    for t in _ticks(y0, y1, log_y):
        v = 10.0**t if log_y else t  # log ticks are exponents
        if not (y0 - 1e-9 <= tr(v) <= y1 + 1e-9):
            continue
        out.append(f'<line x1="{LEFT}" x2="{LEFT + W}" y1="{py(v):.1f}" y2="{py(v):.1f}" '
                   f'stroke="#d0d7de"/><text x="{LEFT - 5}" y="{py(v) + 4:.1f}" '
                   f'text-anchor="end">{_fmt(v)}</text>')  # fmt: skip
    for t in _ticks(x0, x1, False):
        out.append(f'<text x="{px(t):.1f}" y="{TOP + H + 15}" text-anchor="middle">'
                   f"{_fmt(t)}</text>")  # fmt: skip
    out.append(f'<text x="{LEFT + W / 2}" y="{TOP + H + 31}" text-anchor="middle">'
               f"{esc(x_label)}</text>")  # fmt: skip
    out.append(f'<text x="12" y="{TOP + H / 2}" text-anchor="middle" '
               f'transform="rotate(-90 12 {TOP + H / 2})">{esc(y_label)}</text>')  # fmt: skip
    for k, s in enumerate(series):
        colour = s.colour or COLOURS[k % len(COLOURS)]
        out += _draw(s, colour, px, py, keep)
        ly = TOP + H + BOTTOM + 18 * k + 6
        dash = ' stroke-dasharray="6 4"' if s.dashed else ""
        out.append(f'<line x1="{LEFT}" x2="{LEFT + 28}" y1="{ly}" y2="{ly}" stroke="{colour}" '
                   f'stroke-width="2"{dash}/><text x="{LEFT + 34}" y="{ly + 4}">'
                   f"{esc(s.label)}</text>")  # fmt: skip
    out.append("</svg>")
    alt = f"Line chart, {title}; x: {x_label}, y: {y_label}{' (log scale)' if log_y else ''}. "
    alt += "; ".join(_describe(s) for s in series) + "."
    return (f'<figure><img src="{data_uri("".join(out).encode(), "image/svg+xml")}" '
            f'alt="{esc(alt)}" width="{width}" height="{height}">'
            f"<figcaption>{esc(title)}</figcaption></figure>")  # fmt: skip


def _draw(s: Series, colour: str, px, py, keep) -> list[str]:
    pts = [(x, y, (s.errs or [0.0] * len(s.xs))[k])
           for k, (x, y) in enumerate(zip(s.xs, s.ys, strict=True)) if keep(y)]  # fmt: skip
    if not pts:
        return []
    dash = ' stroke-dasharray="6 4"' if s.dashed else ""
    path = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y, _ in pts)
    out = [f'<polyline points="{path}" fill="none" stroke="{colour}" stroke-width="2"{dash}/>']
    for x, y, e in pts:
        if e:
            out.append(f'<line x1="{px(x):.1f}" x2="{px(x):.1f}" y1="{py(y + e):.1f}" '
                       f'y2="{py(max(y - e, 1e-12)):.1f}" stroke="{colour}"/>')  # fmt: skip
        if s.markers or len(pts) == 1:
            out.append(f'<circle cx="{px(x):.1f}" cy="{py(y):.1f}" r="3" fill="{colour}"/>')
    return out
