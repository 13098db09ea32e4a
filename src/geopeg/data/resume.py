"""What ``geopeg collect --resume`` may continue: one file, one set of collection settings.

Every demo of a file must come from the same env (``env_args``) and the same collection
settings (:func:`collect_settings`: every collect option that is neither an env setting,
recorded in ``env_args``, nor one of :data:`RESUME_FREE`, which say how many demos to keep
and how the work runs). A new file records its settings in the root attr
``collect_settings``; a resume compares both records with the requested ones
(:func:`geopeg.resume.refuse_differences`) and refuses, in one line naming each differing
option, instead of mixing settings in one file. Files written before that attr existed are
compared against their ``<stem>.collect.json``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from geopeg.data.locking import open_dataset
from geopeg.data.reader import read_env_args, read_settings
from geopeg.data.writer import canonical, comparable_env_args
from geopeg.errors import GeopegError
from geopeg.provenance import plain
from geopeg.resume import refuse_differences

# Collect options that may differ on --resume: how many demos, and how the work runs.
RESUME_FREE = frozenset({"num_demos", "out", "workers", "ray_address", "resume", "overwrite",
                         "max_failures", "progress"})  # fmt: skip
# Collect options that make the env: compared through the file's env_args, not here.
ENV_OPTIONS = frozenset({"variation", "custom_xt", "custom_zt", "custom_yr_deg", "custom_zr",
                         "image_size", "views", "physics", "shapes", "clearance", "turned45",
                         "align", "env_entry", "env_config_entry"})  # fmt: skip

# env_kwargs keys (EnvConfig fields) -> the collect option that sets them
_ENV_FLAGS = {"objects": "--shapes", "turned45": "--turned45", "align": "--align"}
_FIX = "collect into a new --out"


def collect_settings(cfg: Any) -> dict[str, Any]:
    """The settings of a ``CollectConfig`` that every demo of one file shares."""
    return canonical(
        {
            f.name: plain(getattr(cfg, f.name))
            for f in dataclasses.fields(cfg)
            if f.name not in RESUME_FREE | ENV_OPTIONS
        }
    )


def _flag(key: str) -> str:
    """The collect option for a settings/env_args key (``expert.jitter`` -> ``--expert.jitter``)."""
    key = key.removeprefix("settings.").removeprefix("env.")
    if key.startswith("env_kwargs."):
        key = key.removeprefix("env_kwargs.")
        key = _ENV_FLAGS.get(key, key)
    elif key in ("env_name", "env_version", "type"):
        return f"env {key.removeprefix('env_')}"
    return key if key.startswith("--") else "--" + key.replace("_", "-")


def refuse_if_different(path: Path, what: str, have: Any, want: Any) -> None:
    """A one-line GeopegError naming every option in which ``have`` differs from ``want``."""
    refuse_differences(f"{path} was collected with other {what}", canonical(have),
                       canonical(want), fix=_FIX, flag=_flag)  # fmt: skip


def _legacy_settings(out: Path, keys: Any) -> dict[str, Any] | None:
    """Settings from ``<stem>.collect.json`` for a file that does not record its own."""
    path = out.with_name(out.stem + ".collect.json")
    try:
        config = json.loads(path.read_text())["config"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return {k: config[k] for k in keys if k in config}


def check_resumable(
    out: Path, sources: list[Path], env_args: dict[str, Any], settings: dict[str, Any]
) -> None:
    """Refuse (one line, naming the option) to continue ``sources`` (``out`` and its shards)
    with other ``env_args`` or collection ``settings`` than they were collected with."""
    for src in sources:
        if not src.exists():
            continue
        with open_dataset(src) as f:
            have_env = comparable_env_args(read_env_args(f), env_args)
            have = read_settings(f)
        if have is None:
            have = _legacy_settings(out, settings)
            if have is None:
                raise GeopegError(
                    f"{src} records no collection settings and {out.stem}.collect.json is "
                    "missing, so a resume cannot check them; collect into a new --out"
                )
            want = {k: v for k, v in settings.items() if k in have}  # old files: what they kept
        else:
            want = settings
        refuse_if_different(src, "settings", {"env": have_env, "settings": have},
                            {"env": env_args, "settings": want})  # fmt: skip
