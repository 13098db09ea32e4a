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

import numpy as np
import torch

from geopeg.errors import GeopegError
from geopeg.paths import check_output_dir
from geopeg.policies import (
    POLICIES,
    Policy,
    compute_stats,
    load_policy,
    make_policy,
    validate_config,
)
from geopeg.provenance import save_config
from geopeg.train import state as train_state
from geopeg.train.config import TrainConfig, config_from_dict
from geopeg.train.data import Sampler, check_dataset, load_dataset
from geopeg.train.precision import AMPS, autocast, choose_amp, choose_device, machine_info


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
    """Check a config against its dataset without building anything; returns env_args."""
    if cfg.data is None or cfg.out is None:
        raise GeopegError("give both --data FILE.hdf5 and --out RUN_DIR")
    validate_config(cfg.model, tuple(POLICIES))
    if cfg.amp not in AMPS:
        raise GeopegError(f"unknown amp {cfg.amp!r}; valid: {', '.join(AMPS)}")
    for name in ("steps", "batch_size", "log_every", "eval_every", "checkpoint_every"):
        if getattr(cfg, name) < 1:
            raise GeopegError(f"{name}={getattr(cfg, name)} must be >= 1")
    bad = [s for s in cfg.snapshot_steps if not 1 <= int(s) <= cfg.steps]
    if bad:
        raise GeopegError(f"--snapshot-steps {bad} outside 1..--steps {cfg.steps}; drop them")
    if cfg.lr <= 0:
        raise GeopegError(f"lr={cfg.lr} must be > 0")
    if cfg.optimizer not in OPTIMIZERS:
        raise GeopegError(f"unknown optimizer {cfg.optimizer!r}; valid: {', '.join(OPTIMIZERS)}")
    if not 0 <= cfg.warmup_steps < cfg.steps:
        raise GeopegError(f"warmup_steps={cfg.warmup_steps} must be in [0, steps={cfg.steps})")
    if cfg.lr_schedule not in LR_SCHEDULES:
        raise GeopegError(
            f"unknown lr_schedule {cfg.lr_schedule!r}; valid: {', '.join(LR_SCHEDULES)}"
        )
    choose_device(cfg.device)
    return check_dataset(cfg.data, cfg.model.views)


def _save_last(
    run: Path, policy: Policy, opt, sampler: Sampler, step: int, best: float, seconds: float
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


def _save_snapshot(run: Path, policy: Policy, step: int, samples: int, seconds: float) -> None:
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
    policy: Policy, sampler: Sampler, batches: list[np.ndarray], device: torch.device, amp: str
) -> float:
    policy.eval()
    total, count = 0.0, 0
    for ends in batches:
        with autocast(amp, device):
            total += float(policy.loss(to_device(sampler.batch(ends), device))["loss"]) * len(ends)
        count += len(ends)
    policy.train()
    return total / max(count, 1)


# Settings that do not change what a run computes: they may differ on --resume. ``steps``
# may too (to extend a run; recorded in config.json); every other setting must match.
RESUME_FREE = frozenset({"out", "resume", "progress", "threads", "device", "log_every",
                         "checkpoint_every", "preset", "snapshot_steps"})  # fmt: skip


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and k == "model":
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def resume_conflicts(saved: dict, cfg: TrainConfig, given: set[str] | None = None) -> list[str]:
    """``"key: saved -> new"`` for every setting named in ``given`` (the CLI passes the flags
    that were typed; by default, the settings ``cfg`` sets away from ``TrainConfig()``'s
    defaults) that differs from the saved run's config."""
    from geopeg.provenance import config_to_dict

    old, new = _flat(saved), _flat(config_to_dict(cfg))
    if given is None:
        base = _flat(config_to_dict(TrainConfig(model=type(cfg.model)())))
        given = {k for k, v in new.items() if base.get(k) != v}
    if new.get("data") is not None:
        new["data"] = str(Path(new["data"]).resolve())
    keys = given & set(new)
    return [f"{k}: {old.get(k)!r} -> {new[k]!r}" for k in sorted(keys - RESUME_FREE - {"steps"})
            if old.get(k) != new[k]]  # fmt: skip


def _extend_steps(run: Path, saved_steps: int, steps: int) -> None:
    """Record ``--resume --steps N`` in config.json (the run's config now says N)."""
    path = run / "config.json"
    doc = json.loads(path.read_text())
    doc["config"]["steps"] = steps
    doc.setdefault("steps_extended", []).append({"from": saved_steps, "to": steps})
    path.write_text(json.dumps(doc, indent=2) + "\n")


def _prepare_run(cfg: TrainConfig, given: set[str] | None = None) -> TrainConfig:
    """Fresh run: refuse to overwrite. Resume: reload the saved config, refusing any other
    setting that would change what the run computes, except ``steps`` (to extend it)."""
    if cfg.out is None:
        raise GeopegError("give --out RUN_DIR (the run folder to create or --resume)")
    run = check_output_dir(cfg.out, "--out")
    has_last = train_state.has_state(run)
    if cfg.resume:
        if not has_last or not (run / "config.json").is_file():
            raise GeopegError(f"nothing to resume in {run} (no checkpoints/last); drop --resume")
        saved = json.loads((run / "config.json").read_text())["config"]
        diff = resume_conflicts(saved, cfg, given)
        if diff:
            raise GeopegError(
                f"--resume of {run} with other settings ({'; '.join(diff)}); drop those flags "
                "(only --steps may change, to extend the run) or choose another --out"
            )
        resumed = config_from_dict(saved)
        resumed.resume, resumed.progress, resumed.out = True, cfg.progress, run
        resumed.threads, resumed.device = cfg.threads, cfg.device
        # Snapshots change nothing the run computes: a resume may ask for more of them.
        resumed.snapshot_steps = tuple(sorted({*resumed.snapshot_steps, *cfg.snapshot_steps}))
        wants_steps = "steps" in given if given is not None else cfg.steps != TrainConfig.steps
        if wants_steps and cfg.steps != resumed.steps:
            done = json.loads((run / "checkpoints" / "last" / "trainer.json").read_text())["step"]
            if cfg.steps < done:
                raise GeopegError(
                    f"--steps {cfg.steps} is below the {done} steps {run} has done; "
                    f"give --steps > {done} to extend it"
                )
            _extend_steps(run, resumed.steps, cfg.steps)
            resumed.steps = cfg.steps
        return resumed
    # A folder without checkpoints/last (killed before its first checkpoint) holds nothing
    # worth keeping: it is started afresh.
    if has_last:
        raise GeopegError(
            f"run folder {run} already has a run; pass --resume or choose another --out"
        )
    # Absolute data path in the saved config, so --resume and evaluation work from anywhere.
    return dataclasses.replace(cfg, data=Path(cfg.data).resolve() if cfg.data else None)


def train(cfg: TrainConfig, given: set[str] | None = None) -> Path:
    """Train a policy; returns the run folder. See the module docstring for the layout.

    ``given``: names of the settings the user typed (``model.encoder``, ``steps``, ...); with
    ``--resume`` only those are checked against the saved run (default: every setting)."""
    cfg = _prepare_run(cfg, given)
    env_args = validate(cfg)
    run = Path(cfg.out)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    device = choose_device(cfg.device)
    amp, amp_reason = choose_amp(cfg.amp, device)
    torch.manual_seed(cfg.seed)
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
            stacklevel=2,
        )

    step, best = 0, float("inf")
    seconds_before = 0.0  # wall time of the steps kept from earlier stretches of this run
    if cfg.resume:
        last = load_policy(run / "checkpoints" / "last")
        policy.load_state_dict(last.state_dict())
        del last
        state = train_state.load_state(run)
        saved_step = json.loads((run / "checkpoints" / "last" / "trainer.json").read_text())["step"]
        if saved_step != state["step"]:
            raise GeopegError(
                f"{run}: checkpoints/last (step {saved_step}) and train_state/ "
                f"(step {state['step']}) disagree; start a new run"
            )
        opt.load_state_dict(state["optimizer"])
        torch.set_rng_state(state["torch_rng"])
        if state.get("cuda_rng") and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(state["cuda_rng"])
        sampler.set_state(state["sampler_rng"])
        step, best = int(state["step"]), float(state["best_val"])
        seconds_before = float(state.get("train_seconds", 0.0))
        _truncate_metrics(run / "metrics.jsonl", step)
    else:
        run.mkdir(parents=True, exist_ok=True)
        save_config(cfg, run / "config.json", runtime=_runtime(device, amp, amp_reason))
        (run / "env_args.json").write_text(json.dumps(env_args, indent=2) + "\n")

    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    if not cfg.resume:
        shutil.rmtree(run / "tb", ignore_errors=True)  # stale events of a pre-checkpoint kill
    writer = SummaryWriter(str(run / "tb"), purge_step=step if step else None)
    metrics = (run / "metrics.jsonl").open("a" if cfg.resume else "w")
    bar = tqdm(
        total=cfg.steps,
        initial=step,
        disable=not cfg.progress,
        unit="step",
        dynamic_ncols=True,
        desc=f"train {device.type} {'bf16' if amp == 'bf16' else 'fp32'}",
    )
    if cfg.progress:
        bar.write(f"precision: {amp} ({amp_reason})")
    policy.train()
    window: list[dict[str, torch.Tensor]] = []
    t_start = t_window = time.perf_counter()
    try:
        while step < cfg.steps:
            batch = to_device(sampler.sample(), device)
            for group in opt.param_groups:
                group["lr"] = learning_rate(cfg, step)
            with autocast(amp, device):
                out = policy.loss(batch)
            opt.zero_grad(set_to_none=True)
            out["loss"].backward()
            opt.step()
            step += 1
            policy.after_step(step)  # EMA update (diffusion); its copy lives in the state_dict
            # Detached device tensors: read back (a host sync) only at a logging step.
            window.append({k: v.detach() for k, v in out.items()})
            bar.update(1)
            due = [step % every == 0 for every in (cfg.log_every, cfg.eval_every)]
            if any(due) or step % cfg.checkpoint_every == 0 or step == cfg.steps:
                _check_finite(window, step)  # before anything is logged or saved
            if step % cfg.log_every == 0 or step == cfg.steps:
                sps = len(window) * cfg.batch_size / max(time.perf_counter() - t_window, 1e-9)
                means = {k: float(torch.stack([w[k] for w in window]).float().mean())
                         for k in window[0]}  # fmt: skip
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
                    _validate(policy, sampler, val_batches, device, amp)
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
            if step in cfg.snapshot_steps:
                seconds = seconds_before + time.perf_counter() - t_start
                _save_snapshot(run, policy, step, step * cfg.batch_size, seconds)
            if step % cfg.checkpoint_every == 0 or step == cfg.steps:
                seconds = seconds_before + time.perf_counter() - t_start
                _save_last(run, policy, opt, sampler, step, best, seconds)
    finally:
        bar.close()
        metrics.close()
        writer.close()
    return run


def _runtime(device: torch.device, amp: str, reason: str) -> dict:
    """What the run resolved ``--device`` / ``--amp`` to, why, and on which machine."""
    return {"device": str(device), "amp": amp, "amp_reason": reason, "machine": machine_info()}


def _check_finite(window: list[dict[str, torch.Tensor]], step: int) -> None:
    losses = torch.stack([w["loss"] for w in window]).float()
    if not torch.isfinite(losses).all():
        first = int((~torch.isfinite(losses)).nonzero()[0]) + step - len(window) + 1
        raise GeopegError(f"loss became non-finite at step {first}; lower --lr")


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
