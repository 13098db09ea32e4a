"""Training-step probe: ``python -m geopeg.train.bench [--preset cpu] [--levers] ...``.

Times full optimiser steps (sampling excluded: fixed random uint8 batches) of a preset's
policy and prints samples/s. ``--levers`` measures one speed lever at a time against the
preset's plain fp32 step — channels_last memory, bf16 autocast, fused Adam,
``torch.compile`` of the encoder (its compile time too), intra-op threads — so a figure says
what each is worth on *this* CPU (printed in the header: AMX / AVX512-BF16 decide bf16).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch

from geopeg.policies import compute_stats, make_policy
from geopeg.train.precision import autocast, machine_line


@dataclasses.dataclass(frozen=True)
class Lever:
    """One configuration of the step; defaults are the plain fp32 baseline."""

    name: str
    amp: str = "none"
    channels_last: bool = False
    fused_adam: bool = False
    compile: bool = False
    threads: int = 0


LEVERS = (
    Lever("fp32 baseline"),
    Lever("channels_last", channels_last=True),
    Lever("channels_last + fused Adam", channels_last=True, fused_adam=True),
    Lever("channels_last + bf16 autocast", amp="bf16", channels_last=True),
    Lever("channels_last + torch.compile(encoder)", channels_last=True, compile=True),
    Lever("channels_last, 1 thread", channels_last=True, threads=1),
)


def bench(model, batch: int, lever: Lever, steps: int, warmup: int) -> dict[str, float]:
    """``{"sps": wall samples/s, "per_cpu_s": samples per process CPU-second,
    "warmup_s": seconds of the warm-up steps (compile time included)}``."""
    threads = torch.get_num_threads()
    if lever.threads:
        torch.set_num_threads(lever.threads)
    try:
        torch.manual_seed(0)
        policy = make_policy(model)
        rng = np.random.default_rng(0)
        prop = rng.normal(size=(256, 18)).astype(np.float32)
        policy.set_normalization(compute_stats(prop, prop + 0.01, policy.cfg.action))
        if lever.channels_last:
            policy = policy.to(memory_format=torch.channels_last)
        if lever.compile:
            for key in list(policy.encoders):
                policy.encoders[key] = torch.compile(policy.encoders[key])
        params = [p for p in policy.parameters() if p.requires_grad]
        opt = torch.optim.Adam(params, lr=1e-4, fused=lever.fused_adam or None)
        w = policy.window
        size = model.image_size
        b = {v: torch.randint(0, 255, (batch, w.obs_steps, size, size, 3), dtype=torch.uint8)
             for v in model.views}  # fmt: skip
        b["proprio"] = torch.as_tensor(
            rng.normal(size=(batch, w.obs_steps, 18)), dtype=torch.float32
        )
        b["actions"] = torch.as_tensor(
            rng.normal(size=(batch, w.action_steps, 18)), dtype=torch.float32
        )
        b["action_is_pad"] = torch.zeros(batch, w.action_steps, dtype=torch.bool)
        dev = torch.device("cpu")

        def step() -> None:
            with autocast(lever.amp, dev):
                loss = policy.loss(b)["loss"]
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        t0 = time.perf_counter()
        for _ in range(warmup):
            step()
        warm = time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            step()
        n = steps * batch
        return {
            "sps": n / (time.perf_counter() - t0),
            "per_cpu_s": n / (time.process_time() - c0),
            "warmup_s": warm,
        }
    finally:
        torch.set_num_threads(threads)


def main() -> None:
    from geopeg.train.config import preset

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--preset", default="cpu", help="train preset whose model and batch to time")
    ap.add_argument("--size", type=int, default=0, help="image size (0 = the preset's)")
    ap.add_argument("--batch", type=int, default=0, help="batch size (0 = the preset's)")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--levers", action="store_true", help="time each speed lever")
    args = ap.parse_args()
    cfg = preset(args.preset)
    model = cfg.model if not args.size else dataclasses.replace(cfg.model, image_size=args.size)
    batch = args.batch or cfg.batch_size
    print(f"machine: {machine_line()}")
    print(f"preset {args.preset}: {model.policy} {model.encoder} {model.image_size} px, "
          f"batch {batch}, {len(model.views)} views")  # fmt: skip
    levers = LEVERS if args.levers else (Lever("channels_last", channels_last=True),
                                         Lever("channels_last + bf16", "bf16", True))  # fmt: skip
    base = None
    for lever in levers:
        r = bench(model, batch, lever, args.steps, args.warmup)
        base = base or r["sps"]
        print(f"  {lever.name:<40} {r['sps']:7.1f} samples/s ({r['sps'] / base:4.2f}x)  "
              f"{r['per_cpu_s']:7.1f} per CPU-s  warm-up {r['warmup_s']:.1f} s", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
