"""``PegInHoleEnv``: the Gymnasium environment ``geopeg/PegInHole-v0``.

Observation (dict): one uint8 ``(H, W, 3)`` image per configured view, ``proprio`` float32
``(18,)`` (both ee poses, world, ``[left vec9, right vec9]``), ``joints`` float32 ``(12,)``,
``gripper`` float32 ``(2,)`` (jaw widths, m).
Action: float32 ``(18,)`` ee targets ``[left vec9, right vec9]``; absolute (world) or, with
``action_mode="delta"``, per ``geometry.absolute_from_delta(proprio, action)``.
Reward 1 on success (then the episode terminates), else 0; truncates after ``max_steps``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from geopeg import geometry as g
from geopeg.envs import task
from geopeg.envs.config import EnvConfig
from geopeg.errors import GeopegError
from geopeg.objects import ObjectSpec, make_shape
from geopeg.sim.scene import ARMS, Scene, world_ik

_BISECT = 10  # halvings when clipping an unreachable target (precision ~1e-3 of the move)


class PegInHoleEnv(gym.Env):
    """Dual-UR5e geometric peg-in-hole (PyBullet). ``PegInHoleEnv(EnvConfig(...))`` or kwargs."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self, config: EnvConfig | dict | None = None, render_mode: str | None = None, **kwargs
    ) -> None:
        if isinstance(config, dict):
            config = EnvConfig.from_dict({**config, **kwargs})
        elif config is None:
            config = EnvConfig.from_dict(kwargs)
        elif kwargs:
            raise GeopegError("pass either config=EnvConfig(...) or keyword fields, not both")
        self.config = cfg = config
        self.render_mode = render_mode
        self.spec_obj = ObjectSpec(clearance=cfg.clearance)
        self.shapes = [make_shape(n, cfg.turned45) for n in cfg.shape_names()]
        self.scene = Scene(self.spec_obj, cfg.physics, cfg.views, cfg.image_size, cfg.renderer)
        s = cfg.image_size
        obs = {v: spaces.Box(0, 255, (s, s, 3), np.uint8) for v in cfg.views}
        obs["proprio"] = spaces.Box(-3.0, 3.0, (18,), np.float32)  # |xyz| < reach, |6-D| <= 1
        obs["joints"] = spaces.Box(-2 * np.pi, 2 * np.pi, (12,), np.float32)
        obs["gripper"] = spaces.Box(0.0, 0.085, (2,), np.float32)
        self.observation_space = spaces.Dict(obs)
        reach = 1.5 if cfg.action_mode == "absolute" else 0.5
        bound = np.tile(np.array([reach] * 3 + [1.0] * 6, np.float32), 2)
        self.action_space = spaces.Box(-bound, bound, dtype=np.float32)
        self.episode: task.Episode | None = None
        self._steps = 0
        self._last_obs: dict[str, np.ndarray] | None = None

    def preload(self) -> None:
        """Load the bodies of every shape in the object set now (collection and evaluation
        workers call this once at start; otherwise each loads at its first reset)."""
        self.scene.preload(self.shapes)

    # ------------------------------------------------------------------ observation / info
    def _proprio(self) -> np.ndarray:
        return task.targets_vec18({arm: self.scene.ee_pose(arm) for arm in ARMS})

    def _obs(self) -> dict[str, np.ndarray]:
        obs = self.scene.render()
        obs["proprio"] = self._proprio().astype(np.float32)
        obs["joints"] = np.concatenate([self.scene.q[a] for a in ARMS]).astype(np.float32)
        obs["gripper"] = np.array([self.scene.width[a] for a in ARMS], np.float32)
        self._last_obs = obs
        return obs

    def _info(self, ik_clipped: bool) -> dict[str, Any]:
        ep = self.episode
        blocks = self.scene.block_poses()
        res = task.evaluate(ep, self.spec_obj, blocks["peg"], blocks["hole"], self.config.physics)
        return {
            "shape": ep.shape.name,
            "symmetry_order": ep.shape.symmetry_order,
            "peg_arm": ep.peg_arm,
            "grasp": {arm: dict(ep.grasp[arm]) for arm in ARMS},
            "insert_ee": self._insert_ee.copy(),
            "ik_clipped": bool(ik_clipped),
            **res,
        }

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        self.episode = ep = task.sample_episode(self.np_random, self.config, self.shapes)
        ep = self._apply_options(ep, options or {})
        self.scene.reset(ep.shape, ep.peg_arm, {arm: ep.t_ee_obj(arm) for arm in ARMS})
        self._insert_ee = self.expert_targets(0.0)
        self._steps = 0
        return self._obs(), self._info(False)

    def _apply_options(self, ep: task.Episode, options: dict) -> task.Episode:
        """``options``: ``shape`` (a name in the object set) and/or ``peg_arm`` override the
        draw (the random stream is consumed the same way, so the grasps do not change)."""
        unknown = sorted(set(options) - {"shape", "peg_arm"})
        if unknown:
            raise GeopegError(f"unknown reset option(s) {unknown}; valid: shape, peg_arm")
        if "shape" in options:
            by_name = {s.name: s for s in self.shapes}
            if options["shape"] not in by_name:
                raise GeopegError(
                    f"reset shape {options['shape']!r} is not in the object set {list(by_name)}"
                )
            ep.shape = by_name[options["shape"]]
            for gr in ep.grasp.values():  # keep the turn distinct for this shape's symmetry
                gr["zr"] = gr["zr"] % (4 // ep.shape.symmetry_order)
        if "peg_arm" in options:
            if options["peg_arm"] not in ARMS:
                raise GeopegError(f"reset peg_arm {options['peg_arm']!r}; use 'left' or 'right'")
            ep.peg_arm = options["peg_arm"]
        self.episode = ep
        return ep

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self.episode is None:
            raise GeopegError("step() before reset(); call env.reset(seed=...) first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (18,):
            raise GeopegError(f"action has shape {a.shape}; expected (18,) [left vec9, right vec9]")
        if not np.all(np.isfinite(a)):
            raise GeopegError("action contains NaN or inf; give finite (18,) ee targets")
        if self.config.action_mode == "delta":
            a = g.absolute_from_delta(self._proprio(), a)
        clipped = False
        q_target = {}
        for arm, vec in zip(ARMS, g.split_arms(a), strict=True):
            if g.rot6d_is_degenerate(vec[3:9]):
                raise GeopegError(
                    f"{arm} arm action has a degenerate 6-D rotation {vec[3:9]}; its two "
                    "3-vectors must be non-zero and not parallel"
                )
            q_target[arm], c = self._ik(arm, g.vec9_to_transform(vec))
            clipped |= c
        self.scene.step(q_target)
        self._steps += 1
        obs = self._obs()
        info = self._info(clipped)
        terminated = bool(info["is_success"])
        truncated = self._steps >= self.config.max_steps and not terminated
        return obs, float(terminated), terminated, truncated, info

    def _ik(self, arm: str, target: np.ndarray) -> tuple[np.ndarray, bool]:
        """Joints for an ee target; an unreachable target is clipped to the farthest reachable
        point of the straight move towards it (bisection), and flagged."""
        q_now = self.scene.q[arm]
        q = world_ik(arm, target, q_now)
        if q is not None:
            return q, False
        start = self.scene.ee_pose(arm)
        lo, q_lo = 0.0, q_now.copy()
        hi = 1.0
        for _ in range(_BISECT):
            mid = (lo + hi) / 2
            q_mid = world_ik(arm, g.interpolate_transform(start, target, mid), q_now)
            if q_mid is None:
                hi = mid
            else:
                lo, q_lo = mid, q_mid
        return q_lo, True

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._last_obs is None or "top" not in self._last_obs:
            return self.scene.render().get("top")
        return self._last_obs["top"]

    def close(self) -> None:
        if getattr(self, "scene", None) is not None:
            self.scene.close()
            self.scene = None

    # ------------------------------------------------------------------ privileged API
    def expert_targets(self, separation: float) -> np.ndarray:
        """``(18,)`` world ee targets ``[left vec9, right vec9]`` that make the objects coaxial
        with each feature face ``separation`` m from the meeting point (0 = inserted), using
        the symmetric insert that needs the smallest wrist turn. For the scripted expert."""
        if self.episode is None:
            raise GeopegError("expert_targets() before reset(); call env.reset() first")
        return task.targets_vec18(task.insert_targets(self.episode, self.spec_obj, separation))

    def block_poses(self) -> dict[str, np.ndarray]:
        """World poses ``(4, 4)`` of the ``peg`` and ``hole`` blocks as simulated (privileged)."""
        return self.scene.block_poses()
