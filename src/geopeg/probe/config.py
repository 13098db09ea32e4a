"""``ProbeConfig`` (the ``geopeg probe`` flags) and its resolution against a trained run.

Settings left at ``None`` come from the run given with ``--run`` (its policy's encoder,
width, pooling, views, image size and augmentation; its dataset's variation), else from the
``cpu`` presets of the published grids (slim ResNet-18 at width 16 with spatial softmax,
84 px, the three views, a 4 px random shift) on ZR.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

from geopeg.envs.config import EnvConfig
from geopeg.errors import GeopegError
from geopeg.policies import PolicyConfig, load_policy, validate_config, with_policy
from geopeg.sim.layout import VIEWS
from geopeg.validate import (
    COUNT,
    IMAGE_SIZE,
    NON_NEGATIVE_INT,
    POSITIVE,
    SEED,
    Limit,
    Limits,
    check_fields,
)

PROBES = ("frozen", "run", "trainable")
HEADS = ("linear", "mlp")
DEFAULTS = {"encoder": "resnet18-slim", "width": 16, "pool": "default", "views": VIEWS,
            "image_size": 84, "shift_pad": 4, "variation": "ZR"}  # fmt: skip


@dataclass
class ProbeConfig:
    """Probe what an image encoder's features hold of the grasp: the quarter turn, the peg
    arm and each arm's offsets, on labelled resets (no rollouts)."""

    out: Path | None = None
    """Probe folder to write (summary.json, probe.md/.csv, config.json, probes/)."""
    run: Path | None = None
    """A trained run folder (geopeg train): probe its policy's encoder; its settings become
    the defaults of the settings below."""
    checkpoint: Literal["best", "last"] = "last"
    """With --run: which checkpoint under <run>/checkpoints/ to load."""
    probes: tuple[str, ...] = ()
    """Which probes: frozen (heads on a frozen encoder: pretrained weights, or a random
    initialisation as the floor), run (heads on --run's encoder), trainable (the encoder
    trained end to end on the labels). Default: run with --run, else frozen trainable."""
    encoder: str | None = None
    """Encoder (geopeg.policies.ENCODERS); default: the run's, else resnet18-slim."""
    encoder_weights: str | None = None
    """Pretrained weights file (else looked up in $GEOPEG_WEIGHTS and library caches)."""
    width: int | None = None
    """resnet18-slim base width; default: the run's, else 16 (the cpu presets')."""
    pool: str | None = None
    """From-scratch ResNets: avg, spatial-softmax or default (spatial-softmax for -slim)."""
    views: tuple[str, ...] | None = None
    """Camera views; default: the run's, else top left_wrist right_wrist."""
    image_size: int | None = None
    """Image side (px) the env renders; default: the run's, else 84."""
    variation: str | None = None
    """Variation of the resets; default: the run's, else ZR."""
    num_train: int = 4000
    """Training resets (seeds 20_000_000 + i)."""
    num_test: int = 1000
    """Held-out resets drawn (seeds 21_000_000 + i)."""
    split: Literal["seeds", "scenes"] = "seeds"
    """seeds: every held-out reset is scored (in ZR they repeat the training resets' 156
    scenes); scenes: a quarter of each shape and peg arm's turn pairs is held out, training
    keeps the other pairs' resets and only the held-out pairs' resets are scored."""
    heads: tuple[str, ...] = HEADS
    """Heads fitted on frozen features: linear and/or mlp (one hidden layer)."""
    hidden: int = 256
    """Hidden width of the mlp heads (also the trainable probe's head)."""
    head_steps: int = 500
    """Full-batch Adam steps fitting each frozen head (the best step on a validation tenth
    of the training resets is kept)."""
    steps: int = 1000
    """Trainable probe: optimiser steps."""
    batch_size: int = 32
    """Trainable probe: resets per step."""
    lr: float = 1e-3
    """Trainable probe: peak learning rate (AdamW, cosine decay)."""
    shift_pad: int | None = None
    """Trainable probe: random-shift augmentation (px), as in training; default: the run's,
    else 4."""
    amp: str = "auto"
    """Autocast: auto (bf16 where the CPU/GPU computes it natively), bf16 or none."""
    device: str = "auto"
    """auto (cuda when torch sees a GPU), cpu or cuda."""
    threads: int = 0
    """torch intra-op threads (0 = torch's default)."""
    seed: int = 0
    """Seed of the random initialisation, the heads and the trainable probe's batches."""
    cache: Path | None = None
    """Folder of cached labelled resets; default $GEOPEG_PROBE_CACHE or ~/.cache/geopeg/probes."""
    progress: bool = True
    """Print progress lines."""

    LIMITS: ClassVar[Limits] = {
        "width": COUNT.or_none(), "image_size": IMAGE_SIZE.or_none(), "num_test": COUNT,
        "num_train": Limit(integer=True, ge=10, unit="a tenth of them validates the heads"),
        "hidden": COUNT, "head_steps": COUNT, "steps": COUNT, "batch_size": COUNT,
        "lr": POSITIVE, "shift_pad": NON_NEGATIVE_INT.or_none(), "threads": NON_NEGATIVE_INT,
        "seed": SEED,
    }  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self)  # every numeric field (geopeg.validate)
        bad = [p for p in self.probes if p not in PROBES]
        if bad or len(set(self.probes)) != len(self.probes):
            raise GeopegError(f"bad --probes {list(self.probes)}; choose distinct ones of "
                              f"{', '.join(PROBES)}")  # fmt: skip
        bad = [h for h in self.heads if h not in HEADS]
        if bad or not self.heads:
            raise GeopegError(f"bad --heads {list(self.heads)}; choose from {', '.join(HEADS)}")


@dataclass(frozen=True)
class Resolved:
    """What a probe runs: the env of its resets, the encoder stack's config, its probes."""

    env: EnvConfig
    stack: PolicyConfig
    probes: tuple[str, ...]
    run: Path | None
    run_label: dict[str, Any]

    def key(self) -> dict[str, Any]:
        """What decides the numbers (a resumed probe must match it)."""
        return {"env": self.env.to_dict(), "stack": self.stack.to_dict(),
                "run": None if self.run is None else str(self.run)}  # fmt: skip


def _run_settings(cfg: ProbeConfig) -> tuple[dict[str, Any], dict[str, Any], EnvConfig]:
    """The run's encoder settings, its label and its env (a one-line error if not a run)."""
    from geopeg.evaluate.run_folder import resolve_env_config, run_label

    run = Path(cfg.run)
    ckpt = run / "checkpoints" / cfg.checkpoint
    if not (ckpt / "config.json").is_file():
        raise GeopegError(f"--run {run}: no checkpoint {ckpt} (config.json + model.safetensors);"
                          " is it a run folder from geopeg train?")  # fmt: skip
    pc = load_policy(ckpt).cfg
    env = resolve_env_config(run, None, "kinematic")
    settings = {"encoder": pc.encoder, "width": pc.encoder_width or 32, "pool": pc.encoder_pool,
                "views": tuple(pc.views), "image_size": pc.image_size,
                "shift_pad": pc.shift_pad, "variation": env.variation}  # fmt: skip
    label = {**run_label(run), "checkpoint": str(ckpt)}
    label["policy"] = label.get("policy") or pc.policy  # a run without config.json
    return settings, label, env


def resolve(cfg: ProbeConfig) -> Resolved:
    """The settings a probe runs with, defaults filled from ``--run`` or ``DEFAULTS``."""
    probes = cfg.probes or (("run",) if cfg.run else ("frozen", "trainable"))
    if "run" in probes and cfg.run is None:
        raise GeopegError("--probes run needs --run RUN_DIR (a folder from geopeg train)")
    base, label, env = dict(DEFAULTS), {}, EnvConfig()
    if cfg.run is not None:
        base, label, env = _run_settings(cfg)
    given = {k: getattr(cfg, k) for k in DEFAULTS if getattr(cfg, k) is not None}
    if cfg.run is not None and "run" in probes:
        # The run's encoder sees its own views at its own size: anything else is not its input.
        for k in ("views", "image_size"):
            if k in given and str(given[k]) != str(base[k]):
                raise GeopegError(f"--{k.replace('_', '-')} {given[k]} differs from the run's "
                                  f"{base[k]}, which its encoder takes; drop the flag")  # fmt: skip
    s = {**base, **given}
    stack = PolicyConfig(
        encoder=s["encoder"], encoder_weights=cfg.encoder_weights, encoder_pool=s["pool"],
        encoder_width=s["width"], views=tuple(s["views"]), use_proprio=False,
        image_size=s["image_size"], shift_pad=s["shift_pad"],
    )  # fmt: skip
    validate_config(with_policy(stack, "bc-mlp"))  # the checks every policy's encoder passes
    fields = {"variation": s["variation"], "views": tuple(s["views"]),
              "image_size": s["image_size"], "physics": "kinematic"}  # fmt: skip
    env = EnvConfig.from_dict({**env.to_dict(), **fields})  # validated; resets ignore physics
    return Resolved(env, stack, tuple(probes), cfg.run, label)


def resolved_dict(r: Resolved) -> dict[str, Any]:
    """JSON-able form of a ``Resolved`` (saved in config.json and summary.json)."""
    return {**r.key(), "probes": list(r.probes), "run_label": r.run_label}
