"""``geopeg train``: parse a TrainConfig (preset first, then flags) and run it.

    geopeg train --data data/zr_100.hdf5 --policy bc-mlp --encoder resnet18 \
        --steps 50000 --out runs/NAME [--preset paper|cpu] [--resume]

``--preset`` picks the defaults that the other flags then override, so it is read first.
"""

from __future__ import annotations

import sys

import tyro

from geopeg.train.config import PRESETS, TrainConfig, preset
from geopeg.train.loop import train


def _split_preset(argv: list[str]) -> tuple[str, list[str]]:
    name, rest, i = "paper", [], 0
    while i < len(argv):
        arg = argv[i]
        if arg == "--preset" and i + 1 < len(argv):
            name, i = argv[i + 1], i + 2
            continue
        if arg.startswith("--preset="):
            name = arg.split("=", 1)[1]
        else:
            rest.append(arg)
        i += 1
    return name, rest


def parse(argv: list[str]) -> TrainConfig:
    """TrainConfig from command-line arguments (``--preset`` applied first)."""
    name, rest = _split_preset(argv)
    base = preset(name)
    desc = f"Train a policy. Presets: {', '.join(PRESETS)} (this help shows '{name}')."
    cfg = tyro.cli(TrainConfig, args=rest, default=base, description=desc)
    cfg.preset = name
    return cfg


def main(argv: list[str] | None = None) -> int:
    cfg = parse(list(sys.argv[1:] if argv is None else argv))
    run = train(cfg)
    print(f"geopeg train: done; run folder {run} (checkpoints/best, checkpoints/last)")
    return 0
