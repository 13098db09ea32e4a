"""Where a probe's features come from: an encoder stack built as a policy builds its own (a
random initialisation or pretrained weights), or a trained run's policy.

Both encode observations with the policy's own code (``PolicyModule.features``: the views resized
to the policy's image size, one shared encoder or one per view, the random-shift
augmentation in training mode only), so a probe sees exactly what a policy's head sees.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from geopeg.policies import ENCODERS, PolicyConfig, PolicyModule, load_policy
from geopeg.probe.labels import LabelledSet
from geopeg.train.precision import autocast

PROPRIO_DIM = 18


class EncoderStack(PolicyModule):
    """A policy's observation encoding and nothing else (no head, no proprio): built from a
    ``PolicyConfig`` with ``use_proprio=False``."""

    stat_names = ("proprio_mean", "proprio_std")

    def _build(self, in_dim: int) -> None:
        """No head: the probe's heads live beside the stack."""


def encoder_stack(cfg: PolicyConfig, seed: int, trainable: bool) -> EncoderStack:
    """A fresh stack of ``cfg`` (seeded initialisation; pretrained weights loaded when the
    encoder has them, else a one-line GeopegError). A trainable pretrained encoder is
    fine-tuned (not frozen); a frozen probe runs it in eval mode without gradients anyway."""
    pretrained = ENCODERS[cfg.encoder][1]
    torch.manual_seed(seed)
    return EncoderStack(dataclasses.replace(cfg, frozen=pretrained and not trainable))


def run_policy(checkpoint: Path) -> PolicyModule:
    """A trained run's policy in eval mode (its EMA encoders where it keeps them)."""
    policy = load_policy(checkpoint)
    policy.eval()
    return policy


def image_dim(model: PolicyModule) -> int:
    """Width of the image part of ``model.features``: embed_dim x views."""
    return model.feat_dim - (PROPRIO_DIM if model.cfg.use_proprio else 0)


def image_features(model: PolicyModule, images: dict[str, torch.Tensor]) -> torch.Tensor:
    """Image features ``(B, F)`` of uint8 images ``{view: (B, H, W, 3)}``, as the policy's head
    would get them (its proprio part, fed zeros here, is cut off)."""
    batch: dict[str, torch.Tensor] = {v: images[v] for v in model.cfg.views}
    if model.cfg.use_proprio:
        b = next(iter(batch.values())).shape[0]
        batch["proprio"] = torch.zeros(b, PROPRIO_DIM)
    return model.features(batch)[:, -1, : image_dim(model)]


def batch_images(
    data: LabelledSet, views: tuple[str, ...], idx: np.ndarray
) -> dict[str, torch.Tensor]:
    """uint8 ``{view: (B, H, W, 3)}`` tensors of resets ``idx`` (copied out of the mmap)."""
    return {v: torch.from_numpy(np.ascontiguousarray(data.frames(v, idx))) for v in views}


@torch.no_grad()
def extract(
    model: PolicyModule,
    data: LabelledSet,
    precision: str = "none",
    device: torch.device | None = None,
    batch: int = 64,
    progress: Callable[[int, int], None] | None = None,
) -> np.ndarray:
    """Features ``(N, F)`` float32 of every reset of ``data`` (eval mode: no augmentation)."""
    device = device or torch.device("cpu")
    was = model.training
    model.eval()
    out = np.empty((len(data), image_dim(model)), np.float32)
    try:
        for i in range(0, len(data), batch):
            idx = np.arange(i, min(i + batch, len(data)))
            imgs = {k: v.to(device) for k, v in batch_images(data, model.cfg.views, idx).items()}
            with autocast(precision, device):
                out[idx] = image_features(model, imgs).float().cpu().numpy()
            if progress is not None:
                progress(idx[-1] + 1, len(data))
    finally:
        model.train(was)
    return out
