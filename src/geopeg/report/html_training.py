"""Training on the HTML report: a run's ``metrics.jsonl`` as curves, and success against
training samples where several checkpoints of one run were evaluated.

``metrics.jsonl`` (written by ``geopeg.train``) holds a record every ``log_every`` steps
(``loss`` and the policy's parts of it, ``lr``, ``samples_per_s``) and one every
``eval_every`` steps (``val_loss``). ``training_section`` plots loss, its parts and the
validation loss (log scale), the learning rate and samples/s against step.

A learning curve is a set of evaluations of one run (the same ``label.run``) on one
variation at different training budgets: the snapshots a learning-curve grid evaluates into
``curves/<cell>/step_<N>/`` beside its ``cells/``, or any evaluations of
``--checkpoint step_<N>`` / ``best`` / ``last``. Its x axis is training samples (steps x
batch size), as ``geopeg.evaluate.run_folder.label_budget`` reads them from the label (the
learning curves' reader too). Where the report compares with the paper and the variation is
YRZR, the paper's own curve (``objects_yrzr.csv``: success by symmetry order after 10k..50k steps of
batch 16) is drawn on the same axis, dashed, beside ours by symmetry order.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from geopeg.evaluate.run_folder import label_budget
from geopeg.report.curves import PAPER_BATCH, paper_curve, paper_curve_path
from geopeg.report.html_lines import COLOURS, Series, line_plot
from geopeg.report.html_parts import esc, simple_table
from geopeg.report.html_sources import EvalSource

NOT_PARTS = {"step", "loss", "lr", "samples_per_s", "val_loss"}


def read_metrics(run: Path | None) -> list[dict[str, Any]]:
    """The records of ``<run>/metrics.jsonl``; [] when there is none (a torn line is skipped)."""
    path = None if run is None else Path(run) / "metrics.jsonl"
    if path is None or not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and "step" in rec:
            out.append(rec)
    return out


def _series(records: Sequence[dict[str, Any]], key: str, label: str | None = None, **kw) -> Series:
    pts = [
        (float(r["step"]), float(r[key])) for r in records if isinstance(r.get(key), int | float)
    ]
    return Series(label or key, [x for x, _ in pts], [y for _, y in pts], **kw)


def training_section(src: EvalSource, page_dir: Path) -> str:
    """The run's training curves, or a line saying why there are none (``page_dir``: where
    the page is written; the run's path is given relative to it)."""
    records = read_metrics(src.run_dir)
    where = (Path(os.path.relpath(src.run_dir.resolve(), Path(page_dir).resolve())).as_posix()
             if src.run_dir else "the run folder (not found beside this evaluation)")  # fmt: skip
    if not records:
        return f"<p>No training metrics: no metrics.jsonl in {esc(where)}.</p>"
    # the training loss's parts; the validation's own parts (val_pos_loss, ...) stay in the file
    parts = sorted({k for r in records for k in r
                    if k.endswith("_loss") and k not in NOT_PARTS and not k.startswith("val_")})  # fmt: skip
    losses = [_series(records, "loss", "training loss"), *(_series(records, k) for k in parts),
              _series(records, "val_loss", "validation loss", markers=True)]  # fmt: skip
    plots = [
        line_plot([s for s in losses if s.xs], "Loss against step", "step", "loss", log_y=True),
        line_plot([_series(records, "lr", "learning rate")], "Learning rate", "step", "lr"),
        line_plot(
            [_series(records, "samples_per_s", "samples/s")], "Training speed", "step", "samples/s"
        ),  # fmt: skip
    ]
    steps = max(int(r["step"]) for r in records)
    note = (f"<p>From {esc(where)}/metrics.jsonl: {len(records)} records up to step "
            f"{steps}. Training loss and its parts are means over each logging window; the "
            "validation loss is measured on the held-out demos.</p>")  # fmt: skip
    return note + f'<div class="plots">{"".join(plots)}</div>'


def train_samples(src: EvalSource) -> int | None:
    """Training samples (steps x batch size) behind the evaluated checkpoint, if known."""
    return label_budget(src.label, src.run_config).samples


def curves(sources: Sequence[EvalSource]) -> list[list[EvalSource]]:
    """Groups of evaluations of one run on one variation at >= 2 training budgets, each
    sorted by training samples (one evaluation per budget: the first found)."""
    groups: dict[tuple[str, str, str], dict[int, EvalSource]] = {}
    for s in sources:
        n, run = train_samples(s), s.label.get("run")
        if n is not None and run:
            key = (str(run), str(s.label.get("variation")), s.physics)
            groups.setdefault(key, {}).setdefault(n, s)
    return [[g[n] for n in sorted(g)] for g in groups.values() if len(g) >= 2]


def _paper_curve(orders: Sequence[str]) -> list[Series]:
    """The paper's YRZR success by symmetry order against training samples, dashed."""
    rows = paper_curve(paper_curve_path())  # {"Order 4": [(samples, success), ...], ...}
    out = []
    for k, order in enumerate(orders):
        pts = sorted(rows.get(f"Order {order}", []))
        if pts:
            out.append(Series(f"paper, order {order}", [x for x, _ in pts], [y for _, y in pts],
                              dashed=True, markers=True, colour=COLOURS[1 + k]))  # fmt: skip
    return out


def curve_figure(points: Sequence[EvalSource], compare: str | None, ident: str = "curve") -> str:
    """Success (mean ± std over seed runs; by symmetry order) against training samples."""
    xs = [float(train_samples(p) or 0) for p in points]
    orders = sorted({o for p in points for o in p.summary.get("by_symmetry_order", {})},
                    key=int, reverse=True)  # fmt: skip
    series = [Series("ours, all shapes", xs, [p.summary["success"]["mean"] for p in points],
                     [p.summary["success"]["std"] for p in points], markers=True,
                     colour=COLOURS[0])]  # fmt: skip
    for k, o in enumerate(orders):
        ys = [p.summary["by_symmetry_order"].get(o, {}).get("mean", math.nan) for p in points]
        series.append(Series(f"ours, order {o}", xs, ys, markers=True, colour=COLOURS[1 + k]))
    variation = str(points[0].label.get("variation"))
    with_paper = bool(compare) and variation == "YRZR"
    if with_paper:
        series += _paper_curve(orders)
    title = f"{points[-1].title()}: success against training samples"
    rows = [[f"{int(x):,}", str(p.label.get("train_step") or "–"), esc(p.label.get("checkpoint")),
             f"{p.summary['success']['mean']:.3f} ± {p.summary['success']['std']:.3f}",
             str(p.summary["episodes"])] for x, p in zip(xs, points, strict=True)]  # fmt: skip
    table = simple_table(f"{title} (mean ± std over seed runs)",
                         ["Training samples", "Step", "Checkpoint", "Success", "Episodes"], rows,
                         ident)  # fmt: skip
    note = ("<p>Dashed: the paper's YRZR curve (objects_yrzr.csv), steps x its batch of "
            f"{PAPER_BATCH}.</p>" if with_paper else "")  # fmt: skip
    plot = line_plot(series, title, "training samples (steps x batch size)", "success rate",
                     y_range=(0.0, 1.05))  # fmt: skip
    return f'<div class="plots">{plot}{table}</div>{note}'


def curves_section(groups: Sequence[Sequence[EvalSource]], compare: str | None) -> str:
    """One plot and table per learning curve (table ids ``curve-1``, ``curve-2``, ...)."""
    return "".join(f"<h3>{esc(g[-1].title())}</h3>{curve_figure(g, compare, f'curve-{k}')}"
                   for k, g in enumerate(groups, start=1))  # fmt: skip
