"""``geopeg benchmark``: run a named grid (collect -> train -> eval per cell) and report.

    geopeg benchmark --grid paper-table1 --out bench/t1 --workers 8
    geopeg benchmark --grid tiny --out /tmp/tiny              # seconds; used by the tests
    geopeg benchmark --grid cpu-turns --out runs/t --publish results/cpu-turns  # to commit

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
from typing import ClassVar

from geopeg.errors import GeopegError
from geopeg.pipeline.cells import cell_dir, cell_stage, collect_stage, is_done
from geopeg.pipeline.grids import GRIDS, GridSpec, make_grid
from geopeg.validate import COUNT, IMAGE_SIZE, NON_NEGATIVE, Limits, check_fields


@dataclasses.dataclass
class BenchmarkConfig:
    """Run a named benchmark grid: every cell collects, trains and evaluates, then a report."""

    grid: str
    """Grid name: a key of geopeg.pipeline.grids.GRIDS (paper-table1, paper-table2, cpu-turns,
    curves-bc-mlp, tiny, ...; a typo lists them all)."""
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
    publish: Path | None = None
    """Copy the done cells' summaries and episode logs, a cells table (wall time, commit,
    machine) and the report to this folder (small, to commit: no data, no weights) and exit
    without running; safe while the grid runs."""

    LIMITS: ClassVar[Limits] = {
        "workers": COUNT, "gpus_per_cell": NON_NEGATIVE, "train_steps": COUNT.or_none(),
        "eval_episodes": COUNT.or_none(), "image_size": IMAGE_SIZE.or_none(),
    }  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self)


def cell_status(spec: GridSpec, out: Path) -> list[tuple[str, str, str, int, bool]]:
    """(policy, encoder, variation, demos, done) for every cell."""
    return [(*c, is_done(cell_dir(out, *c))) for c in spec.cells()]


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
    from geopeg.report.curves import curves_report, paper_curve_path

    out = Path(out)
    _check_same_grid(spec, out / "grid.json")
    save_config(spec, out / "grid.json")
    todo = [c[:4] for c in cell_status(spec, out) if not c[4]]
    print(f"benchmark {spec.name}: {len(spec.cells()) - len(todo)}/{len(spec.cells())} cells "
          f"done, {len(todo)} to run", file=sys.stderr)  # fmt: skip
    t0 = time.perf_counter()
    if workers == 1 and ray_address is None:
        failures = _run_inprocess(spec, out, todo)
    else:
        failures = _run_ray(spec, out, todo, workers, ray_address, gpus_per_cell)
    done = [c for c in cell_status(spec, out) if c[4]]
    print(f"benchmark {spec.name}: {len(done)}/{len(spec.cells())} cells done in "
          f"{time.perf_counter() - t0:.0f}s", file=sys.stderr)  # fmt: skip
    report = None
    if done:
        report = results_report(
            [out / "cells"], out / "report", compare_paper=spec.compare_paper, html=True
        )
        curves_report(out, out / "report", paper_curve_path())  # grids with curve_steps
    if failures:
        lines = "; ".join(f"{'/'.join(map(str, c))}: {err}" for c, err in failures)
        raise GeopegError(f"{len(failures)} cell(s) failed ({lines}); fix and re-run to resume")
    assert report is not None
    return report


def check_cells(spec: GridSpec, out: Path) -> None:
    """Build every cell's collect, train and eval config without running anything, so that a
    bad value (``--image-size 7``, ``--train-steps 0``) fails at once, ``--dry-run`` too."""
    from geopeg.data.collect import CollectConfig, env_config_from
    from geopeg.evaluate import EvalConfig
    from geopeg.pipeline.cells import train_config
    from geopeg.policies import validate_config

    for v, n in spec.datasets():
        env_config_from(CollectConfig(variation=v, num_demos=n, image_size=spec.image_size,
                                      views=tuple(spec.views), physics=spec.physics))  # fmt: skip
    for p, e in {(p, e) for p, e, *_ in spec.cells()}:
        cfg = train_config(spec, p, e, str(out / "demos.hdf5"), out / "run", None)
        validate_config(cfg.model)
    EvalConfig(episodes=spec.eval_episodes, seeds=tuple(spec.eval_seeds), max_steps=spec.max_steps)


# GridSpec fields that may differ when a grid folder is run again: the paper table the
# report sets beside the cells changes no cell. (How the grid runs, --workers and the Ray
# settings, is not in the spec.)
RESUME_FREE = frozenset({"compare_paper"})
# GridSpec fields that benchmark's flags override; the others come from the grid's definition.
_GRID_FLAGS = {"name": "--grid", "train_steps": "--train-steps",
               "eval_episodes": "--eval-episodes", "image_size": "--image-size"}  # fmt: skip


def _check_same_grid(spec: GridSpec, path: Path) -> None:
    """Refuse to mix cells of two different grid settings in one output folder."""
    from geopeg.provenance import config_to_dict, plain
    from geopeg.resume import refuse_differences

    if not path.exists():
        return
    old = json.loads(path.read_text()).get("config", {})
    new = json.loads(json.dumps(config_to_dict(spec)))
    # A field added to GridSpec after the folder was made holds its default there.
    for f in dataclasses.fields(GridSpec):
        if f.name not in old and f.name in new:
            default = f.default_factory() if callable(f.default_factory) else f.default
            old[f.name] = json.loads(json.dumps(plain(default)))
    refuse_differences(
        f"{path.parent} holds grid {old.get('name')!r} with other settings",
        old,
        new,
        free=RESUME_FREE,
        flag=lambda k: _GRID_FLAGS.get(k, f"grid field {k}"),
        fix="give another --out",
    )


def _run_inprocess(spec: GridSpec, out: Path, todo: list) -> list:
    datasets: dict[tuple[str, int], str] = {}
    failures = []
    for p, e, v, n in todo:
        try:
            if (v, n) not in datasets:
                datasets[(v, n)] = collect_stage(spec, out, v, n)
            cell_stage(spec, out, p, e, v, n, datasets[(v, n)])
        except Exception as err:  # one bad cell must not lose the others' results
            print(f"benchmark: cell {p}/{e}/{v}/{n} failed: {err}", file=sys.stderr)
            failures.append(((p, e, v, n), f"{type(err).__name__}: {err}"))
    return failures


def _run_ray(spec, out, todo, workers, ray_address, gpus_per_cell) -> list:
    from geopeg.parallel import ray_pool, run_tasks

    failures = []

    def failed(c: tuple, err: BaseException) -> None:  # the others go on
        print(f"benchmark: cell {'/'.join(map(str, c))} failed: {err}", file=sys.stderr)
        failures.append((c, f"{type(err).__name__}: {err}"))

    with ray_pool(workers, ray_address) as ray:
        collect = ray.remote(num_cpus=1)(collect_stage)
        cell = ray.remote(num_cpus=1, num_gpus=gpus_per_cell)(cell_stage)
        # Submitted in grid order (smallest dataset first; a set would shuffle it): Ray
        # starts ready tasks roughly in submission order, so the cheap cells finish first.
        # A cell's dataset argument is its collect task's ObjectRef: Ray starts the cell when
        # the dataset is ready, and a failed collect fails its cells.
        datasets = dict.fromkeys((v, n) for *_, v, n in todo)
        data_refs = {(v, n): collect.remote(spec, out, v, n, 1) for v, n in datasets}
        run_tasks(ray, todo, lambda _, c: cell.remote(spec, out, *c, data_refs[c[2:]], 1),
                  lambda c, _: None, on_error=failed)  # fmt: skip
    return failures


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
    check_cells(spec, cfg.out)
    if cfg.publish is not None:
        from geopeg.pipeline.publish import publish_grid

        _check_same_grid(spec, cfg.out / "grid.json")
        cells = publish_grid(spec, cfg.out, cfg.publish)
        print(f"benchmark: published {len(cells)}/{len(spec.cells())} done cells to {cfg.publish}/")
        return 0
    if cfg.dry_run:
        for p, e, v, n, done in cell_status(spec, cfg.out):
            print(f"{'done' if done else 'todo'}  {p:<10} {e:<18} {v:<7} {n:>6} demos")
        return 0
    report = run_grid(spec, cfg.out, cfg.workers, cfg.ray_address, cfg.gpus_per_cell)
    print(report.read_text())
    print(f"benchmark: report in {report.parent}/")
    return 0
