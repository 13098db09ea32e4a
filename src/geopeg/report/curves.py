"""Learning curves: success against training samples (steps x batch) for the evaluated
snapshots of one run, beside the paper's own curve.

A learning-curve grid (``GridSpec.curve_steps``) leaves, for each cell, the eval of each
snapshot in ``curves/<cell>/step_<N>/`` and the eval of the last step in
``cells/<cell>/eval/``; every summary's label carries ``train_step`` / ``train_samples`` /
``train_seconds`` (``geopeg.evaluate.run_folder.checkpoint_budget``). ``load_curves`` reads
them back as points (``label_budget``, as the HTML report does); ``curve_table``,
``plot_curves`` and ``plot_curves_by_order`` show them. The paper's curve
(``objects_yrzr.csv``: YRZR success by training step, one row per object set, batch 16) is
drawn on the same axis in samples, ``step x 16``.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from geopeg.errors import GeopegError
from geopeg.evaluate.run_folder import label_budget
from geopeg.report.failures import load_episodes, turn_needed
from geopeg.report.tables import Cell, Table

PAPER_BATCH = 16  # the paper's batch size: its curve's steps x 16 = samples
PAPER_CURVE = "objects_yrzr"


@dataclass
class CurvePoint:
    """One evaluated snapshot of a run."""

    cell: str
    """Cell folder name (``<policy>__<encoder>__<variation>__<demos>``)."""
    policy: str
    variation: str
    num_demos: int | None
    step: int
    samples: int
    success: float
    std: float
    """Population std over the evaluation seed runs (one trained model)."""
    turn_wins: tuple[int, int] | None = None
    """(won, episodes) of the episodes that needed a turn; None without ZR."""
    by_order: dict[str, float] = field(default_factory=dict)
    train_seconds: float | None = None


def _point(folder: Path, cell: str, run_config: dict | None) -> CurvePoint | None:
    path = folder / "summary.json"
    if not path.is_file():
        return None
    s = json.loads(path.read_text())
    label = s["label"]
    budget = label_budget(label, run_config)
    if budget.step is None or budget.samples is None:  # a label that cannot say its budget
        return None
    turns = None
    loaded = load_episodes(folder)
    if loaded is not None:
        needed = [r for r in loaded[0] if turn_needed(r)]
        turns = (sum(r.success for r in needed), len(needed)) if needed else None
    order = s.get("by_symmetry_order") or {}
    return CurvePoint(
        cell=cell,
        policy=str(label.get("policy")),
        variation=str(label.get("variation")),
        num_demos=label.get("num_demos"),
        step=budget.step,
        samples=budget.samples,
        success=float(s["success"]["mean"]),
        std=float(s["success"]["std"]),
        turn_wins=turns,
        # pooled over the seed runs (their per-order episode counts differ)
        by_order={
            str(k): v["successes"] / v["episodes"] for k, v in order.items() if v["episodes"]
        },
        train_seconds=budget.seconds,
    )


def load_curves(grid: str | Path) -> dict[str, list[CurvePoint]]:
    """``{cell: points by samples}`` of a grid (or published) folder with ``curves/``: each
    snapshot's eval plus the cell's own (last-step) eval."""
    grid = Path(grid)
    out: dict[str, list[CurvePoint]] = {}
    for cell in sorted(p for p in (grid / "curves").glob("*") if p.is_dir()):
        config = grid / "cells" / cell.name / "run" / "config.json"
        run_config = json.loads(config.read_text()) if config.is_file() else None
        folders = [*cell.glob("step_*"), grid / "cells" / cell.name / "eval"]
        points = [p for f in folders if (p := _point(f, cell.name, run_config)) is not None]
        out[cell.name] = sorted(points, key=lambda p: p.samples)
    return out


def curve_table(curves: dict[str, list[CurvePoint]]) -> Table:
    """One row a point (``<policy> / <variation> x <demos> @ <samples> (<steps> steps)``):
    success (mean ± std over seed runs), the success rate on the episodes that needed a turn,
    per symmetry order (pooled over seed runs) and training minutes to that point."""
    orders = sorted({o for pts in curves.values() for p in pts for o in p.by_order}, key=int)
    columns = ["success", "turn-needed success", *[f"order {o}" for o in orders], "train min"]
    rows, cells = [], {}
    for pts in curves.values():
        for p in pts:
            row = f"{p.policy} / {p.variation} x {p.num_demos} @ {p.samples // 1000}k ({p.step} steps)"
            rows.append(row)
            cells[(row, "success")] = Cell(p.success, p.std)
            if p.turn_wins is not None:
                cells[(row, "turn-needed success")] = Cell(p.turn_wins[0] / p.turn_wins[1])
            for o, v in p.by_order.items():
                cells[(row, f"order {o}")] = Cell(v)
            if p.train_seconds is not None:
                cells[(row, "train min")] = Cell(p.train_seconds / 60)
    title = "Learning curves: success after N training samples (steps x batch), one run each"
    return Table(title, "Run / budget", rows, columns, cells, decimals=3, bold_best=False)


def paper_curve(path: str | Path) -> dict[str, list[tuple[int, float]]]:
    """The paper's ``objects_yrzr.csv``: ``{object set: [(samples, success), ...]}``."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    steps = [int(x) for x in rows[0][1:]]
    return {r[0]: [(s * PAPER_BATCH, float(v)) for s, v in zip(steps, r[1:], strict=True)]
            for r in rows[1:] if r}  # fmt: skip


def _samples_axis(ax) -> None:
    """Log x in samples, labelled ``64k``-style at powers of two (matplotlib's default labels
    every minor tick of a decade and they overlap)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    ax.set_xscale("log")
    ax.xaxis.set_major_locator(FixedLocator([1000 * 2**k for k in range(14)]))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("training samples (steps x batch)")


def plot_curves(
    curves: dict[str, list[CurvePoint]],
    path: str | Path,
    variation: str,
    paper: dict[str, list[tuple[int, float]]] | None = None,
) -> Path:
    """Success against samples (log x) for the runs on ``variation``, error bars = std over
    seed runs; the paper's YRZR curve per object set dashed on the same axis."""
    from geopeg.report.plots import _plt, _save

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for pts in curves.values():
        pts = [p for p in pts if p.variation == variation]
        if pts:
            ax.errorbar([p.samples for p in pts], [p.success for p in pts],
                        yerr=[p.std for p in pts], marker="o", capsize=3,
                        label=f"geopeg {pts[0].policy}, {variation} x {pts[0].num_demos}")  # fmt: skip
    for name, series in (paper or {}).items():
        ax.plot(*zip(*series, strict=True), linestyle="--", marker=".", alpha=0.7,
                label=f"paper YRZR x 1000, {name}")  # fmt: skip
    _samples_axis(ax)
    ax.set_ylabel("success rate")
    ax.set_title(f"Learning curve, {variation}")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))
    return _save(fig, path)


def plot_curves_by_order(
    curves: dict[str, list[CurvePoint]],
    path: str | Path,
    variation: str,
    paper: dict[str, list[tuple[int, float]]] | None = None,
) -> Path:
    """One panel a symmetry order: each run's success on that order's episodes (pooled over
    seed runs) against samples, beside the paper's curve for that order's object set
    (``Order <k>``): the paper reports its YRZR curve per order only."""
    from geopeg.report.plots import _plt, _save

    runs = [[p for p in pts if p.variation == variation] for pts in curves.values()]
    runs = [pts for pts in runs if pts]
    orders = sorted({o for pts in runs for p in pts for o in p.by_order}, key=int, reverse=True)
    plt = _plt()
    fig, axes = plt.subplots(1, len(orders), figsize=(4 * len(orders), 3.6), sharey=True,
                             squeeze=False)  # fmt: skip
    for ax, order in zip(axes[0], orders, strict=True):
        for pts in runs:
            at = [p for p in pts if order in p.by_order]
            ax.plot([p.samples for p in at], [p.by_order[order] for p in at], marker="o",
                    label=f"geopeg {pts[0].policy}, {variation} x {pts[0].num_demos}")  # fmt: skip
        series = (paper or {}).get(f"Order {order}")
        if series:
            ax.plot(*zip(*series, strict=True), linestyle="--", marker=".", color="0.4",
                    label="paper YRZR x 1000")  # fmt: skip
        _samples_axis(ax)
        ax.set_title(f"{variation}, symmetry order {order}")
    axes[0][0].set_ylabel("success rate (pooled over seed runs)")
    axes[0][-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))
    return _save(fig, path)


def merge_curves(
    by_grid: dict[Path, dict[str, list[CurvePoint]]],
) -> dict[str, list[CurvePoint]]:
    """Several grids' ``load_curves`` as one ``{cell: points}``, cells without points left
    out; one cell in two grids is two runs, neither may hide the other: refused."""
    curves: dict[str, list[CurvePoint]] = {}
    for cells in by_grid.values():
        for cell, points in cells.items():
            if not points:
                continue
            if cell in curves:
                raise GeopegError(
                    f"cell {cell} has curves in more than one of {', '.join(map(str, by_grid))}; "
                    "pass grids whose cells differ"
                )
            curves[cell] = points
    return curves


def write_curves(
    curves: dict[str, list[CurvePoint]], out: str | Path, paper_csv: str | Path | None
) -> list[Path]:
    """``curves.md`` / ``curves.csv`` and one ``curve_<variation>.png`` a variation (plus its
    per-order panel where the points have orders) under ``out``; returns the files."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = curve_table(curves)
    written = [out / "curves.md", out / "curves.csv"]
    written[0].write_text(f"## {table.title}\n\n{table.to_markdown()}\n")
    written[1].write_text(table.to_csv())
    paper = paper_curve(paper_csv) if paper_csv else None
    for variation in dict.fromkeys(p.variation for pts in curves.values() for p in pts):
        written.append(plot_curves(curves, out / f"curve_{variation}.png", variation, paper))
        if any(p.by_order for pts in curves.values() for p in pts if p.variation == variation):
            by_order = out / f"curve_{variation}_by_order.png"
            written.append(plot_curves_by_order(curves, by_order, variation, paper))
    return written


def curves_report(
    grids: str | Path | Sequence[str | Path], out: str | Path, paper_csv: str | Path | None
) -> list[Path]:
    """``write_curves`` over one grid's curves or several grids' together (one plot a
    variation then holds every learner run on it); returns the files written (none without
    curves)."""
    grids = [grids] if isinstance(grids, (str, Path)) else list(grids)
    curves = merge_curves({Path(g): load_curves(g) for g in grids})
    return write_curves(curves, out, paper_csv) if curves else []


def paper_curve_path() -> Path:
    """The packaged copy of the paper's YRZR learning curve."""
    from importlib.resources import files

    return Path(str(files("geopeg") / "assets" / "paper_results" / f"{PAPER_CURVE}.csv"))
