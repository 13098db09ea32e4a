"""``report.html``: one self-contained page per evaluation, and for a grid a heat-map page
whose cells link to their own pages (``cells/<name>.html``).

A page needs no server and no network: CSS is inline, plots are SVG data URIs with alt text,
and the rollout videos (``geopeg.report.html_gallery``) are embedded up to a budget, larger
ones referenced by a path relative to the page. An evaluation's page plots its run's
training (``metrics.jsonl``) and, where several checkpoints of the run were evaluated, the
learning curve (``geopeg.report.html_training``).

Rounding is the Markdown report's: overall success mean ± std with 3 decimals, success by
object / symmetry order with 2 (``objects_table``), errors in mm and degrees with 1.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from geopeg.errors import GeopegError
from geopeg.policies import is_paper_policy
from geopeg.report import failures
from geopeg.report.entries import (
    Entry,
    encoder_paper_row,
    load_paper,
    model_order,
    variation_order,
)
from geopeg.report.html_gallery import gallery_section
from geopeg.report.html_parts import (
    bar_plot,
    esc,
    heat_style,
    page,
    section,
    simple_table,
    table_html,
)
from geopeg.report.html_sources import (
    EvalSource,
    curve_sources,
    find_grid_config,
    load_sources,
    machine,
    page_names,
)
from geopeg.report.html_training import curves, curves_section, training_section
from geopeg.report.tables import Table, objects_table


def _rate(stats: dict[str, Any], decimals: int = 3) -> str:
    return f"{stats['mean']:.{decimals}f} ± {stats['std']:.{decimals}f}"


def _paper_cells(paper: Sequence[Entry], src: EvalSource) -> list[Entry]:
    """The paper's numbers for this evaluation's model and variation (any demo count); none
    for a policy other than the paper's BC-MLP."""
    if not is_paper_policy(src.label.get("policy")):
        return []
    row = encoder_paper_row(src.label.get("encoder") or src.label.get("model"))
    variation = str(src.label.get("variation"))
    return sorted(
        (e for e in paper if row and e.paper_row == row and e.variation == variation),
        key=lambda e: e.num_demos or 0,
    )


def _summary_section(src: EvalSource, paper: Sequence[Entry] | None, compare: str | None) -> str:
    s = src.summary
    lab = src.label
    ok = s["success"]
    seeds = [str(k) for k in s.get("seeds", ok["per_seed"])]
    runs = len(ok["per_seed"])
    head = (
        f'<p><span class="headline" id="success-headline">{_rate(ok)}</span> '
        f"success (mean ± std over {runs} seed run{'s' if runs != 1 else ''}, "
        f"{s['episodes']} episodes, {ok['successes']} successes)</p>"
    )
    per_seed = [
        [esc(k), str(ok["episodes_per_seed"].get(k, "")), f"{ok['per_seed'][k]:.3f}"]
        for k in seeds
        if k in ok["per_seed"]
    ]
    rows = simple_table(
        "Success rate per seed run", ["Seed run", "Episodes", "Success rate"], per_seed, "per-seed"
    )
    facts = [
        ["Variation", esc(lab.get("variation"))],
        ["Demonstrations", esc(lab.get("num_demos"))],
        ["Physics", esc(src.physics)],
        ["Mean final translation error", f"{s['mean_trans_err'] * 1000:.1f} mm"],
        ["Mean final rotation error", f"{math.degrees(s['mean_rot_err']):.1f} deg"],
        ["Mean policy steps", f"{s['mean_steps']:.1f}"],
    ]
    if paper is not None:
        cells = _paper_cells(paper, src)
        same = [e for e in cells if e.num_demos == lab.get("num_demos")]
        text = (
            f"{cells[0].model}: "
            + ", ".join(f"{e.mean:.3f} ({e.num_demos} demos)" for e in (same or cells))
            if cells
            else f"no row for {src.model} / {lab.get('variation')}"
        )
        facts.append([f"Paper ({esc(compare)})", esc(text)])
    facts_html = "<dl class=prov>" + "".join(f"<dt>{k}</dt><dd>{v}</dd>" for k, v in facts)
    modes = failures.count_modes(src.episodes, src.physics)
    mode_rows = [[esc(m), str(n)] for m, n in modes.items()]
    mode_table = simple_table(
        "Episodes by outcome (see the failure modes below)", ["Outcome", "Episodes"], mode_rows,
        "outcomes",
    )  # fmt: skip
    return head + facts_html + "</dl>" + rows + (mode_table if src.episodes else "")


def _group_section(src: EvalSource) -> str:
    out = []
    for by, what in (("by_shape", "object"), ("by_symmetry_order", "symmetry order")):
        groups = src.summary.get(by) or {}
        if not groups:
            continue
        table: Table = objects_table([src.summary], by=by)
        names = [r for r in table.rows if r != "all"]
        cells = [table.cells[(r, table.columns[0])] for r in names]
        plot = bar_plot(
            names,
            [c.mean for c in cells],
            [c.std or 0.0 for c in cells],
            f"Success by {what}",
        )
        tid = "by-shape" if by == "by_shape" else "by-order"
        out.append(
            f'<h3>By {what}</h3><div class="plots">'
            f"{table_html(table, f'Success by {what} (mean ± std over seed runs)', tid)}"
            f"{plot}</div>"
        )
    return "".join(out)


def _episodes_section(src: EvalSource) -> str:
    rows = []
    for r in sorted(src.episodes, key=lambda r: r.key):
        depth = "–" if r.insertion_depth is None else f"{r.insertion_depth * 1000:.1f}"
        rows.append(
            [f"{r.seed_run} / {r.index}", esc(r.shape), str(r.symmetry_order), esc(r.peg_arm),
             esc(failures.failure_mode(r, src.physics)), f"{r.trans_err * 1000:.1f}",
             f"{math.degrees(r.rot_err):.1f}", depth, str(r.steps)]
        )  # fmt: skip
    header = ["Seed run / episode", "Shape", "Order", "Peg arm", "Outcome",
              "Trans. error (mm)", "Rot. error (deg)", "Depth (mm)", "Steps"]  # fmt: skip
    rules = (
        "<p>Failure modes, from the final state each episode logs: <b>wrong turn</b> = rotation "
        "error ≥ 5°; <b>lateral miss</b> = rotation within 5°, extrusion level with the pocket "
        "but ≥ 1 cm off the hole's axis; <b>jam</b> = contact physics, rotation within 5°, peg "
        "stalled partly in the pocket or stopped at the hole's face (translation error < 3 cm)"
        "; <b>timeout</b> = rotation within 5° but the peg never reached the hole in time.</p>"
    )
    return rules + simple_table("Every episode", header, rows, "episodes")


def _provenance(src: EvalSource, extra: dict[str, Any] | None = None, cell: bool = True) -> str:
    """Where the numbers came from; ``cell=False`` (a grid page) leaves out what differs
    between cells (dataset, summary file, the resolved configs: see each cell's page)."""
    prov = src.eval_config.get("provenance") or src.run_config.get("provenance") or {}
    train = src.run_config.get("config", {})
    model = train.get("model", {})
    ev = src.eval_config.get("config", {})
    env = src.env_args
    items = [
        ("geopeg version", prov.get("geopeg_version")),
        ("git commit", prov.get("git_commit")),
        ("env", f"{env.get('env_name', '?')} v{env.get('env_version', '?')}" if env else None),
        ("physics", src.physics),
        ("dataset", train.get("data") if cell else "one per variation x demos: see each cell"),
        ("training", ", ".join(f"{k} {v}" for k, v in (
            ("policy", model.get("policy") if cell else None),  # differ between cells
            ("encoder", model.get("encoder") if cell else None),
            ("preset", train.get("preset")), ("steps", train.get("steps")),
            ("batch", train.get("batch_size")), ("lr", train.get("lr")),
            ("amp", train.get("amp"))) if v is not None) or None),
        ("evaluation", ", ".join(f"{k} {v}" for k, v in (
            ("seeds", ev.get("seeds")), ("episodes per seed", ev.get("episodes")),
            ("max steps", ev.get("max_steps")), ("checkpoint", ev.get("checkpoint")))
            if v is not None) or None),
        ("evaluated on", " ".join(str(prov[k]) for k in ("host", "python", "created_utc")
                                  if prov.get(k)) or None),
        ("report machine", machine()),
        ("summary", str(src.summary_path) if cell else None),
        *(extra or {}).items(),
    ]  # fmt: skip
    dl = "".join(f"<dt>{esc(k)}</dt><dd>{esc(v)}</dd>" for k, v in items if v is not None)
    details = "".join(
        f"<details><summary>{esc(name)}</summary><pre>{esc(json.dumps(d, indent=2))}</pre>"
        "</details>"
        for name, d in (("Resolved training config", train), ("Evaluation config", ev))
        if d and cell
    )
    return f'<dl class="prov">{dl}</dl>{details}'


def eval_page(
    src: EvalSource,
    page_dir: Path,
    paper: Sequence[Entry] | None = None,
    compare: str | None = None,
    back: str | None = None,
    curve: Sequence[EvalSource] | None = None,
) -> str:
    """The HTML document of one evaluation (``page_dir``: where it will be written);
    ``curve``: the learning curve it is a point of (``html_training.curves``)."""
    sections = [
        ("summary", "Summary", _summary_section(src, paper, compare)),
        ("groups", "Success by object and symmetry order", _group_section(src)),
        ("gallery", "Rollout videos (failures first)", gallery_section(src, page_dir)),
        ("training", "Training", training_section(src, page_dir)),
        ("episodes", "Episodes", _episodes_section(src)),
        ("provenance", "Provenance", _provenance(src)),
    ]
    if curve:
        sections.insert(4, ("curve", "Success against training samples",
                            curves_section([curve], compare)))  # fmt: skip
    body = "".join(section(a, h, inner) for a, h, inner in sections)
    sub = f'<a href="{esc(back)}">Back to the grid report</a>' if back else ""
    return page(f"geopeg report: {src.title()}", [(a, h) for a, h, _ in sections], body, sub)


def _col_key(src: EvalSource) -> str:
    n = src.label.get("num_demos")
    return f"{src.label.get('variation')}" + (f" ({n})" if n is not None else "")


def spread_note(sources: Sequence[EvalSource]) -> str:
    """In words: what ± is and how many episodes each number rests on."""
    runs = sorted({len(s.summary["success"]["per_seed"]) for s in sources})
    eps = sorted({int(s.summary["episodes"]) for s in sources})
    per = sorted({int(n) for s in sources
                  for n in s.summary["success"].get("episodes_per_seed", {}).values()})  # fmt: skip
    seeds = sorted({str(s.run_config.get("config", {}).get("seed")) for s in sources
                    if s.run_config.get("config", {}).get("seed") is not None})  # fmt: skip
    span = lambda v: str(v[0]) if len(v) == 1 else f"{v[0]} to {v[-1]}"  # noqa: E731
    trained = (
        f"training seed {seeds[0]} for every cell" if len(seeds) == 1
        else f"training seeds {', '.join(seeds)} between cells" if seeds else "training seed "
        "not recorded"
    )  # fmt: skip
    return (
        f"<p class=note>± is the population standard deviation (ddof = 0) of the success "
        f"rate over the {span(runs)} evaluation seed runs of one trained model (one training "
        f"run a cell, {trained}): the spread between sets of test episodes, not between "
        f"training runs. Each number rests on {span(eps)} episodes ({span(runs)} seed runs "
        f"x {span(per)} episodes).</p>"
    )


def heat_map(sources, names, paper: Sequence[Entry] | None, prefix: str = "cells/") -> str:
    """The grid's cells as a table of success rates; each links to ``prefix + name``."""
    rows = model_order(s.row for s in sources)
    order = variation_order(str(s.label.get("variation")) for s in sources)
    cols_src = sorted(sources, key=lambda s: (s.label.get("num_demos") or 0,
                                              order.index(str(s.label.get("variation")))))  # fmt: skip
    cols = list(dict.fromkeys(_col_key(s) for s in cols_src))
    at = {(s.row, _col_key(s)): (s, n) for s, n in zip(sources, names, strict=True)}
    head = '<th scope="col">Model</th>' + "".join(f'<th scope="col">{esc(c)}</th>' for c in cols)
    body = []
    for r in rows:
        cells = []
        for c in cols:
            if (r, c) not in at:
                cells.append('<td style="background:#eeeeee">–</td>')
                continue
            s, name = at[(r, c)]
            ok = s.summary["success"]
            extra = ""
            if paper is not None:
                hit = [e for e in _paper_cells(paper, s)
                       if e.num_demos == s.label.get("num_demos")]  # fmt: skip
                extra = f"<small>paper {hit[0].mean:.3f}</small>" if hit else ""
            cells.append(
                f'<td style="{heat_style(ok["mean"])}"><a href="{esc(prefix + name)}" '
                f'aria-label="{esc(r)}, {esc(c)}: success {_rate(ok)}; open its page">'
                f"{_rate(ok)}{extra}</a></td>"
            )
        body.append(f'<tr><th scope="row">{esc(r)}</th>{"".join(cells)}</tr>')
    caption = "Success (mean ± std over seed runs) per cell: model x variation (demos); "
    caption += "darker = higher; each cell opens its own page"
    return (
        f'<table class="heat" id="heat-map"><caption>{esc(caption)}</caption>'
        f"<thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
    )


def grid_page(
    sources: Sequence[EvalSource],
    names: Sequence[str],
    tables: dict[str, Table],
    paper: Sequence[Entry] | None = None,
    grid: dict[str, Any] | None = None,
    groups: Sequence[Sequence[EvalSource]] = (),
    compare: str | None = None,
) -> str:
    """The HTML document of several evaluations: heat map, learning curves (``groups``), the
    report's tables, provenance."""
    name = (grid or {}).get("config", {}).get("name")
    tables_html = "".join(table_html(t, f"{t.title} ({key})", f"table-{key}")
                          for key, t in tables.items())  # fmt: skip
    cells = [
        [f'<a href="cells/{esc(n)}">{esc(s.title())}</a>', _rate(s.summary["success"]),
         str(s.summary["episodes"])]
        for s, n in zip(sources, names, strict=True)
    ]  # fmt: skip
    cell_list = simple_table("Every cell", ["Cell", "Success", "Episodes"], cells, "cells")
    extra = {"grid": json.dumps(grid.get("config")) if grid else None}
    heat = heat_map(sources, names, paper) + spread_note(sources) + cell_list
    sections = [
        ("heat", "Heat map", heat),
        ("tables", "Tables", tables_html),
        ("provenance", "Provenance", _provenance(sources[0], extra, cell=False)),
    ]
    if groups:
        sections.insert(1, ("curves", "Learning curves: success against training samples",
                            curves_section(groups, compare)))  # fmt: skip
    body = "".join(section(a, h, inner) for a, h, inner in sections)
    title = f"geopeg benchmark report{f': {name}' if name else ''}"
    return page(title, [(a, h) for a, h, _ in sections], body, f"{len(sources)} evaluations")


def write_html_report(
    results: Sequence[str | Path],
    out: str | Path,
    tables: dict[str, Table] | None = None,
    compare_paper: str | None = None,
) -> Path:
    """Write ``<out>/report.html`` (and ``<out>/cells/*.html`` for several evaluations) from
    the summaries under ``results``; returns the report.html path."""
    out = Path(out)
    sources = load_sources(results)
    if not sources:
        raise GeopegError(
            f"no summary.json under {', '.join(map(str, results))}; the HTML report needs "
            "eval folders (run geopeg eval)"
        )
    paper = load_paper(compare_paper) if compare_paper else None
    groups = curves([*sources, *curve_sources(results)])
    curve_of = {p.summary_path: g for g in groups for p in g}
    out.mkdir(parents=True, exist_ok=True)
    path = out / "report.html"
    if len(sources) == 1:
        html = eval_page(sources[0], out, paper, compare_paper,
                         curve=curve_of.get(sources[0].summary_path))  # fmt: skip
        path.write_text(html, encoding="utf-8")
        return path
    names = page_names(sources)
    cells = out / "cells"
    cells.mkdir(exist_ok=True)
    for s, n in zip(sources, names, strict=True):
        html = eval_page(s, cells, paper, compare_paper, back="../report.html",
                         curve=curve_of.get(s.summary_path))  # fmt: skip
        (cells / n).write_text(html, encoding="utf-8")
    if tables is None:
        from geopeg.report.tables import models_table

        entries = [Entry(s.model, str(s.label.get("variation")), s.label.get("num_demos"),
                         s.summary["success"]["mean"]) for s in sources]  # fmt: skip
        tables = {"full": models_table(entries, title="Success rates (variation (demos))")}
    grid = find_grid_config(results)
    html = grid_page(sources, names, tables, paper, grid, groups, compare_paper)
    path.write_text(html, encoding="utf-8")
    return path
