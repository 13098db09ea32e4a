"""``results/index.html``: one page over every published grid (``geopeg report --index DIR``).

A *published grid* is a folder of DIR with the layout ``geopeg benchmark --publish`` writes:
``grid.json`` and ``cells/<cell>/eval/summary.json`` (with ``episodes.jsonl``,
``eval_config.json`` and the run's ``config.json`` / ``metrics.jsonl`` beside them), plus
``machine.json`` and a ``README.md`` whose first heading is the grid's title. Any such
folder is listed, whoever made it and whenever: its title, the dates its cells were
evaluated, the machines they trained on, the commits, the heat map of its cells (each a
link to the cell's page) and a link to its own ``report/report.html``.

``write_index(root)`` first (re)writes each grid's HTML pages from what the folder holds
(its tables as ``geopeg report`` makes them; the Markdown, CSV, LaTeX and PNG files are left
as they are), so every link of the index resolves; ``refresh=False`` (``--publish``, which
has just written its own grid's pages) writes only the pages that are missing.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from geopeg.errors import GeopegError
from geopeg.report.entries import find_summaries, load_paper
from geopeg.report.html import heat_map, spread_note, write_html_report
from geopeg.report.html_parts import esc, page, section, simple_table
from geopeg.report.html_sources import EvalSource, load_sources, page_names, slug


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None


def published_grids(root: str | Path) -> list[Path]:
    """The folders of ``root`` with the published layout, by name: its children, and the
    children of a study folder among them that holds several grids (``learning-curves/``)."""
    root = Path(root)

    def is_grid(d: Path) -> bool:
        return (
            (d / "grid.json").is_file()
            and (d / "cells").is_dir()
            and bool(find_summaries([d / "cells"]))
        )

    found = []
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        found += (
            [d] if is_grid(d) else [g for g in sorted(d.iterdir()) if g.is_dir() and is_grid(g)]
        )
    return found


def grid_title(folder: Path) -> str:
    """The README's first heading, else the grid's name, else the folder's."""
    readme = folder / "README.md"
    if readme.is_file():
        for line in readme.read_text(encoding="utf-8").splitlines():
            if line.startswith("# "):
                return line[2:].strip()
    cfg = (_json(folder / "grid.json") or {}).get("config", {})
    return str(cfg.get("name") or folder.name)


def grid_size(cfg: dict[str, Any]) -> int | None:
    """Cells of a grid config: policies x encoders x (variation, demos) pairs."""
    try:
        pairs = sum(len(cfg.get("variation_demos", {}).get(v, cfg["num_demos"]))
                    for v in cfg["variations"])  # fmt: skip
        return len(cfg.get("policies") or ["bc-mlp"]) * len(cfg["encoders"]) * pairs
    except (KeyError, TypeError):
        return None


def _facts(folder: Path, sources: list[EvalSource]) -> list[tuple[str, str]]:
    grid = _json(folder / "grid.json") or {}
    cfg, prov = grid.get("config", {}), grid.get("provenance", {})
    days = sorted({str(s.eval_config.get("provenance", {}).get("created_utc", ""))[:10]
                   for s in sources} - {""})  # fmt: skip
    machines = _json(folder / "machine.json") or []
    cpus = "; ".join(dict.fromkeys(
        f"{m.get('model')} ({m.get('cores')} cores, AMX {'yes' if m.get('amx') else 'no'}, "
        f"GPU {m.get('gpu') or 'none'})" for m in machines if isinstance(m, dict)
    ))  # fmt: skip
    commits = sorted({str(s.run_config.get("provenance", {}).get("git_commit", ""))[:12]
                      for s in sources} - {""})  # fmt: skip
    size = grid_size(cfg)
    return [
        ("grid", f"{cfg.get('name', folder.name)}: {cfg.get('physics', '?')} physics, "
                 f"{cfg.get('image_size', '?')} px"),
        ("cells", f"{len(sources)} published" + (f" of {size}" if size else "")),
        ("evaluated", " to ".join(dict.fromkeys([days[0], days[-1]])) if days else "unknown"),
        ("machine", cpus or "unknown (no machine.json)"),
        ("commit", f"grid started at {str(prov.get('git_commit', '?'))[:12]}; cells' runs at "
                   + (", ".join(commits) or "unknown")),
    ]  # fmt: skip


def _grid_section(root: Path, folder: Path) -> tuple[str, list[str]]:
    """The grid's section of the index, and its row of the overview table."""
    sources = load_sources([folder / "cells"])
    cfg = (_json(folder / "grid.json") or {}).get("config", {})
    compare = cfg.get("compare_paper")
    paper = load_paper(compare) if compare else None
    rel = folder.relative_to(root).as_posix()
    facts = "".join(f"<dt>{esc(k)}</dt><dd>{esc(v)}</dd>" for k, v in _facts(folder, sources))
    links = f'<p><a href="{esc(rel)}/report/report.html">Open its page</a>'
    if (folder / "README.md").is_file():
        links += f' · <a href="{esc(rel)}/README.md">its README</a>'
    if len(sources) > 1:
        heat = heat_map(sources, page_names(sources), paper, prefix=f"{rel}/report/cells/")
    else:  # one evaluation: its page is the report itself (write_html_report)
        heat = heat_map(sources, ["report.html"], paper, prefix=f"{rel}/report/")
    heat = heat.replace('id="heat-map"', f'id="heat-{esc(slug(rel))}"')
    title = grid_title(folder)
    inner = f'<dl class="prov">{facts}</dl>{links}</p>{heat}{spread_note(sources)}'
    row = [f'<a href="#{esc(slug(rel))}">{esc(rel)}</a>', esc(title), str(len(sources)),
           dict(_facts(folder, sources))["evaluated"]]  # fmt: skip
    return section(slug(rel), title, inner), row


def index_page(root: Path, grids: list[Path]) -> str:
    parts, rows = [], []
    for g in grids:
        html, row = _grid_section(root, g)
        parts.append(html)
        rows.append(row)
    overview = simple_table("Every published grid", ["Folder", "Title", "Cells", "Evaluated"],
                            rows, "grids")  # fmt: skip
    intro = (
        "<p>Every benchmark grid published in this folder (<code>geopeg benchmark --publish"
        "</code>): each cell's summary and episode log are committed, its videos and weights "
        "are not. Each heat-map cell opens that cell's page; each grid's page has its tables "
        "and plots.</p>"
    )
    nav = [("overview", "Overview")] + [(slug(g.relative_to(root).as_posix()), grid_title(g))
                                       for g in grids]  # fmt: skip
    body = section("overview", "Overview", intro + overview) + "".join(parts)
    return page("geopeg published results", nav, body, f"{len(grids)} grids")


def write_index(root: str | Path, refresh: bool = True) -> Path:
    """Write ``<root>/index.html``, after each grid's own pages (``refresh=False``: only
    those that are missing)."""
    root = Path(root)
    if not root.is_dir():
        raise GeopegError(f"--index {root} is not a folder; pass the results folder")
    grids = published_grids(root)
    if not grids:
        raise GeopegError(f"no published grid under {root} (a folder with grid.json and "
                          "cells/*/eval/summary.json); publish one with geopeg benchmark "
                          "--publish")  # fmt: skip
    from geopeg.report.results import results_tables

    for g in grids:
        if refresh or not (g / "report" / "report.html").is_file():
            compare = ((_json(g / "grid.json") or {}).get("config", {})).get("compare_paper")
            tables = results_tables([g / "cells"], compare)
            write_html_report([g / "cells"], g / "report", tables, compare)
    path = root / "index.html"
    path.write_text(index_page(root, grids), encoding="utf-8")
    return path
