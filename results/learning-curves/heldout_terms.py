"""Held-out loss terms (val_turn_acc, val_pos_err_m, ...) of a finished run's checkpoint, on
its dataset's valid demos, with the same code the training loop validates with."""

import json
import sys
from pathlib import Path

import torch

from geopeg.policies import load_policy
from geopeg.train import loop
from geopeg.train.config import config_from_dict

torch.set_num_threads(1)
run, ck = Path(sys.argv[1]), sys.argv[2] if len(sys.argv) > 2 else "last"
cfg = config_from_dict(json.loads((run / "config.json").read_text())["config"])
_, _, sampler, val = loop._build(cfg, torch.device("cpu"))
pol = load_policy(run / "checkpoints" / ck)
print(
    json.dumps(
        {
            "run": str(run),
            "checkpoint": ck,
            "valid_frames": int(sum(len(b) for b in val)),
            **loop._validate(pol, sampler, val, torch.device("cpu"), "none"),
        }
    )
)
