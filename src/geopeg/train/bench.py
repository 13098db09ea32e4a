"""Training throughput probe: ``python -m geopeg.train.bench [--encoder E] [--size S] ...``.

Times full optimiser steps (sampling excluded: random uint8 batches) of a BC policy in fp32
and with bf16 autocast, and prints samples/s for each.
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np
import torch

from geopeg.policies import compute_stats, make_policy


def bench(
    encoder: str, size: int, batch: int, amp: str, steps: int, warmup: int, **model
) -> tuple[float, float]:
    """(wall-clock samples/s, samples per CPU-second of this process) over ``steps``
    optimiser steps after ``warmup`` ones. On a shared machine the second is the steadier
    number: other processes' load does not count against it."""
    torch.manual_seed(0)
    policy = make_policy(encoder=encoder, image_size=size, **model)
    rng = np.random.default_rng(0)
    prop = rng.normal(size=(256, 18)).astype(np.float32)
    policy.set_normalization(compute_stats(prop, prop + 0.01, policy.cfg.action))
    policy = policy.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=1e-4)
    t = policy.seq_len
    b = {
        v: torch.randint(0, 255, (batch, t, size, size, 3), dtype=torch.uint8)
        for v in policy.cfg.views
    }
    b["proprio"] = torch.as_tensor(prop[: batch * t].reshape(batch, t, 18))
    b["actions"] = b["proprio"] + 0.01
    ctx = (
        (lambda: torch.autocast("cpu", dtype=torch.bfloat16))
        if amp == "bf16"
        else contextlib.nullcontext
    )
    for i in range(warmup + steps):
        if i == warmup:
            start, cpu = time.perf_counter(), time.process_time()
        with ctx():
            loss = policy.loss(b)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    n = steps * batch
    return n / (time.perf_counter() - start), n / (time.process_time() - cpu)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--encoder", default="resnet18")
    ap.add_argument("--size", type=int, default=84)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--width", type=int, default=0)
    ap.add_argument("--policy", default="bc-mlp")
    args = ap.parse_args()
    model = {"policy": args.policy}
    if args.width:
        model["encoder_width"] = args.width
    for amp in ("none", "bf16"):
        sps, per_cpu = bench(
            args.encoder, args.size, args.batch, amp, args.steps, args.warmup, **model
        )
        print(
            f"{args.encoder} {args.policy} {args.size}px batch {args.batch} {amp} "
            f"threads {torch.get_num_threads()}: {sps:.1f} samples/s wall, "
            f"{per_cpu:.1f} samples per CPU-second",
            flush=True,
        )


if __name__ == "__main__":
    main()
