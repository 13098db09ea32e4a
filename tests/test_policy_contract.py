"""The policy contract, for every registered policy: finite loss with gradients into the
head, save -> load gives identical actions, ``act`` returns valid absolute 18-D actions
(orthonormal 6-D rotations), chunked policies replan after ``reset()``; plus checkpoints
written before the per-policy folders still loading and acting identically."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from geopeg import geometry
from geopeg.errors import GeopegError
from geopeg.policies import (
    POLICIES,
    POLICY_CONFIGS,
    compute_stats,
    load_policy,
    make_policy,
    make_policy_config,
)

FIXTURES = Path(__file__).parent / "fixtures"
SIZE = 64  # the slim ResNet has stride 32: a 2 x 2 map for the spatial softmax
# Per policy: the smallest head that still exercises every part (chunks of several steps).
TINY = {
    "bc-mlp": {"hidden": (16,)},
    "bc-rnn": {"rnn_hidden": 8, "rnn_layers": 1, "seq_len": 3},
    "diffusion": {"down_dims": (16, 32), "step_embed_dim": 16, "horizon": 8,
                  "n_action_steps": 3, "num_inference_steps": 3},
    "act": {"dim_model": 32, "n_heads": 4, "dim_feedforward": 64, "n_encoder_layers": 1,
            "n_vae_encoder_layers": 1, "chunk_size": 6, "n_action_steps": 3},
}  # fmt: skip
COMMON = {"encoder": "resnet18-slim", "encoder_width": 4, "image_size": SIZE, "shift_pad": 2,
          "views": ("top", "left_wrist")}  # fmt: skip


def _poses(rng, n: int) -> np.ndarray:
    out = np.zeros((n, 18), np.float32)
    for i in range(n):
        for a in range(2):
            m = geometry.quat_to_matrix(rng.normal(size=4))
            out[i, 9 * a : 9 * a + 9] = np.concatenate(
                [0.2 * rng.normal(size=3), geometry.matrix_to_6d(m)]
            )
    return out


def tiny_policy(name: str, **kw):
    torch.manual_seed(0)
    p = make_policy(policy=name, load_weights=False, **{**COMMON, **TINY[name], **kw})
    rng = np.random.default_rng(0)
    prop = _poses(rng, 64)
    p.set_normalization(compute_stats(prop, _poses(rng, 64), p.cfg.action))
    return p


def random_batch(p, b: int = 3, seed: int = 0) -> dict[str, torch.Tensor]:
    """A batch shaped as the sampler serves ``p.window``: (B, To, ...) obs, (B, Ta, 18)."""
    g = torch.Generator().manual_seed(seed)
    w, rng = p.window, np.random.default_rng(seed)
    out = {
        v: torch.randint(0, 256, (b, w.obs_steps, SIZE, SIZE, 3), dtype=torch.uint8, generator=g)
        for v in p.cfg.views
    }
    out["proprio"] = torch.as_tensor(_poses(rng, b * w.obs_steps)).reshape(b, w.obs_steps, 18)
    out["actions"] = torch.as_tensor(_poses(rng, b * w.action_steps)).reshape(b, -1, 18)
    out["action_is_pad"] = torch.zeros(b, w.action_steps, dtype=torch.bool)
    out["action_is_pad"][0, -1] = True
    return out


def _obs(seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    obs = {v: rng.integers(0, 256, (40, 40, 3), dtype=np.uint8) for v in ("top", "left_wrist")}
    obs["proprio"] = _poses(rng, 1)[0]
    return obs


def _assert_valid_action(a: np.ndarray) -> None:
    assert a.shape == (18,) and a.dtype == np.float32 and np.isfinite(a).all()
    for arm in (a[:9], a[9:]):
        c1, c2 = arm[3:6], arm[6:9]
        assert abs(np.linalg.norm(c1) - 1) < 1e-5 and abs(np.linalg.norm(c2) - 1) < 1e-5
        assert abs(float(c1 @ c2)) < 1e-5


@pytest.mark.parametrize("name", list(POLICIES))
def test_loss_is_finite_and_trains_the_head(name):
    p = tiny_policy(name)
    p.train()
    out = p.loss(random_batch(p))
    assert torch.isfinite(out["loss"]) and out["loss"].ndim == 0
    out["loss"].backward()
    trained = [(n, q) for n, q in p.named_parameters() if q.requires_grad]
    assert trained and not any(n.startswith("ema_") for n, _ in trained)
    head = [q for n, q in trained if not n.startswith("encoders.")]
    assert sum(float(q.grad.abs().sum()) for q in head if q.grad is not None) > 0
    enc = [q for n, q in trained if n.startswith("encoders.")]
    assert sum(float(q.grad.abs().sum()) for q in enc if q.grad is not None) > 0


@pytest.mark.parametrize("name", list(POLICIES))
def test_save_load_gives_identical_valid_actions(name, tmp_path):
    p = tiny_policy(name)
    p.train()
    p.loss(random_batch(p))["loss"].backward()
    p.after_step(1)
    p.save_pretrained(tmp_path / "pol")
    q = load_policy(tmp_path / "pol")
    assert type(q) is type(p) and q.cfg == p.cfg
    p.reset(), q.reset()
    for s in range(7):  # past one chunk, so a replan is compared too
        a, b = p.act(_obs(s)), q.act(_obs(s))
        _assert_valid_action(a)
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", [n for n in POLICIES if n in ("diffusion", "act")])
def test_chunked_policies_execute_a_chunk_then_replan_and_reset_replans(name):
    p = tiny_policy(name)
    p.eval()
    calls = []
    real = p._chunk if name == "act" else p.sample
    plan = "_chunk" if name == "act" else "sample"

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    setattr(p, plan, counting)
    p.reset()
    first = [p.act(_obs(s)) for s in range(4)]
    assert len(calls) == 2  # n_action_steps = 3: steps 0-2 from one plan, step 3 replans
    # Different observations give a different plan, but reset() forgets the queue.
    p.reset()
    p.act(_obs(9))
    p.reset()
    assert len(calls) == 3
    np.testing.assert_array_equal(p.act(_obs(0)), first[0])
    assert len(calls) == 4  # a fresh plan from the new episode's first observation


def test_act_temporal_ensemble_queries_every_step_and_averages():
    p = tiny_policy("act", n_action_steps=1, temporal_ensemble_coeff=0.01)
    p.eval()
    p.reset()
    acts = [p.act(_obs(s)) for s in range(4)]
    for a in acts:
        _assert_valid_action(a)
    # The first step has no older prediction: it equals the plain chunk's first action.
    plain = tiny_policy("act", n_action_steps=1)
    plain.load_state_dict(p.state_dict())
    plain.eval()
    plain.reset()
    np.testing.assert_allclose(plain.act(_obs(0)), acts[0], atol=1e-6)
    # Later steps average older chunks in: they differ from the plain one-step policy.
    assert not np.allclose(plain.act(_obs(1)), acts[1], atol=1e-6)


@torch.no_grad()
def test_padded_steps_do_not_change_masked_losses():
    for name in ("act", "bc-rnn"):
        p = tiny_policy(name)
        p.eval()  # no dropout, no VAE sampling noise
        b = random_batch(p)
        b["action_is_pad"][:] = False
        b["action_is_pad"][:, -1] = True
        base = float(p.loss(b)["loss"])
        b["actions"][:, -1] += 5.0  # garbage at the padded steps only
        assert float(p.loss(b)["loss"]) == pytest.approx(base, rel=1e-6), name
        b["action_is_pad"][:] = False
        assert float(p.loss(b)["loss"]) != pytest.approx(base, rel=1e-3), name


@torch.no_grad()
def test_diffusion_pad_mask_is_optional_and_only_reweights_the_error():
    # The UNet sees the whole noisy chunk, so padded steps still shape the prediction; the
    # mask (off by default, as in diffusion_policy) only drops them from the average.
    on, off = tiny_policy("diffusion", mask_pad_loss=True), tiny_policy("diffusion")
    on.eval(), off.eval()  # eval mode: fixed noise, so losses are comparable
    b = random_batch(on)
    b["action_is_pad"][:] = False
    assert float(on.loss(b)["loss"]) == pytest.approx(float(off.loss(b)["loss"]), rel=1e-6)
    b["action_is_pad"][:, 1:] = True
    assert float(on.loss(b)["loss"]) != pytest.approx(float(off.loss(b)["loss"]), rel=1e-3)
    assert float(off.loss(b)["loss"]) == pytest.approx(float(off.loss(b)["loss"]), rel=1e-6)


def test_diffusion_ema_follows_the_weights_and_is_used_for_acting(tmp_path):
    p = tiny_policy("diffusion")
    twin = dict(p.ema_unet.named_parameters())
    assert all(not q.requires_grad for q in twin.values())
    with torch.no_grad():
        for q in p.unet.parameters():
            q.add_(1.0)
    p.after_step(1)  # decay 1 - 2^-0.75 = 0.41: the average moves ~59% of the way
    w, e = next(p.unet.parameters()), next(p.ema_unet.parameters())
    assert 0.4 < float((e - (w - 1.0)).mean()) < 0.8
    assert any(k.startswith("ema_unet.") for k in p.state_dict())
    assert p.inference_module("unet") is p.ema_unet
    off = tiny_policy("diffusion", ema=False)
    assert off.inference_module("unet") is off.unet
    assert not any(k.startswith("ema_") for k in off.state_dict())


@pytest.mark.parametrize("name", ["bc-mlp", "bc-rnn"])
def test_checkpoint_from_before_the_policy_folders_loads_and_acts_identically(name):
    folder = FIXTURES / f"{name}-v1"
    meta = json.loads((folder / "config.json").read_text())
    assert meta["format"] == "geopeg-policy/1" and "rnn_hidden" in meta["policy_config"]
    policy = load_policy(folder)
    assert type(policy) is POLICIES[name]
    expected = json.loads((folder / "expected_actions.json").read_text())
    policy.reset()
    for obs, action in zip(expected["observations"], expected["actions"], strict=True):
        o = {k: np.asarray(v, np.float32 if k == "proprio" else np.uint8) for k, v in obs.items()}
        # To float rounding: the fixture's actions come from one CPU, and another CPU's
        # kernels (AVX2 against AVX-512, say) round the same sums differently (~1e-7).
        np.testing.assert_allclose(policy.act(o), np.asarray(action, np.float32), atol=1e-5)


def test_configs_registry_and_one_line_errors():
    assert set(POLICY_CONFIGS) == set(POLICIES)
    # A new policy's folder needs its one line in TINY above, or this contract skips it.
    assert set(TINY) == set(POLICIES), f"add {sorted(set(POLICIES) - set(TINY))} to TINY"
    for name, cls in POLICY_CONFIGS.items():
        assert make_policy_config(name).policy == name and isinstance(make_policy_config(name), cls)
    with pytest.raises(GeopegError, match="valid policies: ") as err:
        make_policy_config("bc-transformer")
    assert all(name in str(err.value) for name in ("bc-mlp", "bc-rnn", "diffusion", "act"))
    for kw, match in (
        ({"policy": "diffusion", "horizon": 10}, "multiple of 4"),
        ({"policy": "diffusion", "n_action_steps": 16}, "horizon - n_obs_steps"),
        ({"policy": "diffusion", "action": "delta"}, "action='absolute'"),
        ({"policy": "act", "temporal_ensemble_coeff": 0.01}, "n_action_steps=1"),
        ({"policy": "act", "hidden": (3,)}, "unknown act config keys"),
    ):
        with pytest.raises(GeopegError, match=match) as err:
            make_policy(**{"encoder": "resnet18-slim", **kw})
        assert "\n" not in str(err.value)


def _train_demos(proprio: np.ndarray, actions: np.ndarray, images: dict | None = None):
    """``DemoArrays`` of ``(D, T, 18)`` proprio and actions (and ``images``: view -> uint8
    ``(D * T, S, S, 3)``), every demo a training demo."""
    from geopeg.train.data import DemoArrays

    demos, length = proprio.shape[:2]
    first = np.repeat(np.arange(demos) * length, length)
    return DemoArrays(images or {}, proprio.reshape(-1, 18), actions.reshape(-1, 18), first,
                      first + length - 1, np.arange(demos * length), np.arange(0), {})  # fmt: skip


@pytest.mark.parametrize("n_obs_steps", [1, 2, 3])
def test_diffusion_act_conditions_and_aligns_its_chunks_as_the_sampler_trains_them(n_obs_steps):
    # A perfect denoiser stands in for the UNet: given the features of a demo frame's
    # history it returns that frame's training chunk. Replaying the demo through act() must
    # then see exactly the sampler's conditioning and return the demo's own actions; an
    # off-by-one in the history or in where execution starts in the chunk breaks it.
    from geopeg.train.data import Sampler

    p = tiny_policy("diffusion", n_obs_steps=n_obs_steps, horizon=8, n_action_steps=3)
    p.eval()
    rng, length = np.random.default_rng(1), 13
    proprio = _poses(rng, length)
    proprio[:, [0, 1, 2, 9, 10, 11]] = np.linspace(-0.2, 0.2, length)[:, None]  # in the stats
    actions = np.concatenate([proprio[2:], proprio[-1:], proprio[-1:]])  # as the expert's
    images = {v: rng.integers(0, 256, (length, SIZE, SIZE, 3), dtype=np.uint8)
              for v in p.cfg.views}  # fmt: skip
    data = _train_demos(proprio[None], actions[None], images)
    sampler = Sampler(data, p.window, batch_size=1, seed=0)
    frame = {"t": 0}

    def oracle(feats, generator=None):
        batch = sampler.batch(np.array([frame["t"]]))
        torch.testing.assert_close(feats, p.features(batch), rtol=0, atol=1e-5)
        return p.encode_actions(batch["actions"])

    p.sample = oracle
    p.reset()
    for t in range(length):
        frame["t"] = t
        obs = {v: images[v][t] for v in p.cfg.views}
        obs["proprio"] = proprio[t]
        np.testing.assert_allclose(p.act(obs), actions[t], atol=1e-5, err_msg=f"frame {t}")


def test_diffusion_trained_on_three_demos_replays_them_through_act():
    # The whole chain at once: DDPM-noised training, DDIM sampling, decoding, the history
    # and the replanning of act(). Proprio-only demos (straight moves of up to 40 cm, fixed
    # 6-D rotations) so a tiny UNet fits them in seconds; the chunk-predicting setting of
    # the CPU preset (epsilon prediction needs far more steps than a unit test has).
    from geopeg.train.data import Sampler

    rng, demos, length = np.random.default_rng(0), 3, 12
    prop = np.zeros((demos, length, 18), np.float32)
    for d in range(demos):
        start, end = rng.uniform(-0.2, 0.2, 6), rng.uniform(-0.2, 0.2, 6)
        frac = np.minimum(1.0, np.arange(length) / (length - 4))[:, None]
        prop[d] = np.repeat(_poses(rng, 1), length, axis=0)
        prop[d][:, [0, 1, 2, 9, 10, 11]] = start + (end - start) * frac
    acts = np.concatenate([prop[:, 2:], prop[:, -1:], prop[:, -1:]], axis=1)  # as the expert's
    data = _train_demos(prop, acts)
    torch.manual_seed(0)
    p = make_policy(policy="diffusion", views=(), down_dims=(32, 64), step_embed_dim=16,
                    horizon=8, n_action_steps=4, prediction_type="sample", ema=False,
                    load_weights=False)  # fmt: skip
    p.set_normalization(compute_stats(data.proprio, data.actions, "absolute"))

    def replay_error() -> float:
        errs = []
        for d in range(demos):
            p.reset()
            for t in range(length):
                a = p.act({"proprio": prop[d, t]})
                _assert_valid_action(a)
                errs.append(np.abs(a - acts[d, t])[[0, 1, 2, 9, 10, 11]].max())
        return float(np.mean(errs))

    before = replay_error()
    sampler = Sampler(data, p.window, batch_size=16, seed=0)
    opt = torch.optim.AdamW([q for q in p.parameters() if q.requires_grad], lr=2e-3)
    p.train()
    for _ in range(250):
        loss = p.loss(sampler.sample())["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = replay_error()
    assert after < 0.03 and after < 0.2 * before, (before, after)
