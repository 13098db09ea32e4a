"""What ``geopeg train --resume`` may continue, and how it picks up where a run stopped.

A resume reloads the run's saved config. The request (``train(cfg)`` from Python or the
command line, which builds the same ``cfg``) names the settings it sets away from their
defaults (:func:`requested`); a setting left at its default keeps the run's saved value.
Every requested setting outside :data:`RESUME_FREE` must match the saved one, else one line
names each (:func:`geopeg.resume.refuse_differences`); ``--steps`` may grow, to extend the
run. :func:`restore` then loads the weights, optimiser and RNG states of ``checkpoints/last``,
so the resumed run draws the same batches the uninterrupted one would have.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import torch

from geopeg.errors import GeopegError
from geopeg.paths import check_output_dir
from geopeg.policies import PolicyModule, load_policy
from geopeg.provenance import config_to_dict
from geopeg.resume import cli_flag, refuse_differences
from geopeg.train import state as train_state
from geopeg.train.config import TrainConfig, config_from_dict
from geopeg.train.data import Sampler

# Settings that do not change what a run computes: they may differ on --resume. ``steps``
# may too, to extend the run (recorded in config.json, and never below the steps done).
RESUME_FREE = frozenset({"out", "resume", "progress", "threads", "device", "log_every",
                         "checkpoint_every", "preset", "snapshot_steps", "steps"})  # fmt: skip


def flat_settings(d: dict, prefix: str = "") -> dict:
    """A saved config with its ``model`` block flattened to ``model.<field>`` keys."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and k == "model":
            out.update(flat_settings(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def requested(cfg: TrainConfig) -> dict:
    """The flat settings ``cfg`` sets away from the defaults (``TrainConfig()``'s, with its
    policy config's own defaults; the policy itself when it is not the default one), the
    data path resolved as the saved config holds it."""
    new = flat_settings(config_to_dict(cfg))
    base = flat_settings(config_to_dict(TrainConfig(model=type(cfg.model)())))
    base["model.policy"] = TrainConfig().model.policy
    if new.get("data") is not None:
        new["data"] = str(Path(new["data"]).resolve())
    return {k: v for k, v in new.items() if base.get(k) != v}


def _flag(key: str) -> str:
    """``model.encoder_width`` -> ``--encoder-width`` (the policy's flags have no prefix)."""
    return cli_flag(key.removeprefix("model."))


def check_resumable(run: Path, saved: dict, cfg: TrainConfig) -> None:
    """Refuse (one line naming each) the requested settings of ``cfg`` that differ from the
    run's ``saved`` config, outside :data:`RESUME_FREE`."""
    want = requested(cfg)
    have = flat_settings(saved)
    refuse_differences(
        f"--resume of {run} with other settings",
        {k: have.get(k) for k in want},
        want,
        free=RESUME_FREE,
        flag=_flag,
        fix="drop --resume and give another --out for a new run",
    )


def extend_steps(run: Path, saved_steps: int, steps: int) -> None:
    """Record ``--resume --steps N`` in config.json (the run's config now says N)."""
    path = run / "config.json"
    doc = json.loads(path.read_text())
    doc["config"]["steps"] = steps
    doc.setdefault("steps_extended", []).append({"from": saved_steps, "to": steps})
    path.write_text(json.dumps(doc, indent=2) + "\n")


def prepare_run(cfg: TrainConfig) -> TrainConfig:
    """Fresh run: refuse to overwrite. Resume: reload the saved config, refusing any other
    setting that would change what the run computes, except ``steps`` (to extend it)."""
    if cfg.out is None:
        raise GeopegError("give --out RUN_DIR (the run folder to create or --resume)")
    run = check_output_dir(cfg.out, "--out")
    has_last = train_state.has_state(run)
    if cfg.resume:
        if not has_last or not (run / "config.json").is_file():
            raise GeopegError(f"nothing to resume in {run} (no checkpoints/last); drop --resume")
        saved = json.loads((run / "config.json").read_text())["config"]
        check_resumable(run, saved, cfg)
        resumed = config_from_dict(saved)
        resumed.resume, resumed.progress, resumed.out = True, cfg.progress, run
        resumed.threads, resumed.device = cfg.threads, cfg.device
        # Snapshots change nothing the run computes: a resume may ask for more of them.
        resumed.snapshot_steps = tuple(sorted({*resumed.snapshot_steps, *cfg.snapshot_steps}))
        if "steps" in requested(cfg) and cfg.steps != resumed.steps:
            done = json.loads((run / "checkpoints" / "last" / "trainer.json").read_text())["step"]
            if cfg.steps < done:
                raise GeopegError(
                    f"--steps {cfg.steps} is below the {done} steps {run} has done; "
                    f"give --steps > {done} to extend it"
                )
            extend_steps(run, resumed.steps, cfg.steps)
            resumed.steps = cfg.steps
        return resumed
    # A folder without checkpoints/last (killed before its first checkpoint) holds nothing
    # worth keeping: it is started afresh.
    if has_last:
        raise GeopegError(
            f"run folder {run} already has a run; pass --resume or choose another --out"
        )
    # Absolute data path in the saved config, so --resume and evaluation work from anywhere.
    return dataclasses.replace(cfg, data=Path(cfg.data).resolve() if cfg.data else None)


def restore(run: Path, policy: PolicyModule, opt: torch.optim.Optimizer, sampler: Sampler) -> dict:
    """Load checkpoints/last into ``policy``, the optimiser, torch's and the sampler's RNG;
    returns ``{"step", "best", "seconds"}`` (``seconds``: training time of the steps kept)."""
    last = load_policy(run / "checkpoints" / "last")
    policy.load_state_dict(last.state_dict())
    del last
    state = train_state.load_state(run)
    saved_step = json.loads((run / "checkpoints" / "last" / "trainer.json").read_text())["step"]
    if saved_step != state["step"]:
        raise GeopegError(
            f"{run}: checkpoints/last (step {saved_step}) and train_state/ "
            f"(step {state['step']}) disagree; start a new run"
        )
    opt.load_state_dict(state["optimizer"])
    torch.set_rng_state(state["torch_rng"])
    if state.get("cuda_rng") and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda_rng"])
    sampler.set_state(state["sampler_rng"])
    return {
        "step": int(state["step"]),
        "best": float(state["best_val"]),
        "seconds": float(state.get("train_seconds", 0.0)),
    }


def truncate_metrics(path: Path, step: int) -> None:
    """Drop the records an interrupted run wrote after its last checkpoint (they are redone)."""
    if not path.is_file():
        return
    keep = []
    for line in path.read_text().splitlines():
        try:
            if json.loads(line)["step"] <= step:
                keep.append(line)
        except (json.JSONDecodeError, KeyError):
            pass  # a line cut off by the kill
    path.write_text("".join(line + "\n" for line in keep))
