"""One episode of the env: the step loop that every rollout (expert demos, evaluation) runs.

A *policy* (:class:`Policy`) is anything with ``act(obs: dict[str, np.ndarray]) ->
np.ndarray (18,)`` (one env observation in, one absolute env action out) and ``reset()``
(forget the last episode): the trained policies (``geopeg.policies.PolicyModule``), the
adapters around external ones (``geopeg.evaluate.adapters``) and the test suite's stand-ins.
:func:`run_episode` takes the ``act`` itself, so that a driver with its own start (the
scripted expert reads privileged targets at reset) runs the same loop.

An episode stops at the first success (as robomimic's rollouts do), when the env terminates
or truncates, or after ``max_steps`` steps.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from geopeg.errors import GeopegError

Obs = dict[str, np.ndarray]


class Policy(Protocol):
    """What a rollout drives: ``act`` maps one observation to one (18,) action."""

    def act(self, obs: Obs) -> np.ndarray: ...

    def reset(self) -> None: ...


@dataclasses.dataclass
class Rollout:
    """What one episode left: the reset's info (what was drawn), the last observation and
    info (the reset's if no step ran) and each step's reward."""

    start: dict[str, Any]
    obs: Obs
    info: dict[str, Any]
    rewards: list[float]

    @property
    def steps(self) -> int:
        return len(self.rewards)


def run_episode(
    env: Any,
    act: Callable[[Obs], np.ndarray],
    seed: int,
    max_steps: int,
    *,
    on_reset: Callable[[dict[str, Any]], None] | None = None,
    observe: Callable[[Obs], None] | None = None,
) -> Rollout:
    """Reset ``env`` to ``seed``, then step it with ``act(obs)`` until it stops (module doc).

    ``on_reset(info)`` runs after the reset, before the first action (a policy's reset);
    ``observe(obs)`` sees the reset observation and every later one.
    """
    obs, info = env.reset(seed=int(seed))
    start = dict(info)
    if on_reset is not None:
        on_reset(info)
    if observe is not None:
        observe(obs)
    rewards: list[float] = []
    for _ in range(max_steps):
        action = np.asarray(act(obs), dtype=np.float32)
        if action.shape != (18,):
            raise GeopegError(f"policy returned an action of shape {action.shape}; expected (18,)")
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        if observe is not None:
            observe(obs)
        if info.get("is_success") or terminated or truncated:
            break
    return Rollout(start, obs, info, rewards)
