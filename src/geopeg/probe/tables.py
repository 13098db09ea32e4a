"""A probe summary as one table: a row per probe (and per head), the chance levels below,
a column per label (accuracy for classes, R² for continuous factors, 3 decimals).

The HTML report (``geopeg.report``) renders the same rows, so both read alike.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

from geopeg.probe.labels import FACTOR_LABELS
from geopeg.sim.layout import VIEWS

# (column header, label, score key) of the class columns, in order.
CLASS_COLUMNS = (
    ("turn", "turn", "accuracy"),
    ("turn (turn needed)", "turn", "accuracy_nonzero"),
    ("turn from zr left + right (turn needed)", "turn_from_arms", "accuracy_nonzero"),
    ("peg arm", "peg_arm", "accuracy"),
    ("zr left", "zr_left", "accuracy"),
    ("zr right", "zr_right", "accuracy"),
)
CHANCE_ROWS = (("chance: majority class / mean", "majority"),
               ("chance: shape known, turn guessed", "shape"))  # fmt: skip


def run_name(summary: dict[str, Any]) -> str | None:
    """A short name of the probed run: its grid's for a benchmark cell
    (``<grid>/cells/<cell>/run``), else its folder's (its parent's when named ``run``)."""
    ckpt = ((summary.get("settings") or {}).get("run") or {}).get("checkpoint")
    if not ckpt:
        return None
    parts = Path(ckpt).parts[:-2]  # <run>/checkpoints/<which>
    if "cells" in parts:
        return parts[parts.index("cells") - 1]
    return parts[-2] if parts[-1] == "run" and len(parts) > 1 else parts[-1]


def row_label(row: dict[str, Any], summary: dict[str, Any] | None = None) -> str:
    """``resnet18-slim (random init), frozen, linear`` and the like; with ``summary`` a run's
    rows name the run (``bc-mlp run (cpu-turns-zr-paper)'s ...``) and a trainable probe's
    its random shift."""
    text = str(row["encoder"])
    name = run_name(summary) if summary is not None and row.get("probe") == "run" else None
    if name:
        text = text.replace(" run's ", f" run ({name})'s ", 1)
    if summary is not None and row.get("probe") == "trainable":  # its augmentation tells rows apart
        text += f" (shift {summary['settings']['encoder'].get('shift_pad')} px)"
    return f"{text}, {row['head']}" if row.get("head") else text


def columns(summary: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(header, label, score key) of every column the summary has numbers for."""
    factors = summary.get("tasks", {}).get("factors", {})
    cols = list(CLASS_COLUMNS)
    cols += [(f"R² {k.replace('_', ' ')}", k, "r2") for k in FACTOR_LABELS if k in factors]
    return cols


def _cell(scores: dict[str, Any] | None, label: str, key: str) -> str:
    value = ((scores or {}).get(label) or {}).get(key)
    return "–" if value is None else f"{value:.3f}"


def probe_table(summary: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """``(header, rows)`` of cell texts: the probes, then the chance levels."""
    cols = columns(summary)
    header = ["probe", *(c[0] for c in cols)]
    rows = []
    for row in summary["rows"]:
        if row.get("status") != "ok":
            reason = row.get("status", "not run")
            rows.append([row_label(row, summary), reason, *["–"] * (len(cols) - 1)])
            continue
        cells = [_cell(row["scores"], lab, key) for _, lab, key in cols]
        rows.append([row_label(row, summary), *cells])
    for name, which in CHANCE_ROWS:
        scores = summary["chance"][which]
        rows.append([name, *(_cell(scores, lab, key) for _, lab, key in cols)])
    return header, rows


def to_markdown(summary: dict[str, Any]) -> str:
    c = summary["counts"]
    note = (f"\n{c['test']} held-out resets ({c['turn_needed']} need a turn); accuracy for "
            "classes, R² for offsets; 'turn needed': the resets whose turn class is not 0.\n")  # fmt: skip
    return markdown(*probe_table(summary)) + note


def to_csv(summary: dict[str, Any]) -> str:
    header, rows = probe_table(summary)
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


# (label, score key, what it is) of the overview tables across probe folders, in order.
OVERVIEWS = (
    ("turn", "accuracy_nonzero", "Turn accuracy on the turn-needed resets"),
    ("turn_from_arms", "accuracy_nonzero", "Turn from zr left + right, turn-needed resets"),
    ("zr_left", "accuracy", "Left arm's own turn (zr left), accuracy"),
    ("zr_right", "accuracy", "Right arm's own turn (zr right), accuracy"),
    ("turn", "accuracy", "Turn accuracy on every reset"),
)


def setting_label(summary: dict[str, Any]) -> str:
    """``top, 84 px`` / ``all views, 128 px`` (plus the variation when it is not ZR)."""
    s = summary["settings"]
    views = "all views" if len(s["views"]) == 3 else " + ".join(s["views"])
    extra = "" if s["variation"] == "ZR" else f", {s['variation']}"
    split = ", seeds split" if s.get("split") == "seeds" else ""
    return f"{views}, {s['image_size']} px{extra}{split}"


def _setting_key(summary: dict[str, Any]) -> tuple:
    """Column order: scenes split before seeds, then size, then all views, top, the wrists."""
    s = summary["settings"]
    views = 0 if len(s["views"]) == 3 else 1 + VIEWS.index(s["views"][0])
    return (s.get("split") == "seeds", s["variation"], s["image_size"], views)


def overview(
    summaries: list[dict[str, Any]], label: str = "turn", key: str = "accuracy_nonzero"
) -> tuple[list[str], list[list[str]]]:
    """``(header, rows)``: one column per setting (views, size, split; the folders that share
    one share its column), one row per probe (and head), each cell the score ``key`` of
    ``label``; the chance rows last."""
    ordered = sorted(summaries, key=_setting_key)
    cols = list(dict.fromkeys(setting_label(s) for s in ordered))
    names: list[str] = []
    cells: dict[tuple[str, str], str] = {}
    for s in ordered:
        col = setting_label(s)
        for row in s["rows"]:
            name = row_label(row, s)
            names += [name] if name not in names else []
            ok = row.get("status") == "ok"
            cells[(name, col)] = _cell(row["scores"], label, key) if ok else row["status"]
        for name, which in CHANCE_ROWS:
            cells.setdefault((name, col), _cell(s["chance"][which], label, key))
    names += [name for name, _ in CHANCE_ROWS]
    return ["probe", *cols], [[n, *(cells.get((n, c), "–") for c in cols)] for n in names]


def markdown(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table of cell texts (first column left, the others right-aligned)."""
    lines = ["| " + " | ".join(header) + " |", "|---" + "|---:" * (len(header) - 1) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"
