"""What a geopeg dataset file holds: robomimic's HDF5 layout (DESIGN.md), names and constants.

Layout::

    /                       attrs geopeg_version, git_commit, created_utc, num_failures,
                            failed_seeds, collect_settings (JSON: seed, max_frames, expert, ...)
    /data                   attrs total (samples, robomimic's meaning), num_demos, env_args (JSON)
    /data/demo_<i>          attrs num_samples, seed, shape, symmetry_order, peg_arm, grasp (JSON)
        actions (N, 18) float32     ee poses (proprio) of frame min(t + 2, N - 1), absolute
        rewards (N,) float32, dones (N,) int64
        obs/<key>, next_obs/<key>   env observation keys; images uint8 (N, H, W, 3)
    /mask/train, /mask/valid        demo names as bytes (S16)

A demo has N recorded frames: the reset observation and one per env step, ending with the
frame where the env reported success. ``next_obs[t]`` is frame ``min(t + 1, N - 1)``;
``rewards[t]`` is the env reward of the step leaving frame t (the last repeats the final one).

The rest of the package: :mod:`~geopeg.data.locking` opens files (HDF5's file lock),
:mod:`~geopeg.data.reader` reads them, :mod:`~geopeg.data.repair` makes an interrupted file
consistent, :mod:`~geopeg.data.writer` appends demos crash-safely.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from geopeg import geometry as geo
from geopeg.envs.config import ENV_ID, ENV_VERSION

ENV_NAME = ENV_ID  # robomimic's env_args["env_name"]
ACTION_AHEAD = 2
MASK_DTYPE = "S16"
DEMO_RE = re.compile(r"^demo_(\d+)$")
SETTINGS_ATTR = "collect_settings"  # root attr: the collection settings every demo shares

__all__ = [
    "ACTION_AHEAD",
    "DEMO_RE",
    "ENV_NAME",
    "ENV_VERSION",
    "MASK_DTYPE",
    "SETTINGS_ATTR",
    "Demo",
    "actions_from_proprio",
    "delta_actions",
    "demo_index",
    "is_valid_index",
    "make_env_args",
]


def actions_from_proprio(proprio: np.ndarray, ahead: int = ACTION_AHEAD) -> np.ndarray:
    """Paper's actions (N, 18): row t = ``proprio[min(t + ahead, N - 1)]`` (absolute)."""
    proprio = np.asarray(proprio)
    idx = np.minimum(np.arange(len(proprio)) + ahead, len(proprio) - 1)
    return proprio[idx].astype(np.float32)


def delta_actions(proprio: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Delta form (N, 18) of absolute ``actions`` (N, 18) relative to ``proprio`` (N, 18),
    per :func:`geopeg.geometry.delta_from_absolute` (the env's ``action_mode="delta"``)."""
    return np.stack(
        [geo.delta_from_absolute(p, a) for p, a in zip(proprio, actions, strict=True)]
    ).astype(np.float32)


def is_valid_index(i: int, fraction: float) -> bool:
    """Whether demo index ``i`` goes to ``mask/valid``: an even spread, stable as demos are
    appended (about ``fraction`` of any prefix, the first at index ~ 0.5/fraction)."""
    return math.floor((i + 1) * fraction + 0.5) > math.floor(i * fraction + 0.5)


def make_env_args(
    env_kwargs: dict[str, Any], shapes: Sequence[str] | None = None
) -> dict[str, Any]:
    """robomimic's ``env_args`` for geopeg (``env_kwargs`` = ``EnvConfig.to_dict()``), with
    ``shapes``, the resolved list the episodes draw their shape from (``EnvConfig.shape_names``:
    what a seed means depends on it; see ``geopeg.envs.config.record_kwargs``)."""
    args = {
        "env_name": ENV_NAME,
        "env_version": ENV_VERSION,
        "type": "geopeg",
        "env_kwargs": env_kwargs,
    }
    if shapes is not None:
        args["shapes"] = list(shapes)
    return args


def demo_index(name: str) -> int:
    """``i`` of ``"demo_<i>"``; -1 for any other name."""
    m = DEMO_RE.match(name)
    return int(m.group(1)) if m else -1


@dataclasses.dataclass
class Demo:
    """One successful episode in memory: frames (N, ...) per observation key."""

    seed: int
    obs: dict[str, np.ndarray]
    rewards: np.ndarray
    attrs: dict[str, Any]

    @property
    def num_samples(self) -> int:
        return int(len(self.obs["proprio"]))

    @property
    def actions(self) -> np.ndarray:
        return actions_from_proprio(self.obs["proprio"])
