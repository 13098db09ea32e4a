"""Success tables and plots from eval results or the paper's CSVs: ``results_report``,
``paper_report`` and ``write_report(ReportConfig)``, which ``geopeg report`` runs::

    geopeg report --results runs/ --out report/ [--compare-paper wrist_view]
    geopeg report --paper wrist_view --out report/

Tables are written as ``<name>.md``, ``<name>.csv`` (paper-CSV format, re-loadable with
``--results``) and ``<name>.tex``, plus ``report.md`` with all of them. Names:
``single_<N>`` (XT/ZT/YR/ZR at N demos: Table I for N=100), ``combos_<N>`` (the four
combinations: Table II for N=1000), ``full`` (every column), ``objects_<model>`` and
``orders_<model>`` (Table III layout, from eval summaries), ``failures_<N>`` (episodes per
failure mode, from the episodes.jsonl beside each summary) and, with ``--compare-paper``,
``<name>_vs_paper`` (the paper's number of each of our rows beside it) and
``<name>_vs_paper_best`` (our rows, then the paper's best and our encoders' rows).
"""

from __future__ import annotations

import csv
import dataclasses
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from geopeg.envs.config import COMBO_VARIATIONS, SINGLE_VARIATIONS
from geopeg.errors import GeopegError
from geopeg.paths import check_output_dir
from geopeg.probe import SUMMARY_KIND
from geopeg.report import plots
from geopeg.report.entries import (
    Entry,
    find_summaries,
    load_paper,
    load_results,
    load_summary,
    paper_csv_names,
    paper_csv_path,
    summary_row,
)
from geopeg.report.failures import (
    ARM_TURN_GROUPS,
    count_arm_turns,
    count_modes,
    count_turns,
    load_episodes,
    never_turn,
)
from geopeg.report.seeds import training_seeds_table
from geopeg.report.tables import (
    Table,
    comparison_table,
    failures_table,
    models_table,
    objects_table,
    paper_best,
    paper_best_table,
    turns_table,
)

Format = Literal["md", "csv", "tex"]
NEVER_TURNS = "never turns (from the draws)"  # the baseline row of the turns tables


@dataclasses.dataclass
class ReportConfig:
    """Write success tables (Markdown/CSV/LaTeX) and plots (PNG)."""

    out: Path | None = None
    """Output folder (needed except with --index)."""
    results: tuple[Path, ...] = ()
    """Eval output folders (searched for summary.json), summary.json files or result CSVs."""
    paper: str | None = None
    """Reproduce a paper table instead: top_view, wrist_view, objects, rotations, ..."""
    compare_paper: str | None = None
    """Place this paper table's numbers beside ours (e.g. wrist_view, top_view)."""
    formats: tuple[Format, ...] = ("md", "csv", "tex")
    plots: bool = True
    """Also write PNG plots."""
    html: bool = False
    """Also write report.html: one self-contained page (per eval cell, plus a heat map for
    several), with plots, the rollout videos (failures first) and provenance."""
    training_seeds: bool = False
    """Write only training_seeds.md/csv/tex: the cells of --results trained with several
    training seeds (labels that differ only in train_seed, e.g. one grid per seed), with the
    mean over training seeds and both spreads."""
    curves: bool = False
    """Write only the learning curves: curves.md/csv and one curve_<variation>.png a variation
    over the learning-curve grids of --results (benchmark folders with curves/), with the
    paper's YRZR curve on the same axes. Several grids share each variation's plot."""
    index: Path | None = None
    """Write DIR/index.html over every published grid under DIR (geopeg benchmark
    --publish folders), after re-writing each grid's report.html from its cells."""


def standard_tables(
    entries: Sequence[Entry], row_header: str = "Model", with_std: bool = False
) -> dict[str, Table]:
    """Tables I/II-style tables per demo count, plus the full table of every column;
    ``with_std``: cells read ``mean ± std`` over seed runs where an entry has a std."""
    tables: dict[str, Table] = {}
    demo_counts = sorted({e.num_demos for e in entries if e.num_demos is not None})
    for n in demo_counts:
        at_n = {e.variation for e in entries if e.num_demos == n}
        for name, group in (("single", SINGLE_VARIATIONS), ("combos", COMBO_VARIATIONS)):
            vs = [v for v in group if v in at_n]
            if vs:
                tables[f"{name}_{n}"] = models_table(
                    entries,
                    vs,
                    n,
                    title=f"Success rates, {n} demonstrations",
                    row_header=row_header,
                    with_std=with_std,
                )
    tables["full"] = models_table(
        entries,
        title="Success rates (variation (demos))",
        row_header=row_header,
        with_std=with_std,
    )
    return tables


def write_table(table: Table, out: Path, name: str, formats: Sequence[str]) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    render = {"md": table.to_markdown, "csv": table.to_csv, "tex": table.to_latex}
    paths = []
    for fmt in formats:
        paths.append(out / f"{name}.{fmt}")
        paths[-1].write_text(render[fmt]())
    return paths


def _slug(s: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", s.lower()).strip("-") or "model"


def _write_all(tables: dict[str, Table], out: Path, formats: Sequence[str], heading: str) -> Path:
    for name, t in tables.items():
        write_table(t, out, name, formats)
    index = [f"# {heading}", ""]
    for name, t in tables.items():
        index += [f"## {t.title} (`{name}`)", "", t.to_markdown()]
    path = out / "report.md"
    path.write_text("\n".join(index))
    return path


def _plots(
    entries: Sequence[Entry],
    summaries: Sequence[dict[str, Any]],
    out: Path,
    paper: Sequence[Entry] = (),
) -> list[Path]:
    """PNGs; with ``paper`` entries, each variation's best paper number (at the same demo
    count) is drawn across its bars."""
    paths = []
    for n in sorted({e.num_demos for e in entries if e.num_demos is not None}):
        at_n = [e for e in entries if e.num_demos == n]
        best = paper_best(paper, n, {e.variation for e in at_n})
        paths.append(
            plots.plot_by_variation(
                at_n, out / f"by_variation_{n}.png", f"{n} demonstrations", reference=best
            )
        )
    if len({e.num_demos for e in entries if e.num_demos}) > 1:
        paths.append(plots.plot_vs_demos(entries, out / "vs_demos.png"))
    by_model: dict[str, list[dict[str, Any]]] = {}
    for s in summaries:
        by_model.setdefault(summary_row(s), []).append(s)
    for model, group in by_model.items():
        paths.append(
            plots.plot_by_shape(
                group, out / f"by_shape_{_slug(model)}.png", f"Success by object: {model}"
            )
        )
    return paths


def paper_report(
    name: str,
    out: str | Path,
    formats: Sequence[str] = ("md", "csv", "tex"),
    with_plots: bool = True,
) -> Path:
    """Reproduce the paper's tables from its CSV ``name``; returns the report.md path."""
    out = Path(out)
    entries = load_paper(name)
    with paper_csv_path(name).open(newline="") as f:
        row_header = next(csv.reader(f))[0] or "Model"
    tables = standard_tables(entries, row_header)
    path = _write_all(tables, out, formats, f"The paper's results: {name}")
    if with_plots:
        _plots(entries, [], out)
    return path


def paper_tables(tables: dict[str, Table], paper: Sequence[Entry]) -> dict[str, Table]:
    """``<name>_vs_paper`` and ``<name>_vs_paper_best`` for each ``single_<N>`` /
    ``combos_<N>`` table that the paper has numbers for (same demos and variations)."""
    out: dict[str, Table] = {}
    for name, t in tables.items():
        if not name.startswith(("single_", "combos_")):
            continue
        n = int(name.split("_")[1])
        cells = [e for e in paper if e.num_demos == n and e.variation in t.columns]
        if cells:
            p = models_table(cells, t.columns, n)
            out[f"{name}_vs_paper"] = comparison_table(t, p, suffix="paper")
            out[f"{name}_vs_paper_best"] = paper_best_table(t, cells, n)
    return out


def failure_tables(results: Sequence[Path]) -> dict[str, Table]:
    """``failures_<N>`` per demo count (``failures`` without one): episodes per failure mode
    of each summary.json under ``results`` with an episodes.jsonl beside it (others skipped);
    ``turns_<N>`` where some episodes needed a turn (ZR): successes with and without; and
    ``arm_turns_<N>`` for paper-rule evals: successes by how many arms the expert turns."""
    by_n: dict[int | None, dict[tuple[str, str], dict[str, int]]] = {}
    turns: dict[int | None, dict[tuple[str, str], dict[str, tuple[int, int]]]] = {}
    arm_turns: dict[int | None, dict[tuple[str, str], dict[str, tuple[int, int]]]] = {}
    evals: list[tuple[int | None, tuple[str, str], list]] = []
    draws: dict[tuple[int | None, str], list] = {}
    for path in find_summaries(p for p in map(Path, results) if p.suffix != ".csv"):
        loaded = load_episodes(path.parent)
        if loaded is None:
            continue
        episodes, physics = loaded
        summary = load_summary(path)
        label = summary["label"]
        n = None if label.get("num_demos") is None else int(label["num_demos"])
        variation = str(label.get("variation"))
        by_n.setdefault(n, {})[(summary_row(summary), variation)] = count_modes(episodes, physics)
        evals.append((n, (summary_row(summary), variation), episodes))
        # The never-turn baseline of these draws, once per variation (evals of one variation
        # share their seeds, so their draws are the same); its rows come last.
        draws.setdefault((n, variation), never_turn(episodes))
    evals += [(n, (NEVER_TURNS, v), eps) for (n, v), eps in draws.items()]
    for n, key, eps in evals:
        split, arm_split = count_turns(eps), count_arm_turns(eps)
        if split is not None:
            turns.setdefault(n, {})[key] = split
        if arm_split is not None:
            arm_turns.setdefault(n, {})[key] = arm_split
    tables = {}
    for n in sorted(by_n, key=lambda n: (n is None, n or 0)):
        at = "" if n is None else f", {n} demonstrations"
        title = f"Failure modes{at} (episodes)"
        tables["failures" if n is None else f"failures_{n}"] = failures_table(by_n[n], title)
        if n in turns:
            title = f"Successes with and without a turn to correct{at} (episodes)"
            tables["turns" if n is None else f"turns_{n}"] = turns_table(turns[n], title)
        if n in arm_turns:
            title = f"Paper rule: successes by the arms the expert turns{at} (episodes)"
            name = "arm_turns" if n is None else f"arm_turns_{n}"
            tables[name] = turns_table(arm_turns[n], title, ARM_TURN_GROUPS)
    return tables


def results_tables(
    results: Sequence[str | Path],
    compare_paper: str | None = None,
    loaded: tuple[list[Entry], list[dict[str, Any]]] | None = None,
) -> dict[str, Table]:
    """Every table of ``results_report`` by name (``loaded``: ``load_results(results)``)."""
    entries, summaries = loaded or load_results(results)
    # Ours with their spread over seed runs: a gap to the paper reads against it.
    tables = standard_tables(entries, with_std=True)
    paper = load_paper(compare_paper) if compare_paper else []
    if paper:
        tables |= paper_tables(tables, paper)
    tables |= failure_tables(results)
    groups: dict[tuple[str, Any], list[dict[str, Any]]] = {}
    for s in summaries:
        model = summary_row(s)
        groups.setdefault((model, s["label"].get("num_demos")), []).append(s)
    for (model, n), group in groups.items():
        slug = _slug(model) + (f"_{n}" if n is not None else "")
        tables[f"objects_{slug}"] = objects_table(group)
        tables[f"orders_{slug}"] = objects_table(group, by="by_symmetry_order")
    return tables


def results_report(
    results: Sequence[str | Path],
    out: str | Path,
    compare_paper: str | None = None,
    formats: Sequence[str] = ("md", "csv", "tex"),
    with_plots: bool = True,
    html: bool = False,
) -> Path:
    """Tables and plots of our results (optionally beside the paper's), and with ``html`` a
    report.html (``geopeg.report.html``); returns report.md. Probe folders among ``results``
    get their own probes.md / probes.html (report.* when there is nothing else)."""
    out = Path(out)
    probes = find_summaries([p for p in results if Path(p).suffix != ".csv"], SUMMARY_KIND)
    if probes:  # probe folders (geopeg probe): their own page, report.* when nothing else
        from geopeg.report.html_probe import write_probe_report

        others = any(Path(p).suffix == ".csv" for p in results) or find_summaries(results)
        path = write_probe_report(probes, out, html, "probes" if others else "report")
        if not others:
            return path
    entries, summaries = load_results(results)
    tables = results_tables(results, compare_paper, (entries, summaries))
    path = _write_all(tables, out, formats, "Results")
    if with_plots:
        _plots(entries, summaries, out, load_paper(compare_paper) if compare_paper else [])
    if html:
        from geopeg.report.html import write_html_report

        write_html_report(results, out, tables, compare_paper)
    return path


def training_seeds_report(
    results: Sequence[str | Path], out: Path, formats: Sequence[str] = ("md", "csv", "tex")
) -> Path:
    """training_seeds.* over the summaries under ``results`` (``report.seeds``); returns the
    Markdown file. One line when no cell has two training seeds."""
    summaries = [load_summary(p) for p in find_summaries(results)]
    table = training_seeds_table(summaries)
    if table is None:
        raise GeopegError(
            f"no cell under {', '.join(map(str, results))} has evals of two training seeds "
            "(label train_seed); pass the folders of every seed's grid"
        )
    return write_table(table, out, "training_seeds", formats)[0]


def learning_curves_report(grids: list[Path], out: Path) -> Path:
    """curves.md/csv and the plots over the grids' ``curves/`` (``report.curves``); returns
    curves.md. A folder without curves is one line naming it, before anything is written."""
    from geopeg.report.curves import load_curves, merge_curves, paper_curve_path, write_curves

    by_grid = {grid: load_curves(grid) for grid in grids}  # each grid's logs read once
    for grid, cells in by_grid.items():
        if not any(cells.values()):
            raise GeopegError(
                f"--curves: {grid} has no evaluated snapshots under curves/ (pass the --out "
                "folder of a grid with curve_steps, or its --publish folder)"
            )
    return write_curves(merge_curves(by_grid), out, paper_curve_path())[0]


def write_report(cfg: ReportConfig) -> Path:
    """What ``geopeg report`` writes for ``cfg``: the index over published grids
    (``--index``: returns index.html), or a paper table's report or our results' report
    (returns report.md). Conflicting options are one line each, before anything is written."""
    if cfg.index is not None:
        from geopeg.report.html_index import write_index

        if cfg.paper or cfg.results:
            raise GeopegError("--index DIR takes no --results or --paper; pass it alone")
        return write_index(cfg.index)
    if cfg.out is None:
        # as tyro words a missing option (--out is optional only for --index)
        raise GeopegError("Missing from geopeg report: --out DIR (the folder of the report)")
    if bool(cfg.paper) == bool(cfg.results):
        raise GeopegError(
            "pass either --results DIR... or --paper NAME (one of: "
            + ", ".join(paper_csv_names())
            + ")"
        )
    if cfg.curves and (cfg.training_seeds or cfg.html):
        raise GeopegError("--curves writes only the learning curves; drop --training-seeds/--html")
    if cfg.paper and cfg.html:
        raise GeopegError("--html needs --results (eval folders with episodes); drop --html")
    out = check_output_dir(cfg.out, "--out")
    if cfg.paper:
        return paper_report(cfg.paper, out, cfg.formats, cfg.plots)
    if cfg.training_seeds:
        return training_seeds_report(list(cfg.results), out, cfg.formats)
    if cfg.curves:
        return learning_curves_report(list(cfg.results), out)
    return results_report(
        list(cfg.results), out, cfg.compare_paper, cfg.formats, cfg.plots, cfg.html
    )
