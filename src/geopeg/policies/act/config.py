"""ACT's config (defaults: the ACT paper / LeRobot's ACTConfig)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from geopeg.errors import GeopegError
from geopeg.policies.config import PolicyConfig, Window
from geopeg.policies.registry import CPU_CADENCE, CPU_ENCODER, PAPER_ENCODER, TrainPreset
from geopeg.validate import COUNT, FRACTION, NON_NEGATIVE, Limits


@dataclass
class ACTConfig(PolicyConfig):
    """Action Chunking Transformer: one frame in, a chunk of chunk_size actions out."""

    policy: str = "act"
    """Policy kind (see geopeg.policies.POLICIES)."""
    encoder: str = "resnet18-slim"
    """Image encoder (see geopeg.policies.ENCODERS); slim ResNet + spatial softmax by default."""
    chunk_size: int = 100
    """Actions predicted per query, from the current frame on."""
    n_action_steps: int = 100
    """Actions of each chunk executed before replanning (1 with temporal ensembling)."""
    temporal_ensemble_coeff: float | None = None
    """Temporal ensembling (ACT's Algorithm 2): query every step and average every chunk's
    prediction for the step with weights exp(-coeff * age index); ACT uses 0.01. None = off."""
    dim_model: int = 512
    """Transformer width."""
    n_heads: int = 8
    """Attention heads."""
    dim_feedforward: int = 3200
    """Feed-forward width of the transformer layers."""
    n_encoder_layers: int = 4
    """Transformer encoder layers."""
    n_decoder_layers: int = 1
    """Transformer decoder layers (LeRobot: 1; the original code used only the first of 7)."""
    use_vae: bool = True
    """Train as a CVAE (latent from the demo's chunk); False: plain L1 regression."""
    latent_dim: int = 32
    """CVAE latent size."""
    n_vae_encoder_layers: int = 4
    """Layers of the CVAE's encoder (a BERT-style transformer over [cls, proprio, actions])."""
    kl_weight: float = 10.0
    """Weight of the KL term."""
    dropout: float = 0.1
    """Dropout in the transformer layers."""

    LIMITS: ClassVar[Limits] = {
        "chunk_size": COUNT, "n_action_steps": COUNT, "dim_model": COUNT, "n_heads": COUNT,
        "dim_feedforward": COUNT, "n_encoder_layers": COUNT, "n_decoder_layers": COUNT,
        "latent_dim": COUNT, "n_vae_encoder_layers": COUNT, "kl_weight": NON_NEGATIVE,
        "dropout": FRACTION, "temporal_ensemble_coeff": NON_NEGATIVE.or_none(),
    }  # fmt: skip

    def window(self) -> Window:
        return Window(1, 0, self.chunk_size)

    def validate(self) -> None:
        if not 1 <= self.n_action_steps <= self.chunk_size:
            raise GeopegError(
                f"n_action_steps={self.n_action_steps} must be in [1, chunk_size={self.chunk_size}]"
            )
        if self.temporal_ensemble_coeff is not None and self.n_action_steps != 1:
            raise GeopegError(
                "temporal ensembling queries the policy every step: set n_action_steps=1"
            )
        if self.dim_model % self.n_heads:
            raise GeopegError(f"dim_model={self.dim_model} must be a multiple of n_heads")
        if self.action != "absolute":
            raise GeopegError("act predicts chunks of absolute ee targets; use action='absolute'")


# ACT as LeRobot trains it: AdamW 1e-5, weight decay 1e-4, batch 8, constant lr, chunk 100,
# KL weight 10; ResNet-18 (spatial softmax) at 84 px.
_LEROBOT = dict(steps=100_000, batch_size=8, optimizer="adamw", lr=1e-5, weight_decay=1e-4,
                eval_every=2000, checkpoint_every=2000)  # fmt: skip
PRESETS = (
    TrainPreset(
        "act",
        "paper",
        model=PAPER_ENCODER,
        train=_LEROBOT,
    ),
    # Sized for <= 15 min on two cores without AMX: slim ResNet-18 (width 16), a 256-wide
    # transformer (2 + 1 layers, CVAE encoder 2), chunks of 20 with 8 executed, batch 32, 1800
    # steps, AdamW 1e-4 with warm-up + cosine (1e-5 learns too slowly in a few thousand
    # steps). Sized from its measured step (43 samples per CPU-second on one core of a Xeon @
    # 2.0 GHz, AVX-512F, no AMX), see policies/README.md.
    TrainPreset(
        "act-cpu",
        "cpu",
        model=dict(
            **CPU_ENCODER,
            chunk_size=20,
            n_action_steps=8,
            dim_model=256,
            n_heads=8,
            dim_feedforward=1024,
            n_encoder_layers=2,
            n_vae_encoder_layers=2,
        ),
        train={
            **_LEROBOT,
            "steps": 1800,
            "batch_size": 32,
            "lr": 1e-4,
            "lr_schedule": "cosine",
            "warmup_steps": 150,
            **CPU_CADENCE,
        },
    ),  # fmt: skip
)
