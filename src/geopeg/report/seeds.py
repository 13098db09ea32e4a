"""Results over training seeds: one row per cell trained several times.

The success tables give each trained model's mean and std over its evaluation seed runs.
A claim about a *recipe* rests on several trained models, so this table puts the mean over
training seeds beside both spreads: the std over training seeds (population and sample,
both written out, since three seeds make them differ by 22%) and the mean of each model's
std over its evaluation seed runs.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from geopeg.report.entries import summary_row
from geopeg.report.tables import Cell, Table

COLUMNS = ("mean over training seeds", "std over training seeds (population)",
           "std over training seeds (sample)", "mean std over eval seed runs")  # fmt: skip


def seed_groups(summaries: Sequence[dict[str, Any]]) -> dict[tuple, dict[int, dict[str, Any]]]:
    """(row label, variation, demos, train step) -> {training seed: summary}, for the keys
    with more than one training seed (``label["train_seed"]``; for labels written before it
    was recorded, the seed in the run folder's config.json where that folder is at hand;
    summaries that say neither are left out: they cannot say which model they are)."""
    groups: dict[tuple, dict[int, dict[str, Any]]] = {}
    for s in summaries:
        label = s["label"]
        seed = label.get("train_seed")
        if seed is None:  # a label from before train_seed: read the run folder, only then
            seed = _run_seed(label.get("run"))
        if seed is None:
            continue
        key = (summary_row(s), label.get("variation"), label.get("num_demos"),
               label.get("train_step"))  # fmt: skip
        groups.setdefault(key, {})[int(seed)] = s
    return {k: v for k, v in groups.items() if len(v) > 1}


def _run_seed(run: str | None) -> int | None:
    """The training seed in ``<run>/config.json`` (None: no such file)."""
    path = Path(run) / "config.json" if run else None
    if path is None or not path.is_file():
        return None
    return json.loads(path.read_text()).get("config", {}).get("seed")


def training_seeds_table(summaries: Sequence[dict[str, Any]]) -> Table | None:
    """The table of every cell with several training seeds (None: there is none). Columns:
    :data:`COLUMNS`, then each seed's own success mean (``seed <N>``; a dash where a
    cell lacks that seed)."""
    groups = seed_groups(summaries)
    if not groups:
        return None
    seeds = sorted({seed for g in groups.values() for seed in g})
    rows, cells = [], {}
    for (model, variation, demos, step), group in sorted(groups.items(), key=_row_order):
        row = f"{model} / {variation} ({demos})" + (f", step {step}" if step else "")
        means = [group[s]["success"]["mean"] for s in sorted(group)]
        eval_stds = [group[s]["success"]["std"] for s in sorted(group)]
        rows.append(row)
        values = (statistics.fmean(means), statistics.pstdev(means),
                  statistics.stdev(means), statistics.fmean(eval_stds))  # fmt: skip
        cells |= {(row, c): Cell(float(v)) for c, v in zip(COLUMNS, values, strict=True)}
        cells |= {(row, f"seed {s}"): Cell(group[s]["success"]["mean"]) for s in group}
    return Table("Success over training seeds", "Model / variation (demos)", rows,
                 [*COLUMNS, *(f"seed {s}" for s in seeds)], cells, bold_best=False)  # fmt: skip


def _row_order(item: tuple[tuple, Any]) -> tuple:
    """Rows by model, variation, then demos and train step as numbers (2000 before 16000;
    a key of strings would put "16000" first)."""
    model, variation, demos, step = item[0]
    return (str(model), str(variation), demos or 0, step or 0)
