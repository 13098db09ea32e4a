"""geopeg.envs: the Gymnasium env, its config, reset distribution, success and determinism."""

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import geopeg  # noqa: F401  (registers the env id)
from geopeg import geometry as g
from geopeg.envs.config import ENV_ID, ENV_VERSION, VARIATIONS, EnvConfig
from geopeg.envs.peg_in_hole import PegInHoleEnv
from geopeg.errors import GeopegError
from geopeg.objects.shapes import SHAPES

SMALL = {"image_size": 32, "views": ("top",)}


def interp18(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Straight Cartesian interpolation of both ee poses (18,)."""
    out = []
    for x, y in zip(g.split_arms(a), g.split_arms(b), strict=True):
        t = g.interpolate_transform(g.vec9_to_transform(x), g.vec9_to_transform(y), s)
        out.append(g.transform_to_vec9(t))
    return np.concatenate(out)


def scripted_insert(env, turn: float = 0.0, jitter: np.ndarray | None = None, n: int = 10):
    """Expert-like path: show -> align (0.15 m) -> straight move to insert; the peg ee is turned
    by ``turn`` rad about its approach axis. Returns the last (obs, info) and all observations."""
    u = env.unwrapped
    peg = 0 if u.episode.peg_arm == "left" else 9
    obs = u._last_obs
    seen = [obs]
    info = {}
    for sep in (0.15, 0.0):
        target = u.expert_targets(sep)
        if sep > 0 and jitter is not None:
            target[[0, 1, 2, 9, 10, 11]] += jitter
        t_peg = g.vec9_to_transform(target[peg : peg + 9]) @ g.make_transform(
            [0, 0, 0], g.rot_z(turn)
        )
        target[peg : peg + 9] = g.transform_to_vec9(t_peg)
        start = obs["proprio"].astype(np.float64)
        for k in range(1, n + 3):
            obs, _, term, trunc, info = env.step(interp18(start, target, min(1.0, k / n)))
            seen.append(obs)
            if term or trunc:
                return obs, info, seen
    return obs, info, seen


@pytest.mark.parametrize("physics", ["contact", "kinematic"])
def test_check_env(physics):
    env = PegInHoleEnv(physics=physics, image_size=32)
    check_env(env, skip_render_check=True)
    env.close()


def test_gym_make_and_config_round_trip():
    cfg = EnvConfig(objects=("arrow", "2"), variation="YRZR", views=("top", "right_wrist"))
    again = EnvConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg
    assert cfg.shape_names() == tuple(
        n for n in SHAPES if n in ("arrow", "minus", "hexagon", "diamond")
    )
    env = gym.make("geopeg/PegInHole-v2", **{**cfg.to_dict(), "image_size": 32})
    obs, info = env.reset(seed=0)
    assert set(obs) == {"top", "right_wrist", "proprio", "joints", "gripper"}
    assert obs["top"].shape == (32, 32, 3) and obs["proprio"].dtype == np.float32
    assert obs["joints"].shape == (12,) and np.allclose(obs["gripper"], 0.08)
    assert info["shape"] in cfg.shape_names() and info["insert_ee"].shape == (18,)
    env.close()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"objects": ("banana",)}, "unknown object"),
        ({"variation": "XYZ"}, "unknown variation"),
        ({"image_size": 0}, "image_size"),
        ({"views": ("top", "side")}, "unknown view"),
        ({"physics": "soft"}, "unknown physics"),
        ({"variation": "custom", "custom_xt": -1.0}, "custom variation"),
    ],
)
def test_bad_configs_fail_at_construction(kwargs, match):
    with pytest.raises(GeopegError, match=match) as err:
        PegInHoleEnv(**kwargs)
    assert "\n" not in str(err.value)


def test_bad_actions():
    env = PegInHoleEnv(physics="kinematic", **SMALL)
    obs, _ = env.reset(seed=0)
    bad = obs["proprio"].copy()
    bad[4] = np.nan
    with pytest.raises(GeopegError, match="NaN"):
        env.step(bad)
    with pytest.raises(GeopegError, match="shape"):
        env.step(np.zeros(9))
    far = obs["proprio"].astype(np.float64)
    far[:3] += [0.0, 0.0, 1.0]  # 1 m above: inside action_space, out of the arm's reach
    assert env.action_space.contains(far.astype(np.float32))
    obs2, _, _, _, info = env.step(far)
    assert info["ik_clipped"] and not info["action_clipped"]
    assert obs2["proprio"][2] > obs["proprio"][2] + 0.05  # moved towards it as far as it can
    _, _, _, _, info = env.step(obs2["proprio"])
    assert not info["ik_clipped"]
    env.close()


def test_actions_outside_action_space_are_clipped_into_it_and_flagged():
    """v1: positions clipped to the box; a rotation 3-vector beyond +-1 scaled to unit length
    (the same rotation), so the outside action acts exactly like its clipped twin."""
    outside, inside = (PegInHoleEnv(physics="kinematic", **SMALL) for _ in range(2))
    obs, info = outside.reset(seed=4)
    inside.reset(seed=4)
    assert info["action_clipped"] is False
    high = outside.action_space.high
    target = obs["proprio"].astype(np.float64)
    wild = target.copy()
    wild[0] = 7.0  # left x far beyond the +-1.5 m box
    wild[3:6] *= 3.0  # left rotation's first column, 3x longer: components beyond 1
    twin = target.copy()
    twin[0] = high[0]
    assert not outside.action_space.contains(wild.astype(np.float32))
    a, _, _, _, info_a = outside.step(wild)
    b, _, _, _, info_b = inside.step(twin)
    assert info_a["action_clipped"] and not info_b["action_clipped"]
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    # A rotation-only overshoot changes nothing but the flag.
    obs, _ = outside.reset(seed=4)
    big = obs["proprio"].astype(np.float64)
    big[12:15] *= 2.5
    c, _, _, _, info_c = outside.step(big)
    assert info_c["action_clipped"]
    assert np.allclose(c["proprio"], obs["proprio"], atol=1e-6)
    outside.close()
    inside.close()


def test_reset_options_must_be_a_dict():
    env = PegInHoleEnv(physics="kinematic", **SMALL)
    for bad in (5, "key", ["shape"]):
        with pytest.raises(GeopegError, match="reset options must be a dict") as err:
            env.reset(seed=0, options=bad)
        assert "\n" not in str(err.value)
    _, info = env.reset(seed=0, options={"shape": "key"})  # still usable afterwards
    assert info["shape"] == "key"
    env.close()


def test_calls_after_close_are_one_line_errors():
    env = PegInHoleEnv(physics="kinematic", **SMALL)
    obs, _ = env.reset(seed=0)
    env.close()
    env.close()  # closing twice is fine
    calls = {
        "step()": lambda: env.step(obs["proprio"]),
        "reset()": lambda: env.reset(seed=1),
        "render()": env.render,
        "expert_targets()": lambda: env.expert_targets(0.0),
        "preload()": env.preload,
    }
    for name, call in calls.items():
        with pytest.raises(GeopegError, match="closed env") as err:
            call()
        assert str(err.value).startswith(name) and "\n" not in str(err.value)


def test_env_id_is_v2_v1_is_the_relative_rule_and_v0_is_gone():
    assert ENV_ID == "geopeg/PegInHole-v2" and ENV_VERSION == 2
    assert ENV_ID in gym.registry and "geopeg/PegInHole-v0" not in gym.registry
    with pytest.raises(gym.error.DeprecatedEnv, match="PegInHole-v2"):
        gym.make("geopeg/PegInHole-v0")
    assert gym.make(ENV_ID, **SMALL).unwrapped.config.align == "paper"
    v1 = gym.make("geopeg/PegInHole-v1", physics="kinematic", **SMALL).unwrapped
    assert v1.config.align == "relative"
    v2 = gym.make(ENV_ID, physics="kinematic", align="relative", **SMALL).unwrapped
    for seed in (0, 5, 11):  # v1 is exactly v2 with align="relative"
        a, b = v1.reset(seed=seed)[1], v2.reset(seed=seed)[1]
        assert a["grasp"] == b["grasp"] and np.array_equal(a["insert_ee"], b["insert_ee"])


def test_delta_mode_zero_delta_holds_pose():
    env = PegInHoleEnv(physics="kinematic", action_mode="delta", **SMALL)
    obs, _ = env.reset(seed=3)
    zero = np.tile(np.array([0, 0, 0, 1, 0, 0, 0, 1, 0], np.float32), 2)
    obs2, *_ = env.step(zero)
    assert np.allclose(obs2["proprio"], obs["proprio"], atol=1e-5)
    step = zero.copy()
    step[2] = 0.02
    obs3, *_ = env.step(step)
    assert np.isclose(obs3["proprio"][2] - obs2["proprio"][2], 0.02, atol=1e-5)
    env.close()


def test_seeds_give_different_grasps_same_seed_same_grasp():
    env = PegInHoleEnv(physics="kinematic", **SMALL)
    grasps = [json.dumps(env.reset(seed=s)[1]["grasp"], sort_keys=True) for s in (0, 1, 0)]
    assert grasps[0] != grasps[1] and grasps[0] == grasps[2]
    env.close()


def _assert_same_episode(a: PegInHoleEnv, b: PegInHoleEnv, seed: int) -> None:
    """The same seed and scripted actions give bit-identical observations in both envs."""
    runs = []
    for env in (a, b):
        env.reset(seed=seed)
        _, _, seen = scripted_insert(env, jitter=np.full(6, 0.004))
        runs.append(seen)
    assert len(runs[0]) == len(runs[1]) > 10
    for oa, ob in zip(*runs, strict=True):
        for k in oa:
            assert np.array_equal(oa[k], ob[k]), k


@pytest.mark.parametrize("physics", ["contact", "kinematic"])
def test_determinism_over_an_episode(physics):
    a = PegInHoleEnv(physics=physics, image_size=32)
    b = PegInHoleEnv(physics=physics, image_size=32)
    a.reset(seed=11)
    scripted_insert(a)  # a has history (another episode) before the compared one
    _assert_same_episode(a, b, seed=5)
    a.close()
    b.close()


def test_preload_loads_every_shape_and_changes_no_episode():
    lazy = PegInHoleEnv(physics="contact", image_size=32)
    eager = PegInHoleEnv(physics="contact", image_size=32)
    eager.preload()
    assert len(eager.scene._pairs) == len(eager.shapes) == 9
    _assert_same_episode(lazy, eager, seed=5)
    assert len(lazy.scene._pairs) == 1  # the lazy env loaded only the episode's shape
    lazy.close()
    eager.close()


@pytest.mark.parametrize("variation", list(VARIATIONS))
def test_reset_places_blocks_in_hand(variation):
    env = PegInHoleEnv(physics="contact", variation=variation, **SMALL)
    u = env.unwrapped
    for i, shape in enumerate(SHAPES):
        _, info = env.reset(seed=i, options={"shape": shape})
        assert info["shape"] == shape
        blocks = u.block_poses()
        for arm in ("left", "right"):
            body = "peg" if info["peg_arm"] == arm else "hole"
            expect = u.scene.ee_pose(arm) @ u.episode.t_ee_obj(arm)
            tr, rot = g.pose_error(blocks[body], expect)
            assert tr < 1e-6 and rot < 1e-6
            gr = info["grasp"][arm]
            var = VARIATIONS[variation]
            assert abs(gr["xt"]) <= var.xt and abs(gr["zt"]) <= var.zt and abs(gr["yr"]) <= var.yr
            assert gr["zr"] in (u.episode.shape.zr_turns if var.zr else (0,))
    env.close()


@pytest.mark.parametrize("physics", ["contact", "kinematic"])
def test_correct_insertion_succeeds(physics):
    env = PegInHoleEnv(physics=physics, objects=("arrow",), variation="XZTYZR", **SMALL)
    env.reset(seed=2)
    _, info, _ = scripted_insert(env, jitter=np.full(6, 0.008))
    assert info["is_success"] and info["trans_err"] < 0.01
    if physics == "contact":
        assert info["insertion_depth"] >= 0.017
    env.close()


@pytest.mark.parametrize("physics", ["contact", "kinematic"])
def test_wrong_quarter_turn_fails(physics):
    env = PegInHoleEnv(physics=physics, objects=("key",), variation="none", **SMALL)
    env.reset(seed=0)
    _, info, _ = scripted_insert(env, turn=np.pi / 2)
    assert not info["is_success"]
    assert np.isclose(info["rot_err"], np.pi / 2, atol=0.05)
    if physics == "contact":
        # Blocked by contact: the extrusion stays outside the pocket.
        assert info["insertion_depth"] < 0.003 and info["trans_err"] > 0.015
    else:
        # The blocks pass through each other: fully "inserted", but turned wrong.
        assert info["insertion_depth"] > 0.019 and info["trans_err"] < 1e-6
    env.close()


@pytest.mark.parametrize("physics", ["contact", "kinematic"])
def test_order2_symmetric_half_turn_succeeds(physics):
    env = PegInHoleEnv(physics=physics, objects=("minus",), variation="none", **SMALL)
    env.reset(seed=0)
    _, info, _ = scripted_insert(env, turn=np.pi)
    assert info["is_success"] and info["symmetry_order"] == 2
    env.close()


def test_async_vector_env():
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("geopeg/PegInHole-v2", physics="kinematic", **SMALL)] * 2
    )
    obs, infos = envs.reset(seed=[0, 1])
    assert obs["top"].shape == (2, 32, 32, 3) and obs["proprio"].shape == (2, 18)
    obs, _, _, _, infos = envs.step(obs["proprio"])
    assert infos["trans_err"].shape == (2,)
    envs.close()


def test_truncates_at_max_steps_and_rewards_success():
    env = PegInHoleEnv(physics="kinematic", max_steps=3, **SMALL)
    obs, _ = env.reset(seed=0)
    flags = [env.step(obs["proprio"])[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    env.close()
    env = PegInHoleEnv(physics="kinematic", objects=("circle",), variation="none", **SMALL)
    env.reset(seed=0)
    for _ in range(30):  # jump straight to the insert; the velocity limit spreads the move
        _, reward, term, _, info = env.step(env.expert_targets(0.0))
        if term:
            break
    assert term and reward == 1.0 and info["is_success"]
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("physics", ["contact", "kinematic"])
def test_expert_path_reliable(physics):
    env = PegInHoleEnv(physics=physics, variation="XZTYZR", **SMALL)
    rng = np.random.default_rng(0)
    wins = 0
    for seed in range(200):
        env.reset(seed=seed)
        _, info, _ = scripted_insert(env, jitter=rng.uniform(-0.01, 0.01, 6))
        wins += info["is_success"]
    assert wins >= 198
    env.close()
