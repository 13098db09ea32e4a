"""Timing of the scene: ``python -m geopeg.envs.bench [--renderer tiny|egl] [-n 30]``.

Prints CPU milliseconds (process time, robust to a shared machine) per: rendering the three
views (84 and 224 px), the physics of one policy step (24 substeps at 240 Hz, both arms
moving), IK for both arms, a full ``env.step`` and a reset, in both physics modes, measured at
the align pose (objects in view of every camera).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

from geopeg import geometry as g
from geopeg.envs.peg_in_hole import PegInHoleEnv


def _ms(fn: Callable[[], object], n: int) -> float:
    fn()  # warm-up
    t = time.process_time()
    for _ in range(n):
        fn()
    return (time.process_time() - t) / n * 1e3


def _measure(physics: str, size: int, renderer: str, n: int) -> dict[str, float]:
    env = PegInHoleEnv(physics=physics, image_size=size, renderer=renderer)
    env.reset(seed=0)
    sc = env.scene
    align, near = env.expert_targets(0.15), env.expert_targets(0.10)
    for _ in range(8):
        env.step(align)
    out = {f"{physics}/render_3_views_{size}px": _ms(sc.render, n)}
    targets = [near, align]  # alternate so that every step really moves the arms
    out[f"{physics}/env_step_{size}px"] = _ms(lambda: env.step(targets.reverse() or targets[0]), n)
    if size == 84:
        qs = [{a: q + 0.05 for a, q in sc.q.items()}, {a: q.copy() for a, q in sc.q.items()}]
        out[f"{physics}/physics_per_policy_step"] = _ms(lambda: sc.step(qs.reverse() or qs[0]), n)
        arms = zip(("left", "right"), g.split_arms(near), strict=True)
        poses = {a: g.vec9_to_transform(v) for a, v in arms}
        out["ik_both_arms"] = _ms(lambda: [env._ik(a, t) for a, t in poses.items()], n)
        out[f"{physics}/reset"] = _ms(lambda: env.reset(seed=1), 10)
    env.close()
    return out


def bench(renderer: str = "tiny", n: int = 30) -> dict[str, float]:
    """Milliseconds per operation, keyed ``"<physics>/<what>"``."""
    out: dict[str, float] = {}
    for physics in ("contact", "kinematic"):
        for size in (84, 224):
            out.update(_measure(physics, size, renderer, n))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--renderer", default="tiny", choices=("tiny", "egl"))
    ap.add_argument("-n", type=int, default=30)
    args = ap.parse_args()
    for k, v in bench(args.renderer, args.n).items():
        print(f"{k:36s} {v:8.2f} ms")


if __name__ == "__main__":
    main()
