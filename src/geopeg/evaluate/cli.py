"""``geopeg eval``: score a trained run folder in the environment it was trained for.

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
    format_summary,
    read_jsonl,
    summarize,
    write_jsonl,
)
from geopeg.evaluate.resume import check_resumable
from geopeg.evaluate.rollout import VideoMode, evaluate_policy, live_videos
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


def _load_json(path: Path, what: str) -> dict:
    if not path.exists():
        raise GeopegError(f"{path} not found; is {path.parent} a run folder from geopeg train?")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise GeopegError(f"{path} is not valid JSON ({err}); {what}") from err


def resolve_env_config(
    run: Path, variation: str | None, physics: str | None, max_steps: int | None = None
):
    """The run's EnvConfig (from env_args.json) with variation/physics/max_steps overridden."""
    from geopeg.envs.config import EnvConfig, shape_drift

    env_args = _load_json(run / "env_args.json", "re-copy it from the dataset")
    cfg = EnvConfig.from_record(env_args)  # v1 records: align="relative"; shapes as drawn
    drift = shape_drift(env_args)
    if drift:
        print(f"eval: note: {drift}; evaluating on the recorded list, so each seed draws the "
              "episode it drew when the run's data was made", file=sys.stderr)  # fmt: skip
    changes: dict[str, Any] = {}
    if variation is not None:
        changes["variation"] = variation
    if physics is not None:
        changes["physics"] = physics
    if max_steps is not None:
        changes["max_steps"] = max_steps  # the env must not truncate before our step limit
    cfg = dataclasses.replace(cfg, **changes) if changes else cfg
    return EnvConfig.from_dict(cfg.to_dict())  # re-validates the overridden values


def run_label(run: Path) -> dict[str, Any]:
    """Encoder / policy / preset of a run (its typed TrainConfig, from config.json) and the
    number of complete demos in the dataset it trained on; None where the run cannot say."""
    from geopeg.data import list_demos
    from geopeg.train.config import config_from_dict

    path = run / "config.json"
    if not path.is_file():
        return dict.fromkeys(("encoder", "policy", "preset", "num_demos"))
    saved = _load_json(path, "re-create it with geopeg train")
    if "config" not in saved:
        raise GeopegError(f"{path} has no 'config'; is {run} a run folder from geopeg train?")
    cfg = config_from_dict(saved["config"])
    data = Path(cfg.data) if cfg.data is not None else None
    return {
        "encoder": cfg.model.encoder,
        "policy": cfg.model.policy,
        "preset": cfg.preset,
        "num_demos": len(list_demos(data)) if data is not None and data.is_file() else None,
    }


def checkpoint_budget(run: Path, ckpt: Path) -> dict[str, Any]:
    """``train_step``, ``train_samples`` (steps x batch size) and ``train_seconds`` of a
    checkpoint, from its trainer.json and the run's batch size; empty where not recorded."""
    try:
        info = json.loads((ckpt / "trainer.json").read_text())
        batch = int(json.loads((run / "config.json").read_text())["config"]["batch_size"])
        step = int(info["step"])
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    out = {"train_step": step, "train_samples": step * batch}
    if info.get("train_seconds") is not None:
        out["train_seconds"] = float(info["train_seconds"])
    return out


def check_image_size(ckpt: Path, env_size: int) -> None:
    """Say loudly when the env renders at another size than the policy takes: frames are
    then resized for the policy on every step (as training resized the dataset's), which is
    right for a run trained that way and wrong for an env_args.json edited since."""
    meta = _load_json(ckpt / "config.json", "re-save the checkpoint with geopeg train")
    size = meta.get("policy_config", {}).get("image_size")
    if size is not None and int(size) != int(env_size):
        print(
            f"eval: WARNING: the env renders {env_size} px (env_args.json) but the policy in "
            f"{ckpt} takes {size} px; every frame is resized {env_size} -> {size} px",
            file=sys.stderr,
        )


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


def main(argv: list[str]) -> int:
    import tyro

    cfg = tyro.cli(EvalConfig, args=argv)
    summary = run_eval(cfg)
    print(format_summary(summary))
    return 0
