"""What a run folder from ``geopeg train`` says about itself, for evaluation and the report.

``resolve_env_config`` (the env it was trained for, with overrides), ``run_label`` (its
encoder, policy, preset and demo count), ``check_image_size`` (a loud note when the env
renders at another size than the policy takes) and the training budget behind a checkpoint:
``checkpoint_budget`` writes it into an eval label (``train_step``, ``train_samples``,
``train_seconds``) and ``label_budget`` is the one reader of it (the learning curves and the
HTML report's success-against-samples plot both read it there).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from geopeg.errors import GeopegError


def load_json(path: Path, what: str) -> dict:
    """``path`` as JSON; a missing or broken file is one line saying so (``what``: the fix)."""
    if not path.exists():
        raise GeopegError(f"{path} not found; is {path.parent} a run folder from geopeg train?")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise GeopegError(f"{path} is not valid JSON ({err}); {what}") from err


def note_shape_drift(env_args: dict[str, Any]) -> None:
    """Say on stderr when the recorded shape list is not today's (``shape_drift``): the eval
    keeps the recorded one, so each seed draws the episode it drew when the data was made."""
    from geopeg.envs.config import shape_drift

    drift = shape_drift(env_args)
    if drift:
        print(f"eval: note: {drift}; evaluating on the recorded list, so each seed draws the "
              "episode it drew when the run's data was made", file=sys.stderr)  # fmt: skip


def resolve_env_config(
    run: Path, variation: str | None, physics: str | None, max_steps: int | None = None
):
    """The run's EnvConfig (from env_args.json) with variation/physics/max_steps overridden."""
    from geopeg.envs.config import EnvConfig

    env_args = load_json(run / "env_args.json", "re-copy it from the dataset")
    cfg = EnvConfig.from_record(env_args)  # v1 records: align="relative"; shapes as drawn
    note_shape_drift(env_args)
    changes: dict[str, Any] = {}
    if variation is not None:
        changes["variation"] = variation
    if physics is not None:
        changes["physics"] = physics
    if max_steps is not None:
        changes["max_steps"] = max_steps  # the env must not truncate before our step limit
    cfg = dataclasses.replace(cfg, **changes) if changes else cfg
    return EnvConfig.from_dict(cfg.to_dict())  # re-validates the overridden values


def run_label(run: Path) -> dict[str, Any]:
    """Encoder / policy / preset / training seed of a run (its typed TrainConfig, from
    config.json) and the number of complete demos in the dataset it trained on; None where
    the run cannot say."""
    from geopeg.data import list_demos
    from geopeg.train.config import config_from_dict

    path = run / "config.json"
    if not path.is_file():
        return dict.fromkeys(("encoder", "policy", "preset", "seed", "num_demos"))
    saved = load_json(path, "re-create it with geopeg train")
    if "config" not in saved:
        raise GeopegError(f"{path} has no 'config'; is {run} a run folder from geopeg train?")
    cfg = config_from_dict(saved["config"])
    data = Path(cfg.data) if cfg.data is not None else None
    return {
        "encoder": cfg.model.encoder,
        "policy": cfg.model.policy,
        "preset": cfg.preset,
        "seed": cfg.seed,
        "num_demos": len(list_demos(data)) if data is not None and data.is_file() else None,
    }


@dataclasses.dataclass(frozen=True)
class Budget:
    """The training behind one checkpoint: optimiser steps, samples (steps x batch size) and
    training wall time over all of the run's stretches; None where not recorded."""

    step: int | None = None
    samples: int | None = None
    seconds: float | None = None

    def to_label(self) -> dict[str, Any]:
        """The eval label's keys for it (those known)."""
        keys = {"train_step": self.step, "train_samples": self.samples,
                "train_seconds": self.seconds}  # fmt: skip
        return {k: v for k, v in keys.items() if v is not None}


def checkpoint_budget(run: Path, ckpt: Path) -> dict[str, Any]:
    """``train_step``, ``train_samples`` (steps x batch size) and ``train_seconds`` of a
    checkpoint, from its trainer.json and the run's batch size; empty where not recorded."""
    try:
        info = json.loads((ckpt / "trainer.json").read_text())
        batch = int(json.loads((run / "config.json").read_text())["config"]["batch_size"])
        step = int(info["step"])
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    seconds = info.get("train_seconds")
    return Budget(step, step * batch, None if seconds is None else float(seconds)).to_label()


def label_budget(label: dict[str, Any], run_config: dict[str, Any] | None = None) -> Budget:
    """The budget an eval label records (``checkpoint_budget``), completed from the run's
    ``config.json`` record (``run_config``) for labels written before they kept it: samples
    = step x batch size, and a ``last`` checkpoint's step = the run's ``--steps``."""
    cfg = (run_config or {}).get("config", {})
    step, samples = label.get("train_step"), label.get("train_samples")
    if step is None and label.get("checkpoint") == "last" and cfg.get("steps"):
        step = cfg["steps"]  # a grid cell's last checkpoint: its run's last step
    if samples is None and step is not None and cfg.get("batch_size"):
        samples = int(step) * int(cfg["batch_size"])
    seconds = label.get("train_seconds")
    return Budget(
        None if step is None else int(step),
        None if samples is None else int(samples),
        None if seconds is None else float(seconds),
    )


def check_image_size(ckpt: Path, env_size: int) -> None:
    """Say loudly when the env renders at another size than the policy takes: frames are
    then resized for the policy on every step (as training resized the dataset's), which is
    right for a run trained that way and wrong for an env_args.json edited since."""
    meta = load_json(ckpt / "config.json", "re-save the checkpoint with geopeg train")
    size = meta.get("policy_config", {}).get("image_size")
    if size is not None and int(size) != int(env_size):
        print(
            f"eval: WARNING: the env renders {env_size} px (env_args.json) but the policy in "
            f"{ckpt} takes {size} px; every frame is resized {env_size} -> {size} px",
            file=sys.stderr,
        )
