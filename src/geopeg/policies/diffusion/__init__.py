"""Diffusion Policy (Chi et al., RSS 2023): a FiLM-conditioned 1-D conv UNet that denoises
action chunks, DDPM noise for training and DDIM steps for fast inference (diffusers)."""

from geopeg.policies.diffusion.config import PRESETS, DiffusionConfig
from geopeg.policies.diffusion.model import DiffusionPolicy
from geopeg.policies.registry import PolicyEntry

POLICY = PolicyEntry(
    "diffusion", "Diffusion Policy", DiffusionConfig, DiffusionPolicy, PRESETS, order=30
)
