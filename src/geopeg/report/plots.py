"""Plots (matplotlib, PNG): success by variation, by shape, against demos.

The backend is the caller's: a notebook keeps its inline one; the ``geopeg`` command picks
Agg (``geopeg.cli``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from geopeg.evaluate.results import shape_key
from geopeg.report.entries import Entry, model_order, variation_order


def _plt():
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    _plt().close(fig)
    return path


def _finish_bars(fig, ax, groups: Sequence[str], title: str, path: str | Path) -> Path:
    """The common tail of the grouped-bar plots: group labels, 0..1 axis, legend, save."""
    ax.set_xticks(np.arange(len(groups)), groups)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))
    return _save(fig, path)


def plot_by_variation(
    entries: Sequence[Entry],
    path: str | Path,
    title: str = "",
    reference: Mapping[str, float] | None = None,
    reference_label: str = "paper, best encoder",
) -> Path:
    """Grouped bars: variations on x, one bar per model (per demo count if several);
    ``reference`` (variation -> success) a dashed line across each variation's bars."""
    plt = _plt()
    series = model_order(
        e.model if len({x.num_demos for x in entries}) == 1 else f"{e.model} ({e.num_demos})"
        for e in entries
    )
    variations = variation_order(e.variation for e in entries)
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(variations) + 2), 4))
    width = 0.8 / max(1, len(series))
    for k, name in enumerate(series):
        means, stds = [], []
        for v in variations:
            hit = [
                e
                for e in entries
                if e.variation == v and name in (e.model, f"{e.model} ({e.num_demos})")
            ]
            means.append(hit[0].mean if hit else np.nan)
            stds.append((hit[0].std or 0.0) if hit else 0.0)
        x = np.arange(len(variations)) + (k - (len(series) - 1) / 2) * width
        ax.bar(x, means, width, yerr=stds, capsize=2, label=name)
    marked = [(i, reference[v]) for i, v in enumerate(variations) if v in (reference or {})]
    for k, (i, y) in enumerate(marked):
        ax.plot([i - 0.45, i + 0.45], [y, y], "k--", lw=1.2,
                label=reference_label if k == 0 else None)  # fmt: skip
    return _finish_bars(fig, ax, variations, title or "Success by task variation", path)


def plot_by_shape(summaries: Sequence[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """Bars per shape (x), one bar per summary (variation), error bars = std over seed runs."""
    plt = _plt()
    shapes = sorted(
        {s for summ in summaries for s in summ["by_shape"]},
        key=shape_key,
    )
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(shapes) + 2), 4))
    width = 0.8 / max(1, len(summaries))
    for k, summ in enumerate(summaries):
        lab = summ["label"]
        name = f"{lab.get('variation')} ({lab.get('num_demos')} demos)"
        means = [summ["by_shape"].get(s, {}).get("mean", np.nan) for s in shapes]
        stds = [summ["by_shape"].get(s, {}).get("std", 0.0) for s in shapes]
        x = np.arange(len(shapes)) + (k - (len(summaries) - 1) / 2) * width
        ax.bar(x, means, width, yerr=stds, capsize=2, label=name)
    return _finish_bars(fig, ax, shapes, title or "Success by object", path)


def plot_vs_demos(entries: Sequence[Entry], path: str | Path, title: str = "") -> Path:
    """One panel per variation: success against number of demonstrations (log x), per model."""
    plt = _plt()
    sel = [e for e in entries if e.num_demos]
    variations = variation_order(e.variation for e in sel)
    swept = [v for v in variations if len({e.num_demos for e in sel if e.variation == v}) > 1]
    variations = swept or variations  # a variation at a single demo count is a dot, not a curve
    n = max(1, len(variations))
    cols = min(4, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.8 * rows), squeeze=False)
    for ax, v in zip(axes.flat, variations, strict=False):
        for m in model_order(e.model for e in sel if e.variation == v):
            pts = sorted(
                (e.num_demos, e.mean, e.std or 0.0)
                for e in sel
                if e.variation == v and e.model == m
            )
            xs, ys, es = zip(*pts, strict=True)
            ax.errorbar(xs, ys, yerr=es, marker="o", ms=3, capsize=2, label=m)
        ax.set_xscale("log")
        ax.set_ylim(0, 1.05)
        ax.set_title(v, fontsize=9)
        ax.set_xlabel("demonstrations", fontsize=8)
    for ax in list(axes.flat)[len(variations) :]:
        ax.axis("off")
    axes.flat[0].set_ylabel("success rate")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if handles:
        fig.legend(
            handles, labels, fontsize=7, loc="lower center", ncol=4, bbox_to_anchor=(0.5, -0.08)
        )
    fig.suptitle(title or "Success against number of demonstrations")
    fig.tight_layout()
    return _save(fig, path)
