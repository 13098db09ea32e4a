"""``geopeg benchmark``: run a named grid (collect -> train -> eval per cell) and report.

    geopeg benchmark --grid paper-table1 --out bench/t1 --workers 8
    geopeg benchmark --grid tiny --out /tmp/tiny              # seconds; used by the tests

Cells whose ``DONE.json`` exists are skipped, so re-running the same command resumes.
With ``--workers N`` (or ``--ray-address``), datasets and cells are Ray tasks of one CPU
each; a cell's task waits on its dataset's task, so training starts as soon as its data is
ready. A failed cell is reported and the others go on; the report covers the done cells.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

from geopeg.errors import GeopegError
from geopeg.pipeline.cells import cell_dir, cell_stage, collect_stage, is_done
from geopeg.pipeline.grids import GRIDS, GridSpec, make_grid


@dataclasses.dataclass
class BenchmarkConfig:
    """Run a named benchmark grid: every cell collects, trains and evaluates, then a report."""

    grid: str
    """Grid name: paper-table1, paper-table2, paper-full, demos-sweep, cpu-table1, tiny."""
    out: Path
    """Output folder (data/, cells/, report/); re-running resumes it."""
    workers: int = 1
    """Cells in parallel (Ray tasks of one CPU each); 1 runs them in-process, one by one."""
    ray_address: str | None = None
    """Connect to an existing Ray cluster instead of starting a local runtime."""
    gpus_per_cell: float = 0.0
    """Ray GPUs reserved by each cell (e.g. 0.25 packs four cells on one GPU)."""
    train_steps: int | None = None
    """Override the grid's training steps."""
    eval_episodes: int | None = None
    """Override the grid's episodes per seed run."""
    image_size: int | None = None
    """Override the grid's image size."""
    dry_run: bool = False
    """Only list the cells and whether each is done."""


def cell_status(spec: GridSpec, out: Path) -> list[tuple[str, str, int, bool]]:
    return [(e, v, n, is_done(cell_dir(out, e, v, n))) for e, v, n in spec.cells()]


def run_grid(
    spec: GridSpec,
    out: Path,
    workers: int = 1,
    ray_address: str | None = None,
    gpus_per_cell: float = 0.0,
) -> Path:
    """Run every unfinished cell, then write the report; returns ``<out>/report/report.md``."""
    from geopeg.provenance import save_config
    from geopeg.report import results_report

    out = Path(out)
    _check_same_grid(spec, out / "grid.json")
    save_config(spec, out / "grid.json")
    todo = [(e, v, n) for e, v, n, done in cell_status(spec, out) if not done]
    print(f"benchmark {spec.name}: {len(spec.cells()) - len(todo)}/{len(spec.cells())} cells "
          f"done, {len(todo)} to run", file=sys.stderr)  # fmt: skip
    t0 = time.perf_counter()
    if workers == 1 and ray_address is None:
        failures = _run_inprocess(spec, out, todo)
    else:
        failures = _run_ray(spec, out, todo, workers, ray_address, gpus_per_cell)
    done = [c for c in cell_status(spec, out) if c[3]]
    print(f"benchmark {spec.name}: {len(done)}/{len(spec.cells())} cells done in "
          f"{time.perf_counter() - t0:.0f}s", file=sys.stderr)  # fmt: skip
    report = None
    if done:
        report = results_report([out / "cells"], out / "report", compare_paper=spec.compare_paper)
    if failures:
        lines = "; ".join(f"{'/'.join(map(str, c))}: {err}" for c, err in failures)
        raise GeopegError(f"{len(failures)} cell(s) failed ({lines}); fix and re-run to resume")
    assert report is not None
    return report


def _check_same_grid(spec: GridSpec, path: Path) -> None:
    """Refuse to mix cells of two different grid settings in one output folder."""
    from geopeg.provenance import config_to_dict

    if not path.exists():
        return
    old = json.loads(path.read_text()).get("config", {})
    new = json.loads(json.dumps(config_to_dict(spec)))
    diff = sorted(k for k in new if old.get(k) != new[k])
    if diff:
        raise GeopegError(
            f"{path.parent} holds grid {old.get('name')!r} with different {', '.join(diff)}; "
            "pass another --out (or the same overrides as before)"
        )


def _run_inprocess(spec: GridSpec, out: Path, todo: list) -> list:
    datasets: dict[tuple[str, int], str] = {}
    failures = []
    for e, v, n in todo:
        try:
            if (v, n) not in datasets:
                datasets[(v, n)] = collect_stage(spec, out, v, n)
            cell_stage(spec, out, e, v, n, datasets[(v, n)])
        except Exception as err:  # one bad cell must not lose the others' results
            print(f"benchmark: cell {e}/{v}/{n} failed: {err}", file=sys.stderr)
            failures.append(((e, v, n), f"{type(err).__name__}: {err}"))
    return failures


def _run_ray(spec, out, todo, workers, ray_address, gpus_per_cell) -> list:
    try:
        import ray
    except ImportError as err:
        raise GeopegError(
            "Ray is not installed; pip install 'geopeg[ray]' or use --workers 1"
        ) from err
    started = not ray.is_initialized()
    if started:
        env = {"env_vars": {"PYTHONHASHSEED": "0"}}  # workers alike from run to run
        if ray_address:
            ray.init(address=ray_address, runtime_env=env)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, runtime_env=env)
    try:
        collect = ray.remote(num_cpus=1)(collect_stage)
        cell = ray.remote(num_cpus=1, num_gpus=gpus_per_cell)(cell_stage)
        data_refs = {
            (v, n): collect.remote(spec, out, v, n, 1) for v, n in {(v, n) for _, v, n in todo}
        }
        refs = {
            cell.remote(spec, out, e, v, n, data_refs[(v, n)], 1): (e, v, n) for e, v, n in todo
        }
        failures = []
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            try:
                ray.get(ready[0])
            except Exception as err:  # a RayTaskError wraps the cell's own exception
                cause = getattr(err, "cause", None) or err
                print(f"benchmark: cell {'/'.join(map(str, refs[ready[0]]))} failed: {cause}",
                      file=sys.stderr)  # fmt: skip
                failures.append((refs[ready[0]], f"{type(cause).__name__}: {cause}"))
        return failures
    finally:
        if started:
            ray.shutdown()


def main(argv: list[str]) -> int:
    import tyro

    cfg = tyro.cli(BenchmarkConfig, args=argv)
    if cfg.grid not in GRIDS:
        raise GeopegError(f"unknown grid {cfg.grid!r}; valid grids: {', '.join(GRIDS)}")
    spec = make_grid(
        cfg.grid,
        train_steps=cfg.train_steps,
        eval_episodes=cfg.eval_episodes,
        image_size=cfg.image_size,
    )
    if cfg.dry_run:
        for e, v, n, done in cell_status(spec, cfg.out):
            print(f"{'done' if done else 'todo'}  {e:<18} {v:<7} {n:>6} demos")
        return 0
    report = run_grid(spec, cfg.out, cfg.workers, cfg.ray_address, cfg.gpus_per_cell)
    print(report.read_text())
    print(f"benchmark: report in {report.parent}/")
    return 0
