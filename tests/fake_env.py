"""A small stand-in for geopeg's PegInHoleEnv that follows the same contract (DESIGN.md):
obs dict with uint8 views + proprio/joints/gripper, 18-D absolute actions, the info keys and
the privileged ``expert_targets(separation)``. It lets the data layer be tested fast and
without PyBullet. ``fail_every=k`` makes every seed with ``seed % k == k - 1`` impossible
(the true insert pose is 2 cm off the one the expert is told), to exercise failure skipping.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import gymnasium as gym
import numpy as np

from geopeg import geometry as geo

SHAPE_ORDERS = {
    "arrow": 1,
    "key": 1,
    "u": 1,
    "pentagon": 1,
    "minus": 2,
    "hexagon": 2,
    "diamond": 2,
    "plus": 4,
    "circle": 4,
}
VIEWS = ("top", "left_wrist", "right_wrist")


@dataclasses.dataclass
class FakeEnvConfig:
    variation: str = "ZR"
    objects: tuple[str, ...] = ("all",)
    views: tuple[str, ...] = VIEWS
    image_size: int = 32
    physics: str = "contact"
    max_steps: int = 60
    fail_every: int = 0
    step_delay: float = 0.0  # seconds slept per step, to make kill tests land mid-collection

    def __post_init__(self) -> None:
        self.objects, self.views = tuple(self.objects), tuple(self.views)

    def shape_names(self) -> tuple[str, ...]:
        return tuple(SHAPE_ORDERS) if "all" in self.objects else self.objects

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FakeEnvConfig:
        return cls(**d)


class FakePegEnv(gym.Env):
    """Two "end effectors" that track targets at a limited speed; success when both reach
    the true insert pose."""

    metadata = {"render_modes": []}
    speed, turn = 0.06, 0.4  # tracking limits per step (m, rad)

    def __init__(self, config: FakeEnvConfig | None = None, **kwargs: Any) -> None:
        self.config = config or FakeEnvConfig(**kwargs)
        s = self.config.image_size
        spaces = {v: gym.spaces.Box(0, 255, (s, s, 3), np.uint8) for v in self.config.views}
        spaces["proprio"] = gym.spaces.Box(-np.inf, np.inf, (18,), np.float32)
        spaces["joints"] = gym.spaces.Box(-np.inf, np.inf, (12,), np.float32)
        spaces["gripper"] = gym.spaces.Box(0, 0.085, (2,), np.float32)
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = gym.spaces.Box(-np.inf, np.inf, (18,), np.float32)

    # --- episode ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        self._seed = seed
        self.shape = str(rng.choice(self.config.shape_names()))
        self.peg_arm = str(rng.choice(["left", "right"]))
        var = self.config.variation.upper()
        self.grasp = {}
        for arm in ("left", "right"):
            self.grasp[arm] = {
                "xt": float(rng.uniform(-0.01, 0.01)) if "XT" in var or "XZT" in var else 0.0,
                "zt": float(rng.uniform(-0.01, 0.01)) if "ZT" in var else 0.0,
                "yr": float(rng.uniform(-0.196, 0.196)) if "YR" in var or "YZR" in var else 0.0,
                "zr": int(rng.integers(0, 4)) if "ZR" in var else 0,
            }
        self._left = geo.make_transform([-0.35, 0.1, 0.55], geo.rot_x(-np.pi / 2))
        self._right = geo.make_transform([0.35, 0.1, 0.55], geo.rot_x(-np.pi / 2))
        broken = (
            self.config.fail_every
            and seed is not None
            and (seed % self.config.fail_every == self.config.fail_every - 1)
        )
        self._true_shift = np.array([0.0, 0.0, 0.02 if broken else 0.0])
        self._t = 0
        return self._obs(), self._info()

    def step(self, action):
        if self.config.step_delay:
            time.sleep(self.config.step_delay)
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (18,) or not np.all(np.isfinite(action)):
            raise ValueError("action must be finite (18,)")
        left, right = geo.split_arms(action)
        self._left = self._track(self._left, geo.vec9_to_transform(left))
        self._right = self._track(self._right, geo.vec9_to_transform(right))
        self._t += 1
        info = self._info()
        terminated = bool(info["is_success"])
        truncated = self._t >= self.config.max_steps and not terminated
        return self._obs(), float(terminated), terminated, truncated, info

    def _track(self, cur: np.ndarray, tgt: np.ndarray) -> np.ndarray:
        trans, rot = geo.pose_error(cur, tgt)
        s = min(1.0, self.speed / max(trans, 1e-12), self.turn / max(rot, 1e-12))
        return geo.interpolate_transform(cur, tgt, s)

    # --- privileged ------------------------------------------------------------------
    def expert_targets(self, separation: float) -> np.ndarray:
        off = 0.19 + separation
        meet = np.array([0.0, 0.0, 0.45])
        zr = self.grasp["right"]["zr"] - self.grasp["left"]["zr"]
        left = geo.make_transform(meet - [off, 0, 0], geo.rot_y(np.pi / 2))
        right = geo.make_transform(
            meet + [off, 0, 0], geo.rot_y(-np.pi / 2) @ geo.rot_z(zr * np.pi / 2)
        )
        return np.concatenate([geo.transform_to_vec9(left), geo.transform_to_vec9(right)])

    def _true_insert(self) -> np.ndarray:
        t = self.expert_targets(0.0)
        t[0:3] += self._true_shift
        return t

    # --- observation / info ----------------------------------------------------------
    def _proprio(self) -> np.ndarray:
        return np.concatenate(
            [geo.transform_to_vec9(self._left), geo.transform_to_vec9(self._right)]
        )

    def _obs(self) -> dict[str, np.ndarray]:
        p = self._proprio()
        s = self.config.image_size
        obs: dict[str, np.ndarray] = {}
        yy, xx = np.mgrid[0:s, 0:s]
        for k, view in enumerate(self.config.views):
            img = np.zeros((s, s, 3), np.uint8)
            img[..., k] = 40 + 20 * k
            for arm, colour in ((0, 0), (9, 1)):
                cx = int((p[arm] + 0.6) / 1.2 * s) % s
                cy = int((p[arm + 2 - k % 2] + 0.0) / 1.0 * s) % s
                img[..., colour][(abs(xx - cx) < 3) & (abs(yy - cy) < 3)] = 255
            img[0, 0, :] = SHAPE_ORDERS[self.shape] * 50
            obs[view] = img
        obs["proprio"] = p.astype(np.float32)
        obs["joints"] = np.tile(p[:6], 2).astype(np.float32)
        obs["gripper"] = np.array([0.08, 0.08], np.float32)
        return obs

    def _info(self) -> dict[str, Any]:
        true = self._true_insert()
        errs = [
            geo.pose_error(geo.vec9_to_transform(a), geo.vec9_to_transform(b))
            for a, b in zip(geo.split_arms(self._proprio()), geo.split_arms(true), strict=True)
        ]
        trans, rot = max(e[0] for e in errs), max(e[1] for e in errs)
        return {
            "shape": self.shape,
            "symmetry_order": SHAPE_ORDERS[self.shape],
            "peg_arm": self.peg_arm,
            "grasp": self.grasp,
            "insert_ee": true.astype(np.float32),
            "trans_err": trans,
            "rot_err": rot,
            "is_success": bool(trans < 1e-3 and rot < 0.02),
            "ik_clipped": False,
            "insertion_depth": 0.02 if trans < 1e-3 else 0.0,
        }


@dataclasses.dataclass
class SlowFakeEnvConfig(FakeEnvConfig):
    step_delay: float = 0.01


@dataclasses.dataclass
class FailingFakeEnvConfig(FakeEnvConfig):
    fail_every: int = 4


ENTRY = "fake_env:FakePegEnv"
CONFIG_ENTRY = "fake_env:FakeEnvConfig"

TESTS_DIR = __import__("pathlib").Path(__file__).resolve().parent


def fake_collect_config(out, **kwargs: Any):
    """A CollectConfig that records the fake env at 32 px, quietly."""
    from geopeg.data.collect import CollectConfig

    base = {
        "variation": "XZTYZR",
        "num_demos": 6,
        "image_size": 32,
        "progress": False,
        "env_entry": ENTRY,
        "env_config_entry": CONFIG_ENTRY,
    }
    return CollectConfig(out=out, **{**base, **kwargs})
