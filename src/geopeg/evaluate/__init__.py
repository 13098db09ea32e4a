"""Evaluation: roll out a trained policy and score it as the paper does.

``evaluate_policy(policy, env_cfg, seeds, episodes, ...) -> list[EpisodeResult]`` runs
the episodes (in-process or on Ray); ``summarize(results) -> dict`` gives success per seed
run and mean ± std across seed runs, overall, by shape and by symmetry order;
``run_eval(EvalConfig)`` does both for a run folder and writes the files (``geopeg eval``).
"""

from geopeg.evaluate.results import (
    EVAL_SEED_BASE,
    EpisodeResult,
    append_jsonl,
    episode_seed,
    format_summary,
    read_jsonl,
    summarize,
)
from geopeg.evaluate.rollout import EpisodeRunner, evaluate_episode, evaluate_policy, make_env
from geopeg.evaluate.run import EvalConfig, run_eval

__all__ = [
    "EVAL_SEED_BASE",
    "EpisodeResult",
    "EpisodeRunner",
    "EvalConfig",
    "append_jsonl",
    "episode_seed",
    "evaluate_episode",
    "evaluate_policy",
    "format_summary",
    "make_env",
    "read_jsonl",
    "run_eval",
    "summarize",
]
