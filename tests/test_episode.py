"""One episode loop (geopeg.envs.run_episode) and one meaning of "policy": the loop stops
where both of its callers (expert demos, evaluation) stopped, and calls its hooks in order."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from geopeg.envs import Policy, run_episode
from geopeg.errors import GeopegError


class _CountingEnv:
    """Observation = the step count; success at step ``win``; truncates at ``limit``."""

    def __init__(self, win: int | None = None, limit: int = 100, success_ends: bool = True):
        self.win, self.limit, self.success_ends, self.log = win, limit, success_ends, []

    def reset(self, seed: int):
        self.t = 0
        self.log.append(("reset", seed))
        return {"t": np.array(0)}, {"shape": "cube", "is_success": False}

    def step(self, action):
        assert action.dtype == np.float32 and action.shape == (18,)
        self.t += 1
        won = self.t == self.win
        info = {"shape": "cube", "is_success": won, "t": self.t}
        return (
            {"t": np.array(self.t)},
            float(won),
            won and self.success_ends,
            self.t >= self.limit,
            info,
        )


def test_stops_at_success_even_when_the_env_does_not_terminate():
    env = _CountingEnv(win=3, success_ends=False)
    ep = run_episode(env, lambda obs: np.zeros(18), seed=5, max_steps=10)
    assert ep.steps == 3 and ep.info["is_success"] and ep.rewards == [0.0, 0.0, 1.0]


@pytest.mark.parametrize(
    ("win", "limit", "max_steps", "steps"), [(None, 4, 10, 4), (None, 99, 6, 6)]
)
def test_stops_at_truncation_or_the_step_limit(win, limit, max_steps, steps):
    ep = run_episode(_CountingEnv(win, limit), lambda obs: np.zeros(18), 0, max_steps)
    assert ep.steps == steps and int(ep.obs["t"]) == steps and not ep.info["is_success"]


def test_hooks_run_in_order_and_observe_sees_every_observation():
    env, seen = _CountingEnv(win=2), []
    ep = run_episode(
        env,
        lambda obs: seen.append(("act", int(obs["t"]))) or np.zeros(18),
        seed=7,
        max_steps=5,
        on_reset=lambda info: seen.append(("reset", info["shape"])),
        observe=lambda obs: seen.append(("obs", int(obs["t"]))),
    )
    assert env.log == [("reset", 7)] and ep.start["is_success"] is False
    assert seen == [("reset", "cube"), ("obs", 0), ("act", 0), ("obs", 1), ("act", 1), ("obs", 2)]


def test_a_wrong_action_shape_is_one_line():
    with pytest.raises(GeopegError, match=r"action of shape \(17,\); expected \(18,\)"):
        run_episode(_CountingEnv(), lambda obs: np.zeros(17), 0, 3)


def test_one_policy_contract_and_the_module_base_under_its_own_name():
    import geopeg.policies as policies

    assert set(Policy.__dict__) >= {"act", "reset"}  # the contract, defined in envs
    assert callable(policies.PolicyModule.act) and callable(policies.PolicyModule.reset)
    assert all(issubclass(cls, policies.PolicyModule) for cls in policies.POLICIES.values())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        from geopeg.policies import Policy as old  # the base's old name, for existing code
    assert old is policies.PolicyModule
    assert any(issubclass(w.category, DeprecationWarning) for w in caught)
