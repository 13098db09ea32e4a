"""Diffusion Policy's config (defaults: diffusion_policy's CNN policy / LeRobot's, with the
horizon 16 / 2 observation steps / 8 executed actions of Chi et al.'s image tasks)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from geopeg.errors import GeopegError
from geopeg.policies.config import PolicyConfig, Window
from geopeg.policies.registry import CPU_CADENCE, CPU_ENCODER, PAPER_ENCODER, TrainPreset
from geopeg.validate import COUNT, POSITIVE, Limit, Limits

BETA_SCHEDULES = ("squaredcos_cap_v2", "linear", "scaled_linear")
PREDICTIONS = ("epsilon", "sample")


@dataclass
class DiffusionConfig(PolicyConfig):
    """Diffusion Policy over action chunks, conditioned on the last n_obs_steps frames."""

    policy: str = "diffusion"
    """Policy kind (see geopeg.policies.POLICIES)."""
    encoder: str = "resnet18-slim"
    """Image encoder (see geopeg.policies.ENCODERS); slim ResNet + spatial softmax by default."""
    horizon: int = 16
    """Actions per denoised chunk, from the oldest observed frame on."""
    n_obs_steps: int = 2
    """Frames of observation history the chunk is conditioned on."""
    n_action_steps: int = 8
    """Actions of each chunk executed before replanning (from the current frame on)."""
    down_dims: tuple[int, ...] = (512, 1024, 2048)
    """UNet channels per level (the horizon halves at each level but the last)."""
    kernel_size: int = 5
    """Temporal kernel of the UNet convolutions."""
    n_groups: int = 8
    """GroupNorm groups in the UNet."""
    step_embed_dim: int = 128
    """Size of the diffusion-step embedding."""
    film_scale: bool = True
    """FiLM modulates scale and bias (else bias only)."""
    num_train_timesteps: int = 100
    """DDPM noise levels in training."""
    num_inference_steps: int = 10
    """DDIM denoising steps in act()."""
    beta_schedule: str = "squaredcos_cap_v2"
    """diffusers beta schedule: squaredcos_cap_v2, linear or scaled_linear."""
    prediction_type: str = "epsilon"
    """What the UNet predicts: epsilon (the noise) or sample (the clean chunk)."""
    clip_sample: bool = True
    """Clip denoised chunks to [-1, 1] (the normalised action range) at each step."""
    mask_pad_loss: bool = False
    """Leave padded steps (past the demo's end) out of the loss. Off as in diffusion_policy
    and LeRobot: the repeated last action then teaches the chunk to hold the final pose."""
    ema: bool = True
    """Keep an EMA of the weights (in the checkpoint) and act with it."""
    ema_power: float = 0.75
    """EMA warm-up power: decay = 1 - (1 + step) ** -power."""
    ema_max_decay: float = 0.9999
    """EMA decay cap."""

    LIMITS: ClassVar[Limits] = {
        "horizon": COUNT, "n_obs_steps": COUNT, "n_action_steps": COUNT, "down_dims": COUNT,
        "kernel_size": COUNT, "n_groups": COUNT, "num_train_timesteps": COUNT,
        "num_inference_steps": COUNT, "ema_power": POSITIVE, "ema_max_decay": Limit(ge=0, le=1),
        "step_embed_dim": Limit(integer=True, ge=4, multiple_of=2),  # sin + cos halves
    }  # fmt: skip

    def window(self) -> Window:
        return Window(self.n_obs_steps, -(self.n_obs_steps - 1), self.horizon)

    def validate(self) -> None:
        if self.kernel_size % 2 == 0:  # "same" padding (kernel // 2) keeps the horizon only if odd
            raise GeopegError(f"--kernel-size {self.kernel_size} must be odd (e.g. 5)")
        if self.n_action_steps > self.horizon - self.n_obs_steps + 1:
            raise GeopegError(
                f"n_action_steps={self.n_action_steps} must be <= horizon - n_obs_steps + 1 = "
                f"{self.horizon - self.n_obs_steps + 1} (actions executed from the current frame)"
            )
        factor = 2 ** (len(self.down_dims) - 1)
        if not self.down_dims or self.horizon % factor:
            raise GeopegError(
                f"horizon={self.horizon} must be a multiple of {factor} for {len(self.down_dims)}"
                " UNet levels; change --horizon or --down-dims"
            )
        if any(d % self.n_groups for d in self.down_dims):
            raise GeopegError(f"down_dims {self.down_dims} must be multiples of n_groups")
        if self.beta_schedule not in BETA_SCHEDULES:
            raise GeopegError(
                f"unknown beta_schedule {self.beta_schedule!r}; valid: {', '.join(BETA_SCHEDULES)}"
            )
        if self.prediction_type not in PREDICTIONS:
            raise GeopegError(
                f"unknown prediction_type {self.prediction_type!r}; valid: {', '.join(PREDICTIONS)}"
            )
        if not 1 <= self.num_inference_steps <= self.num_train_timesteps:
            raise GeopegError("num_inference_steps must be in [1, num_train_timesteps]")
        if self.action != "absolute":
            raise GeopegError(
                "diffusion predicts chunks of absolute ee targets; use action='absolute'"
            )


# Diffusion Policy as Chi et al. train it: AdamW 1e-4 (betas 0.95/0.999, decay 1e-6), 500
# warm-up steps then cosine, batch 64, EMA; ResNet-18 (spatial softmax) at 84 px.
_CHI = dict(steps=50_000, batch_size=64, optimizer="adamw", lr=1e-4, betas=(0.95, 0.999),
            weight_decay=1e-6, lr_schedule="cosine", warmup_steps=500, eval_every=2000,
            checkpoint_every=2000)  # fmt: skip
PRESETS = (
    TrainPreset(
        "diffusion",
        "paper",
        model=PAPER_ENCODER,
        train=_CHI,
    ),
    # Sized for <= 15 min on two cores without AMX: slim ResNet-18 (width 16), a 3-level
    # UNet of 64/128/256 channels, batch 32, 1200 steps, AdamW at peak lr 1e-3 (warm-up +
    # cosine), and the UNet predicting the clean chunk (``sample``) rather than the noise.
    # Chi et al.'s epsilon prediction and lr 1e-4 are for 100k+ steps: in 1200 steps epsilon
    # prediction left DDIM's chunks 3.3 cm and 0.25 (6-D components) from the demos' on their
    # own training frames, and 0 of 120 episodes succeeded on XT and on ZR; predicting the
    # chunk fits it about 7x closer in the same steps (policies/README.md).
    TrainPreset(
        "diffusion-cpu",
        "cpu",
        model=dict(
            **CPU_ENCODER,
            down_dims=(64, 128, 256),
            step_embed_dim=64,
            prediction_type="sample",
        ),
        train={
            **_CHI,
            "steps": 1200,
            "batch_size": 32,
            "warmup_steps": 100,
            "lr": 1e-3,
            **CPU_CADENCE,
        },
    ),  # fmt: skip
)
