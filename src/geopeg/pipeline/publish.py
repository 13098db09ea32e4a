"""Publish a grid's finished cells as a small folder to commit: no data, no weights.

    geopeg benchmark --grid cpu-turns --out runs/cpu-turns --publish results/cpu-turns

Copies, for every cell whose ``DONE.json`` exists, the files a reader needs to check a
number (``DONE.json``, the eval's ``summary.json`` / ``episodes.jsonl`` /
``eval_config.json``, the training run's ``config.json`` / ``env_args.json`` /
``metrics.jsonl``), the grid's resolved ``grid.json``, and writes:

    cells.md / cells.csv   one row a cell: success, steps x batch, train and eval wall time
                           (a resumed run: its last stretch), training samples/s, precision,
                           threads, the CPU it trained on, the commit the run started at
    machine.json           the machine(s) the cells trained on (CPU model and flags, torch)
    report/                geopeg.report over the published cells (tables, plots, and
                           report.html with a page per cell; videos stay behind)
    ../index.html          the page over every published grid beside this one
                           (geopeg.report.html_index), refreshed

It reads the grid folder only, so it can run while the grid is still running: a cell
appears once it is done. Publishing again replaces the cells and tables it wrote before.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
import statistics
from pathlib import Path
from typing import Any

from geopeg.errors import GeopegError
from geopeg.pipeline.cells import DONE, cell_dir, curve_dir, is_done
from geopeg.pipeline.grids import GridSpec

CELL_FILES = (
    DONE,
    "eval/summary.json",
    "eval/episodes.jsonl",
    "eval/eval_config.json",
    "run/config.json",
    "run/env_args.json",
    "run/metrics.jsonl",
)
CURVE_FILES = ("summary.json", "episodes.jsonl", "eval_config.json")
COLUMNS = ("cell", "success", "steps x batch", "train min", "eval min", "train samples/s",
           "amp", "threads", "cpu", "commit")  # fmt: skip


def _json(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text()) if path.exists() else {}


def _short_commit(commit: str) -> str:
    """12 hex digits, keeping a ``+dirty`` mark (uncommitted changes in the tree)."""
    sha, _, mark = commit.partition("+")
    return sha[:12] + (f"+{mark}" if mark else "")


def cell_row(folder: Path) -> dict[str, Any]:
    """One row of ``cells.md`` from a (grid or published) cell folder."""
    done = _json(folder / DONE)
    run = _json(folder / "run" / "config.json")
    cfg, runtime = run.get("config", {}), run.get("runtime", {})
    metrics = folder / "run" / "metrics.jsonl"
    rows = [json.loads(x) for x in metrics.read_text().splitlines()] if metrics.exists() else []
    sps = [r["samples_per_s"] for r in rows if "samples_per_s" in r]
    eval_s = done.get("eval_seconds")
    return {
        "cell": folder.name,
        "success": f"{done['success_mean']:.3f} ± {done['success_std']:.3f}",
        "steps x batch": f"{cfg.get('steps')} x {cfg.get('batch_size')}",
        "train min": f"{done['train_seconds'] / 60:.1f}",
        "eval min": "" if eval_s is None else f"{eval_s / 60:.1f}",
        "train samples/s": f"{statistics.median(sps):.0f}" if sps else "",
        "amp": runtime.get("amp", ""),
        "threads": cfg.get("threads", ""),
        # Per cell: a grid resumed on another machine holds cells timed on different CPUs.
        "cpu": (runtime.get("machine") or {}).get("model", ""),
        # The commit the run started at. Train time sums a resumed run's stretches, except for
        # runs checkpointed before trainer.json kept it: those show their last stretch.
        "commit": _short_commit(str(run.get("provenance", {}).get("git_commit", ""))),
    }


def cells_table(rows: list[dict[str, Any]]) -> tuple[str, str]:
    """(Markdown, CSV) of the cell rows."""
    md = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    md += ["| " + " | ".join(str(r[c]) for c in COLUMNS) + " |" for r in rows]
    buf = io.StringIO()
    w = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return "\n".join(md) + "\n", buf.getvalue()


def publish_grid(spec: GridSpec, out: Path, dest: Path) -> list[Path]:
    """Copy the done cells of grid ``spec`` at ``out`` to ``dest`` and write its tables;
    returns the published cell folders (grid order)."""
    from geopeg.report import results_report
    from geopeg.report.curves import curves_report, paper_curve_path

    out, dest = Path(out), Path(dest)
    if not (out / "grid.json").exists():
        raise GeopegError(f"{out} holds no grid (no grid.json); run geopeg benchmark first")
    if dest.resolve() == out.resolve():
        raise GeopegError("--publish must name another folder than --out")
    done = [c for c in spec.cells() if is_done(cell_dir(out, *c))]
    shutil.rmtree(dest / "cells", ignore_errors=True)  # a cell re-run since is copied anew
    shutil.rmtree(dest / "curves", ignore_errors=True)
    published = []
    for cell in done:
        src = cell_dir(out, *cell)
        files = [(src / name, dest / "cells" / src.name / name) for name in CELL_FILES]
        for step in (curve_dir(out, *cell)).glob("step_*"):  # a learning curve's points
            files += [(step / n, dest / "curves" / src.name / step.name / n) for n in CURVE_FILES]
        for source, target in files:
            if source.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, target)
        published.append(dest / "cells" / src.name)
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy2(out / "grid.json", dest / "grid.json")
    md, text = cells_table([cell_row(c) for c in published])
    (dest / "cells.md").write_text(md)
    (dest / "cells.csv").write_text(text)
    machines = {
        json.dumps(
            _json(c / "run" / "config.json").get("runtime", {}).get("machine"), sort_keys=True
        )  # fmt: skip
        for c in published
    }
    (dest / "machine.json").write_text(
        json.dumps([json.loads(m) for m in sorted(machines)], indent=2) + "\n"
    )
    shutil.rmtree(dest / "report", ignore_errors=True)
    if published:
        results_report([dest / "cells"], dest / "report", compare_paper=spec.compare_paper,
                       html=True)  # fmt: skip
        curves_report(dest, dest / "report", paper_curve_path())
        from geopeg.report.html_index import write_index

        write_index(dest.parent, refresh=False)  # the other grids' pages stay as they are
        if (dest.parent.parent / "index.html").is_file():  # a study folder: its parent's too
            write_index(dest.parent.parent, refresh=False)
    return published
