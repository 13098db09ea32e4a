"""Training: samples/s of the full training loop against the same model's bare step.

* loop: ``geopeg.train.train(TrainConfig)`` on a real HDF5 dataset (collected here by the
  scripted expert): in-RAM sampler, uint8 -> float, random-shift augmentation, forward, loss,
  backward, Adam, logging, timed per optimiser step from outside (at each progress-bar
  update), the first logging window (warm-up) dropped; dataset loading, the final validation
  and checkpoint lie outside.
* bare: the same network (shared encoder over the views, MLP head) on random float tensors of
  the same shapes, plain MSE, backward, Adam: no preprocessing, no augmentation, no data. One
  bare step runs at every progress update of the loop, outside the loop's timed gaps, so the
  two alternate step by step and every loop / bare quotient compares neighbours in time.
* policy step: ``policy.loss`` + backward + Adam on one fixed random uint8 batch (what
  ``geopeg.train.bench`` times): the loop without the sampler.

* sampler: batch assembly alone (``Sampler.sample`` from the in-RAM uint8 arrays, plus the
  pinned non-blocking copy to the device on CUDA), in samples/s: it must stay far above the
  model step, or the sampler would be the bottleneck.

All three model figures use the same config, autocast, channels_last memory and thread
count. Precisions: fp32 and what ``--amp auto`` picks on this machine (bf16 only where the
CPU has AMX / AVX512-BF16 or the GPU computes bf16); when auto picks fp32 the two rows are
one measurement.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import CallClock, Report, ratio, summarize


def make_dataset(out: Path, num_demos: int, image_size: int) -> Path:
    """A small real dataset (scripted expert, kinematic physics: it is the fastest to record)."""
    from geopeg.data.collect import CollectConfig, collect_dataset

    collect_dataset(CollectConfig(variation="XZTYZR", num_demos=num_demos, out=out,
                                  physics="kinematic", image_size=image_size, overwrite=True,
                                  progress=False))  # fmt: skip
    return out


def _autocast(amp: str):
    import torch

    from geopeg.train.precision import autocast

    return autocast(amp, torch.device("cpu"))


def sampler_sps(data_path: Path, size: int, batch: int, repeats: int = 200) -> list[float]:
    """Samples/s of batch assembly alone, per call (3 views, one frame, ``size`` px)."""
    import torch

    from geopeg.policies.config import VIEWS, Window
    from geopeg.train.data import Sampler, load_dataset
    from geopeg.train.loop import to_device

    data = load_dataset(data_path, VIEWS, size)
    sampler = Sampler(data, Window(), batch, seed=0)
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        b = to_device(sampler.sample(), device)
        if device.type == "cuda":
            torch.cuda.synchronize()
        out.append(batch / (time.perf_counter() - t0))
        del b
    return out


def _policy(model, data_path: Path):
    import torch

    from geopeg.policies import compute_stats, make_policy
    from geopeg.train.data import load_dataset

    torch.manual_seed(0)
    policy = make_policy(model)
    data = load_dataset(data_path, model.views, model.image_size)
    policy.set_normalization(compute_stats(data.proprio, data.actions, model.action))
    policy = policy.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
    return policy, opt


def _step_times(step, steps: int, warmup: int) -> tuple[list[float], list[float]]:
    """Wall and process-CPU seconds of each of ``steps`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        step()
    wall, cpu = [], []
    for _ in range(steps):
        t0, c0 = time.perf_counter(), time.process_time()
        step()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return wall, cpu


def policy_step_sps(model, data_path: Path, batch: int, amp: str, steps: int, warmup: int):
    """Samples/s of ``policy.loss`` + backward + Adam on one fixed random uint8 batch."""
    import torch

    policy, opt = _policy(model, data_path)
    policy.train()
    size, g = model.image_size, torch.Generator().manual_seed(0)
    b = {v: torch.randint(0, 256, (batch, 1, size, size, 3), dtype=torch.uint8, generator=g)
         for v in model.views}  # fmt: skip
    b["proprio"] = torch.as_tensor(policy.stat_proprio_mean).repeat(batch, 1, 1) + 0.01
    b["actions"] = b["proprio"] + 0.01

    def step() -> None:
        with _autocast(amp):
            loss = policy.loss(b)["loss"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return _step_times(step, steps, warmup)


def bare_step(model, data_path: Path, batch: int, amp: str):
    """One step of the bare network: encoder over ``(B * V, 3, S, S)`` float tensors
    (channels_last), concatenated with a ``(B, 1, 18)`` proprio, MLP head, MSE, Adam."""
    import torch
    import torch.nn.functional as F

    policy, opt = _policy(model, data_path)
    policy.train()
    nv, size = len(model.views), model.image_size
    x = torch.rand(batch * nv, 3, size, size).to(memory_format=torch.channels_last)
    prop = torch.randn(batch, 1, 18)
    target = torch.randn(batch, 1, policy.out_dim)
    enc = policy.encoders["shared"]

    def step() -> None:
        with _autocast(amp):
            feats = torch.cat([enc(x).reshape(batch, 1, -1), prop], dim=-1)
            loss = F.mse_loss(policy._head(feats).float(), target)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step


def loop_sps(model, data_path: Path, out: Path, batch: int, amp: str, windows: int, per: int,
             between=None):  # fmt: skip
    """Per-step wall and CPU seconds of the real training loop, timed from outside at each
    progress-bar update (one per optimiser step), for ``windows * per`` steps after ``per``
    warm-up steps, and the wall time of the whole ``train()`` call. With ``between`` (a
    step function), it runs at every update, outside the loop's timed gaps: its own wall
    and CPU seconds come back too, one per loop step, paired with it."""
    import tqdm

    from geopeg.train import TrainConfig, train

    steps = (windows + 1) * per
    cfg = TrainConfig(data=data_path, out=out, model=model, steps=steps, batch_size=batch,
                      amp=amp, log_every=per, eval_every=steps, checkpoint_every=steps,
                      val_max_frames=2 * batch, progress=False)  # fmt: skip
    t0 = time.perf_counter()
    with CallClock(tqdm.tqdm, "update", between) as clock:
        train(cfg)
    wall = time.perf_counter() - t0
    if len(clock.wall) != steps:
        raise RuntimeError(f"expected {steps} progress updates from train(), got {len(clock.wall)}")
    step_wall, step_cpu = clock.gaps(skip=per - 1)
    # Gap k runs from update per-1+k to per+k; the step run at update per-1+k precedes it.
    n = len(step_wall)
    bw, bc = clock.between_wall[per - 1 :][:n], clock.between_cpu[per - 1 :][:n]
    return step_wall, step_cpu, bw, bc, wall


def _round(model, data: Path, out: Path, batch: int, amp: str, windows: int, per: int
           ) -> dict[str, list[float]]:  # fmt: skip
    """One round, as samples/s per step: the training loop with a bare-network step run at
    every one of its progress updates (so loop and bare steps alternate one to one), then
    the policy step on a fixed batch (context); ``loop_wall_s`` is the whole ``train()``."""
    bare = bare_step(model, data, batch, amp)
    lw, lc, bw, bc, wall = loop_sps(model, data, out, batch, amp, windows, per, between=bare)
    pw, pc = policy_step_sps(model, data, batch, amp, windows * per, warmup=per)
    got = {"lw": lw, "lc": lc, "bw": bw, "bc": bc, "pw": pw, "pc": pc}
    return {**{k: [batch / t for t in v] for k, v in got.items()}, "loop_wall_s": [wall]}


def run(
    sizes: tuple[int, ...] = (84, 224),
    batch: int = 16,
    windows: int = 3,
    per: int = 3,
    num_demos: int = 6,
    encoder: str = "resnet18",
    rounds: int = 3,
) -> Report:
    """``rounds`` rounds per (size, precision) of :func:`_round`: loop and bare steps
    alternate one to one, and the loop / bare ratio is the median over every such pair of
    its own quotient, so a machine whose speed drifts within minutes (a shared VM) affects
    both sides of each quotient alike."""
    import statistics

    import torch

    from geopeg.policies import make_policy_config
    from geopeg.train.precision import choose_amp

    auto, reason = choose_amp("auto", torch.device("cpu"))
    amps = ("none",) if auto == "none" else ("none", auto)
    rep = Report(
        "training",
        meta={"model": f"{encoder} bc-mlp [1024, 1024], 3 views, shared encoder",
              "batch": batch, "torch_threads": torch.get_num_threads(),
              "windows_x_steps": [windows, per], "rounds": rounds, "dataset_demos": num_demos,
              "amp_auto": auto, "amp_auto_reason": reason},
    )  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="geopeg-bench-train-") as tmp:
        tmp = Path(tmp)
        data = make_dataset(tmp / "demos.hdf5", num_demos, max(sizes))
        for size in sizes:
            rep.measures.append(
                summarize(f"sampler only, batch assembly ({size} px, 3 views)", "samples/s",
                          sampler_sps(data, size, batch))
            )  # fmt: skip
            for amp in amps:
                model = make_policy_config("bc-mlp", encoder=encoder, image_size=size,
                                           hidden=(1024, 1024), shift_pad=4)  # fmt: skip
                tag = f"{size} px, {'bf16' if amp == 'bf16' else 'fp32'}"
                per_round = [_round(model, data, tmp / f"run_{size}_{amp}_{r}", batch, amp,
                                    windows, per) for r in range(rounds)]  # fmt: skip
                sps = {k: [x for rd in per_round for x in rd[k]] for k in per_round[0]}
                wall = statistics.median(sps["loop_wall_s"])
                rep.measures += [
                    summarize(f"train loop ({tag})", "samples/s", sps["lw"],
                              note=f"train() wall {wall:.1f} s incl. load/ckpt"),
                    summarize(f"  policy.loss step, fixed batch ({tag})", "samples/s", sps["pw"]),
                    summarize(f"  bare net step, random tensors ({tag})", "samples/s", sps["bw"]),
                    summarize(f"  train loop, per CPU-second ({tag})", "samples/cpu-s", sps["lc"]),
                    summarize(f"  bare net step, per CPU-second ({tag})", "samples/cpu-s",
                              sps["bc"]),
                ]  # fmt: skip

                loop_bare = statistics.median(a / b for a, b in zip(sps["lw"], sps["bw"],
                                                                    strict=True))  # fmt: skip
                cpu = statistics.median(a / b for a, b in zip(sps["lc"], sps["bc"], strict=True))
                rep.ratios += [
                    ratio(f"train loop / bare step ({tag})", loop_bare, 0.9),
                    ratio(f"  same, per CPU-second (load-robust, context) ({tag})", cpu),
                    ratio(f"  policy step / bare step, medians (context) ({tag})",
                          float(np.median(sps["pw"]) / np.median(sps["bw"]))),
                ]  # fmt: skip
                if amp == auto:  # the auto choice's own row (the same measurement)
                    rep.ratios.append(ratio(f"train loop / bare step ({size} px, amp auto -> "
                                            f"{tag.split(', ')[1]})", loop_bare, 0.9))  # fmt: skip
    rep.notes += [
        "train loop = per optimiser step of geopeg.train.train(), timed from outside at each "
        "progress-bar update (CallClock on tqdm.update), after one logging window of warm-up "
        "steps; a bare-network step runs inside every update, outside the loop's timed gap, "
        "so loop and bare steps alternate one to one; loop / bare is the median over those "
        f"pairs of each pair's quotient ({rounds} rounds of {windows * per} pairs), robust to "
        "a machine whose speed drifts; the policy step is timed after the loop in each round",
        "per CPU-second: process CPU time instead of wall time (other processes' load does "
        "not count; torch's own spinning threads do)",
        "dataset: scripted-expert demos collected here (kinematic, XZTYZR), "
        f"recorded at {max(sizes)} px and resized once at load",
        f"amp auto on this machine: {auto} ({reason})",
    ]
    return rep
