"""BC-MLP: per-frame features ``(B, T, F)`` -> MLP -> raw action ``(B, T, out_dim)``."""

from __future__ import annotations

import torch
from torch import nn

from geopeg.policies.bc import BCPolicy
from geopeg.policies.bc_mlp.config import BCMLPConfig


class BCMLP(BCPolicy):
    """Behaviour cloning with an MLP head; sees one frame (``window().obs_steps == 1``)."""

    cfg: BCMLPConfig

    def _build_head(self, in_dim: int, out_dim: int) -> None:
        layers: list[nn.Module] = []
        for width in self.cfg.hidden:
            layers += [nn.Linear(in_dim, width), nn.ReLU()]
            in_dim = width
        layers.append(nn.Linear(in_dim, out_dim))
        self.head = nn.Sequential(*layers)

    def _head(self, feats: torch.Tensor) -> torch.Tensor:
        return self.head(feats)  # (B, T, F) -> (B, T, out)
