"""Per-episode results, their JSON-lines file, and the paper-style summary.

An evaluation is a set of *seed runs* (the paper uses seeds 0, 100, 200), each of
``episodes`` episodes. Episode ``i`` of seed run ``s`` resets the environment with
``episode_seed(s, i) = EVAL_SEED_BASE + 1000 * s + i``: deterministic, distinct for
every (s, i) with ``i < 1000``, and offset far above the seeds the data collector uses
for demonstrations (0, 1, 2, ...) so no evaluation episode replays a training demo.

The summary reports, like the paper's tables, the success rate of every seed run and
the mean and (population, ``ddof=0``) standard deviation across the seed runs, overall,
per shape and per symmetry order.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from geopeg.errors import GeopegError

EVAL_SEED_BASE = 10_000_000
MAX_EPISODES_PER_SEED = 1000

# The paper's row order for per-object tables (Table III).
SHAPE_ORDER = ("circle", "plus", "minus", "diamond", "hexagon", "u", "pentagon", "arrow", "key")


def episode_seed(seed_run: int, index: int) -> int:
    """Environment reset seed of episode ``index`` of seed run ``seed_run``."""
    if not 0 <= index < MAX_EPISODES_PER_SEED:
        raise GeopegError(
            f"episode index {index} out of range; use at most {MAX_EPISODES_PER_SEED} "
            "episodes per seed run"
        )
    if seed_run < 0:
        raise GeopegError(f"seed {seed_run} is negative; use seeds >= 0 (e.g. 0 100 200)")
    return EVAL_SEED_BASE + 1000 * int(seed_run) + int(index)


@dataclasses.dataclass
class EpisodeResult:
    """One rollout: what was drawn, what happened."""

    seed_run: int
    """The seed run this episode belongs to (e.g. 0, 100, 200)."""
    index: int
    """Episode number within its seed run (0-based)."""
    episode_seed: int
    """Seed passed to ``env.reset``."""
    shape: str
    symmetry_order: int
    peg_arm: str
    grasp: dict[str, dict[str, float]]
    """Grasp sample per arm: ``{"left": {"xt", "zt", "yr", "zr"}, "right": {...}}``."""
    success: bool
    trans_err: float
    """Final translation error (m) of the peg-in-hole transform."""
    rot_err: float
    """Final rotation error (rad)."""
    steps: int
    """Policy steps taken (<= max steps; stops at the first success)."""
    ik_clipped: bool = False
    insertion_depth: float | None = None
    video: str | None = dataclasses.field(default=None, compare=False)
    """Path of the episode's video, if one was made (where it was written is no part of the
    episode: two results of one episode compare equal with or without it)."""
    final_proprio: list[float] | None = None
    """Both ee poses after the last step (18,): with the errors, the final state a replay
    of the episode must reproduce (``geopeg.evaluate.replay``)."""
    video_replay: str | None = dataclasses.field(default=None, compare=False)
    """How ``video`` was made: None = recorded during the evaluation; ``"same"`` = replayed
    afterwards and its final state and outcome matched this log; else what differed."""
    align: str | None = None
    """The env's alignment rule (``EnvConfig.align``); None in logs made before env v2 (whose
    rule was ``relative``)."""

    @property
    def key(self) -> tuple[int, int]:
        return (self.seed_run, self.index)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeResult:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def append_jsonl(path: str | Path, result: EpisodeResult) -> None:
    """Append one result and flush, so an interrupted evaluation loses at most one line."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as f:
        f.write(json.dumps(result.to_dict(), sort_keys=True) + "\n")
        f.flush()


def write_jsonl(path: str | Path, results: Iterable[EpisodeResult]) -> None:
    """Replace the file with ``results`` (sorted by key) in one atomic rename, so a kill
    leaves the old file or the new one, never half of either."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    lines = [json.dumps(r.to_dict(), sort_keys=True) for r in sorted(results, key=lambda r: r.key)]
    tmp.write_text("".join(line + "\n" for line in lines))
    tmp.replace(path)


def read_jsonl(path: str | Path) -> list[EpisodeResult]:
    """Results in a JSON-lines file; a torn last line (killed mid-write) is ignored."""
    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_text().splitlines()
    out: list[EpisodeResult] = []
    for n, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            out.append(EpisodeResult.from_dict(json.loads(line)))
        except (json.JSONDecodeError, TypeError) as err:
            if n == len(lines) - 1:
                break  # torn final write: that episode is simply re-run
            raise GeopegError(
                f"{path}:{n + 1} is not an episode result ({err}); delete the file to start over"
            ) from err
    return out


def _rate(results: Sequence[EpisodeResult]) -> float:
    return float(np.mean([r.success for r in results])) if results else float("nan")


def _group_stats(results: Sequence[EpisodeResult], seeds: Sequence[int]) -> dict[str, Any]:
    """Success per seed run (runs without episodes in the group are left out) and mean ± std."""
    per_seed: dict[str, float] = {}
    counts: dict[str, int] = {}
    for s in seeds:
        rs = [r for r in results if r.seed_run == s]
        if rs:
            per_seed[str(s)] = _rate(rs)
            counts[str(s)] = len(rs)
    vals = np.array(list(per_seed.values()), dtype=float)
    return {
        "mean": float(vals.mean()) if vals.size else float("nan"),
        "std": float(vals.std(ddof=0)) if vals.size else float("nan"),
        "per_seed": per_seed,
        "episodes_per_seed": counts,
        "episodes": len(results),
        "successes": int(sum(r.success for r in results)),
    }


def shape_key(name: str) -> tuple[int, str]:
    """Sort key for shape names: the paper's row order (``SHAPE_ORDER``; a turned-45 name
    ``<shape>45`` beside its shape), unknown names last, alphabetically."""
    base = name.removesuffix("45")
    return (SHAPE_ORDER.index(base) if base in SHAPE_ORDER else len(SHAPE_ORDER), name)


def summarize(results: Iterable[EpisodeResult], label: dict[str, Any] | None = None) -> dict:
    """The paper-style summary of a list of episode results.

    Keys: ``success`` (overall stats), ``by_shape`` and ``by_symmetry_order`` (same stats per
    group; symmetry orders as string keys ``"4"``, ``"2"``, ``"1"``), ``seeds``,
    ``episodes``, mean final errors and steps, and ``label`` (model / variation / demos
    metadata used by ``geopeg.report``). Each stats dict has ``mean``, ``std`` (across seed
    runs, ddof=0), ``per_seed`` (success rate per seed run), ``episodes``, ``successes``.
    """
    results = sorted(results, key=lambda r: r.key)
    if not results:
        raise GeopegError("no episode results to summarize; run the evaluation first")
    seeds = sorted({r.seed_run for r in results})
    shapes = sorted({r.shape for r in results}, key=shape_key)
    orders = sorted({int(r.symmetry_order) for r in results}, reverse=True)
    return {
        "label": dict(label or {}),
        "seeds": seeds,
        "episodes": len(results),
        "success": _group_stats(results, seeds),
        "by_shape": {s: _group_stats([r for r in results if r.shape == s], seeds) for s in shapes},
        "by_symmetry_order": {
            str(o): _group_stats([r for r in results if int(r.symmetry_order) == o], seeds)
            for o in orders
        },
        "mean_trans_err": float(np.mean([r.trans_err for r in results])),
        "mean_rot_err": float(np.mean([r.rot_err for r in results])),
        "mean_steps": float(np.mean([r.steps for r in results])),
    }


def format_summary(summary: dict) -> str:
    """A few lines for the terminal: overall and per-group success, mean ± std."""
    s = summary["success"]
    per = ", ".join(f"seed {k}: {v:.3f}" for k, v in s["per_seed"].items())
    lines = [
        f"success {s['mean']:.3f} ± {s['std']:.3f} over {summary['episodes']} episodes ({per})"
    ]
    for title, key in (("shape", "by_shape"), ("symmetry order", "by_symmetry_order")):
        parts = [f"{k} {v['mean']:.2f}±{v['std']:.2f}" for k, v in summary[key].items()]
        lines.append(f"  by {title}: " + ", ".join(parts))
    return "\n".join(lines)
