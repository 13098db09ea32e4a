"""The HTML page of representation probes (``geopeg probe`` folders, told apart from eval
folders by their summary's ``kind``): with several folders an overview of the turn accuracy
per setting first, then a section per folder with its table (the cells of its probe.md,
chance levels included), the turn accuracy by symmetry order and its settings."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from geopeg.probe.tables import (
    CHANCE_ROWS,
    OVERVIEWS,
    markdown,
    overview,
    probe_table,
    row_label,
    setting_label,
    to_markdown,
)
from geopeg.report.html_parts import esc, page, section, simple_table
from geopeg.report.html_sources import machine


def _cells(header: list[str], rows: list[list[str]]) -> list[list[str]]:
    return [[esc(c) for c in r] for r in rows]


def _by_order(summary: dict[str, Any]) -> str:
    orders = sorted(summary["counts"]["by_order"], key=int)
    rows = []
    for row in summary["rows"]:
        turn = (row.get("scores") or {}).get("turn") or {}
        by = turn.get("accuracy_by_order", {})
        cells = [f"{by[o]:.3f}" if o in by else "–" for o in orders]
        rows.append([esc(row_label(row, summary)), *cells])
    by = summary["chance"]["shape"]["turn"]["accuracy_by_order"]
    rows.append([esc(CHANCE_ROWS[1][0]), *(f"{by[o]:.3f}" for o in orders)])
    n = summary["counts"]["by_order"]
    header = ["probe", *(f"order {o} ({n[o]} resets)" for o in orders)]
    return simple_table("Turn accuracy by the shape's symmetry order", header, rows, "")


def _folder_section(path: Path, summary: dict[str, Any], k: int) -> str:
    header, rows = probe_table(summary)
    s, c = summary["settings"], summary["counts"]
    caption = (f"Held-out accuracy (classes) and R² (offsets) on {c['test']} resets, "
               f"{c['turn_needed']} of them needing a turn")  # fmt: skip
    facts = [
        ("folder", str(path.parent)),
        ("resets", f"{s['variation']}: {s['num_train']} for training, {s['num_test']} held out"),
        ("views, size", f"{', '.join(s['views'])}; {s['image_size']} px"),
        ("encoder", json.dumps({k: v for k, v in s["encoder"].items() if v is not None})),
        ("trained run", json.dumps(s.get("run")) if s.get("run") else None),
        ("precision", s.get("amp")),
        ("took", f"{summary.get('seconds', 0):.0f} s"),
    ]
    dl = "".join(f"<dt>{esc(a)}</dt><dd>{esc(b)}</dd>" for a, b in facts if b)
    table = simple_table(caption, header, _cells(header, rows), f"probe-{k}")
    return f'<dl class="prov">{dl}</dl>{table}{_by_order(summary)}'


def probe_page(paths: Sequence[Path]) -> str:
    """The HTML document of the probe folders whose summaries are ``paths``."""
    summaries = [json.loads(p.read_text()) for p in paths]
    sections = []
    if len(summaries) > 1:
        parts = []
        for label, key, what in OVERVIEWS:
            header, rows = overview(summaries, label, key)
            parts.append(simple_table(f"{what}, per setting", header, _cells(header, rows),
                                      f"overview-{label}-{key}"))  # fmt: skip
        sections.append(("overview", "The turns per setting", "".join(parts)))
    for k, (p, s) in enumerate(zip(paths, summaries, strict=True)):
        sections.append((f"folder-{k}", setting_label(s), _folder_section(p, s, k)))
    rules = (
        "<p>Chance levels: <b>majority</b> = always the training resets' most common class "
        "(for an offset, their mean); <b>shape known, turn guessed</b> = one of the shape's "
        "distinct quarter turns at random (1 / (4 / order)), what an encoder that sees the "
        f"shape but not the turn reaches. Report machine: {esc(machine())}.</p>"
    )
    body = rules + "".join(section(a, h, inner) for a, h, inner in sections)
    nav = [(a, h) for a, h, _ in sections]
    return page("geopeg probes: what the encoders see of the grasp", nav, body,
                f"{len(summaries)} probe folder{'s' if len(summaries) != 1 else ''}")  # fmt: skip


def probe_markdown(paths: Sequence[Path]) -> str:
    """The probe folders' tables as Markdown (the report.md part)."""
    summaries = [json.loads(p.read_text()) for p in paths]
    parts = ["# Representation probes", ""]
    if len(summaries) > 1:
        for label, key, what in OVERVIEWS:
            parts += [f"## {what}, per setting", "", markdown(*overview(summaries, label, key))]
    for p, s in zip(paths, summaries, strict=True):
        parts += [f"## {setting_label(s)} (`{p.parent}`)", "", to_markdown(s)]
    return "\n".join(parts)


def write_probe_report(paths: Sequence[Path], out: Path, html: bool, stem: str) -> Path:
    """``<out>/<stem>.md`` (and with ``html`` ``<stem>.html``) of the probe folders whose
    summaries are ``paths``; returns the .md path."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{stem}.md"
    path.write_text(probe_markdown(paths))
    if html:
        (out / f"{stem}.html").write_text(probe_page(paths), encoding="utf-8")
    return path
