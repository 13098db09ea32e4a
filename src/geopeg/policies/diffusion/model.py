"""Diffusion Policy: observation features of ``n_obs_steps`` frames condition a 1-D UNet that
turns Gaussian noise into a chunk of ``horizon`` normalised actions ``(B, horizon, 18)``.

Training (DDPM): noise the demo's chunk at a random level, predict the noise (epsilon) or the
clean chunk, MSE. Inference (DDIM, ``num_inference_steps``): denoise from pure noise, decode
the chunk to absolute actions (Gram-Schmidt on each 6-D rotation), execute
``n_action_steps`` of them from the current frame on, then replan. ``reset()`` drops the
queue, so every episode starts with a fresh plan. With ``ema``, eval-mode forwards (``act``,
validation) use the moving-average copies of the encoders and the UNet.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import torch
import torch.nn.functional as F

from geopeg.errors import GeopegError
from geopeg.policies.core import PolicyModule
from geopeg.policies.diffusion.config import DiffusionConfig
from geopeg.policies.diffusion.unet import ConditionalUnet1d
from geopeg.policies.ema import ema_copy, ema_decay, ema_update

VALID_SEED = 1234  # fixed noise for eval-mode losses, so validation losses compare over time


def _scheduler(cfg: DiffusionConfig, kind: str):
    # Imported here: diffusers takes seconds to import and only this policy needs it.
    from diffusers.schedulers.scheduling_ddim import DDIMScheduler
    from diffusers.schedulers.scheduling_ddpm import DDPMScheduler

    cls = DDPMScheduler if kind == "ddpm" else DDIMScheduler
    return cls(
        num_train_timesteps=cfg.num_train_timesteps,
        beta_schedule=cfg.beta_schedule,
        clip_sample=cfg.clip_sample,
        clip_sample_range=1.0,
        prediction_type=cfg.prediction_type,
    )


class DiffusionPolicy(PolicyModule):
    """Conv-1D UNet diffusion over action chunks, FiLM-conditioned on observation features."""

    cfg: DiffusionConfig
    stat_names = ("proprio_mean", "proprio_std", "pos_min", "pos_max")

    def _build(self, in_dim: int) -> None:
        cfg = self.cfg
        self.unet = ConditionalUnet1d(
            18,
            in_dim * cfg.n_obs_steps,
            tuple(cfg.down_dims),
            cfg.kernel_size,
            cfg.n_groups,
            cfg.step_embed_dim,
            cfg.film_scale,
        )
        self.train_scheduler = _scheduler(cfg, "ddpm")
        self.infer_scheduler = _scheduler(cfg, "ddim")
        if cfg.ema:
            self.ema_unet = ema_copy(self.unet)
            if any(p.requires_grad for p in self.encoders.parameters()):
                self.ema_encoders = ema_copy(self.encoders)  # frozen encoders need no average
        self._queue: deque[np.ndarray] = deque()
        self._gen: torch.Generator | None = None

    def inference_module(self, name: str):
        twin = getattr(self, f"ema_{name}", None)
        return getattr(self, name) if twin is None else twin

    def after_step(self, step: int) -> None:
        if not self.cfg.ema:
            return
        decay = ema_decay(step, self.cfg.ema_power, self.cfg.ema_max_decay)
        ema_update(self.ema_unet, self.unet, decay)
        if hasattr(self, "ema_encoders"):
            ema_update(self.ema_encoders, self.encoders, decay)

    def _reset(self) -> None:
        # Each episode draws the same noise sequence: rollouts depend only on what is seen.
        self._queue, self._gen = deque(), None

    def _cond(self, feats: torch.Tensor) -> torch.Tensor:
        """Features ``(B, n_obs_steps, F)`` -> global conditioning ``(B, n_obs_steps * F)``."""
        return feats.float().flatten(1)

    def loss(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """``loss``: MSE of the UNet's prediction (noise, or clean chunk) over the chunk,
        padded steps left out if ``mask_pad_loss``. In eval mode the noise is fixed."""
        self._check_stats()
        cond = self._cond(self.features(batch))
        actions = self._get(batch, "actions").float()
        if actions.ndim != 3 or actions.shape[1] != self.cfg.horizon:
            raise GeopegError(
                f"diffusion needs actions (B, {self.cfg.horizon}, 18), got {tuple(actions.shape)}"
                "; build batches with geopeg.train.data.Sampler(data, policy.window, ...)"
            )
        x0 = self.encode_actions(actions)  # (B, H, 18)
        gen = None
        if not self.training:
            gen = torch.Generator(device=x0.device).manual_seed(VALID_SEED)
        noise = torch.randn(x0.shape, generator=gen, device=x0.device)
        t = torch.randint(
            0, self.cfg.num_train_timesteps, (x0.shape[0],), generator=gen, device=x0.device
        )
        noisy = self.train_scheduler.add_noise(x0, noise, t)
        unet = self.unet if self.training else self.inference_module("unet")
        pred = unet(noisy, t, cond).float()
        target = noise if self.cfg.prediction_type == "epsilon" else x0
        err = F.mse_loss(pred, target, reduction="none")  # (B, H, 18)
        if self.cfg.mask_pad_loss:
            valid = (~self._pad_mask(batch, tuple(x0.shape[:2])))[..., None].expand_as(err)
            loss = (err * valid).sum() / valid.sum().clamp_min(1)
        else:
            loss = err.mean()
        return {"loss": loss, "mse": loss.detach()}

    @torch.no_grad()
    def sample(self, feats: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """DDIM: features ``(B, n_obs_steps, F)`` -> normalised chunks ``(B, horizon, 18)``."""
        cond = self._cond(feats)
        unet = self.inference_module("unet")
        sched = self.infer_scheduler
        sched.set_timesteps(self.cfg.num_inference_steps)
        x = torch.randn(
            (cond.shape[0], self.cfg.horizon, 18), generator=generator, device=cond.device
        )
        for t in sched.timesteps:
            step = torch.full((x.shape[0],), int(t), dtype=torch.long, device=x.device)
            x = sched.step(unet(x, step, cond).float(), t, x, generator=generator).prev_sample
        return x

    def _act(self, history: torch.Tensor, obs: dict[str, np.ndarray]) -> np.ndarray:
        if not self._queue:
            if self._gen is None:
                self._gen = torch.Generator(device=history.device).manual_seed(0)
            chunk = self.decode_actions(self.sample(history, self._gen)[0])  # (H, 18) absolute
            start = self.cfg.n_obs_steps - 1  # the chunk begins at the oldest observed frame
            todo = chunk[start : start + self.cfg.n_action_steps].double().cpu().numpy()
            self._queue.extend(todo)
        return self._queue.popleft()
