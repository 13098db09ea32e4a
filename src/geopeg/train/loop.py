"""The training loop: ``train(cfg) -> run_dir``.

Everything that can be wrong with a config (encoder, weights, views, representations, the
run folder) is checked before the first step. Checkpoints are safetensors + JSON, and so is
the optimiser/RNG state for ``--resume`` (``train/state.py``: no pickle). Resuming restores
the sampler's and torch's RNG states, so the resumed run draws the same batches the
uninterrupted one would have.

Device and precision are chosen once (``train/precision.py``: ``--device auto``,
``--amp auto``) and recorded in ``config.json``. Batches leave the sampler as uint8 and
become float only on the device (pinned host memory and a non-blocking copy on CUDA); the
loss scalars stay on the device until a logging step, so a GPU never waits for the host.

``metrics.jsonl`` (docs/DESIGN.md): each logged loss term is its mean over the steps since
the previous log line; ``val_loss`` is the loss on the valid demos or, without any, the mean
training loss since the previous validation (:func:`window_loss`; until 2026-12-17 it was the
last step's loss alone). Resume rules and restoring a checkpoint: ``train/resume.py``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from geopeg.errors import GeopegError
from geopeg.policies import POLICIES, PolicyModule, compute_stats, make_policy, validate_config
from geopeg.provenance import save_config
from geopeg.train import state as train_state
from geopeg.train.config import TrainConfig
from geopeg.train.data import Sampler, check_dataset, load_dataset
from geopeg.train.precision import autocast, choose_amp, choose_device, machine_info
from geopeg.train.resume import prepare_run, restore, truncate_metrics
from geopeg.validate import check_fields


def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    """Move a sampler batch to ``device`` as it is (uint8 images stay uint8: 4x fewer bytes
    over the bus; the policy converts and augments them there). On CUDA the host copy is
    pinned so the transfer is asynchronous and overlaps the previous step."""
    if device.type == "cpu":
        return batch
    return {k: v.pin_memory().to(device, non_blocking=True) for k, v in batch.items()}


LR_SCHEDULES = ("constant", "cosine")
OPTIMIZERS = ("adam", "adamw")


def learning_rate(cfg: TrainConfig, step: int) -> float:
    """The lr of optimiser step ``step`` (0-based): linear warm-up over ``warmup_steps``, then
    constant or a cosine to 0 at ``steps`` (diffusers' cosine-with-warm-up). A pure function
    of the step, so a resumed run follows the same schedule with no scheduler state to save."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    if cfg.lr_schedule == "cosine":
        span = max(cfg.steps - cfg.warmup_steps, 1)
        done = min(step - cfg.warmup_steps, span) / span
        return 0.5 * cfg.lr * (1.0 + math.cos(math.pi * done))
    return cfg.lr


def make_optimizer(cfg: TrainConfig, params: list[torch.nn.Parameter]) -> torch.optim.Optimizer:
    """Adam (weight decay as an L2 gradient term, the paper's) or AdamW (decoupled decay, as
    diffusion_policy and ACT train)."""
    cls = torch.optim.AdamW if cfg.optimizer == "adamw" else torch.optim.Adam
    return cls(params, lr=cfg.lr, betas=tuple(cfg.betas), weight_decay=cfg.weight_decay)


def validate(cfg: TrainConfig) -> dict:
    """Check a config against its dataset without building anything; returns env_args.

    Each numeric field's range is ``TrainConfig.LIMITS`` (re-checked here: a config may be
    changed after it was built); here are the rules between fields and the named choices."""
    if cfg.data is None or cfg.out is None:
        raise GeopegError("give both --data FILE.hdf5 and --out RUN_DIR")
    validate_config(cfg.model, tuple(POLICIES))
    check_fields(cfg)
    bad = [s for s in cfg.snapshot_steps if int(s) > cfg.steps]
    if bad:
        raise GeopegError(f"--snapshot-steps {bad} outside 1..--steps {cfg.steps}; drop them")
    if cfg.optimizer not in OPTIMIZERS:
        raise GeopegError(f"unknown optimizer {cfg.optimizer!r}; valid: {', '.join(OPTIMIZERS)}")
    if cfg.warmup_steps >= cfg.steps:
        raise GeopegError(f"warmup_steps={cfg.warmup_steps} must be in [0, steps={cfg.steps})")
    if cfg.lr_schedule not in LR_SCHEDULES:
        raise GeopegError(
            f"unknown lr_schedule {cfg.lr_schedule!r}; valid: {', '.join(LR_SCHEDULES)}"
        )
    choose_amp(cfg.amp, choose_device(cfg.device))  # an unknown amp or device: one line
    return check_dataset(cfg.data, cfg.model.views)


def _save_last(
    run: Path, policy: PolicyModule, opt, sampler: Sampler, step: int, best: float, seconds: float
) -> None:
    """Write checkpoints/last (weights, trainer.json, train_state/) under a temporary name,
    then swap it in: two renames, whose gap ``train_state.last_checkpoint`` repairs.
    ``seconds``: the training wall time of steps 1..step over all of the run's stretches."""
    ck = run / "checkpoints"
    tmp = ck / "last.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    policy.save_pretrained(tmp)
    (tmp / "trainer.json").write_text(
        json.dumps({"step": step, "train_seconds": round(seconds, 3)}) + "\n"
    )
    train_state.save_state(
        tmp,
        step=step,
        best=best,
        optimizer=opt.state_dict(),
        sampler_rng=sampler.state(),
        train_seconds=seconds,
    )
    old = ck / "last.old"
    shutil.rmtree(old, ignore_errors=True)
    if (ck / "last").exists():
        os.replace(ck / "last", old)
    os.replace(tmp, ck / "last")
    shutil.rmtree(old, ignore_errors=True)
    (run / train_state.LEGACY_FILE).unlink(missing_ok=True)


def _save_snapshot(
    run: Path, policy: PolicyModule, step: int, samples: int, seconds: float
) -> None:
    """checkpoints/step_<step>: the weights after ``step`` steps (``samples`` = steps x batch)
    for a learning curve, written under a temporary name and renamed, so a kill never leaves
    half a snapshot. A resumed run re-writes a snapshot past its last checkpoint."""
    ck = run / "checkpoints"
    final, tmp = ck / f"step_{step}", ck / f"step_{step}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    policy.save_pretrained(tmp)
    info = {"step": step, "samples": samples, "train_seconds": round(seconds, 3)}
    (tmp / "trainer.json").write_text(json.dumps(info) + "\n")
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)


@torch.no_grad()
def _validate(
    policy: PolicyModule,
    sampler: Sampler,
    batches: list[np.ndarray],
    device: torch.device,
    amp: str,
) -> dict[str, float]:
    """Each scalar term of ``policy.loss`` (loss, pos_err_m, turn_acc, ...) averaged over the
    valid demos' batches, weighted by batch size."""
    policy.eval()
    totals: dict[str, float] = {}
    count = 0
    for ends in batches:
        with autocast(amp, device):
            terms = policy.loss(to_device(sampler.batch(ends), device))
        for k, v in terms.items():
            if torch.is_tensor(v) and v.numel() == 1:
                totals[k] = totals.get(k, 0.0) + float(v) * len(ends)
        count += len(ends)
    policy.train()
    return {k: v / max(count, 1) for k, v in totals.items()}


def train(cfg: TrainConfig) -> Path:
    """Train a policy; returns the run folder. See the module docstring for the layout.
    With ``resume``, the settings ``cfg`` sets away from their defaults are checked against
    the saved run (``geopeg.train.resume``)."""
    cfg = prepare_run(cfg)
    env_args = validate(cfg)
    run = Path(cfg.out)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    device = choose_device(cfg.device)
    amp, amp_reason = choose_amp(cfg.amp, device)
    torch.manual_seed(cfg.seed)
    policy, opt, sampler, val_batches = _build(cfg, device)
    if cfg.resume:
        start = restore(run, policy, opt, sampler)
        truncate_metrics(run / "metrics.jsonl", start["step"])
    else:
        start = {"step": 0, "best": float("inf"), "seconds": 0.0}
        run.mkdir(parents=True, exist_ok=True)
        save_config(cfg, run / "config.json", runtime=_runtime(device, amp, amp_reason))
        (run / "env_args.json").write_text(json.dumps(env_args, indent=2) + "\n")
    logs = _Logs.open(
        cfg, run, start["step"], f"{device.type} {'bf16' if amp == 'bf16' else 'fp32'}"
    )
    if cfg.progress:
        logs.bar.write(f"precision: {amp} ({amp_reason})")
    loop = _Loop(cfg, run, policy, opt, sampler, val_batches, device, amp, logs, **start)
    try:
        loop.run()
    finally:
        logs.close()
    return run


def _build(
    cfg: TrainConfig, device: torch.device
) -> tuple[PolicyModule, torch.optim.Optimizer, Sampler, list[np.ndarray]]:
    """The policy (normalised on the train split, on ``device``), its optimiser, the sampler
    and the validation batches (empty, with a warning, when the file has no valid demos)."""
    policy = make_policy(cfg.model)  # looks up pretrained weights: fails before any data load
    data = load_dataset(cfg.data, cfg.model.views, cfg.model.image_size)
    if len(data.train_idx) == 0:
        raise GeopegError(f"{cfg.data}: the train mask selects no frames")
    policy.set_normalization(
        compute_stats(data.proprio[data.train_idx], data.actions[data.train_idx], cfg.model.action)
    )
    policy = policy.to(device)
    if cfg.channels_last:
        policy = policy.to(memory_format=torch.channels_last)
    params = [p for p in policy.parameters() if p.requires_grad]
    opt = make_optimizer(cfg, params)  # EMA copies have requires_grad=False: not optimised
    sampler = Sampler(data, policy.window, cfg.batch_size, cfg.seed)
    val_batches = sampler.valid_batches(cfg.val_max_frames)
    if not val_batches:
        warnings.warn(
            f"{cfg.data} has no mask/valid demos: checkpoints/best tracks the training loss",
            stacklevel=3,
        )
    return policy, opt, sampler, val_batches


@dataclasses.dataclass
class _Logs:
    """Where a stretch of training reports: TensorBoard, metrics.jsonl, the progress bar."""

    writer: Any
    metrics: Any
    bar: Any

    @classmethod
    def open(cls, cfg: TrainConfig, run: Path, step: int, precision: str) -> _Logs:
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        if not cfg.resume:
            shutil.rmtree(run / "tb", ignore_errors=True)  # stale events of a pre-checkpoint kill
        writer = SummaryWriter(str(run / "tb"), purge_step=step if step else None)
        metrics = (run / "metrics.jsonl").open("a" if cfg.resume else "w")
        bar = tqdm(total=cfg.steps, initial=step, disable=not cfg.progress, unit="step",
                   dynamic_ncols=True, desc=f"train {precision}")  # fmt: skip
        return cls(writer, metrics, bar)

    def record(self, record: dict[str, float]) -> None:
        """One line of metrics.jsonl, flushed (a kill loses at most the line being written)."""
        self.metrics.write(json.dumps(record) + "\n")
        self.metrics.flush()

    def close(self) -> None:
        self.bar.close()
        self.metrics.close()
        self.writer.close()


@dataclasses.dataclass
class _Loop:
    """The optimiser steps from ``step`` to ``cfg.steps``, and what happens after each:
    logging, validation (and checkpoints/best), snapshots, checkpoints/last."""

    cfg: TrainConfig
    run_dir: Path
    policy: PolicyModule
    opt: torch.optim.Optimizer
    sampler: Sampler
    val_batches: list[np.ndarray]
    device: torch.device
    amp: str
    logs: _Logs
    step: int = 0
    best: float = float("inf")
    seconds: float = 0.0  # wall time of the steps kept from earlier stretches of this run
    t_start: float = 0.0  # when this stretch's first step began (perf_counter)

    def run(self) -> None:
        cfg = self.cfg
        self.policy.train()
        # Detached loss tensors of the steps since the last log (window) and the last
        # validation (since_val): read back (a host sync) only when they are reported.
        window: list[dict[str, torch.Tensor]] = []
        since_val: list[torch.Tensor] = []
        self.t_start = t_window = time.perf_counter()
        while self.step < cfg.steps:
            out = self.optimiser_step()
            window.append({k: v.detach() for k, v in out.items()})
            since_val.append(window[-1]["loss"])
            self.logs.bar.update(1)
            step, last = self.step, self.step == cfg.steps
            due = [step % every == 0 for every in (cfg.log_every, cfg.eval_every)]
            if any(due) or step % cfg.checkpoint_every == 0 or last:
                _check_finite(window, step)  # before anything is logged or saved
            if step % cfg.log_every == 0 or last:
                self.log(window, time.perf_counter() - t_window)
                window, t_window = [], time.perf_counter()
            if step % cfg.eval_every == 0 or last:
                self.validate(since_val)
                since_val = []
            if step in cfg.snapshot_steps:
                _save_snapshot(self.run_dir, self.policy, step, step * cfg.batch_size,
                               self.elapsed())  # fmt: skip
            if step % cfg.checkpoint_every == 0 or last:
                _save_last(self.run_dir, self.policy, self.opt, self.sampler, step, self.best,
                           self.elapsed())  # fmt: skip

    def optimiser_step(self) -> dict[str, torch.Tensor]:
        """One step on one sampled batch; returns the policy's loss terms (on the device)."""
        batch = to_device(self.sampler.sample(), self.device)
        for group in self.opt.param_groups:
            group["lr"] = learning_rate(self.cfg, self.step)
        with autocast(self.amp, self.device):
            out = self.policy.loss(batch)
        self.opt.zero_grad(set_to_none=True)
        out["loss"].backward()
        self.opt.step()
        self.step += 1
        self.policy.after_step(self.step)  # EMA update (diffusion); its copy is in the state_dict
        return out

    def elapsed(self) -> float:
        """Training wall time of steps 1..step over every stretch of the run."""
        return self.seconds + time.perf_counter() - self.t_start

    def log(self, window: list[dict[str, torch.Tensor]], seconds: float) -> None:
        """The window's mean of each loss term, the lr and the throughput."""
        sps = len(window) * self.cfg.batch_size / max(seconds, 1e-9)
        means = {k: float(torch.stack([w[k] for w in window]).float().mean()) for k in window[0]}
        lr = self.opt.param_groups[0]["lr"]
        for k, v in {**{f"train/{k}": v for k, v in means.items()}, "train/lr": lr,
                     "train/samples_per_s": sps}.items():  # fmt: skip
            self.logs.writer.add_scalar(k, v, self.step)
        self.logs.record({"step": self.step, **means, "lr": lr, "samples_per_s": sps})
        self.logs.bar.set_postfix(loss=f"{means['loss']:.4f}", sps=f"{sps:.1f}")

    def validate(self, since_val: list[torch.Tensor]) -> None:
        """``val_loss`` (and ``val_<term>`` of each other loss term) on the valid demos (or, without them, the mean training loss of the
        steps since the last validation); a new lowest one replaces checkpoints/best."""
        terms: dict[str, float] = {}
        if self.val_batches:
            terms = _validate(self.policy, self.sampler, self.val_batches, self.device, self.amp)
            val = terms.pop("loss")
        else:
            val = window_loss(since_val)
        self.logs.writer.add_scalar("valid/loss", val, self.step)
        for k, v in terms.items():
            self.logs.writer.add_scalar(f"valid/{k}", v, self.step)
        # the other terms (val_pos_err_m, val_turn_acc, ...) show what the loss is made of
        self.logs.record(
            {"step": self.step, "val_loss": val, **{f"val_{k}": v for k, v in terms.items()}}
        )
        if val < self.best:
            self.best = val
            best = self.run_dir / "checkpoints" / "best"
            self.policy.save_pretrained(best)
            (best / "trainer.json").write_text(
                json.dumps({"step": self.step, "val_loss": val}) + "\n"
            )


def _runtime(device: torch.device, amp: str, reason: str) -> dict:
    """What the run resolved ``--device`` / ``--amp`` to, why, and on which machine."""
    return {"device": str(device), "amp": amp, "amp_reason": reason, "machine": machine_info()}


def _check_finite(window: list[dict[str, torch.Tensor]], step: int) -> None:
    losses = torch.stack([w["loss"] for w in window]).float()
    if not torch.isfinite(losses).all():
        first = int((~torch.isfinite(losses)).nonzero()[0]) + step - len(window) + 1
        raise GeopegError(f"loss became non-finite at step {first}; lower --lr")


def window_loss(losses: list[torch.Tensor]) -> float:
    """Without validation demos, "best" falls back to the training loss: the mean over the
    steps since the last validation (``losses``: their detached loss scalars), not the last
    step's alone, which one lucky batch could make the "best"."""
    return float(torch.stack(losses).float().mean())
