"""Training configuration and its presets.

``paper``: the paper's setting — Adam, lr 1e-3, batch 16, 50k steps, 224 px, ResNet-18 from
scratch, BC-MLP [1024, 1024], 6-D rotations + MSE.

``cpu``: what trains a useful policy in minutes on two CPU cores (AMX-bf16): 84 px images,
batch 32, bf16 autocast, a cosine learning-rate decay over 5000 steps, and a *slim* ResNet-18
(the same 2-2-2-2 basic-block layout at a quarter of the width, 16-32-64-128 channels, ~1/16
of the FLOPs) ending in a spatial-softmax keypoint layer instead of global average pooling.
The spatial softmax keeps *where* the objects are, which the XT/ZT/YR grasp offsets are
about; the narrow width buys the step count (~380 samples/s, 5000 steps in ~7 min on two
idle cores; 200 XT demos -> 0.950 +- 0.054 success in contact physics over 3 x 40 episodes,
as ``geopeg quickstart`` runs it).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import tyro

from geopeg.errors import GeopegError
from geopeg.policies import PolicyConfig


@dataclass
class TrainConfig:
    """Train a policy on an HDF5 dataset of demonstrations."""

    data: Path | None = None
    """HDF5 dataset (robomimic layout, from 'geopeg collect')."""
    out: Path | None = None
    """Run folder to create (config.json, env_args.json, checkpoints/, tb/, train_state.pt)."""
    model: Annotated[PolicyConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=PolicyConfig)
    """Policy network."""
    preset: str = "paper"
    """Preset the defaults came from: paper or cpu (set with --preset before other flags)."""
    steps: int = 50_000
    """Optimiser steps."""
    batch_size: int = 16
    """Samples (windows, for bc-rnn) per step."""
    lr: float = 1e-3
    """Adam learning rate (peak, with --lr-schedule cosine)."""
    lr_schedule: str = "constant"
    """Learning-rate schedule: constant (the paper's) or cosine (decays to 0 at --steps)."""
    weight_decay: float = 0.0
    """Adam weight decay."""
    seed: int = 0
    """Seed for initialisation, sampling and augmentation."""
    amp: str = "bf16"
    """Autocast dtype on CPU: bf16 (AMX) or none (fp32)."""
    device: str = "cpu"
    """Where to train: cpu, cuda, or auto (cuda if available)."""
    channels_last: bool = True
    """Use channels_last memory for convolutions (faster on CPU)."""
    threads: int = 0
    """torch intra-op threads (0 = torch's default)."""
    log_every: int = 50
    """Log training scalars every N steps."""
    eval_every: int = 1000
    """Validation loss (and best checkpoint) every N steps."""
    checkpoint_every: int = 1000
    """Save checkpoints/last + train_state.pt every N steps."""
    val_max_frames: int = 512
    """Validation uses at most this many frames, spread evenly over the valid demos."""
    resume: bool = False
    """Continue the run in --out from checkpoints/last (its saved config wins)."""
    progress: bool = True
    """Show a tqdm progress bar."""


def paper_preset() -> TrainConfig:
    return TrainConfig(
        preset="paper",
        model=PolicyConfig(encoder="resnet18", image_size=224, hidden=(1024, 1024)),
        steps=50_000,
        batch_size=16,
        lr=1e-3,
    )


def cpu_preset() -> TrainConfig:
    return TrainConfig(
        preset="cpu",
        model=PolicyConfig(
            encoder="resnet18-slim",
            encoder_width=16,
            image_size=84,
            shift_pad=4,
            hidden=(1024, 1024),
        ),
        steps=5_000,
        batch_size=32,
        lr=1e-3,
        lr_schedule="cosine",
        eval_every=500,
        checkpoint_every=500,
    )


PRESETS = {"paper": paper_preset, "cpu": cpu_preset}


def preset(name: str) -> TrainConfig:
    if name not in PRESETS:
        raise GeopegError(f"unknown preset {name!r}; valid presets: {', '.join(PRESETS)}")
    return PRESETS[name]()


def config_from_dict(d: dict) -> TrainConfig:
    """Inverse of ``provenance.config_to_dict`` for a TrainConfig (used by --resume)."""
    d = dict(d)
    d["model"] = PolicyConfig.from_dict(d.get("model", {}))
    for key in ("data", "out"):
        if d.get(key) is not None:
            d[key] = Path(d[key])
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    return TrainConfig(**{k: v for k, v in d.items() if k in names})
