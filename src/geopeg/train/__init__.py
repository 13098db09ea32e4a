"""Training: ``train(TrainConfig(...)) -> run_dir`` and the ``geopeg train`` command.

A run folder holds ``config.json`` (resolved config + provenance), ``env_args.json`` (from the
dataset), ``checkpoints/last`` and ``checkpoints/best`` (policies: ``load_policy`` them),
``checkpoints/last/train_state/`` (optimiser and RNG state for ``--resume``, safetensors +
JSON), ``tb/`` and ``metrics.jsonl``.
"""

from geopeg.train.config import TrainConfig, cpu_preset, paper_preset, preset, presets
from geopeg.train.loop import train, validate

__all__ = ["TrainConfig", "cpu_preset", "paper_preset", "preset", "presets", "train", "validate"]
