"""The paper's scripted expert: show -> align -> insert.

The episode starts in the env's "show" configuration. Both arms move at once to the "align"
targets (``expert_targets(align_separation)``: objects coaxial, each feature face
``align_separation`` m from the meeting point), with the meeting point jittered by up to
``jitter`` m per axis. Then a straight Cartesian move brings them to "insert"
(``expert_targets(0.0)``), and the expert holds there until the env reports success.

The same jitter translation is added to both arms, so the objects stay coaxial at align and
all along the straight move (the offset cancels in their relative pose). Step counts follow
from speed limits per policy step, because the env tracks one target per step (0.1 s).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np

from geopeg import geometry as geo
from geopeg.envs.episode import run_episode
from geopeg.errors import GeopegError
from geopeg.validate import NON_NEGATIVE, NON_NEGATIVE_INT, POSITIVE, Limits, check_fields


@dataclasses.dataclass(frozen=True)
class ExpertConfig:
    """Speeds and phases of the scripted expert."""

    align_separation: float = 0.15
    """Distance (m) of each feature face from the meeting point at "align"."""
    jitter: float = 0.01
    """Uniform jitter (m, per axis) of the meeting point at "align"; 0 disables it."""
    move_speed: float = 0.04
    """Largest end-effector translation per policy step (m) on the way to "align"."""
    turn_speed: float = 0.2
    """Largest end-effector rotation per policy step (rad) on the way to "align"."""
    insert_speed: float = 0.02
    """Largest end-effector translation per policy step (m) on the straight insert."""
    min_align_steps: int = 6
    """At least this many steps from "show" to "align" (a smooth, filmable approach)."""
    min_insert_steps: int = 6
    """At least this many steps from "align" to "insert"."""
    settle_steps: int = 2
    """Steps holding "align" before the straight move (lets the arms catch up)."""

    LIMITS: ClassVar[Limits] = {
        "align_separation": NON_NEGATIVE, "jitter": NON_NEGATIVE, "move_speed": POSITIVE,
        "turn_speed": POSITIVE, "insert_speed": POSITIVE, "min_align_steps": NON_NEGATIVE_INT,
        "min_insert_steps": NON_NEGATIVE_INT, "settle_steps": NON_NEGATIVE_INT,
    }  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self, prefix="--expert.")  # as geopeg collect spells its flags


def _arm_steps(t0: np.ndarray, t1: np.ndarray, speed: float, turn: float) -> int:
    """Steps for one arm to go from ``t0`` to ``t1`` (4, 4) within the speed limits."""
    trans, rot = geo.pose_error(t0, t1)
    return math.ceil(max(trans / speed, rot / turn, 1e-9))


def _segment(a18: np.ndarray, b18: np.ndarray, n: int) -> np.ndarray:
    """``n`` targets (n, 18) from ``a18`` (excluded) to ``b18`` (included), per arm along
    a straight line with geodesic rotation (geometry.interpolate_transform)."""
    out = np.empty((n, 18))
    arms = [
        (geo.vec9_to_transform(a), geo.vec9_to_transform(b))
        for a, b in zip(geo.split_arms(a18), geo.split_arms(b18), strict=True)
    ]
    for k in range(n):
        s = (k + 1) / n
        out[k] = np.concatenate(
            [geo.transform_to_vec9(geo.interpolate_transform(t0, t1, s)) for t0, t1 in arms]
        )
    return out


def jitter_targets(targets18: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Both arms' positions in ``targets18`` (18,) shifted by the same ``offset`` (3,)."""
    out = np.array(targets18, dtype=np.float64)
    out[0:3] += offset
    out[9:12] += offset
    return out


def plan_waypoints(
    start18: np.ndarray, align18: np.ndarray, insert18: np.ndarray, cfg: ExpertConfig
) -> tuple[np.ndarray, int]:
    """The expert's targets (T, 18) from ``start18`` and the index where the insert begins.

    Phase 1 goes from the show pose to align (rotations included), phase 2 holds align for
    ``settle_steps``, phase 3 is the straight Cartesian insert. The last row is the insert
    target, which the expert then holds.
    """
    start = [geo.vec9_to_transform(v) for v in geo.split_arms(start18)]
    align = [geo.vec9_to_transform(v) for v in geo.split_arms(align18)]
    insert = [geo.vec9_to_transform(v) for v in geo.split_arms(insert18)]
    n_align = max(
        cfg.min_align_steps,
        *(
            _arm_steps(s, a, cfg.move_speed, cfg.turn_speed)
            for s, a in zip(start, align, strict=True)
        ),
    )
    n_insert = max(
        cfg.min_insert_steps,
        *(
            _arm_steps(a, i, cfg.insert_speed, cfg.turn_speed)
            for a, i in zip(align, insert, strict=True)
        ),
    )
    hold = np.repeat(np.asarray(align18, dtype=np.float64)[None], cfg.settle_steps, axis=0)
    phases = [_segment(start18, align18, n_align), hold, _segment(align18, insert18, n_insert)]
    return np.concatenate(phases), n_align + cfg.settle_steps


class ScriptedExpert:
    """Privileged scripted expert. ``reset(env, rng)`` after ``env.reset``, then ``act``.

    ``env.unwrapped.expert_targets(separation) -> (18,)`` gives the align/insert targets
    (including the ZR turn the grasp needs); the plan starts from the first observed
    ``proprio`` (the show pose).
    """

    def __init__(self, config: ExpertConfig | None = None) -> None:
        self.config = config or ExpertConfig()
        self._align: np.ndarray | None = None
        self._insert: np.ndarray | None = None
        self.plan: np.ndarray | None = None
        self.insert_start = 0
        self._t = 0

    def reset(self, env: Any, rng: np.random.Generator) -> None:
        """Read the privileged targets of the episode ``env`` was just reset to."""
        base = getattr(env, "unwrapped", env)
        if not hasattr(base, "expert_targets"):
            raise GeopegError(
                f"{type(base).__name__} has no expert_targets(separation); "
                "the scripted expert needs geopeg's PegInHoleEnv"
            )
        offset = rng.uniform(-self.config.jitter, self.config.jitter, size=3)
        align = np.asarray(base.expert_targets(self.config.align_separation), dtype=np.float64)
        self._align = jitter_targets(align, offset)
        self._insert = np.asarray(base.expert_targets(0.0), dtype=np.float64)
        self.plan, self._t = None, 0

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The next absolute target (18,) float32; holds "insert" once the plan is done."""
        if self._align is None or self._insert is None:
            raise GeopegError("ScriptedExpert.act called before reset(env, rng)")
        if self.plan is None:
            self.plan, self.insert_start = plan_waypoints(
                np.asarray(obs["proprio"], dtype=np.float64), self._align, self._insert, self.config
            )
        action = self.plan[min(self._t, len(self.plan) - 1)]
        self._t += 1
        return action.astype(np.float32)


def expert_episode(
    env: Any, expert: ScriptedExpert, seed: int, max_frames: int = 40
) -> tuple[list[dict[str, np.ndarray]], list[float], dict[str, Any]]:
    """One expert episode from ``env.reset(seed)``: ``(observations, rewards, last info)``.

    ``observations`` holds the reset observation and one per step (at most ``max_frames``).
    The expert's jitter draws from its own stream (seeded by ``seed``), never the env's, so an
    episode depends on its seed alone. The loop is ``geopeg.envs.run_episode``'s.
    """
    frames: list[dict[str, np.ndarray]] = []
    episode = run_episode(
        env, expert.act, seed, max_frames - 1, observe=frames.append,
        on_reset=lambda info: expert.reset(env, np.random.default_rng([int(seed), 7])),
    )  # fmt: skip
    return frames, episode.rewards, episode.info
