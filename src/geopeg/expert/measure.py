"""Measure the scripted expert's success rate per variation, physics mode and shape.

``python -m geopeg.expert.measure --seeds 200`` runs seeds ``first_seed .. first_seed +
seeds - 1`` for every paper variation in both physics modes and both alignment rules (rendering one tiny view: images do not affect success) and
prints a table plus every failure (seed, shape, final errors) so that it can be reproduced
with ``env.reset(seed=...)``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections import Counter
from pathlib import Path
from typing import ClassVar

from geopeg.envs.config import ALIGN_RULES, PAPER_VARIATIONS, EnvConfig
from geopeg.expert.scripted import ExpertConfig, ScriptedExpert, expert_episode
from geopeg.validate import COUNT, SEED, Limits, check_fields


@dataclasses.dataclass
class MeasureConfig:
    """Expert success over seeds 0..seeds-1 for each variation and physics mode."""

    seeds: int = 200
    """Episodes per variation, physics mode and alignment rule."""
    first_seed: int = 0
    """Seed of the first episode (pick others than the tests' 0..199 to check unseen seeds)."""
    variations: tuple[str, ...] = PAPER_VARIATIONS
    """Task variations to measure."""
    physics: tuple[str, ...] = ("kinematic", "contact")
    """Physics modes to measure."""
    align: tuple[str, ...] = ALIGN_RULES
    """Alignment rules to measure (paper, relative)."""
    clearance: float = 0.004
    """Peg/pocket clearance (m): the paper's sets use 0.004 and 0.002."""
    turned45: bool = False
    """Measure on the harder set of shapes turned 45 degrees."""
    out: Path | None = None
    """Optional JSON file for the results."""
    expert: ExpertConfig = dataclasses.field(default_factory=ExpertConfig)
    """Expert settings."""

    LIMITS: ClassVar[Limits] = {
        "seeds": COUNT, "first_seed": SEED, "clearance": EnvConfig.LIMITS["clearance"]
    }  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self)


def measure(cfg: MeasureConfig) -> list[dict]:
    from geopeg.envs.peg_in_hole import PegInHoleEnv

    rows = []
    runs = [(a, p, v) for a in cfg.align for p in cfg.physics for v in cfg.variations]
    for align, physics, variation in runs:
        env = PegInHoleEnv(
            EnvConfig(
                variation=variation,
                physics=physics,
                image_size=16,
                views=("top",),
                clearance=cfg.clearance,
                turned45=cfg.turned45,
                align=align,
            )
        )
        expert, t0 = ScriptedExpert(cfg.expert), time.perf_counter()
        per_shape, ok_shape, failures, frames = Counter(), Counter(), [], []
        for seed in range(cfg.first_seed, cfg.first_seed + cfg.seeds):
            recorded, _, info = expert_episode(env, expert, seed, max_frames=40)
            shape = str(info["shape"])
            stats = {
                "seed": seed,
                "success": bool(info["is_success"]),
                "frames": len(recorded),
                "trans_err": float(info["trans_err"]),
                "rot_err": float(info["rot_err"]),
            }
            per_shape[shape] += 1
            if stats["success"]:
                ok_shape[shape] += 1
                frames.append(stats["frames"])
            else:
                failures.append({"shape": shape, **stats})
        env.close()
        ok = sum(ok_shape.values())
        rows.append(
            {
                "variation": variation,
                "align": align,
                "clearance": cfg.clearance,
                "turned45": cfg.turned45,
                "physics": physics,
                "seeds": cfg.seeds,
                "success": ok,
                "rate": ok / cfg.seeds,
                "frames_min": min(frames, default=0),
                "frames_max": max(frames, default=0),
                "by_shape": {s: f"{ok_shape[s]}/{n}" for s, n in sorted(per_shape.items())},
                "failures": failures,
                "seconds": time.perf_counter() - t0,
            }
        )
        r = rows[-1]
        print(
            f"{align:8s} {physics:9s} {variation:7s} {ok}/{cfg.seeds} = {r['rate']:.3f}  frames "
            f"{r['frames_min']}-{r['frames_max']}  {r['seconds']:.0f}s  "
            f"fails {[(f['seed'], f['shape']) for f in failures][:8]}",
            flush=True,
        )
    if cfg.out is not None:
        cfg.out.parent.mkdir(parents=True, exist_ok=True)
        cfg.out.write_text(json.dumps(rows, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    import tyro

    measure(tyro.cli(MeasureConfig))
