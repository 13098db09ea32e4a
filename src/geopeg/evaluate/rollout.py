"""Roll a policy out in the peg-in-hole environment, in-process or across Ray workers.

A *policy* is anything with ``act(obs: dict[str, np.ndarray]) -> np.ndarray (18,)`` and
``reset()`` (``geopeg.envs.Policy``, docs/DESIGN.md). ``evaluate_policy`` also accepts a
zero-argument factory that builds one, which is what each Ray worker calls, so a checkpoint
is loaded once per worker instead of being pickled through the object store.

A policy that needs privileged state (a scripted baseline, the test suite's expert replay)
may define ``bind_env(env)``: each worker calls it once with the env it built.

An episode is ``geopeg.envs.run_episode``'s loop: it stops at the first success (as
robomimic's rollouts do), when the env terminates or truncates, or after ``max_steps`` policy
steps.
"""

from __future__ import annotations

import contextlib
import random
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from geopeg.envs.episode import Policy, run_episode
from geopeg.errors import GeopegError
from geopeg.evaluate.results import EpisodeResult, episode_seed
from geopeg.provenance import plain
from geopeg.sim.layout import VIEWS

PolicyLike = Policy | Callable[[], Policy]


def _resolve_policy(policy: PolicyLike) -> Policy:
    if hasattr(policy, "act"):
        return policy  # type: ignore[return-value]
    if callable(policy):
        built = policy()
        if not hasattr(built, "act"):
            raise GeopegError("policy factory returned an object without act(obs); fix the factory")
        return built
    raise GeopegError(f"{type(policy).__name__} is not a policy (needs act(obs) and reset())")


def make_env(env_cfg: Any):
    """The peg-in-hole env for an ``EnvConfig`` (or its ``to_dict()``)."""
    from geopeg.envs.config import EnvConfig
    from geopeg.envs.peg_in_hole import PegInHoleEnv

    if isinstance(env_cfg, dict):
        env_cfg = EnvConfig.from_dict(env_cfg)
    return PegInHoleEnv(config=env_cfg)


def seed_everything(seed: int) -> None:
    """Seed every global RNG a stochastic policy may draw from, before each episode: Python's
    ``random``, NumPy's legacy global RNG and torch's (CPU and CUDA). torch is imported here
    if it is installed, so the seeding does not depend on whether something imported it first
    (a policy that imports torch lazily, inside ``act``, is seeded like any other)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 (legacy global RNG is what policies may use)
    torch = _torch()
    if torch is not None:
        torch.manual_seed(seed)  # CPU and every CUDA device


def _torch() -> Any:
    """torch if it is installed, else None (a NumPy-only install can still run rollouts)."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a core dependency
        return None
    return torch


def _no_grad():
    """torch.no_grad() when torch is in use (no autograd graph per step), else a no-op."""
    if "torch" in sys.modules:
        return sys.modules["torch"].no_grad()
    return contextlib.nullcontext()


def evaluate_episode(
    policy: Policy,
    env: Any,
    seed_run: int,
    index: int,
    max_steps: int = 60,
    frames: list[dict[str, np.ndarray]] | None = None,
) -> EpisodeResult:
    """One rollout (``geopeg.envs.run_episode``) of episode ``index`` of ``seed_run``, its
    result for the episode log; appends each observation's images to ``frames`` if given."""
    seed = episode_seed(seed_run, index)
    seed_everything(seed)

    def on_reset(info: dict[str, Any]) -> None:
        policy.reset()
        if hasattr(policy, "on_reset"):  # adapters (evaluate.adapters) build the task string
            policy.on_reset(info)

    def act(obs: dict[str, np.ndarray]) -> np.ndarray:
        with _no_grad():
            return policy.act(obs)

    observe = None if frames is None else (lambda obs: frames.append(_images(obs)))
    ep = run_episode(env, act, seed, max_steps, on_reset=on_reset, observe=observe)
    start, info = ep.start, ep.info  # start: what was drawn (shape, grasp, peg arm)
    depth = info.get("insertion_depth")
    return EpisodeResult(
        seed_run=int(seed_run),
        index=int(index),
        episode_seed=seed,
        shape=str(start["shape"]),
        symmetry_order=int(start["symmetry_order"]),
        peg_arm=str(start["peg_arm"]),
        grasp=plain(start["grasp"]),
        success=bool(info["is_success"]),
        trans_err=float(info["trans_err"]),
        rot_err=float(info["rot_err"]),
        steps=ep.steps,
        ik_clipped=bool(info.get("ik_clipped", False)),
        insertion_depth=None if depth is None else float(depth),
        align=start.get("align"),
        final_proprio=_final_proprio(ep.obs),
    )


def _final_proprio(obs: dict[str, np.ndarray]) -> list[float] | None:
    """The (18,) ee poses of the last observation as floats (JSON keeps them exactly)."""
    if "proprio" not in obs:
        return None
    return [float(x) for x in np.asarray(obs["proprio"]).reshape(-1)]


def _images(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: np.array(v) for k, v in obs.items() if k in VIEWS}


class EpisodeRunner:
    """An env + policy pair that runs episodes by (seed run, index); one per worker."""

    def __init__(
        self,
        policy: PolicyLike,
        env_cfg: Any,
        max_steps: int = 60,
        video_dir: str | None = None,
        video_format: str = "mp4",
        threads: int | None = None,
    ) -> None:
        torch = _torch()  # explicitly: the policy below may import torch only later
        if threads is not None and torch is not None:
            torch.set_num_threads(threads)
        self.policy = _resolve_policy(policy)
        self.env = make_env(env_cfg)
        if hasattr(self.env, "preload"):  # shape loads at start-up, not inside the episodes
            self.env.preload()
        if hasattr(self.policy, "bind_env"):
            self.policy.bind_env(self.env)
        self.max_steps = max_steps
        self.video_dir = video_dir
        self.video_format = video_format

    def run(self, seed_run: int, index: int, video: bool = False) -> EpisodeResult:
        frames: list[dict[str, np.ndarray]] | None = [] if video else None
        result = evaluate_episode(self.policy, self.env, seed_run, index, self.max_steps, frames)
        if video and self.video_dir is not None:
            from geopeg.evaluate.video import write_video

            name = f"seed{seed_run}_ep{index:03d}_{'success' if result.success else 'failure'}"
            path = Path(self.video_dir) / f"{name}.{self.video_format}"
            result.video = str(write_video(frames or [], path, result))
        return result

    def close(self) -> None:
        self.env.close()


VideoMode = int | Literal["all", "failures", "none"]


def live_videos(videos: VideoMode, total: int) -> int:
    """How many episodes (the first, in seed-run order) record their video while they run:
    K for an int K, every one for ``"all"``; none for ``"failures"`` (those are replayed
    afterwards, ``geopeg.evaluate.replay``) and ``"none"``."""
    if isinstance(videos, int) and not isinstance(videos, bool):
        if videos < 0:
            raise GeopegError(f"--videos {videos} is negative; use all, failures, none or K >= 0")
        return videos
    if videos not in ("all", "failures", "none"):
        raise GeopegError(f"--videos {videos!r}: use all, failures, none or a count K >= 0")
    return total if videos == "all" else 0


def evaluate_policy(
    policy: PolicyLike,
    env_cfg: Any,
    seeds: Sequence[int] = (0, 100, 200),
    episodes: int = 40,
    max_steps: int = 60,
    workers: int = 1,
    ray_address: str | None = None,
    skip: set[tuple[int, int]] | None = None,
    videos: VideoMode = 0,
    video_dir: str | Path | None = None,
    video_format: str = "mp4",
    on_result: Callable[[EpisodeResult], None] | None = None,
    replay: Callable[[list[EpisodeResult]], Sequence[tuple[int, int]]] | None = None,
    on_replay: Callable[[EpisodeResult], None] | None = None,
) -> list[EpisodeResult]:
    """Roll out ``episodes`` episodes for every seed run; results sorted by (seed run, index).

    ``skip``: (seed run, index) keys already done (resume); they are not run or returned.
    ``videos``: which episodes record a video while they run (:func:`live_videos`), to
    ``video_dir``. ``workers > 1`` or ``ray_address`` runs episodes on Ray actors (one env +
    policy each). ``replay``: called with the new results once they are all in, names
    (seed run, index) keys to run again with video on, on the same workers
    (``geopeg.evaluate.replay``: failure videos after the fact); each replayed result goes
    to ``on_replay``, not into the returned list.
    """
    if episodes < 1 or workers < 1:
        raise GeopegError(f"episodes={episodes}, workers={workers}; both must be >= 1")
    order = [(s, i) for s in seeds for i in range(episodes)]
    live = live_videos(videos, len(order))
    if (live or replay) and video_dir is None:
        raise GeopegError("videos requested without a video_dir; pass video_dir")
    todo = [(s, i, k < live) for k, (s, i) in enumerate(order) if (s, i) not in (skip or set())]
    for s, i, _ in todo:
        episode_seed(s, i)  # validate before starting anything
    vdir = None if video_dir is None else str(video_dir)
    with RolloutPool(policy, env_cfg, max_steps, workers, ray_address, vdir, video_format) as pool:
        out = pool.run(todo, on_result)
        again = list(replay(sorted(out, key=lambda r: r.key))) if replay else []
        pool.run([(s, i, True) for s, i in again], on_replay)
    return sorted(out, key=lambda r: r.key)


class RolloutPool:
    """Where episodes run: one in-process :class:`EpisodeRunner`, or Ray actors (one env +
    policy each, one torch thread). Started by the first batch that has episodes and kept
    for the later ones, so a replay after the evaluation runs on the same workers: no second
    Ray start or policy load, and the torch thread count of the episodes it replays."""

    def __init__(
        self, policy: PolicyLike, env_cfg: Any, max_steps: int, workers: int,
        ray_address: str | None, video_dir: str | None, video_format: str,
    ) -> None:  # fmt: skip
        self.args = (policy, env_cfg, max_steps, video_dir, video_format)
        self.workers, self.ray_address = workers, ray_address
        self.local: EpisodeRunner | None = None
        self.actors: Any = None  # a geopeg.parallel.ActorPool once started
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> RolloutPool:
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            if self.local is not None:
                self.local.close()
        finally:
            self._stack.__exit__(*exc)  # the actors closed, then Ray shut down

    def run(
        self, todo: Sequence[tuple[int, int, bool]],
        on_result: Callable[[EpisodeResult], None] | None = None,
    ) -> list[EpisodeResult]:  # fmt: skip
        """Run (seed run, index, video) episodes; results in the order they finish."""
        out: list[EpisodeResult] = []

        def done(_: Any, result: EpisodeResult) -> None:
            out.append(result)
            if on_result:
                on_result(result)

        if not todo:
            return out
        if self.workers == 1 and self.ray_address is None:
            if self.local is None:
                self.local = EpisodeRunner(*self.args)
            for s, i, v in todo:
                done(None, self.local.run(s, i, v))
            return out
        # One episode in flight per actor, refilled as they finish: episodes differ in
        # length, and a queued episode is bound to its actor, so queueing more unbalances the
        # tail (an episode's seconds dwarf the round trip through the driver).
        self._start_actors(max(1, min(self.workers, len(todo))))
        self.actors.run(todo, lambda actor, job: actor.run.remote(*job), done)
        return out

    def _start_actors(self, n: int) -> None:
        """The Ray actors, ``n`` of them, the first time episodes run on Ray."""
        if self.actors is not None:
            return
        from geopeg.parallel import ActorPool, ray_pool

        ray = self._stack.enter_context(
            ray_pool(self.workers, self.ray_address, log_to_driver=False)
        )
        policy, env_cfg, max_steps, video_dir, video_format = self.args
        if hasattr(env_cfg, "to_dict"):
            env_cfg = env_cfg.to_dict()  # plain data travels to workers without class pickling
        args = [(policy, env_cfg, max_steps, video_dir, video_format, 1)] * n
        self.actors = self._stack.enter_context(ActorPool(ray, EpisodeRunner, args))
