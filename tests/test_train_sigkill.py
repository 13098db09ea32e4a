"""Training: --resume after a SIGKILL continues the same loss curve to the same final step,
the training time summed over the kill. Its own file, the slowest of the training tests, so
that ``--dist loadfile`` runs it on one worker while test_train.py runs on the other."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dataset_factory import make_dataset
from geopeg.train import TrainConfig, train
from test_train import _cfg, _metrics


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_dataset(tmp_path_factory.mktemp("data") / "synthetic.hdf5", num_demos=6, size=48)


def test_resume_after_sigkill_continues_the_same_curve(dataset, tmp_path):
    common = dict(steps=80, checkpoint_every=10, eval_every=40, model={"views": ("top",)})
    ref = _metrics(train(_cfg(dataset, tmp_path / "ref", **common)))
    out = tmp_path / "killed"
    args = [
        sys.executable,
        "-m",
        "geopeg.cli",
        "train",
        "--data",
        str(dataset),
        "--out",
        str(out),
        "--encoder",
        "resnet18-slim",
        "--encoder-width",
        "8",
        "--encoder-pool",
        "avg",
        "--hidden",
        "64",
        "64",
        "--image-size",
        "32",
        "--shift-pad",
        "0",
        "--views",
        "top",
        "--steps",
        "80",
        "--batch-size",
        "8",
        "--log-every",
        "1",
        "--eval-every",
        "40",
        "--checkpoint-every",
        "10",
        "--threads",
        "1",
        "--no-progress",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    marker = out / "checkpoints" / "last" / "trainer.json"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if marker.exists() and json.loads(marker.read_text())["step"] >= 20:
            break
        time.sleep(0.02)
    assert proc.poll() is None, (
        f"training ended before the kill: {proc.stderr.read().decode()[-500:]}"
    )
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed = json.loads(marker.read_text())
    killed_at = killed["step"]
    assert 20 <= killed_at < 80 and killed["train_seconds"] > 0
    # Train time carries over the kill: give the first stretch a long one to see it summed.
    state_file = out / "checkpoints" / "last" / "train_state" / "state.json"
    state_file.write_text(json.dumps({**json.loads(state_file.read_text()), "train_seconds": 1e4}))
    t0 = time.perf_counter()
    resumed = _metrics(train(TrainConfig(out=out, resume=True, progress=False)))
    stretch = time.perf_counter() - t0
    assert max(resumed) == 80
    final = json.loads(marker.read_text())
    assert final["step"] == 80 and 1e4 < final["train_seconds"] < 1e4 + stretch + 0.1
    # Same batches, weights, optimiser and RNG state: the curve continues exactly.
    for step in range(killed_at + 1, 81):
        assert resumed[step]["loss"] == pytest.approx(ref[step]["loss"], rel=1e-3, abs=1e-5), step
    assert resumed[killed_at + 1]["loss"] < 0.8 * ref[1]["loss"]  # not restarted from scratch
