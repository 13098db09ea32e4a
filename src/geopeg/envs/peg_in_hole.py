"""``PegInHoleEnv``: the Gymnasium environment ``geopeg/PegInHole-v2``.

Observation (dict): one uint8 ``(H, W, 3)`` image per configured view, ``proprio`` float32
``(18,)`` (both ee poses, world, ``[left vec9, right vec9]``), ``joints`` float32 ``(12,)``,
``gripper`` float32 ``(2,)`` (jaw widths, m).
Action: float32 ``(18,)`` ee targets ``[left vec9, right vec9]``; absolute (world) or, with
``action_mode="delta"``, per ``geometry.absolute_from_delta(proprio, action)``.
Reward 1 on success (then the episode terminates), else 0; truncates after ``max_steps``.

Actions outside ``action_space`` are clipped into it and flagged (``info["action_clipped"]``):
positions are clipped to the box, and a 6-D rotation 3-vector with a component beyond +-1 is
first scaled to unit length, which leaves the rotation it encodes unchanged (Gram-Schmidt
ignores a positive scale). Wrong shapes, NaN/inf and degenerate rotations raise instead.
A target that is in the space but out of the arm's reach is clipped by IK
(``info["ik_clipped"]``). After ``close()``, every call raises a one-line ``GeopegError``.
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
from geopeg.sim.layout import ARMS, world_ik
from geopeg.sim.scene import Scene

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

    def _require_open(self, call: str) -> None:
        if getattr(self, "scene", None) is None:
            raise GeopegError(
                f"{call} on a closed env; close() released its simulator, so make a new env "
                "(gymnasium.make('geopeg/PegInHole-v2', ...))"
            )

    def preload(self) -> None:
        """Load the bodies of every shape in the object set now (collection and evaluation
        workers call this once at start; otherwise each loads at its first reset)."""
        self._require_open("preload()")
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

    def _info(self, ik_clipped: bool, action_clipped: bool = False) -> dict[str, Any]:
        ep = self.episode
        blocks = self.scene.block_poses()
        res = task.evaluate(ep, self.spec_obj, blocks["peg"], blocks["hole"], self.config.physics)
        return {
            "shape": ep.shape.name,
            "symmetry_order": ep.shape.symmetry_order,
            "peg_arm": ep.peg_arm,
            "grasp": {arm: dict(ep.grasp[arm]) for arm in ARMS},
            "align": self.config.align,
            "relative_turn": task.relative_turn(ep),
            "arm_turns": task.arm_turns(ep, self.config.align),
            "insert_ee": self._insert_ee.copy(),
            "ik_clipped": bool(ik_clipped),
            "action_clipped": bool(action_clipped),
            **res,
        }

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        self._require_open("reset()")
        if options is not None and not isinstance(options, dict):
            raise GeopegError(
                f"reset options must be a dict such as {{'shape': 'key', 'peg_arm': 'left'}} "
                f"or None; got {type(options).__name__} {options!r}"
            )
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
        self._require_open("step()")
        if self.episode is None:
            raise GeopegError("step() before reset(); call env.reset(seed=...) first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (18,):
            raise GeopegError(f"action has shape {a.shape}; expected (18,) [left vec9, right vec9]")
        if not np.all(np.isfinite(a)):
            raise GeopegError("action contains NaN or inf; give finite (18,) ee targets")
        a, action_clipped = self._into_space(a)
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
        info = self._info(clipped, action_clipped)
        terminated = bool(info["is_success"])
        truncated = self._steps >= self.config.max_steps and not terminated
        return obs, float(terminated), terminated, truncated, info

    def _into_space(self, a: np.ndarray) -> tuple[np.ndarray, bool]:
        """``a (18,)`` moved into ``action_space``, and whether it was outside (see the module
        docstring: rotation 3-vectors are rescaled, never clipped component-wise, because
        clipping one component would turn the commanded orientation)."""
        low = self.action_space.low.astype(np.float64)
        high = self.action_space.high.astype(np.float64)
        if np.all(a >= low) and np.all(a <= high):
            return a, False
        out = a.copy()
        for start in (3, 6, 12, 15):  # the four rotation 3-vectors
            v = out[start : start + 3]
            if np.max(np.abs(v)) > 1.0:
                v /= np.linalg.norm(v)  # in place: v is a view of out
        return np.clip(out, low, high), True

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
        self._require_open("render()")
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
        with each feature face ``separation`` m from the meeting point (0 = inserted), by the
        config's ``align`` rule (``task.insert_targets``). For the scripted expert."""
        self._require_open("expert_targets()")
        if self.episode is None:
            raise GeopegError("expert_targets() before reset(); call env.reset() first")
        return task.targets_vec18(
            task.insert_targets(self.episode, self.spec_obj, separation, self.config.align)
        )

    def block_poses(self) -> dict[str, np.ndarray]:
        """World poses ``(4, 4)`` of the ``peg`` and ``hole`` blocks as simulated (privileged)."""
        self._require_open("block_poses()")
        return self.scene.block_poses()
