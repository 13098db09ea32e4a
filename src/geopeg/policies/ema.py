"""Exponential moving average of a module's weights, kept *inside* the policy.

The copy is an ordinary submodule with ``requires_grad=False``: it travels in the policy's
``state_dict`` (so ``save_pretrained``, ``load_policy`` and ``--resume`` carry it with no
extra files) and the optimiser never sees it (the loop trains ``requires_grad`` parameters
only). diffusers' ``EMAModel`` keeps its shadow weights in a Python list outside the module,
which would need a second checkpoint format beside ours; this is the same update rule in a
few lines instead.
"""

from __future__ import annotations

import copy

import torch
from torch import nn


def ema_copy(module: nn.Module) -> nn.Module:
    """A frozen deep copy of ``module`` to hold its moving average."""
    twin = copy.deepcopy(module)
    twin.requires_grad_(False)
    return twin


def ema_decay(step: int, power: float = 0.75, max_decay: float = 0.9999) -> float:
    """Decay after optimiser step ``step`` (1-based): ``1 - (1 + step) ** -power``, capped.

    The warm-up of diffusion_policy's EMAModel (inv_gamma 1, power 0.75): early steps
    average over few updates, so the copy is not dragged back towards the random init."""
    return float(min(max_decay, max(0.0, 1.0 - (1.0 + step) ** -power)))


@torch.no_grad()
def ema_update(average: nn.Module, online: nn.Module, decay: float) -> None:
    """``average <- decay * average + (1 - decay) * online`` for trained parameters; frozen
    parameters and buffers (batch-norm running statistics, already averages) are copied."""
    for p_avg, p in zip(average.parameters(), online.parameters(), strict=True):
        if p.requires_grad:
            p_avg.lerp_(p.detach().to(p_avg.dtype), 1.0 - decay)
        else:
            p_avg.copy_(p)
    for b_avg, b in zip(average.buffers(), online.buffers(), strict=True):
        b_avg.copy_(b)
