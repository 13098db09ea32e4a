"""What BC-MLP and BC-RNN share: the rotation output (6-D or quaternion), the paper's
position MSE + rotation loss, and a one-action-per-step ``act``.

Layout of the head's raw output ``(..., 2 * (3 + R))``: per arm ``[xyz (normalised), rot]``
with ``rot`` a 6-D vector (R=6) or a quaternion (R=4). With ``turn_mixture`` the head gives
one such arm action per in-hand quarter turn, ``(..., 2 * 4 * (3 + R))`` (arm-major), and each
arm's is picked by its turn: the demo's recorded one in the loss, the turn head's argmax in
``act``. Targets come from the dataset as
absolute vec9 actions ``(..., 18)``; with ``action="delta"`` they are first expressed relative
to the current proprio (``rotations.delta_from_absolute``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch

from geopeg.errors import GeopegError
from geopeg.policies import rotations as R
from geopeg.policies.config import PolicyConfig
from geopeg.policies.core import POS_IDX, PolicyModule
from geopeg.validate import NON_NEGATIVE, POSITIVE, Limits

ROTATIONS = {"6d": 6, "quat": 4}
TURN_CLASSES = 4  # in-hand quarter turns zr = 0..3
ROT_LOSSES = ("mse", "frobenius", "geodesic")


@dataclass
class BCConfig(PolicyConfig):
    """Fields of the behaviour-cloning heads."""

    rotation: str = "6d"
    """Rotation output: 6d (Gram-Schmidt at the output) or quat."""
    rot_loss: str = "mse"
    """Rotation loss: mse (on the raw representation), frobenius or geodesic (on matrices)."""
    rot_weight: float = 1.0
    """Weight of the rotation loss relative to the (normalised) position MSE."""
    turn_aux_weight: float = 0.0
    """Weight of an auxiliary cross-entropy that classifies each arm's in-hand quarter turn
    (0-3, the demos' recorded grasps) from the features of the current frame; training only,
    0 = off. Under the paper's alignment rule that turn is what each wrist must undo."""
    turn_mixture: bool = False
    """One action head per in-hand quarter turn and arm, picked by the turn: in training the
    demo's recorded turn, when acting the turn head's prediction (so regression never
    averages the turns). Needs turn_aux_weight > 0 (the turn head)."""

    LIMITS: ClassVar[Limits] = {"rot_weight": POSITIVE, "turn_aux_weight": NON_NEGATIVE}

    def validate(self) -> None:
        for name, value, valid in (
            ("rotation", self.rotation, tuple(ROTATIONS)),
            ("rot_loss", self.rot_loss, ROT_LOSSES),
        ):
            if value not in valid:
                raise GeopegError(f"unknown {name} {value!r}; valid: {', '.join(valid)}")
        if self.turn_mixture and self.turn_aux_weight <= 0:
            raise GeopegError(
                "turn_mixture picks each arm's action by the turn head: set turn_aux_weight > 0"
            )


def _masked_mean(err: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean of ``err (B, T, ...)`` over the steps where ``valid (B, T)`` holds."""
    w = valid.reshape(*valid.shape, *([1] * (err.ndim - valid.ndim))).to(err.dtype)
    w = w.expand_as(err)
    return (err * w).sum() / w.sum().clamp_min(1)


class BCPolicy(PolicyModule):
    """Base of the BC heads: ``_head(features (B, T, F)) -> raw (B, T, out_dim)``."""

    cfg: BCConfig

    def _build(self, in_dim: int) -> None:
        self.rot_dim = ROTATIONS[self.cfg.rotation]
        self.out_dim = 2 * (3 + self.rot_dim)
        mixture = TURN_CLASSES if self.cfg.turn_mixture else 1
        self._build_head(in_dim, self.out_dim * mixture)
        if self.cfg.turn_aux_weight > 0:  # (F,) -> 2 arms x 4 quarter turns
            self.turn_head = torch.nn.Linear(in_dim, 2 * TURN_CLASSES)

    def _turn_loss(self, feats: torch.Tensor, batch: dict) -> dict[str, torch.Tensor]:
        """Cross-entropy of the turn head on ``feats (B, T, F)``'s last frame against
        ``batch["turns"] (B, 2)`` (left, right zr), and its accuracy; empty when off."""
        if self.cfg.turn_aux_weight <= 0:
            return {}
        if "turns" not in batch:
            raise GeopegError("turn_aux_weight > 0 needs the batch's 'turns' (the demos' grasps)")
        logits = self._turn_logits(feats[:, -1])
        target = self._get(batch, "turns").long()
        ce = torch.nn.functional.cross_entropy(logits.flatten(0, 1), target.flatten())
        acc = (logits.argmax(-1) == target).float().mean().detach()
        return {"turn_loss": ce, "turn_acc": acc}

    def _turn_logits(self, feats: torch.Tensor) -> torch.Tensor:
        """``feats (..., F)`` -> each arm's quarter-turn logits ``(..., 2, 4)``."""
        return self.turn_head(feats.float()).reshape(*feats.shape[:-1], 2, TURN_CLASSES)

    def _pick_turn(self, raw: torch.Tensor, turns: torch.Tensor) -> torch.Tensor:
        """The mixture's raw ``(B, T, 2 * 4 * A)`` -> ``(B, T, 2 * A)``: each arm's action for
        its quarter turn ``turns (B, 2)`` (A = 3 + R); ``raw`` as it is without the mixture."""
        if not self.cfg.turn_mixture:
            return raw
        per = raw.reshape(*raw.shape[:-1], 2, TURN_CLASSES, 3 + self.rot_dim)
        index = turns.long()[:, None, :, None, None].expand(-1, per.shape[1], -1, 1, per.shape[-1])
        return per.gather(-2, index).flatten(-3)

    def _build_head(self, in_dim: int, out_dim: int) -> None:
        raise NotImplementedError

    def _head(self, feats: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def _split(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """raw ``(..., out_dim)`` -> normalised xyz ``(..., 6)``, rotation ``(..., 2, R)``."""
        arms = raw.float().reshape(*raw.shape[:-1], 2, 3 + self.rot_dim)
        return arms[..., :3].flatten(-2), arms[..., 3:]

    def _matrices(self, rot: torch.Tensor) -> torch.Tensor:
        return R.gram_schmidt(rot) if self.cfg.rotation == "6d" else R.quat_to_matrix(rot)

    def loss(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Loss dict: ``loss`` (to minimise), ``pos_loss``, ``rot_loss`` and detached metrics
        ``pos_err_m`` (mean xyz error, metres) and ``rot_err_deg`` (mean angle, degrees).
        Steps flagged in ``action_is_pad`` (frames before the demo) are left out."""
        self._check_stats()
        feats = self.features(batch)  # (B, T, F)
        raw = self._head(feats)  # (B, T, out)
        turn = self._turn_loss(feats, batch)
        if self.cfg.turn_mixture:  # train each turn's head on the demos with that turn
            raw = self._pick_turn(raw, self._get(batch, "turns"))
        actions = self._get(batch, "actions").float()
        actions = actions if actions.ndim == 3 else actions[:, None]
        valid = ~self._pad_mask(batch, tuple(actions.shape[:2]))
        target = actions
        if self.cfg.action == "delta":
            p = self._get(batch, "proprio").float()
            target = R.delta_from_absolute(p if p.ndim == 3 else p[:, None], actions)
        pos_n, rot = self._split(raw)
        pos_t = target[..., POS_IDX]
        pos_sq = (pos_n - (pos_t - self.stat_pos_mean) / self.stat_pos_std).square()
        pos_loss = _masked_mean(pos_sq, valid)
        rot6_t = torch.stack([target[..., 3:9], target[..., 12:18]], dim=-2)  # (..., 2, 6)
        r_t = R.gram_schmidt(rot6_t)
        r_p = self._matrices(rot)
        if self.cfg.rot_loss == "mse":
            goal = rot6_t if self.cfg.rotation == "6d" else R.matrix_to_quat(r_t)
            rot_loss = _masked_mean((rot - goal).square(), valid)
        elif self.cfg.rot_loss == "frobenius":
            rot_loss = _masked_mean(R.frobenius_loss(r_p, r_t), valid)
        else:
            rot_loss = _masked_mean(R.geodesic_loss(r_p, r_t), valid)
        with torch.no_grad():
            pos = pos_n * self.stat_pos_std + self.stat_pos_mean
            pos_err = _masked_mean((pos - pos_t).reshape(*pos.shape[:-1], 2, 3).norm(dim=-1), valid)
            rot_err = _masked_mean(torch.rad2deg(R.geodesic_loss(r_p, r_t, eps=0.0)), valid)
        loss = pos_loss + self.cfg.rot_weight * rot_loss
        if turn:
            loss = loss + self.cfg.turn_aux_weight * turn["turn_loss"]
            turn["turn_loss"] = turn["turn_loss"].detach()
        return {
            "loss": loss,
            "pos_loss": pos_loss.detach(),
            "rot_loss": rot_loss.detach(),
            "pos_err_m": pos_err,
            "rot_err_deg": rot_err,
            **turn,
        }

    def _act(self, history: torch.Tensor, obs: dict[str, np.ndarray]) -> np.ndarray:
        raw = self._head(history)[:, -1:]  # (1, 1, out)
        if self.cfg.turn_mixture:  # each arm's action for the turn its head sees now
            raw = self._pick_turn(raw, self._turn_logits(history[:, -1]).argmax(-1))
        raw = raw[0, 0]  # (out,)
        pos_n, rot = self._split(raw)
        pos = (pos_n * self.stat_pos_std + self.stat_pos_mean).reshape(2, 3)
        rot6 = R.matrix_to_6d(self._matrices(rot))  # (2, 6), orthonormalised
        return torch.cat([pos, rot6], dim=-1).reshape(18).double().cpu().numpy()
