"""Every encoder under the BC heads {bc-mlp, bc-rnn}: finite loss, gradients reach the
trainable parts only, save -> load gives identical actions; plus config validation,
normalisation and the action/rotation representations. The contract of every registered
policy (diffusion and act included) is tests/test_policy_contract.py."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from geopeg import geometry
from geopeg.errors import GeopegError
from geopeg.policies import ENCODERS, compute_stats, load_policy, make_policy

VIEWS = ("top", "left_wrist", "right_wrist")
BC = ("bc-mlp", "bc-rnn")
SMALL = {"bc-mlp": {"hidden": (32,)}, "bc-rnn": {"rnn_hidden": 16, "rnn_layers": 2, "seq_len": 3}}
SMALL_ENC = {"resnet18-slim": {"encoder_width": 8}}


def _poses(rng, n: int) -> np.ndarray:
    out = np.zeros((n, 18), np.float32)
    for i in range(n):
        for a in range(2):
            m = geometry.quat_to_matrix(rng.normal(size=4))
            out[i, 9 * a : 9 * a + 9] = np.concatenate(
                [rng.normal(size=3), geometry.matrix_to_6d(m)]
            )
    return out


def _policy(encoder: str, policy: str, **kw):
    # Seeded: an unseeded random ResNet-50 (frozen, eval-mode batch norm) can saturate the
    # LSTM's gates for some draws, and its draw would then depend on the test order.
    torch.manual_seed(0)
    p = make_policy(
        encoder=encoder,
        policy=policy,
        image_size=64,
        load_weights=False,
        vit_size=32,
        **SMALL[policy],
        **SMALL_ENC.get(encoder, {}),
        **kw,
    )
    rng = np.random.default_rng(0)
    prop = _poses(rng, 32)
    p.set_normalization(
        compute_stats(prop, prop + 0.01 * rng.normal(size=prop.shape), p.cfg.action)
    )
    return p


def _batch(p, b: int = 2, size: int = 64, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    t = p.seq_len
    out = {
        v: torch.randint(0, 256, (b, t, size, size, 3), dtype=torch.uint8, generator=g)
        for v in p.cfg.views
    }
    prop = torch.as_tensor(_poses(np.random.default_rng(seed), b * t)).reshape(b, t, 18)
    out["proprio"], out["actions"] = prop, prop + 0.01
    return out


def _obs(seed: int, size: int = 40) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    obs = {v: rng.integers(0, 256, (size, size, 3), dtype=np.uint8) for v in VIEWS}
    obs["proprio"] = _poses(rng, 1)[0]
    return obs


def _check_contract(p, tmp_path):
    enc_params = list(p.encoders.parameters())
    frozen = p.cfg.frozen if p.cfg.frozen is not None else ENCODERS[p.cfg.encoder][1]
    bn = [m for m in p.encoders.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    before = [m.running_mean.clone() for m in bn]
    p.train()
    out = p.loss(_batch(p))
    assert {"loss", "pos_loss", "rot_loss"} <= set(out)
    assert torch.isfinite(out["loss"])
    out["loss"].backward()
    head = [q for n, q in p.named_parameters() if not n.startswith("encoders.")]
    assert head and all(q.grad is not None and q.grad.abs().sum() > 0 for q in head)
    if frozen:
        assert all(not q.requires_grad and q.grad is None for q in enc_params)
        assert all(torch.equal(m.running_mean, b) for m, b in zip(bn, before, strict=True))
    elif enc_params:
        assert all(q.requires_grad and q.grad is not None for q in enc_params)
        assert sum(float(q.grad.abs().sum()) for q in enc_params) > 0
    # save -> load: identical actions over a few steps (history included for bc-rnn)
    p.save_pretrained(tmp_path / "pol")
    q = load_policy(tmp_path / "pol")
    p.reset(), q.reset()
    for s in range(3):
        a, b = p.act(_obs(s)), q.act(_obs(s))
        assert a.shape == (18,) and a.dtype == np.float32 and np.isfinite(a).all()
        np.testing.assert_array_equal(a, b)


CHEAP = [
    "resnet18",
    "resnet18-slim",
    "resnet50",
    "imagenet-resnet50",
    "r3m-resnet50",
]
# ViT-B/16s (86M parameters to initialise, save and load twice) and open_clip models (which
# build the text tower too) take 5-25 s each on a shared 2-core box; their weight *loading*
# stays in the default suite via tests/test_encoders.py.
HEAVY = [e for e in ENCODERS if e not in CHEAP]


# The ResNet-50 encoders (one architecture, three input conventions) each keep their BC-MLP
# contract in the default run; BC-RNN's runs there on the ResNet-18s, the pairs are slow.
RESNET50S = ("resnet50", "imagenet-resnet50", "r3m-resnet50")
CONTRACT = [
    pytest.param(e, p, marks=pytest.mark.slow) if e in RESNET50S and p == "bc-rnn" else (e, p)
    for e in CHEAP
    for p in BC
]


@pytest.mark.parametrize(("encoder", "policy"), CONTRACT)
def test_contract(encoder, policy, tmp_path):
    _check_contract(_policy(encoder, policy), tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("policy", BC)
@pytest.mark.parametrize("encoder", HEAVY)
def test_contract_heavy(encoder, policy, tmp_path):
    pytest.importorskip("open_clip" if encoder.startswith("clip") else "timm")
    _check_contract(_policy(encoder, policy), tmp_path)


@pytest.mark.parametrize(
    "encoder",
    ["imagenet-resnet50", pytest.param("mae-vit-b16", marks=pytest.mark.slow)],
)
def test_unfrozen_pretrained_architecture_passes_gradients_into_its_encoder(encoder, tmp_path):
    """The contract with ``frozen=False`` on a pretrained encoder's architecture (random
    initialisation, no file loaded): gradients reach the encoder, save -> load is exact."""
    _check_contract(_policy(encoder, "bc-mlp", frozen=False), tmp_path)


def test_pretrained_encoder_loads_a_weights_file_and_fine_tunes_it(tmp_path, no_weight_caches):
    """A weights file this test writes is what the encoder starts from, and one optimiser
    step on the policy's loss moves those weights (fine-tuning really trains the file's)."""
    import torchvision
    from safetensors.torch import save_file

    torch.manual_seed(1)
    state = torchvision.models.resnet50(weights=None).state_dict()
    path = tmp_path / "my-resnet50.safetensors"
    save_file({k: v.contiguous() for k, v in state.items()}, str(path))
    torch.manual_seed(0)  # another draw: a policy that ignored the file would differ from it
    p = make_policy(encoder="imagenet-resnet50", policy="bc-mlp", image_size=32, frozen=False,
                    encoder_weights=str(path), views=("top",), **SMALL["bc-mlp"])  # fmt: skip
    conv1 = next(q for n, q in p.named_parameters() if n.endswith("conv1.weight"))
    assert torch.equal(conv1.detach(), state["conv1.weight"])
    rng = np.random.default_rng(0)
    prop = _poses(rng, 32)
    p.set_normalization(compute_stats(prop, prop + 0.01, p.cfg.action))
    opt = torch.optim.Adam([q for q in p.parameters() if q.requires_grad], lr=1e-3)
    p.train()
    loss = p.loss(_batch(p, size=32))["loss"]
    assert torch.isfinite(loss)
    loss.backward()
    opt.step()
    moved = (conv1.detach() - state["conv1.weight"]).abs().max()
    assert 0 < float(moved) <= 1.1e-3  # Adam's first step: at most lr per weight


@pytest.mark.parametrize(
    "kw",
    [
        {"rotation": "quat", "rot_loss": "mse"},
        {"rotation": "quat", "rot_loss": "frobenius"},
        {"rotation": "6d", "rot_loss": "geodesic"},
        {"action": "delta"},
        {"views": ("top",), "share_encoder": False},
        {"views": (), "use_proprio": True},
        {"views": ("left_wrist",), "use_proprio": False},
    ],
)
def test_representations_and_inputs(kw, tmp_path):
    _check_contract(_policy("resnet18-slim", "bc-mlp", **kw), tmp_path)


def test_actions_are_absolute_with_orthonormal_rotations():
    for action in ("absolute", "delta"):
        for rotation in ("6d", "quat"):
            p = _policy("resnet18-slim", "bc-mlp", action=action, rotation=rotation)
            a = p.act(_obs(0))
            for arm in (a[:9], a[9:]):
                m = geometry.gram_schmidt(arm[3:9])
                np.testing.assert_allclose(arm[3:9], geometry.matrix_to_6d(m), atol=1e-5)


def test_augmentation_only_in_training():
    p = _policy("resnet18-slim", "bc-mlp", shift_pad=3)
    b = _batch(p)
    p.eval()
    assert torch.equal(p.features(b), p.features(b))
    p.train()
    torch.manual_seed(0)
    f1 = p.features(b)
    assert not torch.equal(f1, p.features(b))


def test_rnn_history_and_reset():
    p = _policy("resnet18-slim", "bc-rnn")
    first = p.act(_obs(0))
    later = [p.act(_obs(s)) for s in (1, 2, 3)]
    p.reset()
    np.testing.assert_array_equal(p.act(_obs(0)), first)
    assert not np.array_equal(later[-1], p.act(_obs(3)))  # history changed the answer


def test_missing_normalisation_and_keys_fail_loudly(tmp_path):
    p = make_policy(encoder="resnet18-slim", encoder_width=8, **SMALL["bc-mlp"], image_size=64)
    with pytest.raises(GeopegError, match="no normalisation statistics"):
        p.act(_obs(0))
    with pytest.raises(GeopegError, match="lack 'pos_std'"):
        p.set_normalization(
            {"proprio_mean": np.zeros(18), "proprio_std": np.ones(18), "pos_mean": np.zeros(6)}
        )
    p = _policy("resnet18-slim", "bc-mlp")
    b = _batch(p)
    del b["left_wrist"]
    with pytest.raises(GeopegError, match="no view 'left_wrist'"):
        p.loss(b)
    p.save_pretrained(tmp_path / "pol")
    from safetensors.torch import load_file, save_file

    state = load_file(str(tmp_path / "pol" / "model.safetensors"))
    del state["stat_pos_std"]
    save_file(state, str(tmp_path / "pol" / "model.safetensors"))
    with pytest.raises(GeopegError, match="missing"):
        load_policy(tmp_path / "pol")


def test_saved_config_is_json_not_pickle(tmp_path):
    p = _policy("resnet18-slim", "bc-rnn")
    p.save_pretrained(tmp_path / "pol")
    meta = json.loads((tmp_path / "pol" / "config.json").read_text())
    assert meta["policy_config"]["policy"] == "bc-rnn"
    assert len(meta["normalization"]["proprio_mean"]) == 18
    assert sorted(p.name for p in (tmp_path / "pol").iterdir()) == [
        "config.json",
        "model.safetensors",
    ]


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"encoder": "resnet19"}, "valid encoders"),
        ({"policy": "bc-transformer"}, "valid policies"),
        ({"rotation": "euler"}, "valid: 6d, quat"),
        ({"rot_loss": "l1"}, "valid: mse, frobenius, geodesic"),
        ({"action": "velocity"}, "valid: absolute, delta"),
        ({"views": ("front",)}, "bad views"),
        ({"views": (), "use_proprio": False}, "sees nothing"),
        ({"action": "delta", "use_proprio": False}, "use_proprio=True"),
        ({"shift_pad": 40}, "shift_pad"),
    ],
)
def test_bad_configs_fail_in_one_line(kw, match):
    with pytest.raises(GeopegError, match=match) as err:
        make_policy(**{"encoder": "resnet18-slim", **kw})
    assert "\n" not in str(err.value)


def test_random_shift_is_an_integer_crop_of_the_padded_image():
    from geopeg.policies.images import random_shift

    x = torch.rand(6, 3, 8, 8)
    out = random_shift(x, 2, generator=torch.Generator().manual_seed(0))
    padded = torch.nn.functional.pad(x, (2, 2, 2, 2), mode="replicate")
    for i in range(6):
        crops = [padded[i, :, dy : dy + 8, dx : dx + 8] for dy in range(5) for dx in range(5)]
        assert any(torch.equal(out[i], c) for c in crops)
    assert not all(torch.equal(out[i], x[i]) for i in range(6))


def test_stats_floor_near_constant_proprio_dimensions():
    rng = np.random.default_rng(0)
    prop = _poses(rng, 50)
    prop[:, 3:9] = [1, 0, 0, 0, 1, 0]  # one arm never turns
    prop[:, 0] = 0.3  # nor moves in x
    stats = compute_stats(prop, prop, "absolute")
    assert stats["proprio_std"][0] == pytest.approx(0.01)  # 1 cm, not 0
    assert np.all(stats["proprio_std"][3:9] == pytest.approx(0.1))
    assert stats["proprio_std"][1] == pytest.approx(prop[:, 1].std(ddof=1), rel=1e-4)


@pytest.mark.parametrize("policy", BC)
def test_turn_mixture_trains_the_demos_turn_and_acts_with_the_predicted_one(policy):
    """turn_mixture: the loss reaches only the output rows of each arm's recorded turn, and
    ``act`` returns, per arm, the action of the turn the turn head predicts."""
    p = _policy("resnet18-slim", policy, turn_aux_weight=0.5, turn_mixture=True)
    batch = _batch(p)
    batch["turns"] = torch.tensor([[2, 1], [2, 1]])  # (B, 2): left, right quarter turns
    p.zero_grad()
    p.loss(batch)["loss"].backward()
    last = [m for m in p.modules() if isinstance(m, torch.nn.Linear) and m is not p.turn_head][-1]
    rows = last.weight.grad.abs().sum(-1).reshape(2, 4, 9)  # arm, turn, 3 + 6
    touched = rows.sum(-1) > 0
    assert touched.tolist() == [[False, False, True, False], [False, True, False, False]]

    obs = _obs(1, size=64)
    with torch.no_grad():  # the turn head now says left 3, right 0 whatever it sees
        p.turn_head.weight.zero_()
        p.turn_head.bias.copy_(torch.tensor([0, 0, 0, 9.0, 9.0, 0, 0, 0]))
    p.eval()
    p.reset()
    action = p.act(obs)
    with torch.no_grad():
        feats = p.features({k: torch.as_tensor(v)[None, None] for k, v in obs.items()})
        history = feats.repeat(1, p.seq_len, 1)  # act pads a first frame's history with it
        per = p._head(history)[0, -1].reshape(2, 4, 9)
    for arm, turn in ((0, 3), (1, 0)):
        pos = per[arm, turn, :3] * p.stat_pos_std[3 * arm : 3 * arm + 3]
        pos = pos + p.stat_pos_mean[3 * arm : 3 * arm + 3]
        np.testing.assert_allclose(action[9 * arm : 9 * arm + 3], pos.double().numpy(), atol=1e-5)


def test_turn_mixture_saves_and_loads_to_the_same_actions(tmp_path):
    p = _policy("resnet18-slim", "bc-mlp", turn_aux_weight=0.5, turn_mixture=True).eval()
    p.save_pretrained(tmp_path / "ckpt")
    q = load_policy(tmp_path / "ckpt").eval()
    assert q.cfg.turn_mixture and q.cfg.turn_aux_weight == 0.5
    obs = _obs(2, size=64)
    p.reset(), q.reset()
    np.testing.assert_array_equal(p.act(obs), q.act(obs))


def test_turn_mixture_needs_the_turn_head():
    with pytest.raises(GeopegError, match="turn_aux_weight > 0"):
        make_policy(encoder="resnet18-slim", policy="bc-mlp", turn_mixture=True, image_size=64)
