"""The part of every policy that is not its head: observation encoding with the shared
encoder stack, normalisation statistics, the observation history of ``act``, the action
chunk representation of chunked policies, and safetensors save/load.

A subclass sets ``stat_names`` (which statistics it stores) and implements ``_build(in_dim)``,
``loss(batch)`` and ``_act(history (1, T, F), obs) -> absolute action (18,)``.

Chunked policies (diffusion, act) predict *normalised action vectors* ``(..., 18)``: per arm
``[xyz scaled to the dataset's range, 6-D rotation]``; :meth:`PolicyModule.encode_actions` and
:meth:`PolicyModule.decode_actions` map absolute vec9 actions to and from it (decode ends in
Gram-Schmidt, so every decoded rotation is orthonormal).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from torch import nn

from geopeg import geometry
from geopeg.errors import GeopegError
from geopeg.policies import rotations as R
from geopeg.policies.config import PolicyConfig, Window
from geopeg.policies.encoders import Encoder, make_encoder
from geopeg.policies.images import random_shift, resize_uint8, to_float_nchw

POS_IDX = [0, 1, 2, 9, 10, 11]  # xyz of each arm inside a two-arm vec9 (18,)
ROT_IDX = [i for i in range(18) if i not in POS_IDX]
PROPRIO_POS_STD_FLOOR = 0.01  # metres
PROPRIO_ROT_STD_FLOOR = 0.1  # 6-D rotation components (unitless, in [-1, 1])
STAT_SIZES = {
    "proprio_mean": 18,
    "proprio_std": 18,
    "pos_mean": 6,
    "pos_std": 6,
    "pos_min": 6,
    "pos_max": 6,
}
FORMAT = "geopeg-policy/2"


def compute_stats(proprio: np.ndarray, actions: np.ndarray, action: str) -> dict[str, np.ndarray]:
    """Normalisation statistics from dataset arrays ``proprio (N, 18)`` and ``actions (N, 18)``:
    proprio mean/std and the mean/std/min/max of the target positions in the chosen
    representation (each policy keeps the ones it uses)."""
    p = torch.as_tensor(np.asarray(proprio), dtype=torch.float32)
    a = torch.as_tensor(np.asarray(actions), dtype=torch.float32)
    if p.ndim != 2 or p.shape[-1] != 18 or a.shape != p.shape:
        raise GeopegError(
            f"stats need proprio and actions of shape (N, 18); got {tuple(p.shape)}, {tuple(a.shape)}"
        )
    target = R.delta_from_absolute(p, a) if action == "delta" else a
    pos = target[:, POS_IDX]
    # Std floors (1 cm for xyz, 0.1 for 6-D components) stop near-constant dimensions (a
    # fixed orientation, say) from being scaled up: a tiny closed-loop deviation there would
    # otherwise become a many-sigma input and throw the policy off its data.
    floor = torch.full((18,), PROPRIO_ROT_STD_FLOOR)
    floor[POS_IDX] = PROPRIO_POS_STD_FLOOR
    return {
        "proprio_mean": p.mean(0).numpy(),
        "proprio_std": torch.maximum(p.std(0), floor).numpy(),
        "pos_mean": pos.mean(0).numpy(),
        "pos_std": pos.std(0).clamp_min(1e-4).numpy(),
        "pos_min": pos.min(0).values.numpy(),
        "pos_max": pos.max(0).values.numpy(),
    }


class PolicyModule(nn.Module):
    """Base class of every trainable policy: ``loss(batch)``, ``act(obs)``, ``reset()``,
    ``save_pretrained(dir)`` (see docs/DESIGN.md for the contract); ``act`` and ``reset``
    make it a ``geopeg.envs.Policy``, what a rollout drives."""

    stat_names: ClassVar[tuple[str, ...]] = ("proprio_mean", "proprio_std", "pos_mean", "pos_std")

    def __init__(self, cfg: PolicyConfig, load_weights: bool = True) -> None:
        super().__init__()
        self.cfg = cfg
        kwargs = {}
        if cfg.encoder_pool != "default":
            kwargs["pool"] = cfg.encoder_pool
        if cfg.encoder_width:
            kwargs["width"] = cfg.encoder_width

        def enc() -> Encoder:
            return make_encoder(
                cfg.encoder, cfg.frozen, cfg.encoder_weights, cfg.vit_size, load_weights, **kwargs
            )

        self.encoders = nn.ModuleDict()
        if cfg.views:
            if cfg.share_encoder:
                self.encoders["shared"] = enc()
            else:
                for v in cfg.views:
                    self.encoders[v] = enc()
        embed = next(iter(self.encoders.values())).embed_dim if cfg.views else 0
        self.feat_dim = embed * len(cfg.views) + (18 if cfg.use_proprio else 0)
        for name in self.stat_names:
            self.register_buffer(f"stat_{name}", torch.full((STAT_SIZES[name],), float("nan")))
        self._build(self.feat_dim)
        self._history: list[torch.Tensor] = []

    # --- subclass hooks ------------------------------------------------------------
    def _build(self, in_dim: int) -> None:
        raise NotImplementedError

    def loss(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Loss dict with key ``loss`` (to minimise) plus detached metrics."""
        raise NotImplementedError

    def _act(self, history: torch.Tensor, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Absolute float64 action (18,) from features ``(1, obs_steps, F)`` of the history."""
        raise NotImplementedError

    def _reset(self) -> None:
        """Policy-specific episode state (action queues) to forget at ``reset()``."""

    def after_step(self, step: int) -> None:
        """Called by the training loop after optimiser step ``step`` (1-based); EMA hooks."""

    def inference_module(self, name: str) -> nn.Module:
        """The submodule ``name`` that eval-mode forwards use (an EMA copy, if any)."""
        return getattr(self, name)

    @property
    def window(self) -> Window:
        return self.cfg.window()

    @property
    def seq_len(self) -> int:
        """Frames of observation history per sample (the sampler's ``obs_steps``)."""
        return self.window.obs_steps

    # --- normalisation --------------------------------------------------------------
    def set_normalization(self, stats: dict[str, np.ndarray]) -> None:
        """Store dataset statistics (from :func:`compute_stats`) inside the policy."""
        for name in self.stat_names:
            if name not in stats:
                raise GeopegError(f"normalisation stats lack {name!r}; use policies.compute_stats")
            value = torch.as_tensor(np.asarray(stats[name]), dtype=torch.float32).reshape(-1)
            if value.numel() != STAT_SIZES[name] or not torch.isfinite(value).all():
                raise GeopegError(
                    f"normalisation stat {name!r} must be {STAT_SIZES[name]} finite numbers"
                )
            getattr(self, f"stat_{name}").copy_(value)

    def normalization(self) -> dict[str, list[float]]:
        return {n: getattr(self, f"stat_{n}").tolist() for n in self.stat_names}

    def _check_stats(self) -> None:
        if not all(torch.isfinite(getattr(self, f"stat_{n}")).all() for n in self.stat_names):
            raise GeopegError(
                "policy has no normalisation statistics; call "
                "policy.set_normalization(compute_stats(proprio, actions, cfg.action)) first"
            )

    # --- observations --------------------------------------------------------------
    def features(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Per-frame features ``(B, T, F)`` from a batch of raw observations, where images are
        uint8 ``(B, T, H, W, 3)`` and proprio ``(B, T, 18)`` (T may be absent: then T=1)."""
        parts = []
        if self.cfg.views:
            encoders = self.inference_module("encoders") if not self.training else self.encoders
            imgs = []
            for v in self.cfg.views:
                if v not in batch:
                    raise GeopegError(f"batch has no view {v!r}; it has {sorted(batch)}")
                img = self._get(batch, v)
                imgs.append(img if img.ndim == 5 else img[:, None])
            b, t = imgs[0].shape[:2]
            stack = torch.stack(imgs, dim=2)  # (B, T, V, H, W, 3) uint8
            flat = resize_uint8(stack.reshape(-1, *stack.shape[-3:]), self.cfg.image_size)
            x = to_float_nchw(flat)
            if self.training:
                x = random_shift(x, self.cfg.shift_pad)
            nv = len(self.cfg.views)
            if "shared" in encoders:
                emb = encoders["shared"](x).reshape(b, t, nv, -1)
            else:
                x = x.reshape(b, t, nv, *x.shape[1:])
                emb = torch.stack(
                    [encoders[v](x[:, :, i].flatten(0, 1)) for i, v in enumerate(self.cfg.views)],
                    dim=2,
                ).reshape(b, t, nv, -1)
            parts.append(emb.flatten(2))
        if self.cfg.use_proprio:
            p = self._get(batch, "proprio").float()
            p = p if p.ndim == 3 else p[:, None]
            parts.append((p - self.stat_proprio_mean) / self.stat_proprio_std)
        return torch.cat(parts, dim=-1)  # promotes a bf16 embedding (autocast) to float32

    def _get(self, batch: dict, key: str) -> torch.Tensor:
        """``batch[key]`` as a tensor on the policy's device (one-line error if missing)."""
        if key not in batch:
            raise GeopegError(f"batch has no {key!r}; it has {sorted(batch)}")
        return torch.as_tensor(batch[key], device=self.stat_proprio_mean.device)

    def _pad_mask(self, batch: dict, shape: tuple[int, int]) -> torch.Tensor:
        """``action_is_pad`` ``(B, T)`` bool from the batch; all False when it has none."""
        if "action_is_pad" not in batch:
            return torch.zeros(shape, dtype=torch.bool, device=self.stat_proprio_mean.device)
        return self._get(batch, "action_is_pad").bool().reshape(shape)

    # --- chunked action representation ------------------------------------------------
    def encode_actions(self, actions: torch.Tensor) -> torch.Tensor:
        """Absolute vec9 actions ``(..., 18)`` -> normalised vectors ``(..., 18)``: xyz mapped
        from the dataset's [min, max] to [-1, 1], 6-D rotations as they are (already in
        [-1, 1], the range the diffusion schedule clips samples to)."""
        out = actions.float().clone()
        lo, hi = self.stat_pos_min, self.stat_pos_max
        out[..., POS_IDX] = 2 * (out[..., POS_IDX] - lo) / (hi - lo).clamp_min(1e-4) - 1
        return out

    def decode_actions(self, vec: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`encode_actions`, rotations Gram-Schmidt-orthonormalised."""
        vec = vec.float()
        lo, hi = self.stat_pos_min, self.stat_pos_max
        pos = (vec[..., POS_IDX] + 1) / 2 * (hi - lo).clamp_min(1e-4) + lo
        rot6 = torch.stack([vec[..., 3:9], vec[..., 12:18]], dim=-2)  # (..., 2, 6)
        rot6 = R.matrix_to_6d(R.gram_schmidt(rot6))
        arms = torch.cat([pos.reshape(*pos.shape[:-1], 2, 3), rot6], dim=-1)
        return arms.flatten(-2)  # (..., 18)

    # --- rollouts ------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the observation history and queued actions (call at every episode start)."""
        self._history = []
        self._reset()

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """One env observation (uint8 HWC images, proprio (18,)) -> absolute action (18,)."""
        self._check_stats()
        if "proprio" not in obs:
            raise GeopegError(f"observation has no 'proprio'; it has {sorted(obs)}")
        was_training = self.training
        self.eval()
        try:
            batch = {
                k: torch.as_tensor(np.asarray(obs[k]))[None] for k in self.cfg.views if k in obs
            }
            batch["proprio"] = torch.as_tensor(np.asarray(obs["proprio"], dtype=np.float32))[None]
            feat = self.features(batch)[:, -1]  # (1, F)
            steps = self.window.obs_steps
            if not self._history:
                self._history = [feat] * steps  # pad at the start, as training does
            self._history = (self._history + [feat])[-steps:]
            out = self._act(torch.stack(self._history, dim=1), obs)
        finally:
            self.train(was_training)
        if self.cfg.action == "delta":
            out = geometry.absolute_from_delta(np.asarray(obs["proprio"], np.float64), out)
        return np.asarray(out).astype(np.float32)

    # --- persistence ---------------------------------------------------------------
    def save_pretrained(self, directory: str | Path) -> Path:
        """Write ``model.safetensors`` and ``config.json`` (config + normalisation) to a folder."""
        from safetensors.torch import save_file

        from geopeg import __version__

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().contiguous().clone() for k, v in self.state_dict().items()}
        save_file(state, str(directory / "model.safetensors"), metadata={"format": "pt"})
        meta = {
            "format": FORMAT,
            "geopeg_version": __version__,
            "policy_config": self.cfg.to_dict(),
            "normalization": self.normalization(),
        }
        (directory / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
        return directory
