"""``geopeg eval``: score a trained run folder in the environment it was trained for.

Writes, under ``--out`` (default ``<run>/eval/<variation>-<checkpoint>``):
``episodes.jsonl`` (one line per episode, appended as they finish; a re-run skips the
episodes already there), ``summary.json`` (``geopeg.evaluate.summarize``),
``eval_config.json`` (resolved config + provenance) and ``videos/``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import sys
import time
from pathlib import Path
from typing import Any, Literal

from geopeg.errors import GeopegError
from geopeg.evaluate.results import append_jsonl, format_summary, read_jsonl, summarize
from geopeg.evaluate.rollout import evaluate_policy


@dataclasses.dataclass
class EvalConfig:
    """Evaluate a trained policy (paper protocol: 3 seed runs x 40 episodes, <= 60 steps)."""

    run: Path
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
    checkpoint: Literal["best", "last"] = "best"
    """Which checkpoint under <run>/checkpoints/ to load."""
    max_steps: int = 60
    """Policy steps per episode at most."""
    videos: int = 0
    """Record videos of the first K episodes (seed runs in order)."""
    video_format: Literal["mp4", "gif"] = "mp4"
    ray_address: str | None = None
    """Connect to an existing Ray cluster instead of starting a local one."""
    out: Path | None = None
    """Output folder; default <run>/eval/<variation>-<checkpoint>."""
    model_name: str | None = None
    """Label for report tables; default: the encoder recorded in the run's config.json."""
    num_demos: int | None = None
    """Label for report tables; default: the dataset size recorded in the run."""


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
    from geopeg.envs.config import EnvConfig

    env_args = _load_json(run / "env_args.json", "re-copy it from the dataset")
    cfg = EnvConfig.from_dict(env_args["env_kwargs"])
    changes: dict[str, Any] = {}
    if variation is not None:
        changes["variation"] = variation
    if physics is not None:
        changes["physics"] = physics
    if max_steps is not None:
        changes["max_steps"] = max_steps  # the env must not truncate before our step limit
    cfg = dataclasses.replace(cfg, **changes) if changes else cfg
    return EnvConfig.from_dict(cfg.to_dict())  # re-validates the overridden values


def _find(d: Any, keys: tuple[str, ...]) -> Any:
    """First value under any of ``keys`` anywhere in a nested dict (breadth first)."""
    queue = [d]
    while queue:
        cur = queue.pop(0)
        if isinstance(cur, dict):
            for k in keys:
                if k in cur and not isinstance(cur[k], dict):
                    return cur[k]
            queue += [v for v in cur.values() if isinstance(v, dict)]
    return None


def run_label(run: Path) -> dict[str, Any]:
    """Model / policy / demo-count metadata recorded in a run's config.json (best effort)."""
    path = run / "config.json"
    cfg = json.loads(path.read_text()) if path.exists() else {}
    demos = _find(cfg, ("num_demos", "max_demos"))
    data = _find(cfg, ("data", "dataset"))
    if demos is None and isinstance(data, str) and Path(data).is_file():
        import h5py

        with h5py.File(data, "r") as f:  # the dataset's own count of demos
            demos = sum(1 for k in f["data"] if k.startswith("demo_"))
    return {
        "encoder": _find(cfg, ("encoder", "encoder_name")),
        "policy": _find(cfg, ("policy", "policy_name")),
        "num_demos": demos,
    }


def _load_run_policy(ckpt_dir: str):
    from geopeg.policies import load_policy

    policy = load_policy(ckpt_dir)
    if hasattr(policy, "eval"):
        policy.eval()
    return policy


def _check_resume(out: Path, key: dict[str, Any]) -> None:
    path = out / "eval_config.json"
    if not path.exists():
        return
    old = json.loads(path.read_text()).get("resume_key")
    if old is not None and old != key:
        diff = sorted(k for k in key if old.get(k) != key[k])
        raise GeopegError(
            f"{out} holds an evaluation with different {', '.join(diff)}; "
            "pass another --out or delete that folder"
        )


def run_eval(cfg: EvalConfig) -> dict:
    """Evaluate, write episodes.jsonl / summary.json / eval_config.json; returns the summary."""
    from geopeg.provenance import save_config

    run = Path(cfg.run)
    env_cfg = resolve_env_config(run, cfg.variation, cfg.physics, cfg.max_steps)
    ckpt = run / "checkpoints" / cfg.checkpoint
    if not ckpt.is_dir():
        raise GeopegError(f"{ckpt} not found; train first or pass --checkpoint last|best")
    variation = getattr(env_cfg, "variation", cfg.variation)
    out = Path(cfg.out) if cfg.out else run / "eval" / f"{variation}-{cfg.checkpoint}"
    env_dict = env_cfg.to_dict()
    key = {
        "run": str(run.resolve()),
        "checkpoint": cfg.checkpoint,
        "env": env_dict,
        "max_steps": cfg.max_steps,
    }
    _check_resume(out, key)
    meta = run_label(run)
    label = {
        "model": cfg.model_name or meta["encoder"] or run.name,
        "encoder": meta["encoder"],
        "policy": meta["policy"],
        "variation": variation,
        "num_demos": cfg.num_demos if cfg.num_demos is not None else meta["num_demos"],
        "run": str(run),
        "checkpoint": cfg.checkpoint,
    }
    save_config(cfg, out / "eval_config.json", env_config=env_dict, resume_key=key, label=label)

    jsonl = out / "episodes.jsonl"
    wanted = {(s, i) for s in cfg.seeds for i in range(cfg.episodes)}
    done = [r for r in read_jsonl(jsonl) if r.key in wanted]
    total = len(wanted)
    if done:
        print(f"eval: resuming, {len(done)}/{total} episodes already in {jsonl}", file=sys.stderr)
    t0 = time.perf_counter()
    count = [len(done)]

    def on_result(r) -> None:
        append_jsonl(jsonl, r)
        count[0] += 1
        rate = (count[0] - len(done)) / max(time.perf_counter() - t0, 1e-9)
        print(
            f"eval: [{count[0]}/{total}] seed {r.seed_run} ep {r.index} {r.shape:<8} "
            f"{'ok  ' if r.success else 'FAIL'} steps {r.steps:2d} ({rate:.2f} ep/s)",
            file=sys.stderr,
        )

    new = evaluate_policy(
        functools.partial(_load_run_policy, str(ckpt)),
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
    )
    summary = summarize(done + new, label=label)
    summary["eval_seconds"] = round(time.perf_counter() - t0, 2)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def main(argv: list[str]) -> int:
    import tyro

    cfg = tyro.cli(EvalConfig, args=argv)
    summary = run_eval(cfg)
    print(format_summary(summary))
    return 0
