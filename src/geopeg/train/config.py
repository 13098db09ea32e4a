"""Training configuration and its presets.

``paper``: the paper's setting — Adam, lr 1e-3, batch 16, 50k steps, 224 px, ResNet-18 from
scratch, BC-MLP [1024, 1024], 6-D rotations + MSE.

``cpu``: what trains a useful policy in minutes on any two-core x86 CPU: 84 px images,
batch 32, a cosine learning-rate decay over 2000 steps, and a *slim* ResNet-18 (the same
2-2-2-2 basic-block layout at a quarter of the width, 16-32-64-128 channels, ~1/16 of the
FLOPs) ending in a spatial-softmax keypoint layer instead of global average pooling. The
spatial softmax keeps *where* the objects are, which the XT/ZT/YR grasp offsets are about;
the narrow width buys the step count. Precision is ``auto`` like every preset's: bf16 only on
a CPU with AMX / AVX512-BF16, fp32 elsewhere (where emulated bf16 is 2x slower). Sized on a
CPU without either (Xeon @ 2.0 GHz, AVX-512F; README "Measured"), where the step runs at
~113 samples/s on two cores: 2000 steps keep ``geopeg quickstart`` within 15 minutes there.
On 200 XT demos in contact physics (3 x 40 episodes) 2500 steps gave 0.975 +- 0.020, the
same samples as batch 16 x 5000 steps 0.975 +- 0.020, 3000 steps at 64 px 0.858 +- 0.059;
the former 5000 steps at batch 32 gave 0.950 +- 0.054 but take ~25 min there.

``cpu-recipe``: BC-MLP's best found on the turn variations (results/recipe/): ``cpu`` with
RECIPE_MODEL's three changes, at 256k samples.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Any, ClassVar

import tyro

from geopeg.errors import GeopegError
from geopeg.policies import (
    POLICY_ENTRIES,
    BCMLPConfig,
    PolicyConfig,
    TrainPreset,
    make_policy_config,
    policy_config_from_dict,
)
from geopeg.policies.registry import CPU_CADENCE, CPU_ENCODER
from geopeg.validate import (
    COUNT,
    FRACTION,
    NON_NEGATIVE,
    NON_NEGATIVE_INT,
    POSITIVE,
    SEED,
    Limits,
    check_fields,
)


@dataclass
class TrainConfig:
    """Train a policy on an HDF5 dataset of demonstrations."""

    data: Path | None = None
    """HDF5 dataset (robomimic layout, from 'geopeg collect')."""
    out: Path | None = None
    """Run folder to create (config.json, env_args.json, checkpoints/, tb/)."""
    model: Annotated[PolicyConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=BCMLPConfig)
    """Policy network (its config class is the one of --policy)."""
    preset: str = "paper"
    """Preset the defaults came from (see presets(); set with --preset before other flags)."""
    steps: int = 50_000
    """Optimiser steps."""
    batch_size: int = 16
    """Samples (each the window its policy declares) per step."""
    optimizer: str = "adam"
    """Optimiser: adam (the paper's; weight decay added to the gradient) or adamw (decoupled)."""
    lr: float = 1e-3
    """Peak learning rate (after --warmup-steps; decayed by --lr-schedule cosine)."""
    betas: tuple[float, float] = (0.9, 0.999)
    """Adam(W) betas."""
    lr_schedule: str = "constant"
    """Learning-rate schedule: constant (the paper's) or cosine (decays to 0 at --steps)."""
    warmup_steps: int = 0
    """Linear learning-rate warm-up from 0 over this many steps (then the schedule)."""
    weight_decay: float = 0.0
    """Weight decay of the optimiser."""
    seed: int = 0
    """Seed for initialisation, sampling and augmentation."""
    amp: str = "auto"
    """Autocast precision: auto (bf16 where the CPU/GPU computes it natively: AMX or
    AVX512-BF16 CPUs, bf16 GPUs; else fp32), bf16 or none (fp32) to force it."""
    device: str = "auto"
    """Where to train: auto (cuda when torch sees a GPU, else cpu), cpu or cuda."""
    channels_last: bool = True
    """Use channels_last memory for convolutions (faster on CPU)."""
    threads: int = 0
    """torch intra-op threads (0 = torch's default)."""
    log_every: int = 50
    """Log training scalars every N steps."""
    eval_every: int = 1000
    """Validation loss (and best checkpoint) every N steps."""
    checkpoint_every: int = 1000
    """Save checkpoints/last (weights + trainer state) every N steps."""
    snapshot_steps: tuple[int, ...] = ()
    """Also keep the weights after these steps as checkpoints/step_<N> (a learning curve:
    evaluate each with geopeg eval --checkpoint step_<N>). With a constant --lr-schedule each
    is the model after N steps of one recipe; under cosine an early one is mid-decay."""
    val_max_frames: int = 512
    """Validation uses at most this many frames, spread evenly over the valid demos."""
    resume: bool = False
    """Continue the run in --out from checkpoints/last (its saved config wins)."""
    progress: bool = True
    """Show a tqdm progress bar."""

    LIMITS: ClassVar[Limits] = {
        "steps": COUNT, "batch_size": COUNT, "lr": POSITIVE, "betas": FRACTION,
        "warmup_steps": NON_NEGATIVE_INT, "weight_decay": NON_NEGATIVE, "seed": SEED,
        "threads": NON_NEGATIVE_INT, "log_every": COUNT, "eval_every": COUNT,
        "checkpoint_every": COUNT, "snapshot_steps": COUNT, "val_max_frames": COUNT,
    }  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self)


def paper_preset() -> TrainConfig:
    return TrainConfig(
        preset="paper",
        model=BCMLPConfig(encoder="resnet18", image_size=224, hidden=(1024, 1024)),
        steps=50_000,
        batch_size=16,
        lr=1e-3,
    )


def cpu_preset() -> TrainConfig:
    return TrainConfig(
        preset="cpu",
        model=BCMLPConfig(**CPU_ENCODER, shift_pad=4, hidden=(1024, 1024)),
        steps=2_000,
        batch_size=32,
        lr=1e-3,
        lr_schedule="cosine",
        **CPU_CADENCE,
    )


# The recipe (results/recipe/): the best change to the cpu preset found on ZR x 100
# (results/learning-curves/): no random shift (it hid the in-hand turn), the auxiliary turn
# classifier, and one action head per quarter turn picked by that classifier.
RECIPE_MODEL: Mapping[str, Any] = MappingProxyType(
    {"shift_pad": 0, "turn_aux_weight": 0.1, "turn_mixture": True}
)


def cpu_recipe_preset() -> TrainConfig:
    """``cpu-recipe``: the cpu preset's BC-MLP with RECIPE_MODEL, at 4x its samples (8000 x 32
    = 256k, cosine): about 41 min at the 104 samples/s of a two-core Xeon without AMX."""
    cfg = cpu_preset()
    model = dataclasses.replace(cfg.model, **RECIPE_MODEL)
    return dataclasses.replace(cfg, preset="cpu-recipe", model=model, steps=8_000)


def _policy_preset(policy: str, spec: TrainPreset) -> TrainConfig:
    """The TrainConfig of a preset a policy folder declares (``policies/<name>/config.py``)."""
    names = {f.name for f in dataclasses.fields(TrainConfig)} - {"model", "preset"}
    bad = sorted(set(spec.train) - names)
    if bad:
        raise GeopegError(
            f"preset {spec.name!r} of policy {policy!r} sets unknown TrainConfig field(s) {bad}; "
            f"fix its TrainPreset (valid: {', '.join(sorted(names))})"
        )
    model = make_policy_config(policy, **spec.model)
    return TrainConfig(preset=spec.name, model=model, **dict(spec.train))


# The generic presets (BC-MLP's, and the start of every policy that declares none); each
# policy's own presets come from its folder (geopeg.policies.POLICY_ENTRIES).
GENERIC_PRESETS: dict[str, Callable[[], TrainConfig]] = {
    "paper": paper_preset,
    "cpu": cpu_preset,
    "cpu-recipe": cpu_recipe_preset,
}


def presets() -> dict[str, Callable[[], TrainConfig]]:
    """Every preset by name: the generic ones, then each registered policy's, in order."""
    out = dict(GENERIC_PRESETS)
    for entry in POLICY_ENTRIES.values():
        out.update(
            {p.name: functools.partial(_policy_preset, entry.name, p) for p in entry.presets}
        )
    return out


def preset(name: str) -> TrainConfig:
    """A fresh TrainConfig of preset ``name`` (a one-line error lists the valid names)."""
    table = presets()
    if name not in table:
        raise GeopegError(f"unknown preset {name!r}; valid presets: {', '.join(table)}")
    return table[name]()


def config_from_dict(d: dict) -> TrainConfig:
    """Inverse of ``provenance.config_to_dict`` for a TrainConfig (used by --resume)."""
    d = dict(d)
    d["model"] = policy_config_from_dict(d.get("model", {}))
    for key in ("betas", "snapshot_steps"):
        if isinstance(d.get(key), list):
            d[key] = tuple(d[key])
    for key in ("data", "out"):
        if d.get(key) is not None:
            d[key] = Path(d[key])
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(d) - names)
    if unknown:  # the same rule as EnvConfig.from_dict / policy configs: never drop a setting
        raise GeopegError(f"unknown TrainConfig field(s) {unknown}; valid: {', '.join(names)}")
    return TrainConfig(**d)
