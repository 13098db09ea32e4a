"""Failure videos after the fact: an episode replayed from its reset seed with the same policy.

A rollout is a function of its reset seed and the policy. ``evaluate_episode`` seeds the env
and every global RNG (``seed_everything``) with the episode's seed and resets the policy, which
clears its history and its action queue; Diffusion Policy's sampling noise then restarts
from its own generator, seeded the same for every episode. The env's reset leaves nothing
of the episodes before it: the blocks of other shapes are parked out of collision, the
grasp constraints are made anew. So an episode run again, in another worker or after other
episodes, takes the same steps to the same final state (``tests/test_evaluate_replay.py``).

``geopeg eval --videos failures`` (the default) therefore records nothing while it
evaluates. Once every episode is in, it runs again, on the same workers and with the frames
kept, the failures (the first ``video_cap`` by seed run and episode) and the first
``video_successes`` successes, writes their videos, and checks each replay against the log:
the same outcome (success, steps) and the same final state (final translation and rotation
errors, insertion depth, both ee poses, to ``TOLERANCE``). A replay that differs keeps its
video, marked with what differed (``EpisodeResult.video_replay``), and the evaluation says
so on stderr; the report's caption says so too.

Cost: one more rollout per video, plus its encoding; ``benchmarks/videos.py`` measures it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

from geopeg.evaluate.results import EpisodeResult

TOLERANCE = 1e-9  # m, rad: a replay is bitwise the same rollout; this only absorbs printing
SAME = "same"


def has_video(result: EpisodeResult) -> bool:
    return bool(result.video) and Path(str(result.video)).is_file()


def pick_replays(
    results: Iterable[EpisodeResult], cap: int, successes: int
) -> list[tuple[int, int]]:
    """(seed run, index) of the episodes to replay for videos: the first ``cap`` failures
    and the first ``successes`` successes by key, less those that already have a video."""
    ordered = sorted(results, key=lambda r: r.key)
    failed = [r for r in ordered if not r.success][: max(cap, 0)]
    won = [r for r in ordered if r.success][: max(successes, 0)]
    return sorted(r.key for r in failed + won if not has_video(r))


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return math.isclose(a, b, rel_tol=0.0, abs_tol=TOLERANCE)


def compare(logged: EpisodeResult, replayed: EpisodeResult) -> str:
    """``SAME`` when the replay reproduces the logged episode, else what differed."""
    diffs = [
        f"{name} {getattr(logged, name)} -> {getattr(replayed, name)}"
        for name in ("episode_seed", "shape", "peg_arm", "success", "steps")
        if getattr(logged, name) != getattr(replayed, name)
    ]
    if logged.grasp != replayed.grasp:
        diffs.append("grasp")
    for name, scale, unit in (("trans_err", 1000, "mm"), ("rot_err", 180 / math.pi, "deg"),
                              ("insertion_depth", 1000, "mm")):  # fmt: skip
        a, b = getattr(logged, name), getattr(replayed, name)
        if not _close(a, b):
            shown = [None if v is None else round(v * scale, 3) for v in (a, b)]
            diffs.append(f"{name} {shown[0]} -> {shown[1]} {unit}")
    old, new = logged.final_proprio, replayed.final_proprio
    if old is not None and new is not None:  # logs from before it was kept have none
        worst = max((abs(x - y) for x, y in zip(old, new, strict=True)), default=0.0)
        if len(old) != len(new) or worst > TOLERANCE:
            diffs.append(f"final ee poses (up to {worst:.2e})")
    return SAME if not diffs else "differs: " + "; ".join(diffs)


def attach(
    results: Sequence[EpisodeResult], replayed: Sequence[EpisodeResult]
) -> tuple[list[EpisodeResult], list[EpisodeResult]]:
    """The logged results with each replay's video attached (the logged numbers stay), and
    the replays that did not reproduce their episode."""
    by_key = {r.key: r for r in replayed}
    merged, differing = [], []
    for r in sorted(results, key=lambda r: r.key):
        again = by_key.get(r.key)
        if again is not None:
            verdict = compare(r, again)
            r = EpisodeResult.from_dict({**r.to_dict(), "video": again.video,
                                         "video_replay": verdict})  # fmt: skip
            if verdict != SAME:
                differing.append(r)
        merged.append(r)
    return merged, differing
