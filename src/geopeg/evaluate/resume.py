"""What a re-run of ``geopeg eval`` into the same ``--out`` may continue.

``eval_config.json`` keeps the evaluation's resume key: what decides each episode (the run
and checkpoint, or the adapter and its argument; the env; the step limit). A re-run with the
same key runs only the episodes not yet in ``episodes.jsonl``; one with another key is
refused in one line naming each difference (:func:`geopeg.resume.refuse_differences`).
:data:`RESUME_FREE` are the options that may differ: which and how many episodes (more
extend the folder), how the work runs, the videos and the report's labels.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from geopeg.errors import GeopegError
from geopeg.resume import cli_flag, refuse_differences

# EvalConfig options that may differ on a re-run into the same --out.
RESUME_FREE = frozenset({"episodes", "seeds", "workers", "ray_address", "videos", "video_cap",
                         "video_successes", "video_format", "out", "model_name", "num_demos"})  # fmt: skip
# EvalConfig options that make the env: compared through the key's ``env``.
IN_ENV = frozenset({"variation", "physics", "env_from"})
# The env's step limit follows --max-steps (compared once, as that flag).
_ENV_FREE = frozenset({"env.max_steps"})


def _flag(key: str) -> str:
    """``env.variation`` -> ``--variation``; env settings no flag sets -> ``env image_size``."""
    if key.startswith("env."):
        name = key.removeprefix("env.")
        return cli_flag(name) if name in IN_ENV else f"env {name}"
    return cli_flag(key)


def check_resumable(out: Path, key: dict[str, Any]) -> None:
    """Refuse (one line naming each) to continue ``out`` with another resume ``key``."""
    path = out / "eval_config.json"
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text()).get("resume_key")
    except json.JSONDecodeError as err:
        raise GeopegError(
            f"{path} is not valid JSON ({err}); delete it (or pass another --out) to start "
            f"{out} afresh"
        ) from None
    if old is None:  # written before evaluations kept their key: nothing to compare
        return
    refuse_differences(
        f"{out} holds an evaluation with other settings",
        old,
        json.loads(json.dumps(key)),
        free=_ENV_FREE,
        flag=_flag,
        fix="pass another --out (or delete that folder to start afresh)",
    )
