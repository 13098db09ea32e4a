"""Collect scripted-expert demonstrations: in-process or on Ray workers, resumable.

Seeds: attempts use seeds ``seed, seed + 1, ...``; the dataset is the first ``num_demos``
*successful* seeds in that order (failures are skipped and counted). This rule does not depend
on how many workers ran or when the job was interrupted, so the same options always give the
same demos. ``--workers 1`` writes straight into ``--out``, demo by demo. With N > 1, N Ray
actors each append to their own shard (``<stem>.shards/shard_<k>.hdf5``) and the driver merges
all shards (plus any earlier ``--out``) in seed order at the end, or on ``--resume``.
``--resume`` continues only a file of the same settings (:mod:`geopeg.data.resume`).
"""

from __future__ import annotations

import dataclasses
import importlib
import shutil
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from geopeg.data.layout import Demo, make_env_args
from geopeg.data.locking import open_dataset
from geopeg.data.merge import collect_outcomes, merge
from geopeg.data.reader import demo_seeds, failed_seeds, scan
from geopeg.data.resume import check_resumable, collect_settings
from geopeg.data.seeds import SeedPlan
from geopeg.data.writer import DemoWriter
from geopeg.envs.config import CUSTOM_RANGES, EnvConfig, check_custom_flags
from geopeg.errors import GeopegError
from geopeg.expert import ExpertConfig, ScriptedExpert, expert_episode
from geopeg.paths import check_output_file
from geopeg.provenance import plain
from geopeg.sim.layout import VIEWS
from geopeg.validate import COUNT, FRACTION, NON_NEGATIVE_INT, SEED, Limit, Limits, check_fields


@dataclasses.dataclass
class CollectConfig:
    """Record scripted-expert demonstrations into an HDF5 dataset (robomimic layout)."""

    variation: str = "ZR"
    """Task variation: XT, ZT, YR, ZR, XTZR, ZTZR, YRZR, XZTYZR, none or custom (--custom-*)."""
    custom_xt: float = 0.0
    """--variation custom: half-range (m, at most 0.03) of the X translation."""
    custom_zt: float = 0.0
    """--variation custom: half-range (m, at most 0.03) of the approach-axis translation."""
    custom_yr_deg: float = 0.0
    """--variation custom: half-range (degrees, at most 45) of the rotation about the jaw axis."""
    custom_zr: bool = False
    """--variation custom: sample quarter turns about the approach axis."""
    num_demos: int = 100
    """Number of successful demonstrations to keep."""
    out: Path = Path("data/demos.hdf5")
    """Output dataset (.hdf5). Its resolved config is saved next to it as <stem>.collect.json."""
    image_size: int = 84
    """Square image size in pixels (the paper used 224)."""
    views: tuple[str, ...] = VIEWS
    """Camera views to record."""
    physics: str = "contact"
    """Physics mode: contact or kinematic."""
    shapes: tuple[str, ...] | None = None
    """Object set: shape names, symmetry orders (1, 2, 4) or all (default: the env's)."""
    clearance: float | None = None
    """Peg/pocket clearance in m (default: the env's, 0.004)."""
    turned45: bool = False
    """Use the harder set of shapes turned 45 degrees."""
    align: str | None = None
    """Expert's alignment rule: paper (each arm undoes its own grasp, the paper's code) or
    relative (only the peg arm turns); default: the env's, paper."""
    workers: int = 1
    """Parallel workers; 1 runs in-process without Ray."""
    seed: int = 0
    """First seed; attempt j uses seed + j."""
    resume: bool = False
    """Continue an interrupted or shorter collection in --out up to --num-demos."""
    overwrite: bool = False
    """Replace an existing --out (and its shards)."""
    ray_address: str | None = None
    """Address of an existing Ray cluster (default: start a local one for this job)."""
    valid_fraction: float = 0.1
    """Fraction of demos in mask/valid (evenly spread)."""
    max_frames: int = 40
    """An attempt not successful within this many recorded frames counts as a failure."""
    max_failures: int | None = None
    """Stop with an error after this many failures in one run (default: max(20, num_demos))."""
    progress: bool = True
    """Show a progress bar (demos/s, ETA)."""
    expert: ExpertConfig = dataclasses.field(default_factory=ExpertConfig)
    """Scripted expert settings."""
    env_entry: str = "geopeg.envs.peg_in_hole:PegInHoleEnv"
    """module:Class of the environment (tests swap in a fake)."""
    env_config_entry: str = "geopeg.envs.config:EnvConfig"
    """module:Class of the environment's config dataclass."""

    LIMITS: ClassVar[Limits] = {
        "num_demos": COUNT, "workers": COUNT, "seed": SEED, "valid_fraction": FRACTION,
        "max_frames": Limit(integer=True, ge=2), "max_failures": NON_NEGATIVE_INT.or_none(),
        # the env's own rules, so that the flag is named before the env config is built
        **{k: EnvConfig.LIMITS[k] for k in ("image_size", "custom_xt", "custom_zt", "custom_yr_deg")},
        "clearance": EnvConfig.LIMITS["clearance"].or_none(),
    }  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self)
        check_custom_flags(self)
        self.out = Path(self.out)


def import_entry(entry: str) -> Any:
    """``"module:attr"`` -> the attribute (one-line error on a typo)."""
    module, _, attr = entry.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise GeopegError(f"cannot import {entry!r} ({err}); expected 'module:attribute'") from None


def env_config_from(cfg: CollectConfig) -> Any:
    """The env config the collect options ask for."""
    kwargs: dict[str, Any] = {
        "variation": cfg.variation,
        "image_size": cfg.image_size,
        "views": tuple(cfg.views),
        "physics": cfg.physics,
    }
    if cfg.shapes is not None:
        kwargs["objects"] = tuple(cfg.shapes)
    if cfg.clearance is not None:
        kwargs["clearance"] = cfg.clearance
    if cfg.turned45:
        kwargs["turned45"] = True
    if cfg.align is not None:
        kwargs["align"] = cfg.align
    if cfg.variation == "custom":
        kwargs.update({k: getattr(cfg, k) for k in CUSTOM_RANGES})
    return import_entry(cfg.env_config_entry)(**kwargs)


def record_episode(
    env: Any, expert: ScriptedExpert, seed: int, max_frames: int = 40
) -> tuple[Demo | None, dict[str, Any]]:
    """Run one expert episode; the Demo if it succeeded within ``max_frames`` frames."""
    frames, rewards, info = expert_episode(env, expert, seed, max_frames)
    success = bool(info["is_success"])
    stats = {
        "seed": int(seed),
        "success": success,
        "frames": len(frames),
        "trans_err": float(info["trans_err"]),
        "rot_err": float(info["rot_err"]),
    }
    if not success:
        return None, stats
    attrs = {
        "shape": str(info["shape"]),
        "symmetry_order": int(info["symmetry_order"]),
        "peg_arm": str(info["peg_arm"]),
        "grasp": plain(info["grasp"]),
        "final_trans_err": stats["trans_err"],
        "final_rot_err": stats["rot_err"],
        "insertion_depth": float(info.get("insertion_depth", 0.0)),
    }
    stacked = {k: np.stack([fr[k] for fr in frames]) for k in frames[0]}
    return Demo(int(seed), stacked, np.array(rewards + rewards[-1:], np.float32), attrs), stats


class ShardWorker:
    """One collector: an env, the expert and a shard file (a Ray actor, or in-process)."""

    def __init__(self, cfg: CollectConfig, shard: str, env_args: dict[str, Any]) -> None:
        env_cls, cfg_cls = import_entry(cfg.env_entry), import_entry(cfg.env_config_entry)
        self.env = env_cls(config=cfg_cls.from_dict(env_args["env_kwargs"]))
        if hasattr(self.env, "preload"):  # shape loads at start-up, not inside the demos
            self.env.preload()
        self.expert = ScriptedExpert(cfg.expert)
        self.max_frames = cfg.max_frames
        self.writer = DemoWriter(
            shard, env_args, resume=True, valid_fraction=cfg.valid_fraction,
            settings=collect_settings(cfg),
        )  # fmt: skip

    def run(self, seed: int) -> dict[str, Any]:
        demo, stats = record_episode(self.env, self.expert, seed, self.max_frames)
        if demo is None:
            self.writer.record_failure(seed)
        else:
            self.writer.append(demo)
        return stats

    def close(self) -> None:
        self.writer.close()
        self.env.close()


def shard_dir(out: Path) -> Path:
    """Where the workers' shards go: ``data/zr_100.hdf5`` -> ``data/zr_100.shards/``."""
    return out.with_name(out.stem + ".shards")


def _progress(cfg: CollectConfig, initial: int) -> Any:
    from tqdm.auto import tqdm

    return tqdm(
        total=cfg.num_demos,
        initial=min(initial, cfg.num_demos),
        unit="demo",
        desc=f"collect {cfg.variation}",
        disable=not cfg.progress,
        smoothing=0.1,
    )


def collect_dataset(cfg: CollectConfig) -> dict[str, Any]:
    """Run a collection job; returns a summary: ``new_demos`` and ``failures`` (how many this
    run added to the file), ``demos`` (in the file now), ``seconds``, ``demos_per_s`` ..."""
    out, shards = cfg.out, shard_dir(cfg.out)
    env_cfg = env_config_from(cfg)  # bad options fail before any I/O
    shapes = env_cfg.shape_names() if hasattr(env_cfg, "shape_names") else None
    env_args = make_env_args(env_cfg.to_dict(), shapes)
    settings = collect_settings(cfg)
    if out.is_dir():
        raise GeopegError(
            f"--out {out} is a folder; give a .hdf5 file path (e.g. {out}/demos.hdf5)"
        )
    check_output_file(out, "--out")  # its folder creatable and writable (shards go there too)
    if cfg.overwrite:
        out.unlink(missing_ok=True)
        shutil.rmtree(shards, ignore_errors=True)
    elif not cfg.resume and (out.exists() or shards.exists()):
        raise GeopegError(
            f"{out} already exists; pass --resume to continue it or --overwrite to replace it"
        )
    shard_files = sorted(shards.glob("shard_*.hdf5")) if shards.exists() else []
    check_resumable(out, [out, *shard_files], env_args, settings)  # before anything is written
    if cfg.workers == 1 and shard_files:  # an interrupted parallel job: consolidate first
        merge([out, *shard_files], out, env_args, None, cfg.valid_fraction, settings)
        shutil.rmtree(shards)
        shard_files = []
    found, failures = collect_outcomes([out, *shard_files], env_args)
    from geopeg.provenance import save_config

    save_config(cfg, out.with_name(out.stem + ".collect.json"), env_args=env_args)
    plan = SeedPlan(cfg.seed, cfg.num_demos, set(found), failures)
    start_failures, t0 = len(failures), time.perf_counter()
    limit = cfg.max_failures if cfg.max_failures is not None else max(20, cfg.num_demos)
    bar = _progress(cfg, len(found))
    try:
        run = _run_inprocess if cfg.workers == 1 else _run_ray
        startup = run(cfg, env_args, plan, bar, start_failures + limit)
    finally:
        bar.close()
    recorded = len(plan.successes) - len(found)  # may exceed what is kept (see below)
    t_merge = time.perf_counter()
    if cfg.workers > 1 or _needs_merge(out, cfg.num_demos):
        sources = [out, *sorted(shards.glob("shard_*.hdf5"))] if shards.exists() else [out]
        merge(sources, out, env_args, cfg.num_demos, cfg.valid_fraction, settings)
        shutil.rmtree(shards, ignore_errors=True)
    t1 = time.perf_counter()
    # Count what the file gained, not what ran: the merge keeps only the first num_demos
    # successes, so demos still in flight when the target was reached are dropped.
    with open_dataset(out) as f:
        kept = demo_seeds(f, scan(f)[0])
        kept_failures = set(failed_seeds(f))
    n_new = len(set(kept) - set(found))
    steady = t_merge - t0 - startup  # excluding env/Ray start-up and the final merge
    return {
        "out": str(out),
        "new_demos": n_new,
        "demos": len(kept),
        "failures": len(kept_failures - failures),
        "recorded_demos": recorded,
        "seconds": t1 - t0,
        "demos_per_s": n_new / (t1 - t0) if t1 > t0 else 0.0,
        "startup_s": startup,
        "merge_s": t1 - t_merge,
        "steady_demos_per_s": recorded / steady if steady > 0 else 0.0,
    }


def _needs_merge(out: Path, num_demos: int) -> bool:
    """Whether ``out`` holds more than the first ``num_demos`` successes or is out of order
    (possible after resuming a parallel job; a plain sequential run never needs it)."""
    with open_dataset(out) as f:
        names, _ = scan(f)
        seeds = demo_seeds(f, names)
        fails = failed_seeds(f)
    return (
        seeds != sorted(seeds)
        or len(seeds) > num_demos
        or (bool(seeds) and len(seeds) == num_demos and any(s > seeds[-1] for s in fails))
    )


def _check_failures(plan: SeedPlan, limit: int) -> None:
    if len(plan.failures) > limit:
        raise GeopegError(
            f"the expert failed {len(plan.failures)} attempts (limit {limit}); "
            "completed demos are kept; check the env (see --max-failures)"
        )


def _run_inprocess(
    cfg: CollectConfig, env_args: dict[str, Any], plan: SeedPlan, bar: Any, limit: int
) -> float:
    """Collect in this process straight into ``cfg.out``; returns the start-up seconds."""
    t0 = time.perf_counter()
    worker = ShardWorker(cfg, str(cfg.out), env_args)
    startup = time.perf_counter() - t0
    try:
        while (seed := plan.next_seed()) is not None:
            stats = worker.run(seed)
            plan.record(seed, stats["success"])
            bar.update(int(stats["success"]))
            bar.set_postfix(failures=len(plan.failures), refresh=False)
            _check_failures(plan, limit)
    finally:
        worker.close()
    return startup


# Two demos queued per actor: it starts the next one the moment it finishes one, instead of
# idling for the round trip through the driver (which, on a machine with one core per worker,
# waits for a time slice of its own).
IN_FLIGHT_PER_WORKER = 2
DRAIN_S = 120  # on an error, in-flight demos get this long to finish: no shard left mid-write


def _run_ray(
    cfg: CollectConfig, env_args: dict[str, Any], plan: SeedPlan, bar: Any, limit: int
) -> float:
    """Collect on Ray actors, one shard each; returns the start-up seconds (Ray + envs)."""
    from geopeg.parallel import ActorPool, ray_pool

    t0 = time.perf_counter()
    shards = shard_dir(cfg.out)
    shards.mkdir(parents=True, exist_ok=True)
    args = [(cfg, str(shards / f"shard_{k}.hdf5"), env_args) for k in range(cfg.workers)]

    def on_result(seed: int, stats: dict[str, Any]) -> None:
        plan.record(seed, stats["success"])
        bar.update(int(stats["success"]))
        bar.set_postfix(failures=len(plan.failures), refresh=False)
        _check_failures(plan, limit)

    with ray_pool(cfg.workers, cfg.ray_address) as ray, ActorPool(ray, ShardWorker, args) as pool:
        pool.ready()
        startup = time.perf_counter() - t0
        pool.run(plan.next_seed, lambda actor, seed: actor.run.remote(seed), on_result,
                 per_actor=IN_FLIGHT_PER_WORKER, drain_s=DRAIN_S)  # fmt: skip
    return startup
