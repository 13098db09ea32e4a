"""``run_eval(EvalConfig)``: score a trained run folder in the environment it was trained for
(``geopeg eval`` parses the config and prints the summary: ``geopeg.evaluate.cli``).

Writes, under ``--out`` (default ``<run>/eval/<variation>-<checkpoint>``):
``episodes.jsonl`` (one line per episode, appended as they finish; a re-run skips the
episodes already there), ``summary.json`` (``geopeg.evaluate.summarize``),
``eval_config.json`` (resolved config + provenance) and ``videos/``: by default every
failure (up to ``--video-cap``) and two successes, replayed with rendering on once the
episodes are in (``geopeg.evaluate.replay``).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import re
import shutil
import sys
import time
from pathlib import Path
from typing import Any, ClassVar, Literal

from geopeg.errors import GeopegError
from geopeg.evaluate import replay
from geopeg.evaluate.results import (
    MAX_EPISODES_PER_SEED,
    append_jsonl,
    read_jsonl,
    summarize,
    write_jsonl,
)
from geopeg.evaluate.resume import check_resumable
from geopeg.evaluate.rollout import VideoMode, evaluate_policy, live_videos
from geopeg.evaluate.run_folder import (
    check_image_size,
    checkpoint_budget,
    resolve_env_config,
    run_label,
)
from geopeg.paths import check_output_dir
from geopeg.validate import COUNT, NON_NEGATIVE_INT, SEED, Limit, Limits, check_fields


@dataclasses.dataclass
class EvalConfig:
    """Evaluate a trained policy (paper protocol: 3 seed runs x 40 episodes, <= 60 steps)."""

    run: Path | None = None
    """Run folder written by ``geopeg train`` (has env_args.json and checkpoints/)."""
    variation: str | None = None
    """Task variation to evaluate on (XT, ZT, YR, ZR, XTZR, ...); default: the run's own."""
    episodes: int = 40
    """Episodes per seed run."""
    seeds: tuple[int, ...] = (0, 100, 200)
    """Seed runs; episode i of seed run s resets the env with 10_000_000 + 1000*s + i."""
    workers: int = 1
    """Parallel rollout workers; >1 starts a local Ray runtime with that many CPUs."""
    physics: str | None = None
    """Override the env's physics mode (e.g. kinematic, contact); default: the run's own."""
    checkpoint: str = "best"
    """Which checkpoint under <run>/checkpoints/ to load: best, last, or step_<N> (a snapshot
    kept by geopeg train --snapshot-steps, for learning curves)."""
    max_steps: int = 60
    """Policy steps per episode at most."""
    videos: VideoMode = "failures"
    """Rollout videos: failures (every failed episode up to --video-cap and the first
    --video-successes successes, replayed with rendering on after the evaluation: no cost
    while it runs), all (every episode, recorded as it runs), none, or K (the first K
    episodes in seed-run order, recorded as they run)."""
    video_cap: int = 24
    """With --videos failures: at most this many failure videos (the first by seed run and
    episode); the report states the cap."""
    video_successes: int = 2
    """With --videos failures: videos of this many successes (the first by seed run)."""
    video_format: Literal["mp4", "gif"] = "mp4"
    ray_address: str | None = None
    """Connect to an existing Ray cluster instead of starting a local one."""
    out: Path | None = None
    """Output folder; default <run>/eval/<variation>-<checkpoint>."""
    model_name: str | None = None
    """Label for report tables; default: the encoder recorded in the run's config.json."""
    num_demos: int | None = None
    """Label for report tables; default: the dataset size recorded in the run."""
    adapter: str | None = None
    """Score an external policy instead of a run: module:Class or file.py:Class (adapters.py).
    An exception raised by the adapter (importing it, its constructor, reset() or act()) is
    one line naming the adapter and the call; GEOPEG_DEBUG=1 shows its full traceback."""
    adapter_arg: str | None = None
    """With --adapter: passed to the adapter's constructor (e.g. its checkpoint folder)."""
    env_from: Path | None = None
    """With --adapter: env settings from a dataset .hdf5, LeRobot export or env_args.json."""

    LIMITS: ClassVar[Limits] = {
        "episodes": Limit(integer=True, ge=1, le=MAX_EPISODES_PER_SEED), "seeds": SEED,
        "workers": COUNT, "max_steps": COUNT, "video_cap": NON_NEGATIVE_INT,
        "video_successes": NON_NEGATIVE_INT, "num_demos": COUNT.or_none(),
    }  # fmt: skip

    def __post_init__(self) -> None:
        if not self.seeds:
            raise GeopegError("--seeds needs at least one value, e.g. --seeds 0 100 200")
        check_fields(self)
        if not re.fullmatch(r"best|last|step_[0-9]+", self.checkpoint):
            raise GeopegError(
                f"--checkpoint {self.checkpoint!r} is not a checkpoint name; use best, last or "
                "step_<N> (a snapshot from geopeg train --snapshot-steps)"
            )
        live_videos(self.videos, 1)  # all, failures, none or K >= 0


def _load_run_policy(ckpt_dir: str):
    from geopeg.policies import load_policy

    policy = load_policy(ckpt_dir)
    if hasattr(policy, "eval"):
        policy.eval()
    return policy


def run_eval(cfg: EvalConfig) -> dict:
    """Evaluate, write episodes.jsonl / summary.json / eval_config.json; returns the summary."""
    if cfg.adapter:  # an external policy (geopeg.evaluate.adapters), same protocol
        from geopeg.evaluate.adapters import adapter_setup

        return _score(cfg, *adapter_setup(cfg))
    if cfg.run is None:
        raise GeopegError("pass --run RUN_FOLDER, or --adapter SPEC --env-from DATASET")
    run = Path(cfg.run)
    env_cfg = resolve_env_config(run, cfg.variation, cfg.physics, cfg.max_steps)
    ckpt = run / "checkpoints" / cfg.checkpoint
    if not ckpt.is_dir():
        kept = sorted(p.name for p in (run / "checkpoints").glob("step_*") if p.is_dir())
        raise GeopegError(
            f"{ckpt} not found; train first or pass --checkpoint best|last"
            + (f" or one of the snapshots {', '.join(kept)}" if kept else "")
        )
    check_image_size(ckpt, env_cfg.image_size)
    variation = getattr(env_cfg, "variation", cfg.variation)
    out = Path(cfg.out) if cfg.out else run / "eval" / f"{variation}-{cfg.checkpoint}"
    env_dict = env_cfg.to_dict()
    key = {
        "run": str(run.resolve()),
        "checkpoint": cfg.checkpoint,
        "env": env_dict,
        "max_steps": cfg.max_steps,
    }
    meta = run_label(run)
    label = {
        "model": cfg.model_name or meta["encoder"] or run.name,
        "encoder": meta["encoder"],
        "policy": meta["policy"],
        "preset": meta["preset"],
        "train_seed": meta["seed"],  # one trained model of several (results over seeds)
        "variation": variation,
        "num_demos": cfg.num_demos if cfg.num_demos is not None else meta["num_demos"],
        "run": str(run),
        "checkpoint": cfg.checkpoint,
        **checkpoint_budget(run, ckpt),
    }
    return _score(cfg, env_cfg, functools.partial(_load_run_policy, str(ckpt)), out, key, label)


def _score(cfg: EvalConfig, env_cfg: Any, policy: Any, out: Path, key: dict, label: dict) -> dict:
    """Run the episodes not yet in ``out``, write the files, return the summary."""
    from geopeg.provenance import save_config

    check_output_dir(out, "--out")
    check_resumable(out, key)
    env_dict = env_cfg.to_dict()
    config_path, jsonl = out / "eval_config.json", out / "episodes.jsonl"
    fresh = not config_path.exists()
    made = _first_missing(out)  # the folder this call creates, if any
    shapes = list(env_cfg.shape_names()) if hasattr(env_cfg, "shape_names") else None
    save_config(cfg, config_path, env_config=env_dict, shapes=shapes, resume_key=key, label=label)
    try:
        return _run_episodes(cfg, env_cfg, policy, out, label)
    except BaseException:
        if fresh and not read_jsonl(jsonl):  # nothing to resume: leave no half-made folder
            config_path.unlink(missing_ok=True)
            if made is not None:
                shutil.rmtree(made, ignore_errors=True)
        raise


def _first_missing(path: Path) -> Path | None:
    """The outermost folder of ``path`` that does not exist yet (None if ``path`` exists)."""
    if path.exists():
        return None
    while not path.parent.exists():
        path = path.parent
    return path


def _run_episodes(cfg: EvalConfig, env_cfg: Any, policy: Any, out: Path, label: dict) -> dict:
    jsonl = out / "episodes.jsonl"
    wanted = {(s, i) for s in cfg.seeds for i in range(cfg.episodes)}
    done = [r for r in read_jsonl(jsonl) if r.key in wanted]
    total = len(wanted)
    if done:
        print(f"eval: resuming, {len(done)}/{total} episodes already in {jsonl}", file=sys.stderr)
    t0 = time.perf_counter()
    count = [len(done)]
    clock: dict[str, float] = {}
    replayed: list = []

    def on_result(r) -> None:
        append_jsonl(jsonl, r)
        count[0] += 1
        rate = (count[0] - len(done)) / max(time.perf_counter() - t0, 1e-9)
        print(
            f"eval: [{count[0]}/{total}] seed {r.seed_run} ep {r.index} {r.shape:<8} "
            f"{'ok  ' if r.success else 'FAIL'} steps {r.steps:2d} ({rate:.2f} ep/s)",
            file=sys.stderr,
        )

    def pick(new: list) -> list[tuple[int, int]]:
        clock["episodes"] = time.perf_counter()
        keys = replay.pick_replays(done + new, cfg.video_cap, cfg.video_successes)
        if keys:
            print(f"eval: replaying {len(keys)} episodes for their videos", file=sys.stderr)
        return keys

    new = evaluate_policy(
        policy,
        env_cfg,
        seeds=cfg.seeds,
        episodes=cfg.episodes,
        max_steps=cfg.max_steps,
        workers=cfg.workers,
        ray_address=cfg.ray_address,
        skip={r.key for r in done},
        videos=cfg.videos,
        video_dir=out / "videos",
        video_format=cfg.video_format,
        on_result=on_result,
        replay=pick if cfg.videos == "failures" else None,
        on_replay=replayed.append,
    )
    t_end = time.perf_counter()
    results = done + new
    if replayed:
        results, differing = replay.attach(results, replayed)
        write_jsonl(jsonl, results)
        print(f"eval: {len(replayed)} replayed videos in {t_end - clock['episodes']:.1f} s; "
              f"{len(replayed) - len(differing)} reproduce their logged episode", file=sys.stderr)  # fmt: skip
        for r in differing:
            print(f"eval: WARNING: the replay of seed {r.seed_run} ep {r.index} is not the "
                  f"logged episode ({r.video_replay})", file=sys.stderr)  # fmt: skip
    summary = summarize(results, label=label)
    summary["eval_seconds"] = round(clock.get("episodes", t_end) - t0, 2)
    summary["video_seconds"] = round(t_end - clock.get("episodes", t_end), 2)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
