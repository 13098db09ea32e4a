"""The training loop: ``train(cfg) -> run_dir``.

Everything that can be wrong with a config (encoder, weights, views, representations, the
run folder) is checked before the first step. Checkpoints are safetensors + JSON; the
optimiser/RNG state for ``--resume`` is a torch file of tensors and plain data, loaded with
``weights_only=True``. Resuming restores the sampler's and torch's RNG states, so the
resumed run draws the same batches the uninterrupted one would have.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from geopeg.errors import GeopegError
from geopeg.policies import (
    POLICIES,
    Policy,
    compute_stats,
    load_policy,
    make_policy,
    validate_config,
)
from geopeg.provenance import save_config
from geopeg.train.config import TrainConfig, config_from_dict
from geopeg.train.data import Sampler, check_dataset, load_dataset


def _device(cfg: TrainConfig) -> torch.device:
    if cfg.device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if cfg.device not in ("cpu", "cuda"):
        raise GeopegError(f"unknown device {cfg.device!r}; valid: cpu, cuda, auto")
    if cfg.device == "cuda" and not torch.cuda.is_available():
        raise GeopegError("device='cuda' but torch sees no GPU; use --device cpu")
    return torch.device(cfg.device)


def _autocast(cfg: TrainConfig):
    if cfg.amp == "bf16":
        return torch.autocast(_device(cfg).type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


LR_SCHEDULES = ("constant", "cosine")


def learning_rate(cfg: TrainConfig, step: int) -> float:
    """The lr of optimiser step ``step`` (0-based). A pure function of the step, so a resumed
    run follows the same schedule with no scheduler state to save."""
    if cfg.lr_schedule == "cosine":
        return 0.5 * cfg.lr * (1.0 + math.cos(math.pi * min(step, cfg.steps) / cfg.steps))
    return cfg.lr


def validate(cfg: TrainConfig) -> dict:
    """Check a config against its dataset without building anything; returns env_args."""
    if cfg.data is None or cfg.out is None:
        raise GeopegError("give both --data FILE.hdf5 and --out RUN_DIR")
    validate_config(cfg.model, tuple(POLICIES))
    if cfg.amp not in ("bf16", "none"):
        raise GeopegError(f"unknown amp {cfg.amp!r}; valid: bf16, none")
    for name in ("steps", "batch_size", "log_every", "eval_every", "checkpoint_every"):
        if getattr(cfg, name) < 1:
            raise GeopegError(f"{name}={getattr(cfg, name)} must be >= 1")
    if cfg.lr <= 0:
        raise GeopegError(f"lr={cfg.lr} must be > 0")
    if cfg.lr_schedule not in LR_SCHEDULES:
        raise GeopegError(
            f"unknown lr_schedule {cfg.lr_schedule!r}; valid: {', '.join(LR_SCHEDULES)}"
        )
    _device(cfg)
    return check_dataset(cfg.data, cfg.model.views)


def _save_last(run: Path, policy: Policy, opt, sampler: Sampler, step: int, best: float) -> None:
    """Write checkpoints/last and train_state.pt via temporary names, then swap them in."""
    ck = run / "checkpoints"
    tmp = ck / "last.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    policy.save_pretrained(tmp)
    (tmp / "trainer.json").write_text(json.dumps({"step": step}) + "\n")
    state = {
        "step": step,
        "best_val": best,
        "optimizer": opt.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "sampler_rng": sampler.state(),
    }
    torch.save(state, run / "train_state.pt.tmp")
    old = ck / "last.old"
    shutil.rmtree(old, ignore_errors=True)
    if (ck / "last").exists():
        os.replace(ck / "last", old)
    os.replace(tmp, ck / "last")
    os.replace(run / "train_state.pt.tmp", run / "train_state.pt")
    shutil.rmtree(old, ignore_errors=True)


@torch.no_grad()
def _validate(
    policy: Policy, sampler: Sampler, batches: list[np.ndarray], cfg: TrainConfig
) -> float:
    policy.eval()
    total, count = 0.0, 0
    for ends in batches:
        with _autocast(cfg):
            total += float(policy.loss(sampler.batch(ends))["loss"]) * len(ends)
        count += len(ends)
    policy.train()
    return total / max(count, 1)


def _prepare_run(cfg: TrainConfig) -> TrainConfig:
    """Fresh run: refuse to overwrite. Resume: reload the saved config."""
    if cfg.out is None:
        raise GeopegError("give --out RUN_DIR (the run folder to create or --resume)")
    run = Path(cfg.out)
    has_last = (run / "checkpoints" / "last").is_dir() and (run / "train_state.pt").is_file()
    if cfg.resume:
        if not has_last or not (run / "config.json").is_file():
            raise GeopegError(f"nothing to resume in {run} (no checkpoints/last); drop --resume")
        saved = json.loads((run / "config.json").read_text())["config"]
        resumed = config_from_dict(saved)
        resumed.resume, resumed.progress, resumed.out = True, cfg.progress, run
        return resumed
    # A folder without checkpoints/last (killed before its first checkpoint) holds nothing
    # worth keeping: it is started afresh.
    if has_last:
        raise GeopegError(
            f"run folder {run} already has a run; pass --resume or choose another --out"
        )
    # Absolute data path in the saved config, so --resume and evaluation work from anywhere.
    return dataclasses.replace(cfg, data=Path(cfg.data).resolve() if cfg.data else None)


def train(cfg: TrainConfig) -> Path:
    """Train a policy; returns the run folder. See the module docstring for the layout."""
    cfg = _prepare_run(cfg)
    env_args = validate(cfg)
    run = Path(cfg.out)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    policy = make_policy(cfg.model)  # looks up pretrained weights: fails before any data load
    data = load_dataset(cfg.data, cfg.model.views, cfg.model.image_size)
    if len(data.train_idx) == 0:
        raise GeopegError(f"{cfg.data}: the train mask selects no frames")
    policy.set_normalization(
        compute_stats(data.proprio[data.train_idx], data.actions[data.train_idx], cfg.model.action)
    )
    policy = policy.to(_device(cfg))
    if cfg.channels_last:
        policy = policy.to(memory_format=torch.channels_last)
    params = [p for p in policy.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    sampler = Sampler(data, policy.seq_len, cfg.batch_size, cfg.seed)
    val_batches = sampler.valid_batches(cfg.val_max_frames)
    if not val_batches:
        warnings.warn(
            f"{cfg.data} has no mask/valid demos: checkpoints/best tracks the training loss",
            stacklevel=2,
        )

    step, best = 0, float("inf")
    if cfg.resume:
        last = load_policy(run / "checkpoints" / "last")
        policy.load_state_dict(last.state_dict())
        del last
        state = torch.load(run / "train_state.pt", map_location="cpu", weights_only=True)
        saved_step = json.loads((run / "checkpoints" / "last" / "trainer.json").read_text())["step"]
        if saved_step != state["step"]:
            raise GeopegError(
                f"{run}: checkpoints/last (step {saved_step}) and train_state.pt disagree"
            )
        opt.load_state_dict(state["optimizer"])
        torch.set_rng_state(state["torch_rng"])
        if state.get("cuda_rng") and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(state["cuda_rng"])
        sampler.set_state(state["sampler_rng"])
        step, best = int(state["step"]), float(state["best_val"])
        _truncate_metrics(run / "metrics.jsonl", step)
    else:
        run.mkdir(parents=True, exist_ok=True)
        save_config(cfg, run / "config.json")
        (run / "env_args.json").write_text(json.dumps(env_args, indent=2) + "\n")

    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    if not cfg.resume:
        shutil.rmtree(run / "tb", ignore_errors=True)  # stale events of a pre-checkpoint kill
    writer = SummaryWriter(str(run / "tb"), purge_step=step if step else None)
    metrics = (run / "metrics.jsonl").open("a" if cfg.resume else "w")
    bar = tqdm(
        total=cfg.steps, initial=step, disable=not cfg.progress, unit="step", dynamic_ncols=True
    )
    policy.train()
    window: list[dict[str, float]] = []
    t_window = time.perf_counter()
    try:
        while step < cfg.steps:
            batch = sampler.sample()
            for group in opt.param_groups:
                group["lr"] = learning_rate(cfg, step)
            with _autocast(cfg):
                out = policy.loss(batch)
            opt.zero_grad(set_to_none=True)
            out["loss"].backward()
            opt.step()
            step += 1
            if not torch.isfinite(out["loss"]):
                raise GeopegError(f"loss became {float(out['loss'])} at step {step}; lower --lr")
            window.append({k: float(v.detach()) for k, v in out.items()})
            bar.update(1)
            if step % cfg.log_every == 0 or step == cfg.steps:
                sps = len(window) * cfg.batch_size / max(time.perf_counter() - t_window, 1e-9)
                means = {k: float(np.mean([w[k] for w in window])) for k in window[0]}
                for k, v in means.items():
                    writer.add_scalar(f"train/{k}", v, step)
                lr = opt.param_groups[0]["lr"]
                writer.add_scalar("train/lr", lr, step)
                writer.add_scalar("train/samples_per_s", sps, step)
                metrics.write(
                    json.dumps({"step": step, **means, "lr": lr, "samples_per_s": sps}) + "\n"
                )
                metrics.flush()
                bar.set_postfix(loss=f"{means['loss']:.4f}", sps=f"{sps:.1f}")
                window, t_window = [], time.perf_counter()
            if step % cfg.eval_every == 0 or step == cfg.steps:
                val = (
                    _validate(policy, sampler, val_batches, cfg)
                    if val_batches
                    else window_loss(out)
                )
                writer.add_scalar("valid/loss", val, step)
                metrics.write(json.dumps({"step": step, "val_loss": val}) + "\n")
                metrics.flush()
                if val < best:
                    best = val
                    policy.save_pretrained(run / "checkpoints" / "best")
                    (run / "checkpoints" / "best" / "trainer.json").write_text(
                        json.dumps({"step": step, "val_loss": val}) + "\n"
                    )
            if step % cfg.checkpoint_every == 0 or step == cfg.steps:
                _save_last(run, policy, opt, sampler, step, best)
    finally:
        bar.close()
        metrics.close()
        writer.close()
    return run


def _truncate_metrics(path: Path, step: int) -> None:
    """Drop the records an interrupted run wrote after its last checkpoint (they are redone)."""
    if not path.is_file():
        return
    keep = []
    for line in path.read_text().splitlines():
        try:
            if json.loads(line)["step"] <= step:
                keep.append(line)
        except (json.JSONDecodeError, KeyError):
            pass  # a line cut off by the kill
    path.write_text("".join(line + "\n" for line in keep))


def window_loss(out: dict[str, torch.Tensor]) -> float:
    """Without validation demos, "best" falls back to the latest training loss."""
    return float(out["loss"].detach())
