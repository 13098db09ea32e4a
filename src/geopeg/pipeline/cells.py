"""The stages of one benchmark cell, each skipped when its done marker exists.

Layout under the grid's ``--out``::

    grid.json                                resolved grid + provenance
    data/<variation>-<demos>/demos.hdf5      one dataset per (variation, demos), shared
    data/<variation>-<demos>/DONE.json       collection finished
    cells/<policy>__<encoder>__<variation>__<demos>/run/       geopeg.train run folder
    cells/<policy>__<encoder>__<variation>__<demos>/eval/      geopeg.evaluate output
    cells/<policy>__<encoder>__<variation>__<demos>/DONE.json  train + eval finished
    curves/<policy>__<encoder>__<variation>__<demos>/step_<N>/ eval of the run's snapshot
                                             after N steps (grids with curve_steps)
    report/                                  geopeg.report over cells/

A marker is written only after its stage returned, so an interrupted grid re-runs only
unfinished stages (collection and evaluation also resume inside a stage).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from geopeg.errors import GeopegError
from geopeg.pipeline.grids import GridSpec
from geopeg.provenance import plain

DONE = "DONE.json"


def data_dir(out: Path, variation: str, demos: int) -> Path:
    return Path(out) / "data" / f"{variation}-{demos}"


def cell_dir(out: Path, policy: str, encoder: str, variation: str, demos: int) -> Path:
    return Path(out) / "cells" / f"{policy}__{encoder}__{variation}__{demos}"


def is_done(folder: Path) -> bool:
    """``folder`` holds its stage's DONE.json marker."""
    return (Path(folder) / DONE).exists()


def _mark_done(marker: Path, payload: dict[str, Any]) -> None:
    tmp = marker.with_name(marker.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2) + "\n")
    tmp.replace(marker)  # atomic: a marker is never half written


def _log(msg: str) -> None:
    print(f"benchmark: {msg}", file=sys.stderr, flush=True)


def _limit_threads(threads: int | None) -> None:
    if threads:
        import torch

        torch.set_num_threads(threads)


def run_collect(cfg: Any, marker: Path, threads: int | None = None) -> str:
    """Collect ``cfg.out`` (a ``CollectConfig``) unless ``marker`` exists, continuing a
    collection cut short (collect's own ``--resume`` check refuses other settings); writes
    the marker; returns the HDF5 path. The grid's datasets and the quickstart's go here."""
    from geopeg.data.collect import collect_dataset

    path = Path(cfg.out)
    if marker.exists():
        return str(path)
    _limit_threads(threads)
    path.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    result = collect_dataset(dataclasses.replace(cfg, resume=True))
    _mark_done(marker, {"dataset": str(path), "seconds": time.perf_counter() - t0, **plain(result)})
    return str(path)


def collect_stage(
    spec: GridSpec, out: Path, variation: str, demos: int, threads: int | None = None
) -> str:
    """Collect the (variation, demos) dataset unless done; returns the HDF5 path."""
    from geopeg.data.collect import CollectConfig

    folder = data_dir(out, variation, demos)
    path = folder / "demos.hdf5"
    if not is_done(folder):
        _log(f"collect {variation} x {demos} demos -> {path}")
    cfg = CollectConfig(
        variation=variation,
        num_demos=demos,
        out=path,
        image_size=spec.image_size,
        views=tuple(spec.views),
        physics=spec.physics,
        align=spec.align,
        workers=1,
        progress=False,
    )
    return run_collect(cfg, folder / DONE, threads)


def train_config(
    spec: GridSpec, policy: str, encoder: str, dataset: str, run: Path, threads: int | None
):
    """The geopeg.train config of one cell: the policy's preset with the cell's fields."""
    from geopeg.policies import with_policy
    from geopeg.train.config import preset

    cfg = preset(spec.policy_presets.get(policy, spec.train_preset))
    model = with_policy(cfg.model, policy)
    names = {f.name for f in dataclasses.fields(model)}
    bad = sorted(set(spec.model_overrides) - names)
    if bad:
        raise GeopegError(f"model_overrides {bad} are not {policy} config fields; valid: "
                          f"{sorted(names)}")  # fmt: skip
    model = dataclasses.replace(
        model,
        encoder=encoder,
        image_size=spec.image_size,
        views=tuple(spec.views),
        **spec.model_overrides,
    )
    fields = {f.name for f in dataclasses.fields(cfg)}
    bad = sorted(set(spec.train_overrides) - fields)
    if bad:
        raise GeopegError(
            f"train_overrides {bad} are not TrainConfig fields; valid: {sorted(fields)}"
        )
    extra = dict(spec.train_overrides)
    steps = cfg.steps if spec.train_steps is None else spec.train_steps
    # A grid's own step count keeps the preset's warm-up *fraction* of the run.
    warmup = cfg.warmup_steps * steps // cfg.steps
    cfg = dataclasses.replace(
        cfg,
        warmup_steps=warmup,
        data=Path(dataset),
        out=run,
        model=model,
        steps=steps,
        batch_size=cfg.batch_size if spec.batch_size is None else spec.batch_size,
        progress=False,
        snapshot_steps=tuple(s for s in spec.curve_steps if s < steps),
        **({"threads": threads} if threads else {}),
        **extra,
    )
    return cfg


def curve_dir(out: Path, policy: str, encoder: str, variation: str, demos: int) -> Path:
    return Path(out) / "curves" / cell_dir(out, policy, encoder, variation, demos).name


def _eval_config(spec: GridSpec, run: Path, encoder: str, variation: str, demos: int, **kw):
    from geopeg.evaluate import EvalConfig

    return EvalConfig(run=run, variation=variation, episodes=spec.eval_episodes,
                      seeds=tuple(spec.eval_seeds), workers=1, max_steps=spec.max_steps,
                      model_name=encoder, num_demos=demos, **kw)  # fmt: skip


def curve_stage(
    spec: GridSpec, out: Path, cell: tuple[str, str, str, int], run: Path
) -> list[dict[str, Any]]:
    """Evaluate the run's snapshots (``spec.curve_steps``) into ``curves/<cell>/step_<N>``;
    returns one point a snapshot (evaluations resume episode by episode)."""
    from geopeg.evaluate import run_eval

    points = []
    for step in sorted(s for s in spec.curve_steps if (run / "checkpoints" / f"step_{s}").is_dir()):
        folder = curve_dir(out, *cell) / f"step_{step}"
        _log(f"eval {'/'.join(map(str, cell))} after {step} steps")
        # A curve point needs no video gallery: the cell's own (last-step) eval has one.
        ev = _eval_config(spec, run, cell[1], cell[2], cell[3], checkpoint=f"step_{step}",
                          out=folder, videos="none")  # fmt: skip
        summary = run_eval(ev)
        label = summary["label"]
        points.append({"step": step, "samples": label.get("train_samples"),
                       "success_mean": summary["success"]["mean"],
                       "success_std": summary["success"]["std"],
                       "summary": str(folder / "summary.json")})  # fmt: skip
    return points


def _train_seconds(run: Path, stretch: float) -> float:
    """The run's training wall time summed over all its stretches, as its last checkpoint
    keeps it; ``stretch`` (this call's) for runs written before checkpoints kept it."""
    marker = run / "checkpoints" / "last" / "trainer.json"
    saved = json.loads(marker.read_text()).get("train_seconds") if marker.exists() else None
    return float(saved) if saved is not None else stretch


def run_cell(
    folder: Path,
    train_cfg: Any,
    eval_cfg: Any,
    marker: dict[str, Any],
    curves: Callable[[Path], list[dict[str, Any]]] | None = None,
    threads: int | None = None,
    log: Callable[[str], None] = _log,
) -> dict[str, Any]:
    """Train ``train_cfg`` (resuming a run cut short; its own ``--resume`` check refuses
    other settings), evaluate it with ``eval_cfg`` (episodes already there are kept) and
    write ``folder/DONE.json`` (``marker`` with the scores and times), unless it exists;
    returns it. ``folder/TRAINED`` marks the training done. The grid's cells and the
    quickstart go here; ``curves`` evaluates a run's snapshots first (grids' learning curves)."""
    from geopeg.evaluate import run_eval
    from geopeg.train import train
    from geopeg.train.state import has_state

    if is_done(folder):
        return json.loads((folder / DONE).read_text())
    _limit_threads(threads)
    folder.mkdir(parents=True, exist_ok=True)
    run = Path(train_cfg.out)
    t0 = time.perf_counter()
    trained = (folder / "TRAINED").exists()
    if not (trained and (run / "checkpoints" / eval_cfg.checkpoint / "config.json").exists()):
        if has_state(run):
            train_cfg = dataclasses.replace(train_cfg, resume=True)
        elif run.exists():
            shutil.rmtree(run)  # started but never checkpointed: start clean
        log(f"train ({train_cfg.steps} steps) -> {run}")
        run = Path(train(train_cfg) or run)
        (folder / "TRAINED").write_text(str(run) + "\n")
    t_train = _train_seconds(run, time.perf_counter() - t0)
    curve = curves(run) if curves is not None else []
    log(f"eval {eval_cfg.episodes} x {len(eval_cfg.seeds)} episodes -> {eval_cfg.out}")
    summary = run_eval(eval_cfg)
    marker = {
        **marker,
        "success_mean": summary["success"]["mean"],
        "success_std": summary["success"]["std"],
        "summary": str(Path(eval_cfg.out) / "summary.json"),
        "train_seconds": round(t_train, 1),
        "eval_seconds": summary.get("eval_seconds"),
        **({"curve": curve} if curve else {}),
    }
    _mark_done(folder / DONE, marker)
    return marker


def cell_stage(
    spec: GridSpec, out: Path, policy: str, encoder: str, variation: str, demos: int,
    dataset: str, threads: int | None = None,
) -> dict[str, Any]:  # fmt: skip
    """Train (resuming a run cut short) and evaluate one cell unless done; returns its marker."""
    cell = (policy, encoder, variation, demos)
    folder = cell_dir(out, *cell)
    run = folder / "run"
    train_cfg = train_config(spec, policy, encoder, dataset, run, threads)
    eval_cfg = _eval_config(
        spec, run, encoder, variation, demos, checkpoint=spec.checkpoint, out=folder / "eval"
    )
    name = f"{policy} {encoder} on {variation} x {demos}"
    marker = run_cell(
        folder, train_cfg, eval_cfg,
        {"policy": policy, "encoder": encoder, "variation": variation, "num_demos": demos},
        curves=lambda r: curve_stage(spec, out, cell, r),
        threads=threads,
        log=lambda msg: _log(f"{name}: {msg}"),
    )  # fmt: skip
    _log(f"done {name}: success {marker['success_mean']:.3f}")
    return marker
