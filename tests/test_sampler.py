"""The sampler serves each policy's declared window (observation history, action chunk),
padded at demo ends as the references do and flagged in ``action_is_pad``; the optimiser
and warm-up schedule; diffusion and ACT train through ``geopeg.train`` and their run
folders load back with the EMA weights."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from dataset_factory import make_dataset
from geopeg.policies import Window, load_policy, make_policy_config
from geopeg.train import TrainConfig, train
from geopeg.train.cli import parse
from geopeg.train.data import Sampler, load_dataset
from geopeg.train.loop import learning_rate


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_dataset(tmp_path_factory.mktemp("data") / "synthetic.hdf5", num_demos=4, size=48)


@pytest.fixture(scope="module")
def data(dataset):
    return load_dataset(dataset, ("top",), 32)


def test_dataset_arrays_and_demo_bounds(data):
    assert data.images["top"].dtype == np.uint8 and data.images["top"].shape[1:] == (32, 32, 3)
    assert len(set(data.train_idx) & set(data.valid_idx)) == 0
    first = int(data.demo_start[data.train_idx[0]])
    last = int(data.demo_end[first])
    assert (data.demo_start[first : last + 1] == first).all()
    assert data.demo_start[last + 1] == last + 1  # the next demo starts right after


def test_history_repeats_the_first_frame_and_actions_match_their_frames(data):
    s = Sampler(data, Window(4, -3, 4), batch_size=3, seed=0)  # bc-rnn with seq_len 4
    first = int(data.demo_start[data.train_idx[0]])
    frames = np.array([first, first + 1, first + 5])
    assert s.obs_indices(frames).tolist() == [
        [first] * 4,
        [first] * 3 + [first + 1],
        list(range(first + 2, first + 6)),
    ]
    b = s.batch(frames)
    assert b["top"].shape == (3, 4, 32, 32, 3) and b["actions"].shape == (3, 4, 18)
    assert b["action_is_pad"].tolist()[0] == [True, True, True, False]  # before the demo
    assert b["action_is_pad"].tolist()[2] == [False] * 4
    np.testing.assert_array_equal(b["actions"][0, 0], data.actions[first])


def test_future_chunks_repeat_the_last_action_and_are_flagged(data):
    s = Sampler(data, Window(2, -1, 8), batch_size=2, seed=0)  # diffusion-style window
    first = int(data.demo_start[data.train_idx[0]])
    last = int(data.demo_end[first])
    b = s.batch(np.array([last - 2, first]))
    idx, pad = s.action_indices(np.array([last - 2, first]))
    assert idx[0].tolist() == [last - 3, last - 2, last - 1, last, last, last, last, last]
    assert pad[0].tolist() == [False] * 4 + [True] * 4
    assert idx[1].tolist() == [first] + list(range(first, first + 7))  # one step before t=0
    assert pad[1].tolist() == [True] + [False] * 7
    np.testing.assert_array_equal(b["actions"][0, -1], data.actions[last])
    assert b["proprio"].shape == (2, 2, 18) and b["action_is_pad"].dtype == torch.bool
    # No action from the next demo ever leaks into a chunk.
    assert (idx <= data.demo_end[[last - 2, first]][:, None]).all()


def test_sampler_serves_the_policies_declared_windows(data):
    for name, fields, shape in (
        ("bc-mlp", {}, (1, 1)),
        ("bc-rnn", {"seq_len": 5}, (5, 5)),
        ("diffusion", {"horizon": 16, "n_obs_steps": 2}, (2, 16)),
        ("act", {"chunk_size": 12, "n_action_steps": 4}, (1, 12)),
    ):
        w = make_policy_config(name, **fields).window()
        b = Sampler(data, w, batch_size=2, seed=0).sample()
        assert (b["top"].shape[1], b["actions"].shape[1]) == shape, name


def test_warmup_then_cosine_and_optimizer_kind(dataset, tmp_path):
    cfg = TrainConfig(steps=110, lr=1e-3, warmup_steps=10, lr_schedule="cosine")
    assert learning_rate(cfg, 0) == pytest.approx(1e-4)
    assert learning_rate(cfg, 9) == pytest.approx(1e-3)
    assert learning_rate(cfg, 60) == pytest.approx(0.5e-3)
    assert learning_rate(cfg, 110) == pytest.approx(0.0, abs=1e-12)
    d = parse(["--preset", "diffusion", "--data", str(dataset), "--out", "r"])
    assert (d.optimizer, d.lr, d.warmup_steps, d.lr_schedule) == ("adamw", 1e-4, 500, "cosine")
    assert (d.model.horizon, d.model.n_obs_steps, d.model.n_action_steps) == (16, 2, 8)
    assert d.model.num_train_timesteps == 100 and d.model.beta_schedule == "squaredcos_cap_v2"
    a = parse(["--preset", "act-cpu", "--policy", "act", "--data", "d", "--out", "r"])
    assert (a.model.policy, a.model.kl_weight, a.preset) == ("act", 10.0, "act-cpu")
    assert parse(["--policy", "act", "--data", "d", "--out", "r"]).model.chunk_size == 100


def _tiny(dataset: Path, out: Path, policy: str, **fields) -> TrainConfig:
    model = make_policy_config(policy, encoder="resnet18-slim", encoder_width=4,
                               encoder_pool="avg", image_size=32, views=("top",), **fields)  # fmt: skip
    return TrainConfig(data=dataset, out=out, model=model, steps=6, batch_size=4,
                       optimizer="adamw", lr=1e-3, warmup_steps=2, lr_schedule="cosine",
                       log_every=1, eval_every=3, checkpoint_every=3, threads=1,
                       progress=False)  # fmt: skip


@pytest.mark.parametrize(
    ("policy", "fields"),
    [
        ("diffusion", {"down_dims": (16, 32), "step_embed_dim": 16, "horizon": 8,
                       "n_action_steps": 4, "num_inference_steps": 2}),
        ("act", {"dim_model": 32, "n_heads": 4, "dim_feedforward": 64, "n_encoder_layers": 1,
                 "n_vae_encoder_layers": 1, "chunk_size": 6, "n_action_steps": 3}),
    ],
)  # fmt: skip
def test_chunked_policies_train_and_load_from_the_run_folder(dataset, tmp_path, policy, fields):
    run = train(_tiny(dataset, tmp_path / policy, policy, **fields))
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    losses = [x["loss"] for x in lines if "loss" in x]
    assert len(losses) == 6 and all(np.isfinite(losses))
    assert any("val_loss" in x for x in lines)
    saved = json.loads((run / "config.json").read_text())["config"]["model"]
    assert saved["policy"] == policy
    pol = load_policy(run / "checkpoints" / "last")
    assert pol.cfg.policy == policy
    if policy == "diffusion":  # the EMA copy moved away from the online weights
        w, e = next(pol.unet.parameters()), next(pol.ema_unet.parameters())
        assert not torch.equal(w, e)
