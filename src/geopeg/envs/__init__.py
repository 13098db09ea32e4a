"""geopeg.envs: the peg-in-hole env (``peg_in_hole``, ``config``, ``task``) and the episode
loop every rollout runs (``episode``: ``Policy``, ``run_episode``)."""

from geopeg.envs.episode import Policy, Rollout, run_episode

__all__ = ["Rollout", "Policy", "run_episode"]
