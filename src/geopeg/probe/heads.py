"""Probe heads, one per label: linear or one hidden layer, fitted on frozen features (full
batch) or trained end to end with an encoder stack (``train_end_to_end``).

Class labels are fitted with cross-entropy, continuous factors with the squared error of the
factor standardised over the training resets; labels that do not vary in the training resets
(every offset in ZR, say) get no head.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from geopeg.probe.features import batch_images, image_features
from geopeg.probe.labels import CLASS_LABELS, FACTOR_LABELS, LabelledSet
from geopeg.train.precision import autocast

HEAD_LR = {"linear": 1e-2, "mlp": 1e-3}
HEAD_DECAY = 1e-4
VAL_EVERY = 10  # full-batch steps between validation checks of the frozen heads
WARMUP = 0.05  # fraction of the trainable probe's steps spent warming the learning rate up


@dataclasses.dataclass
class Tasks:
    """What a probe predicts: ``classes`` {label: number of classes} and ``factors`` {label:
    (mean, std) over the training resets}, the labels that vary there."""

    classes: dict[str, int]
    factors: dict[str, tuple[float, float]]

    @classmethod
    def from_labels(cls, labels: dict[str, np.ndarray]) -> Tasks:
        classes = {k: n for k, n in CLASS_LABELS.items() if len(np.unique(labels[k])) > 1}
        factors = {k: (float(labels[k].mean()), float(labels[k].std())) for k in FACTOR_LABELS}
        return cls(classes, {k: ms for k, ms in factors.items() if ms[1] > 1e-12})

    def out_dims(self) -> dict[str, int]:
        return {**self.classes, **dict.fromkeys(self.factors, 1)}

    def targets(self, labels: dict[str, np.ndarray], idx: np.ndarray | None = None) -> dict:
        """Tensors: class indices (long) and standardised factors (float), rows ``idx``."""
        sel = slice(None) if idx is None else idx
        out = {k: torch.as_tensor(labels[k][sel], dtype=torch.long) for k in self.classes}
        for k, (mean, std) in self.factors.items():
            out[k] = torch.as_tensor((labels[k][sel] - mean) / std, dtype=torch.float32)
        return out

    def losses(self, outs: dict[str, torch.Tensor], targets: dict) -> dict[str, torch.Tensor]:
        """Per-label loss: cross-entropy, or mean squared error of the standardised factor."""
        loss = {k: F.cross_entropy(outs[k].float(), targets[k]) for k in self.classes}
        for k in self.factors:
            loss[k] = F.mse_loss(outs[k].float()[:, 0], targets[k])
        return loss

    def predict(self, outs: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
        """Predicted classes, and factors in their own units."""
        pred = {k: outs[k].argmax(-1).cpu().numpy() for k in self.classes}
        for k, (mean, std) in self.factors.items():
            pred[k] = outs[k].float()[:, 0].cpu().numpy() * std + mean
        return pred


class Heads(nn.Module):
    """One head per task over features ``(N, D)``, standardised by ``mean``/``std`` first.
    (Separate modules: fusing them into one wide layer and a grouped or batched second
    layer measured 1.5-2.7x slower on a CPU, the work being the same matrix products.)"""

    def __init__(self, in_dim: int, dims: dict[str, int], hidden: int = 0) -> None:
        super().__init__()

        def head(k: int) -> nn.Module:
            if hidden == 0:
                return nn.Linear(in_dim, k)
            return nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(), nn.Linear(hidden, k))

        self.heads = nn.ModuleDict({name: head(k) for name, k in dims.items()})
        self.register_buffer("mean", torch.zeros(in_dim))
        self.register_buffer("std", torch.ones(in_dim))

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        x = (x - self.mean) / self.std
        return {name: h(x) for name, h in self.heads.items()}


def fit_predict(
    x: np.ndarray,
    labels: dict[str, np.ndarray],
    x_test: np.ndarray,
    tasks: Tasks,
    kind: str,
    hidden: int,
    steps: int,
    seed: int,
) -> dict[str, np.ndarray]:
    """Heads fitted on features ``x (N, D)`` of the training resets, full-batch Adam on their
    first nine tenths; returns each label's predictions for ``x_test`` from the step of its
    lowest loss on the last tenth (checked every ``VAL_EVERY`` steps)."""
    torch.manual_seed(seed)
    n_val = max(1, len(x) // 10)
    xt, xs = (torch.as_tensor(a, dtype=torch.float32) for a in (x, x_test))
    fit, val = slice(0, len(x) - n_val), slice(len(x) - n_val, len(x))
    heads = Heads(x.shape[1], tasks.out_dims(), hidden if kind == "mlp" else 0)
    heads.mean.copy_(xt[fit].mean(0))
    heads.std.copy_(xt[fit].std(0).clamp_min(1e-6))
    t_fit = tasks.targets(labels, np.arange(len(x) - n_val))
    t_val = tasks.targets(labels, np.arange(len(x) - n_val, len(x)))
    opt = torch.optim.Adam(heads.parameters(), lr=HEAD_LR[kind], weight_decay=HEAD_DECAY)
    best: dict[str, tuple[float, np.ndarray]] = {}
    for step in range(1, steps + 1):
        loss = sum(tasks.losses(heads(xt[fit]), t_fit).values())
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % VAL_EVERY == 0 or step == steps:
            with torch.no_grad():
                val_loss = tasks.losses(heads(xt[val]), t_val)
                pred = tasks.predict(heads(xs))
            for k, v in val_loss.items():
                if k not in best or float(v) < best[k][0]:
                    best[k] = (float(v), pred[k])
    return {k: p for k, (_, p) in best.items()}


@torch.no_grad()
def predict_features(heads: Heads, x: np.ndarray, tasks: Tasks) -> dict[str, np.ndarray]:
    """Predictions of ``heads`` for features ``x (N, D)``."""
    heads.eval()
    return tasks.predict(heads(torch.as_tensor(x, dtype=torch.float32, device=heads.mean.device)))


def _lr_factor(step: int, steps: int) -> float:
    """Linear warm-up over ``WARMUP`` of the steps, then cosine decay to 0 (0-based step)."""
    warm = max(1, int(WARMUP * steps))
    if step < warm:
        return (step + 1) / warm
    return 0.5 * (1 + math.cos(math.pi * (step - warm) / max(1, steps - warm)))


def train_end_to_end(
    stack: nn.Module,
    heads: Heads,
    train: LabelledSet,
    tasks: Tasks,
    steps: int,
    batch_size: int,
    lr: float,
    precision: str,
    seed: int,
    log: Callable[[int, float], None] | None = None,
) -> list[dict[str, float]]:
    """Train ``stack`` and ``heads`` together on random batches of ``train`` (the stack's
    random shift on, as in policy training); returns the loss every 50 steps."""
    params = [p for p in [*stack.parameters(), *heads.parameters()] if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=HEAD_DECAY)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: _lr_factor(s, steps))
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)  # the random shift's draws
    stack.train()
    heads.train()
    device = next(iter(heads.buffers())).device
    history = []
    for step in range(1, steps + 1):
        idx = np.sort(rng.choice(len(train), size=min(batch_size, len(train)), replace=False))
        images = batch_images(train, stack.cfg.views, idx)
        targets = {k: v.to(device) for k, v in tasks.targets(train.labels, idx).items()}
        with autocast(precision, device):
            outs = heads(image_features(stack, images).float())
        loss = sum(tasks.losses(outs, targets).values())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if step % 50 == 0 or step == steps:
            history.append({"step": step, "loss": float(loss.detach())})
            if log is not None:
                log(step, history[-1]["loss"])
    stack.eval()
    heads.eval()
    return history
