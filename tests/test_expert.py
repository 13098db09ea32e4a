"""The scripted expert: plan geometry (speed limits, coaxial jitter, frame counts) on pure
data, success on the fake env, and success on the real env for a few seeds per variation and
physics mode (the 200-seed measurement is slow-marked)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from fake_env import FakeEnvConfig, FakePegEnv
from geopeg import geometry as geo
from geopeg.data.collect import record_episode
from geopeg.errors import GeopegError
from geopeg.expert import ExpertConfig, ScriptedExpert, jitter_targets, plan_waypoints

PAPER_VARIATIONS = ("XT", "ZT", "YR", "ZR", "XTZR", "ZTZR", "YRZR", "XZTYZR")
HAVE_ENV = importlib.util.find_spec("geopeg.envs.peg_in_hole") is not None


def _pose18(pl, rl, pr, rr):
    return np.concatenate(
        [
            geo.transform_to_vec9(geo.make_transform(pl, rl)),
            geo.transform_to_vec9(geo.make_transform(pr, rr)),
        ]
    )


START = _pose18([-0.3, 0.2, 0.6], geo.rot_x(0.3), [0.3, 0.2, 0.6], geo.rot_x(-0.4))
ALIGN = _pose18([-0.34, 0, 0.4], geo.rot_y(np.pi / 2), [0.34, 0, 0.4], geo.rot_y(-np.pi / 2))
INSERT = _pose18([-0.19, 0, 0.4], geo.rot_y(np.pi / 2), [0.19, 0, 0.4], geo.rot_y(-np.pi / 2))


def _steps(plan, start):
    rows = np.vstack([start[None], plan])
    out = []
    for a, b in zip(rows[:-1], rows[1:], strict=True):
        for arm in (slice(0, 9), slice(9, 18)):
            out.append(geo.pose_error(geo.vec9_to_transform(a[arm]), geo.vec9_to_transform(b[arm])))
    return np.array(out)


def test_plan_respects_speed_limits_and_ends_at_insert():
    cfg = ExpertConfig()
    plan, k = plan_waypoints(START, ALIGN, INSERT, cfg)
    steps = _steps(plan, START)
    assert steps[:, 0].max() <= cfg.move_speed + 1e-9
    assert steps[:, 1].max() <= cfg.turn_speed + 1e-9
    assert np.allclose(plan[k - 1], ALIGN) and np.allclose(plan[-1], INSERT)
    # insert phase: straight line at no more than insert_speed, no rotation
    ins = _steps(plan[k:], plan[k - 1])
    assert ins[:, 0].max() <= cfg.insert_speed + 1e-9 and ins[:, 1].max() < 1e-9
    # the whole trajectory plus the reset frame fits the paper's 10-40 recorded frames
    assert 10 <= len(plan) + 1 <= 40


def test_jitter_keeps_objects_coaxial_along_the_insert():
    cfg = ExpertConfig()
    offset = np.array([0.01, -0.007, 0.004])
    plain, k = plan_waypoints(START, ALIGN, INSERT, cfg)
    jit, kj = plan_waypoints(START, jitter_targets(ALIGN, offset), INSERT, cfg)
    assert k == kj and not np.allclose(plain[k - 1], jit[k - 1])

    def rel(row):
        left, right = (geo.vec9_to_transform(v) for v in geo.split_arms(row))
        return geo.invert_transform(left) @ right

    r_align, r_insert = rel(plain[k - 1]), rel(plain[-1])
    axis = r_align[:3, 3] - r_insert[:3, 3]
    for row in jit[kj - 1 :]:  # same relative rotation, relative offset on the assembly axis
        r = rel(row)
        assert np.allclose(r[:3, :3], r_insert[:3, :3], atol=1e-9)
        assert np.linalg.norm(np.cross(r[:3, 3] - r_insert[:3, 3], axis)) < 1e-9
    assert np.allclose(rel(jit[kj - 1]), r_align, atol=1e-9)


def test_expert_requires_reset_and_privileged_env():
    with pytest.raises(GeopegError, match="before reset"):
        ScriptedExpert().act({"proprio": START})
    with pytest.raises(GeopegError, match="expert_targets"):
        ScriptedExpert().reset(object(), np.random.default_rng(0))
    with pytest.raises(GeopegError, match="--expert.move-speed"):
        ExpertConfig(move_speed=0)


@pytest.mark.parametrize("variation", PAPER_VARIATIONS)
def test_expert_succeeds_on_fake_env(variation):
    env = FakePegEnv(FakeEnvConfig(variation=variation, image_size=8))
    for seed in range(10):
        demo, stats = record_episode(env, ScriptedExpert(), seed)
        assert stats["success"], stats
        assert 10 <= demo.num_samples <= 40


def _real_env(variation: str, physics: str, align: str = "paper"):
    from geopeg.envs.config import EnvConfig
    from geopeg.envs.peg_in_hole import PegInHoleEnv

    return PegInHoleEnv(
        EnvConfig(variation=variation, physics=physics, image_size=16, views=("top",), align=align)
    )


def success_over_seeds(
    variation: str, physics: str, seeds: range, align: str = "paper"
) -> tuple[int, list]:
    env = _real_env(variation, physics, align)
    expert, ok, failures = ScriptedExpert(), 0, []
    try:
        for seed in seeds:
            demo, stats = record_episode(env, expert, seed)
            ok += stats["success"]
            if not stats["success"]:
                failures.append((seed, env.unwrapped.episode.shape.name, stats))
            else:
                assert 10 <= demo.num_samples <= 40
    finally:
        env.close()
    return ok, failures


@pytest.mark.skipif(not HAVE_ENV, reason="geopeg.envs.peg_in_hole not built yet")
@pytest.mark.parametrize("align", ["paper", "relative"])
@pytest.mark.parametrize("physics", ["kinematic", "contact"])
def test_expert_succeeds_on_real_env_sample(physics, align):
    for variation in PAPER_VARIATIONS:
        ok, failures = success_over_seeds(variation, physics, range(3), align)
        assert ok == 3, (variation, physics, align, failures)


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_ENV, reason="geopeg.envs.peg_in_hole not built yet")
@pytest.mark.parametrize("align", ["paper", "relative"])
@pytest.mark.parametrize("physics", ["kinematic", "contact"])
@pytest.mark.parametrize("variation", PAPER_VARIATIONS)
def test_expert_success_rate_200_seeds(variation, physics, align):
    ok, failures = success_over_seeds(variation, physics, range(200), align)
    print(f"{variation} {physics} {align}: {ok}/200; failures {failures[:5]}")
    assert ok >= 198, (variation, physics, align, failures[:10])
