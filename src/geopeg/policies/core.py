"""The policy contract shared by BC-MLP and BC-RNN: config, observation encoding, action
representations, losses, normalisation, ``act``, and safetensors save/load.

Layout of the network's raw output ``(..., 2 * (3 + R))``: per arm ``[xyz (normalised), rot]``
with ``rot`` a 6-D vector (R=6) or a quaternion (R=4). Targets come from the dataset as
absolute vec9 actions ``(..., 18)``; with ``action="delta"`` they are first expressed relative
to the current proprio (``rotations.delta_from_absolute``).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from geopeg import geometry
from geopeg.errors import GeopegError
from geopeg.policies import rotations as R
from geopeg.policies.encoders import Encoder, check_encoder_name, make_encoder
from geopeg.policies.images import random_shift, resize_uint8, to_float_nchw

VIEWS = ("top", "left_wrist", "right_wrist")
ROTATIONS = {"6d": 6, "quat": 4}
ROT_LOSSES = ("mse", "frobenius", "geodesic")
ACTIONS = ("absolute", "delta")
POS_IDX = [0, 1, 2, 9, 10, 11]  # xyz of each arm inside a two-arm vec9 (18,)
PROPRIO_POS_STD_FLOOR = 0.01  # metres
PROPRIO_ROT_STD_FLOOR = 0.1  # 6-D rotation components (unitless, in [-1, 1])


@dataclass
class PolicyConfig:
    """Everything that defines a policy network (saved in its config.json)."""

    policy: str = "bc-mlp"
    """Policy kind: bc-mlp or bc-rnn."""
    encoder: str = "resnet18"
    """Image encoder (see geopeg.policies.ENCODERS)."""
    frozen: bool | None = None
    """Freeze the encoder; None = frozen iff pretrained (the paper's setting)."""
    encoder_weights: str | None = None
    """Explicit pretrained weight file (else looked up in $GEOPEG_WEIGHTS and library caches)."""
    encoder_pool: str = "default"
    """From-scratch ResNets: avg or spatial-softmax; default = avg (spatial-softmax for -slim)."""
    encoder_width: int = 0
    """resnet18-slim base width (0 = 32)."""
    share_encoder: bool = True
    """One encoder for all views (batched in one pass) instead of one per view."""
    views: tuple[str, ...] = VIEWS
    """Camera views fed to the policy (subset of top, left_wrist, right_wrist)."""
    use_proprio: bool = True
    """Feed the 18-D end-effector poses to the head."""
    image_size: int = 84
    """Images are resized to image_size x image_size before the encoder."""
    vit_size: int = 224
    """Input size of ViT encoders (multiple of 16; position embeddings interpolated)."""
    shift_pad: int = 4
    """Random-shift augmentation in pixels at image_size (0 = off); never in eval mode."""
    rotation: str = "6d"
    """Rotation output: 6d (Gram-Schmidt at the output) or quat."""
    rot_loss: str = "mse"
    """Rotation loss: mse (on the raw representation), frobenius or geodesic (on matrices)."""
    rot_weight: float = 1.0
    """Weight of the rotation loss relative to the (normalised) position MSE."""
    action: str = "absolute"
    """Action representation: absolute ee targets or delta relative to the current proprio."""
    hidden: tuple[int, ...] = (1024, 1024)
    """bc-mlp: hidden layer sizes."""
    rnn_hidden: int = 1024
    """bc-rnn: LSTM hidden size."""
    rnn_layers: int = 2
    """bc-rnn: LSTM layers."""
    seq_len: int = 10
    """bc-rnn: frames of history (training windows and act() history)."""

    @classmethod
    def from_dict(cls, d: dict) -> PolicyConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise GeopegError(
                f"unknown policy config keys {sorted(unknown)}; valid: {sorted(names)}"
            )
        d = dict(d)
        for key in ("views", "hidden"):
            if key in d:
                d[key] = tuple(d[key])
        return cls(**d)

    def to_dict(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self)))


def validate_config(cfg: PolicyConfig, policies: tuple[str, ...]) -> None:
    """One-line GeopegError for any bad or incompatible setting (before anything is built)."""
    if cfg.policy not in policies:
        raise GeopegError(f"unknown policy {cfg.policy!r}; valid policies: {', '.join(policies)}")
    check_encoder_name(cfg.encoder)
    for name, value, valid in (
        ("rotation", cfg.rotation, tuple(ROTATIONS)),
        ("rot_loss", cfg.rot_loss, ROT_LOSSES),
        ("action", cfg.action, ACTIONS),
    ):
        if value not in valid:
            raise GeopegError(f"unknown {name} {value!r}; valid: {', '.join(valid)}")
    bad = [v for v in cfg.views if v not in VIEWS]
    if bad or len(set(cfg.views)) != len(cfg.views):
        raise GeopegError(
            f"bad views {list(cfg.views)}; choose distinct ones of {', '.join(VIEWS)}"
        )
    if not cfg.views and not cfg.use_proprio:
        raise GeopegError("policy sees nothing: give at least one view or use_proprio=True")
    if cfg.action == "delta" and not cfg.use_proprio:
        raise GeopegError(
            "action='delta' is relative to the current ee poses, which the policy must see: "
            "set use_proprio=True or action='absolute'"
        )
    if not 0 <= cfg.shift_pad < cfg.image_size // 4:
        raise GeopegError(f"shift_pad={cfg.shift_pad} must be in [0, image_size/4)")
    if cfg.rot_weight <= 0:
        raise GeopegError(
            f"rot_weight={cfg.rot_weight} must be > 0 (rotations are half the action)"
        )
    if cfg.policy == "bc-rnn" and cfg.seq_len < 1:
        raise GeopegError(f"seq_len={cfg.seq_len} must be >= 1 for bc-rnn")


def compute_stats(proprio: np.ndarray, actions: np.ndarray, action: str) -> dict[str, np.ndarray]:
    """Normalisation statistics from dataset arrays ``proprio (N, 18)`` and ``actions (N, 18)``:
    proprio mean/std and the mean/std of the target positions in the chosen representation."""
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
    }


STAT_SIZES = {"proprio_mean": 18, "proprio_std": 18, "pos_mean": 6, "pos_std": 6}


class Policy(nn.Module):
    """Base class: subclasses implement ``_build_head(in_dim, out_dim)`` and
    ``_head(features (B, T, F)) -> raw (B, T, out_dim)``, and set ``seq_len``."""

    seq_len = 1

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
        self.rot_dim = ROTATIONS[cfg.rotation]
        self.out_dim = 2 * (3 + self.rot_dim)
        for name, size in STAT_SIZES.items():
            self.register_buffer(f"stat_{name}", torch.full((size,), float("nan")))
        self._build_head(self.feat_dim, self.out_dim)
        self._history: list[torch.Tensor] = []

    # --- subclass hooks ------------------------------------------------------------
    def _build_head(self, in_dim: int, out_dim: int) -> None:
        raise NotImplementedError

    def _head(self, feats: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    # --- normalisation --------------------------------------------------------------
    def set_normalization(self, stats: dict[str, np.ndarray]) -> None:
        """Store dataset statistics (from :func:`compute_stats`) inside the policy."""
        for name, size in STAT_SIZES.items():
            if name not in stats:
                raise GeopegError(f"normalisation stats lack {name!r}; use policies.compute_stats")
            value = torch.as_tensor(np.asarray(stats[name]), dtype=torch.float32).reshape(-1)
            if value.numel() != size or not torch.isfinite(value).all():
                raise GeopegError(f"normalisation stat {name!r} must be {size} finite numbers")
            getattr(self, f"stat_{name}").copy_(value)

    def normalization(self) -> dict[str, list[float]]:
        return {n: getattr(self, f"stat_{n}").tolist() for n in STAT_SIZES}

    def _check_stats(self) -> None:
        if not torch.isfinite(self.stat_pos_std).all():
            raise GeopegError(
                "policy has no normalisation statistics; call "
                "policy.set_normalization(compute_stats(proprio, actions, cfg.action)) first"
            )

    # --- forward -------------------------------------------------------------------
    def features(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Per-frame features ``(B, T, F)`` from a batch of raw observations, where images are
        uint8 ``(B, T, H, W, 3)`` and proprio ``(B, T, 18)`` (T may be absent: then T=1)."""
        parts = []
        if self.cfg.views:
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
            if "shared" in self.encoders:
                emb = self.encoders["shared"](x).reshape(b, t, nv, -1)
            else:
                x = x.reshape(b, t, nv, *x.shape[1:])
                emb = torch.stack(
                    [
                        self.encoders[v](x[:, :, i].flatten(0, 1))
                        for i, v in enumerate(self.cfg.views)
                    ],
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
        return torch.as_tensor(batch[key], device=self.stat_pos_std.device)

    def _split(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """raw ``(..., out_dim)`` -> normalised xyz ``(..., 6)``, rotation ``(..., 2, R)``."""
        arms = raw.float().reshape(*raw.shape[:-1], 2, 3 + self.rot_dim)
        return arms[..., :3].flatten(-2), arms[..., 3:]

    def _matrices(self, rot: torch.Tensor) -> torch.Tensor:
        return R.gram_schmidt(rot) if self.cfg.rotation == "6d" else R.quat_to_matrix(rot)

    # --- training ------------------------------------------------------------------
    def loss(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Loss dict: ``loss`` (to minimise), ``pos_loss``, ``rot_loss`` and detached metrics
        ``pos_err_m`` (mean xyz error, metres) and ``rot_err_deg`` (mean angle, degrees)."""
        self._check_stats()
        raw = self._head(self.features(batch))  # (B, T, out)
        actions = self._get(batch, "actions").float()
        actions = actions if actions.ndim == 3 else actions[:, None]
        target = actions
        if self.cfg.action == "delta":
            p = self._get(batch, "proprio").float()
            target = R.delta_from_absolute(p if p.ndim == 3 else p[:, None], actions)
        pos_n, rot = self._split(raw)
        pos_t = target[..., POS_IDX]
        pos_loss = F.mse_loss(pos_n, (pos_t - self.stat_pos_mean) / self.stat_pos_std)
        rot6_t = torch.stack([target[..., 3:9], target[..., 12:18]], dim=-2)  # (..., 2, 6)
        r_t = R.gram_schmidt(rot6_t)
        r_p = self._matrices(rot)
        if self.cfg.rot_loss == "mse":
            goal = rot6_t if self.cfg.rotation == "6d" else R.matrix_to_quat(r_t)
            rot_loss = F.mse_loss(rot, goal)
        elif self.cfg.rot_loss == "frobenius":
            rot_loss = R.frobenius_loss(r_p, r_t).mean()
        else:
            rot_loss = R.geodesic_loss(r_p, r_t).mean()
        with torch.no_grad():
            pos = pos_n * self.stat_pos_std + self.stat_pos_mean
            pos_err = (pos - pos_t).reshape(*pos.shape[:-1], 2, 3).norm(dim=-1).mean()
            rot_err = torch.rad2deg(R.geodesic_loss(r_p, r_t, eps=0.0)).mean()
        return {
            "loss": pos_loss + self.cfg.rot_weight * rot_loss,
            "pos_loss": pos_loss.detach(),
            "rot_loss": rot_loss.detach(),
            "pos_err_m": pos_err,
            "rot_err_deg": rot_err,
        }

    # --- rollouts ------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the observation history (call at every episode start)."""
        self._history = []

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """One env observation (uint8 HWC images, proprio (18,)) -> absolute action (18,)."""
        self._check_stats()
        was_training = self.training
        self.eval()
        try:
            batch = {
                k: torch.as_tensor(np.asarray(obs[k]))[None] for k in self.cfg.views if k in obs
            }
            if "proprio" not in obs:
                raise GeopegError(f"observation has no 'proprio'; it has {sorted(obs)}")
            batch["proprio"] = torch.as_tensor(np.asarray(obs["proprio"], dtype=np.float32))[None]
            feat = self.features(batch)[:, -1]  # (1, F)
            if not self._history:
                self._history = [feat] * self.seq_len  # pad at the start, as training does
            self._history = (self._history + [feat])[-self.seq_len :]
            raw = self._head(torch.stack(self._history, dim=1))[0, -1]  # (out,)
        finally:
            self.train(was_training)
        pos_n, rot = self._split(raw)
        pos = (pos_n * self.stat_pos_std + self.stat_pos_mean).reshape(2, 3)
        rot6 = R.matrix_to_6d(self._matrices(rot))  # (2, 6), orthonormalised
        out = torch.cat([pos, rot6], dim=-1).reshape(18).double().cpu().numpy()
        if self.cfg.action == "delta":
            out = geometry.absolute_from_delta(np.asarray(obs["proprio"], np.float64), out)
        return out.astype(np.float32)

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
            "format": "geopeg-policy/1",
            "geopeg_version": __version__,
            "policy_config": self.cfg.to_dict(),
            "normalization": self.normalization(),
        }
        (directory / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
        return directory
