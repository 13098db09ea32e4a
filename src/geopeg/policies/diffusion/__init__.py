"""Diffusion Policy (Chi et al., RSS 2023): a FiLM-conditioned 1-D conv UNet that denoises
action chunks, DDPM noise for training and DDIM steps for fast inference (diffusers)."""
