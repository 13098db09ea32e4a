"""Evaluation: episodes per minute with 1 and 2 Ray workers, and policy inference latency.

Rollouts go through ``geopeg.evaluate.evaluate_policy`` with a policy factory that loads a
saved policy (``load_policy``), as ``geopeg eval`` does. The policy is an untrained ResNet-18
BC-MLP with real normalisation statistics: it never succeeds, so every episode runs exactly
``max_steps`` steps, which keeps the work per episode equal across worker counts.

Both worker counts run on Ray (1 worker is given the running Ray's address; each actor uses
one torch thread), so the ratio compares like with like. One-off costs are excluded as in
the collection benchmark: paired runs of two episode counts with the same seeds, and the
extra episodes' time is the steady state.
"""

from __future__ import annotations

import functools
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import Report, marginal_rates, scaling_ratio, summarize


def _save_policy(out: Path, size: int, encoder: str) -> Path:
    """An untrained BC-MLP with normalisation stats from expert-like poses, saved."""
    import torch

    from geopeg.envs.peg_in_hole import PegInHoleEnv
    from geopeg.policies import PolicyConfig, compute_stats, make_policy

    torch.manual_seed(0)
    policy = make_policy(PolicyConfig(encoder=encoder, image_size=size))
    env = PegInHoleEnv(image_size=size, physics="kinematic")
    prop = np.stack([env.reset(seed=s)[0]["proprio"] for s in range(8)])
    env.close()
    policy.set_normalization(compute_stats(prop, prop, "absolute"))
    return policy.save_pretrained(out)


def latency_ms(policy_dir: Path, size: int, repeats: int, threads: int | None) -> list[float]:
    """Milliseconds of ``policy.act`` on one real env observation, per call."""
    import torch

    from geopeg.envs.peg_in_hole import PegInHoleEnv
    from geopeg.policies import load_policy

    old = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        policy = load_policy(policy_dir)
        env = PegInHoleEnv(image_size=size, physics="kinematic")
        obs, _ = env.reset(seed=0)
        env.close()
        policy.reset()
        for _ in range(3):
            policy.act(obs)
        out = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            policy.act(obs)
            out.append(1e3 * (time.perf_counter() - t0))
        return out
    finally:
        torch.set_num_threads(old)


def _episodes(policy_dir: Path, env_cfg, n: int, max_steps: int, workers: int, address) -> float:
    from geopeg.evaluate import evaluate_policy
    from geopeg.policies import load_policy

    t0 = time.perf_counter()
    res = evaluate_policy(functools.partial(load_policy, str(policy_dir)), env_cfg, seeds=(0,),
                          episodes=n, max_steps=max_steps, workers=workers,
                          ray_address=address)  # fmt: skip
    seconds = time.perf_counter() - t0
    assert len(res) == n, f"expected {n} episodes, got {len(res)}"
    return seconds


def run(
    sizes: tuple[int, int] = (2, 16),
    repeats: int = 3,
    max_steps: int = 30,
    image_size: int = 84,
    latency_sizes: tuple[int, ...] = (84, 224),
    latency_repeats: int = 20,
    encoder: str = "resnet18",
    ray_address: str | None = None,
) -> Report:
    """``sizes``: episodes of the small and the big run of each pair. ``ray_address``: the
    running Ray (None skips the worker-scaling part and times 1 worker in-process)."""
    import torch

    from geopeg.envs.config import EnvConfig

    small, big = sizes
    rep = Report(
        "evaluation",
        meta={"policy": f"{encoder} bc-mlp, untrained", "image_size": image_size,
              "physics": "contact", "max_steps": max_steps, "episodes_small_big": list(sizes),
              "repeats": repeats, "torch_threads": torch.get_num_threads()},
    )  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="geopeg-bench-eval-") as tmp:
        tmp = Path(tmp)
        for size in latency_sizes:
            pdir = _save_policy(tmp / f"policy_{size}", size, encoder)
            for threads in dict.fromkeys((1, torch.get_num_threads())):
                rep.measures.append(
                    summarize(f"policy.act latency, {size} px, {threads} thread(s)", "ms",
                              latency_ms(pdir, size, latency_repeats, threads))
                )  # fmt: skip
        pdir = tmp / f"policy_{image_size}"
        if not pdir.exists():
            pdir = _save_policy(pdir, image_size, encoder)
        env_cfg = EnvConfig(variation="XZTYZR", image_size=image_size, physics="contact",
                            max_steps=max_steps)  # fmt: skip
        counts = (1, 2) if ray_address else (1,)
        pairs: dict[int, dict[str, list]] = {w: {"small": [], "big": []} for w in counts}
        _episodes(pdir, env_cfg, 1, 2, 1, ray_address)  # warm-up (imports, caches)
        for _ in range(repeats):
            for w in counts:
                for key, n in (("small", small), ("big", big)):
                    pairs[w][key].append((n, _episodes(pdir, env_cfg, n, max_steps, w,
                                                       ray_address)))  # fmt: skip
        rates = {}
        for w in counts:
            rates[w], fixed = marginal_rates(pairs[w]["small"], pairs[w]["big"])
            where = "Ray" if ray_address else "in-process"
            rep.measures += [
                summarize(f"eval, {w} worker(s) ({where}), steady state", "episodes/min",
                          [60 * r for r in rates[w]], note=f"{max_steps} steps each"),
                summarize(f"  eval, {w} worker(s), policy steps per second", "steps/s",
                          [max_steps * r for r in rates[w]]),
                summarize(f"  eval, {w} worker(s), fixed cost per job", "s", fixed,
                          note="actor start-up, policy load (excluded above)"),
            ]  # fmt: skip
        if ray_address:
            rep.ratios.append(scaling_ratio("eval 2 Ray workers / 1 Ray worker (steady state)",
                                            rates[1], rates[2]))  # fmt: skip
    rep.notes += [
        f"steady state = (t({big} episodes) - t({small} episodes)) with the same seeds: "
        "excludes Ray actor start-up and the policy load per worker; Ray is started once "
        "before timing (ray.init excluded)",
        "latency: policy.act on one real 3-view observation (resize, encoder, head, "
        "Gram-Schmidt), after 3 warm-up calls",
    ]
    if not ray_address:
        rep.notes.append("Ray parts skipped (--no-ray): 1 worker in-process only")
    return rep
