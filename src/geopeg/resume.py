"""One rule for every resume: compare the settings saved with earlier work to the requested ones.

Each stage that continues earlier work (``collect --resume``, ``train --resume``, an ``eval``
re-run, a grid or quickstart folder run again) keeps a record of the settings the work was
made with and declares which of them may differ (how many, how the work runs: workers,
progress, videos, ...). :func:`refuse_differences` compares the rest, leaf by leaf, and
refuses in one line that names each difference as the command line spells it, with the
saved and the requested value, and how to go on: pass the saved values, or start afresh.
The check looks only at the two records, never at which flags were typed, so a stage
called from Python and from its command line refuses the same conflicts.
"""

from __future__ import annotations

import shlex
from collections.abc import Callable, Collection
from typing import Any, NamedTuple

from geopeg.errors import GeopegError


class Difference(NamedTuple):
    """One setting (dotted key, e.g. ``expert.jitter``) whose saved and requested values differ."""

    key: str
    saved: Any
    requested: Any


def _is_free(key: str, free: Collection[str]) -> bool:
    """``key`` or one of its dotted parents (``expert`` for ``expert.jitter``) may differ."""
    parts = key.split(".")
    return any(".".join(parts[:i]) in free for i in range(1, len(parts) + 1))


def differences(
    saved: Any, requested: Any, free: Collection[str] = (), prefix: str = ""
) -> list[Difference]:
    """Every leaf where two JSON-like records differ (a key missing on one side reads as
    None), sorted by key, except the keys in ``free`` and the keys below them."""
    if isinstance(saved, dict) and isinstance(requested, dict):
        out: list[Difference] = []
        for k in sorted(set(saved) | set(requested), key=str):
            out += differences(saved.get(k), requested.get(k), free, f"{prefix}{k}.")
        return out
    key = prefix.rstrip(".")
    if saved == requested or (key and _is_free(key, free)):
        return []
    return [Difference(key, saved, requested)]


def cli_flag(key: str) -> str:
    """The usual spelling of a settings key as a flag: ``max_frames`` -> ``--max-frames``."""
    return "--" + key.replace("_", "-")


def _as_argument(flag: str, value: Any) -> str | None:
    """``--flag VALUE`` as a command line takes it, or None where no flag passes it."""
    if not flag.startswith("--") or value is None or isinstance(value, dict):
        return None
    if isinstance(value, bool):
        return flag if value else "--no-" + flag[2:]
    if isinstance(value, (list, tuple)):
        return " ".join([flag, *(shlex.quote(str(v)) for v in value)])
    return f"{flag} {shlex.quote(str(value))}"


def describe(found: list[Difference], flag: Callable[[str], str] = cli_flag) -> str:
    """``--seed 0 saved, 5 requested; ...`` (one line)."""
    return "; ".join(f"{flag(d.key)} {d.saved!r} saved, {d.requested!r} requested" for d in found)


def refuse_differences(
    subject: str,
    saved: Any,
    requested: Any,
    *,
    fix: str,
    free: Collection[str] = (),
    flag: Callable[[str], str] = cli_flag,
) -> None:
    """A one-line GeopegError ``<subject> (<each difference>); pass the saved values (...)
    or <fix>`` when ``saved`` and ``requested`` differ outside ``free``; nothing if not."""
    found = differences(saved, requested, free)
    if not found:
        return
    args = [a for d in found if (a := _as_argument(flag(d.key), d.saved)) is not None]
    hint = (
        f"pass the saved value{'s' if len(args) > 1 else ''} ({' '.join(args)}) or " if args else ""
    )
    raise GeopegError(f"{subject} ({describe(found, flag)}); {hint}{fix}")
