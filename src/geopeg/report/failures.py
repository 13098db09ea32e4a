"""Why an episode failed, from what ``episodes.jsonl`` records about its final state.

An episode log keeps the final translation error (``trans_err``, m: the distance of the peg
from its inserted pose in the hole frame), rotation error (``rot_err``, rad), insertion
depth (m of the 20 mm extrusion inside the pocket) and the physics mode (in the eval's
``eval_config.json``). The modes, checked in this order:

==============  ==============================================================================
success         the env reported success
wrong turn      final rotation error >= 5 deg (the peg faces the hole at the wrong angle)
lateral miss    rotation within 5 deg, the extrusion level with the pocket (depth > 0) but
                >= 1 cm off the hole's axis
jam             contact physics, rotation within 5 deg, and the peg stalled at the hole: the
                extrusion partly in the pocket (short of 17 mm), or stopped at the hole's face
                (depth 0 and translation error < 3 cm = the 20 mm extrusion + 1 cm)
timeout         rotation within 5 deg but the peg never reached the hole (or, without contact,
                never went deep enough) before the step limit
==============  ==============================================================================

While the extrusion is in the pocket the translation error splits exactly into the axial
gap (``20 mm - depth``) and the lateral offset; once it is out (depth 0) the log holds only
the norm, so "stopped at the face" is judged from the norm alone.

``load_counts(folder)`` counts the modes of one eval folder (``episodes.jsonl`` and the
physics mode from ``eval_config.json``), for the report's ``failures_<N>`` tables.

Turns: ZR grasps each object turned by ``zr`` quarter turns in its gripper. The arms face
each other, so the peg goes in with no corrective turn exactly when the two turns cancel
up to the shape's symmetry, ``(zr_peg + zr_hole) mod (4 / order) == 0`` (a test checks this
against the task's insert targets). ``load_turn_counts(folder)`` splits an eval's successes
by that, for the ``turns_<N>`` tables: a learner that never turns wins every episode of the
first kind and none of the second.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from geopeg.evaluate.results import EpisodeResult, read_jsonl

# The success thresholds of geopeg.envs.task (tests check they agree); copied so that a
# report does not import the simulator (3 s) only to name why an episode failed.
SUCCESS_TRANS = 0.01  # m
SUCCESS_ROT = math.radians(5.0)  # rad
SUCCESS_DEPTH = 0.017  # m, contact physics
EXTRUSION = 0.02  # m: ObjectSpec.depth, the peg extrusion's length = the pocket's depth
AT_FACE = EXTRUSION + SUCCESS_TRANS  # m: within this of the inserted pose = at the hole's face

MODES = ("success", "wrong turn", "lateral miss", "jam", "timeout")


def lateral_error(result: EpisodeResult) -> float | None:
    """Offset (m) of the peg from the hole's axis, when the log determines it (depth > 0)."""
    depth = result.insertion_depth
    if depth is None or depth <= 0.0:
        return None
    axial = EXTRUSION - min(depth, EXTRUSION)
    return math.sqrt(max(result.trans_err**2 - axial**2, 0.0))


def failure_mode(result: EpisodeResult, physics: str = "contact") -> str:
    """One of ``MODES`` for an episode, by the rules in this module's docstring."""
    if result.success:
        return "success"
    if result.rot_err >= SUCCESS_ROT:
        return "wrong turn"
    depth = result.insertion_depth or 0.0
    lateral = lateral_error(result)
    if lateral is not None and lateral >= SUCCESS_TRANS:
        return "lateral miss"
    if physics == "contact" and (depth > 0.0 or result.trans_err < AT_FACE):
        return "jam"
    return "timeout"


def count_modes(results: Iterable[EpisodeResult], physics: str = "contact") -> dict[str, int]:
    """Episodes per mode, every mode listed (zeros included) in ``MODES`` order."""
    counts = dict.fromkeys(MODES, 0)
    for r in results:
        counts[failure_mode(r, physics)] += 1
    return counts


def eval_physics(
    eval_config: Mapping[str, Any], env_kwargs: Mapping[str, Any] | None = None
) -> str:
    """The physics mode an eval ran with: ``eval_config["env_config"]["physics"]``, else the
    training run's ``env_kwargs`` (when given), else the env's default ``"contact"``."""
    env = eval_config.get("env_config") or env_kwargs or {}
    return str(env.get("physics", "contact"))


def _read_json(path: Path) -> dict[str, Any]:
    # A missing or unreadable eval_config.json leaves the default physics, as in the HTML
    # report (geopeg.report.html_sources): the counts should not stop a report.
    try:
        d = json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return d if isinstance(d, dict) else {}


def load_counts(folder: str | Path) -> dict[str, int] | None:
    """``count_modes`` of the eval in ``folder`` (its ``episodes.jsonl``, physics from its
    ``eval_config.json``); None when it logged no episodes (e.g. only a summary.json)."""
    both = load_eval_counts(folder)
    return None if both is None else both[0]


def load_eval_counts(
    folder: str | Path,
) -> tuple[dict[str, int], dict[str, tuple[int, int]] | None] | None:
    """``(load_counts, load_turn_counts)`` of the eval in ``folder``, its episode log read
    once; None when it logged no episodes."""
    folder = Path(folder)
    episodes = read_jsonl(folder / "episodes.jsonl")
    if not episodes:
        return None
    physics = eval_physics(_read_json(folder / "eval_config.json"))
    return count_modes(episodes, physics), count_turns(episodes)


TURN_GROUPS = ("no turn needed", "turn needed")


def turn_needed(result: EpisodeResult) -> bool:
    """Whether the episode's ZR grasps leave the peg a quarter turn (or more) to correct."""
    peg = result.peg_arm
    hole = "right" if peg == "left" else "left"
    grasp = result.grasp or {}  # logs without grasps (or without zr) count as unturned
    turns = sum(int((grasp.get(arm) or {}).get("zr", 0)) for arm in (peg, hole))
    return turns % (4 // int(result.symmetry_order)) != 0


def count_turns(episodes: Sequence[EpisodeResult]) -> dict[str, tuple[int, int]] | None:
    """``{group: (successes, episodes)}`` over ``TURN_GROUPS``; None when no episode needed
    a turn (no ZR in the grasps)."""
    needed = [turn_needed(r) for r in episodes]
    if not any(needed):
        return None
    out = {}
    for group, flag in zip(TURN_GROUPS, (False, True), strict=True):
        picked = [r for r, n in zip(episodes, needed, strict=True) if n == flag]
        out[group] = (sum(r.success for r in picked), len(picked))
    return out


def load_turn_counts(folder: str | Path) -> dict[str, tuple[int, int]] | None:
    """``count_turns`` of the eval in ``folder``; None also when it logged no episodes."""
    return count_turns(read_jsonl(Path(folder) / "episodes.jsonl"))
