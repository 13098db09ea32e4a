"""What ``geopeg collect --resume`` may continue: one file, one set of collection settings.

Every demo of a file must come from the same env (``env_args``) and the same collection
settings (:func:`collect_settings`: first seed, expert, frame limit, validation fraction);
only ``--num-demos`` (how many) and how the work runs (``--workers``, ...) may change. A new
file records its settings in the root attr ``collect_settings``; a resume compares them and
refuses, in one line naming each differing option, instead of mixing settings in one file.
Files written before that attr existed are compared against their ``<stem>.collect.json``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from geopeg.data.locking import open_dataset
from geopeg.data.reader import read_env_args, read_settings
from geopeg.data.writer import canonical
from geopeg.envs.config import legacy_kwargs
from geopeg.errors import GeopegError

# env_kwargs keys (EnvConfig fields) -> the collect option that sets them
_ENV_FLAGS = {"objects": "--shapes", "turned45": "--turned45", "align": "--align"}


def collect_settings(cfg: Any) -> dict[str, Any]:
    """The settings of a ``CollectConfig`` that every demo of one file shares."""
    return canonical(
        {
            "seed": cfg.seed,
            "max_frames": cfg.max_frames,
            "expert": dataclasses.asdict(cfg.expert),
            "valid_fraction": cfg.valid_fraction,
        }
    )


def diff(have: Any, want: Any, prefix: str = "") -> list[tuple[str, Any, Any]]:
    """``(dotted key, have, want)`` for every leaf where two JSON-like values differ."""
    if isinstance(have, dict) and isinstance(want, dict):
        out = []
        for k in sorted(set(have) | set(want), key=str):
            out += diff(have.get(k), want.get(k), f"{prefix}{k}.")
        return out
    return [] if have == want else [(prefix.rstrip("."), have, want)]


def _flag(key: str) -> str:
    """The collect option for a settings/env_args key (``expert.jitter`` -> ``--expert.jitter``)."""
    if key.startswith("env_kwargs."):
        key = key.removeprefix("env_kwargs.")
        key = _ENV_FLAGS.get(key, key)
    elif key in ("env_name", "env_version", "type"):
        return f"env {key.removeprefix('env_')}"
    return key if key.startswith("--") else "--" + key.replace("_", "-")


def describe(differences: list[tuple[str, Any, Any]]) -> str:
    """``--seed 0 in the file, 5 now; ...`` (one line)."""
    return "; ".join(f"{_flag(k)} {h!r} in the file, {w!r} now" for k, h, w in differences)


def comparable_env_args(have: dict[str, Any], want: dict[str, Any]) -> dict[str, Any]:
    """A file's ``env_args`` in today's form, to compare with ``want``: a v1 file's demos were
    made under the relative rule (say so, not "None"), and a file from before shape lists
    were recorded is taken to have today's list."""
    have = {**have, "env_kwargs": legacy_kwargs(have)}
    if "shapes" in want:
        have.setdefault("shapes", want["shapes"])
    return have


def refuse_if_different(path: Path, what: str, have: Any, want: Any) -> None:
    """A one-line GeopegError naming every option in which ``have`` differs from ``want``."""
    found = diff(canonical(have), canonical(want))
    if found:
        raise GeopegError(
            f"{path} was collected with other {what} ({describe(found)}); resume with the "
            "same options, or collect into a new --out"
        )


def _legacy_settings(out: Path) -> dict[str, Any] | None:
    """Settings from ``<stem>.collect.json`` for a file that does not record its own."""
    path = out.with_name(out.stem + ".collect.json")
    try:
        config = json.loads(path.read_text())["config"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    keys = ("seed", "max_frames", "expert", "valid_fraction")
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
            refuse_if_different(src, "env settings", have_env, env_args)
            have = read_settings(f)
        if have is None:
            have = _legacy_settings(out)
            if have is None:
                raise GeopegError(
                    f"{src} records no collection settings and {out.stem}.collect.json is "
                    "missing, so a resume cannot check them; collect into a new --out"
                )
            want = {k: v for k, v in settings.items() if k in have}  # old files: what they kept
        else:
            want = settings
        refuse_if_different(src, "collection settings", have, want)
