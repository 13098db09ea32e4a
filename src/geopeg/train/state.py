"""The trainer's resumable state without pickle: safetensors for tensors, JSON for the rest.

``<run>/checkpoints/last/train_state/`` holds ``tensors.safetensors`` (the optimiser's
per-parameter tensors and torch's RNG states, under flat dotted names) and ``state.json``
(step, best validation loss, the optimiser's param groups and scalar state, the sampler's
NumPy RNG state) — the split LeRobot uses for its optimiser state. Nothing in either file can
run code when read. It lives *inside* the checkpoint folder so that one folder rename swaps
weights and trainer state together: a kill can never leave them at different steps.

Runs written by geopeg 0.1 kept a ``<run>/train_state.pt`` (``torch.save``); it is still
read, with ``weights_only=True`` (tensors and plain data only), and removed at the run's
next checkpoint.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch

from geopeg.errors import GeopegError

STATE_DIR = "train_state"
LEGACY_FILE = "train_state.pt"


def last_checkpoint(run: Path) -> Path:
    """``checkpoints/last``, first putting back ``last.old`` if a kill struck between the
    two renames that swap a new checkpoint in (``train.loop._save_last``)."""
    ck = run / "checkpoints"
    if not (ck / "last").is_dir() and (ck / "last.old" / STATE_DIR / "state.json").is_file():
        os.replace(ck / "last.old", ck / "last")
    return ck / "last"


def has_state(run: Path) -> bool:
    """Whether ``run`` has a checkpoint to resume from (either layout)."""
    last = last_checkpoint(run)
    return (last / STATE_DIR / "state.json").is_file() or (
        last.is_dir() and (run / LEGACY_FILE).is_file()
    )


def _flatten_optimizer(sd: dict) -> tuple[dict[str, torch.Tensor], dict]:
    """Optimizer ``state_dict`` -> (tensors by ``optim.<param>.<key>``, JSON-able rest)."""
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, slots in sd["state"].items():
        for key, value in slots.items():
            if isinstance(value, torch.Tensor):
                tensors[f"optim.{pid}.{key}"] = value.detach().cpu().contiguous()
            else:
                scalars.setdefault(str(pid), {})[key] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def _unflatten_optimizer(tensors: dict[str, torch.Tensor], meta: dict) -> dict:
    state: dict[int, dict[str, Any]] = {}
    for name, value in tensors.items():
        if name.startswith("optim."):
            _, pid, key = name.split(".", 2)
            state.setdefault(int(pid), {})[key] = value
    for pid, slots in meta["scalars"].items():
        state.setdefault(int(pid), {}).update(slots)
    return {"state": state, "param_groups": meta["param_groups"]}


def save_state(
    checkpoint: Path,
    *,
    step: int,
    best: float,
    optimizer: dict,
    sampler_rng: str,
    train_seconds: float = 0.0,
) -> None:
    """Write ``<checkpoint>/train_state/`` (into the not yet swapped-in checkpoint folder).
    ``train_seconds``: wall time of the steps up to ``step``, summed over every stretch of a
    resumed run."""
    from safetensors.torch import save_file

    tensors, optim_meta = _flatten_optimizer(optimizer)
    tensors["rng.torch"] = torch.get_rng_state()
    cuda = torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []
    for i, s in enumerate(cuda):
        tensors[f"rng.cuda.{i}"] = s
    meta = {
        "format": "geopeg-train-state/2",
        "step": step,
        "best_val": best,
        "optimizer": optim_meta,
        "sampler_rng": sampler_rng,
        "cuda_devices": len(cuda),
        "train_seconds": train_seconds,
    }
    folder = checkpoint / STATE_DIR
    folder.mkdir(parents=True, exist_ok=True)
    save_file(tensors, str(folder / "tensors.safetensors"))
    (folder / "state.json").write_text(json.dumps(meta) + "\n")


def load_state(run: Path) -> dict:
    """``{"step", "best_val", "optimizer" (a state_dict), "torch_rng", "cuda_rng" (list),
    "sampler_rng", "train_seconds"}`` from either layout (``train_seconds`` is 0.0 in states
    written before it was kept); a one-line GeopegError if it cannot be read."""
    folder = last_checkpoint(run) / STATE_DIR
    if (folder / "state.json").is_file():
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        try:
            meta = json.loads((folder / "state.json").read_text())
            tensors = load_file(str(folder / "tensors.safetensors"))
        except (OSError, json.JSONDecodeError, SafetensorError) as err:
            raise GeopegError(
                f"{folder} is damaged ({type(err).__name__}); start a new run, or keep "
                "checkpoints/last for evaluation"
            ) from None
        return {
            "step": int(meta["step"]),
            "best_val": float(meta["best_val"]),
            "optimizer": _unflatten_optimizer(tensors, meta["optimizer"]),
            "torch_rng": tensors["rng.torch"],
            "cuda_rng": [tensors[f"rng.cuda.{i}"] for i in range(meta["cuda_devices"])],
            "sampler_rng": meta["sampler_rng"],
            "train_seconds": float(meta.get("train_seconds", 0.0)),
        }
    legacy = run / LEGACY_FILE
    if legacy.is_file():
        try:
            return torch.load(legacy, map_location="cpu", weights_only=True)
        except Exception as err:  # torch raises several types for a bad file
            raise GeopegError(
                f"{legacy} cannot be read ({type(err).__name__}); start a new run"
            ) from None
    raise GeopegError(f"{run} has no checkpoints/last/{STATE_DIR}/ to resume; drop --resume")
