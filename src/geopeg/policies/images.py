"""Image preprocessing shared by training and rollouts, and the random-shift augmentation.

Images travel as uint8 ``(..., H, W, 3)`` (as the env and the HDF5 store them) and become
float only inside the model, one batch at a time.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def resize_uint8(images: np.ndarray | torch.Tensor, size: int) -> torch.Tensor:
    """uint8 ``(N, H, W, 3)`` -> uint8 ``(N, size, size, 3)`` (antialiased bilinear).

    Training resizes its whole dataset once with this and rollouts resize each frame with it,
    so both see identical pixels for the same scene.
    """
    x = torch.as_tensor(images)
    if x.shape[-3:-1] == (size, size):
        return x
    f = x.permute(0, 3, 1, 2).float()
    f = F.interpolate(f, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
    return f.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous()


def to_float_nchw(images: torch.Tensor) -> torch.Tensor:
    """uint8 ``(N, H, W, 3)`` -> float ``(N, 3, H, W)`` in [0, 1].

    The permuted view of an NHWC tensor *is* channels_last memory, which the CPU
    convolutions prefer, so no copy is made beyond the dtype conversion.
    """
    return images.permute(0, 3, 1, 2).float().div_(255.0)


def random_shift(
    x: torch.Tensor, pad: int, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Random-shift augmentation (DrQ / robomimic / diffusion_policy style): replicate-pad
    ``x (N, C, H, W)`` by ``pad`` pixels and crop back to ``H x W`` at an independent random
    integer offset per image, vectorised with one ``grid_sample``."""
    if pad <= 0:
        return x
    n, _, h, w = x.shape
    padded = F.pad(x, (pad, pad, pad, pad), mode="replicate")
    hp, wp = h + 2 * pad, w + 2 * pad
    # Pixel-centre coordinates of the top-left h x w window in normalised [-1, 1] units.
    ys = torch.linspace(-1 + 1 / hp, 1 - 1 / hp, hp, device=x.device)[:h]
    xs = torch.linspace(-1 + 1 / wp, 1 - 1 / wp, wp, device=x.device)[:w]
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    base = torch.stack([gx, gy], dim=-1).unsqueeze(0)  # (1, h, w, 2), grid_sample wants (x, y)
    shift = torch.randint(0, 2 * pad + 1, (n, 1, 1, 2), generator=generator, device=x.device)
    scale = torch.tensor([2.0 / wp, 2.0 / hp], device=x.device)
    grid = base + shift.to(x.dtype) * scale
    out = F.grid_sample(padded, grid.to(padded.dtype), mode="nearest", align_corners=False)
    return out.contiguous(memory_format=torch.channels_last)  # what the CPU convolutions like
