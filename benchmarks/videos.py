"""Failure videos: the seconds they add to an evaluation of 120 episodes (3 seed runs x 40).

A tiny trained policy (BC-MLP, the cpu preset's slim ResNet-18, ``steps`` steps on
``demos`` XT demos at 84 px, contact physics) wins some episodes and fails others. The same
120 episodes are then evaluated three times through ``geopeg.evaluate.run_eval`` (1 worker,
in-process, this process's torch threads), each into a fresh folder:

- ``--videos none``: the baseline;
- ``--videos failures`` (the default): nothing recorded while the episodes run, then the
  failures (up to the cap) and two successes replayed with rendering on, each replay
  checked against its log; its ``video_seconds`` are the seconds it adds;
- ``--videos all``: every episode recorded while it runs (the frames are the policy's own
  observations, so the cost is composing and encoding the video): seconds added = its
  wall time less the baseline's.

One run each (an evaluation of 120 episodes takes minutes). Wall seconds are what a user
waits; on a shared machine they move with the neighbours' load, so each evaluation's CPU
seconds (this process, where 1 worker runs, and the encoder's subprocesses) are given too,
and the CPU seconds added
are the figure to compare between machines and loads.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

from benchmarks.common import Report, ratio, summarize


def train_tiny(out: Path, demos: int, steps: int, batch: int, image_size: int) -> Path:
    """Collect ``demos`` XT demos (contact, 84 px) and train a BC-MLP run; returns the run
    (one trained before in ``out`` is reused)."""
    import dataclasses

    from geopeg.data import CollectConfig, collect_dataset
    from geopeg.train import cpu_preset, train

    if (out / "run" / "checkpoints" / "last" / "trainer.json").is_file():
        return out / "run"
    data = out / "xt.hdf5"
    collect_dataset(CollectConfig(variation="XT", num_demos=demos, out=data,
                                  image_size=image_size, physics="contact", workers=1,
                                  progress=False))  # fmt: skip
    cfg = cpu_preset()
    cfg = dataclasses.replace(cfg, data=data, out=out / "run", steps=steps, batch_size=batch,
                              eval_every=steps, checkpoint_every=steps, progress=False)  # fmt: skip
    cfg.model = dataclasses.replace(cfg.model, image_size=image_size)
    return Path(train(cfg) or out / "run")


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the video encoder may be
    an ffmpeg subprocess)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _eval(run: Path, out: Path, videos, episodes: int, seeds: tuple[int, ...]) -> tuple:
    """(wall s, CPU s, summary, episodes) of a fresh evaluation with ``--videos videos``."""
    from geopeg.evaluate import EvalConfig, read_jsonl, run_eval

    shutil.rmtree(out, ignore_errors=True)  # a folder left by an earlier run would resume
    t0, c0 = time.perf_counter(), _cpu()
    summary = run_eval(EvalConfig(run=run, variation="XT", episodes=episodes, seeds=seeds,
                                  checkpoint="last", out=out, videos=videos))  # fmt: skip
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    return wall, cpu, summary, read_jsonl(out / "episodes.jsonl")


def run(
    demos: int = 30,
    steps: int = 300,
    batch: int = 16,
    image_size: int = 84,
    episodes: int = 40,
    seeds: tuple[int, ...] = (0, 100, 200),
    work: Path | None = None,
) -> Report:
    """``work``: keep the dataset, run and eval folders there (default: a temporary folder)."""
    import torch

    n = episodes * len(seeds)
    rep = Report(
        "failure videos",
        meta={"policy": f"bc-mlp cpu preset, {steps} steps x {batch}, {demos} XT demos",
              "image_size": image_size, "physics": "contact", "episodes": n,
              "torch_threads": torch.get_num_threads(), "workers": 1},
    )  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="geopeg-bench-videos-") as tmp:
        root = Path(work) if work else Path(tmp)
        t0 = time.perf_counter()
        run_dir = train_tiny(root, demos, steps, batch, image_size)
        rep.meta["setup_s"] = round(time.perf_counter() - t0, 1)
        t_none, c_none, s_none, _ = _eval(run_dir, root / "none", "none", episodes, seeds)
        t_fail, c_fail, s_fail, eps = _eval(run_dir, root / "failures", "failures", episodes,
                                            seeds)  # fmt: skip
        t_all, c_all, _, _ = _eval(run_dir, root / "all", "all", episodes, seeds)
    failed = sum(not r.success for r in eps)
    replays = [r for r in eps if r.video_replay is not None]
    same = sum(r.video_replay == "same" for r in replays)
    added = s_fail["video_seconds"]
    rep.measures += [
        summarize(f"eval {n} episodes, --videos none", "s", [t_none],
                  note=f"success {s_none['success']['mean']:.3f}, {failed} failures"),
        summarize(f"eval {n} episodes, --videos failures (episodes part)", "s",
                  [s_fail["eval_seconds"]]),
        summarize(f"  seconds added by --videos failures ({len(replays)} replays)", "s",
                  [added], note=f"{same}/{len(replays)} replays reproduce their episode"),
        summarize("  per replayed video", "s", [added / max(len(replays), 1)]),
        summarize(f"eval {n} episodes, --videos all", "s", [t_all]),
        summarize(f"  seconds added by --videos all ({n} videos while running)", "s",
                  [t_all - t_none]),
        summarize(f"CPU s of eval {n} episodes, --videos none", "CPU s", [c_none]),
        summarize("  CPU s added by --videos failures", "CPU s", [c_fail - c_none],
                  note=f"{(c_fail - c_none) / max(len(replays), 1):.2f} CPU s per video"),
        summarize("  CPU s added by --videos all", "CPU s", [c_all - c_none],
                  note=f"{(c_all - c_none) / n:.2f} CPU s per video"),
    ]  # fmt: skip
    rep.ratios += [
        ratio("--videos failures: eval CPU time / --videos none", c_fail / c_none),
        ratio("--videos all: eval CPU time / --videos none", c_all / c_none),
    ]
    rep.notes += [
        "one evaluation each, in this order, same seeds, 1 worker in-process; 'seconds "
        "added by --videos failures' is the replay phase timed inside that evaluation "
        "(summary.json video_seconds), the others are differences of whole evaluations, "
        "which carry the machine's drift between runs",
        "setup (collect + train, excluded) in meta.setup_s",
    ]
    return rep
