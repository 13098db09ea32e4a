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
up to the shape's symmetry (``geopeg.envs.task.quarter_turns``; a test checks it against the
task's insert targets). ``load_turn_counts(folder)`` splits an eval's successes by that, for
the ``turns_<N>`` tables: a learner that never turns wins every episode of the first kind and
none of the second, under either alignment rule.

What the demonstrations showed depends on the rule (``EnvConfig.align``). Under ``relative``
only the peg arm turns, exactly in the "turn needed" episodes. Under ``paper`` each arm undoes
its own in-hand turn, so ``count_arm_turns`` splits a paper-rule eval by how many arms the
expert turns and whether the two turns cancel (``ARM_TURN_GROUPS``), for the
``arm_turns_<N>`` tables. Logs from before the rule was recorded are relative-rule logs.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from geopeg.envs.task import SUCCESS_DEPTH, SUCCESS_ROT, SUCCESS_TRANS, quarter_turns, turns_by_arm
from geopeg.evaluate.results import EpisodeResult, read_jsonl
from geopeg.objects import ObjectSpec

__all__ = ["SUCCESS_DEPTH", "SUCCESS_ROT", "SUCCESS_TRANS"]  # the task's own, re-exported
EXTRUSION = ObjectSpec().depth  # m: the peg extrusion's length = the pocket's depth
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


Split = dict[str, tuple[int, int]]  # group -> (successes, episodes)


def load_episodes(folder: str | Path) -> tuple[list[EpisodeResult], str] | None:
    """The eval in ``folder``: its logged episodes and physics mode; None when it logged no
    episodes (e.g. only a summary.json)."""
    folder = Path(folder)
    episodes = read_jsonl(folder / "episodes.jsonl")
    if not episodes:
        return None
    return episodes, eval_physics(_read_json(folder / "eval_config.json"))


def load_eval_counts(
    folder: str | Path,
) -> tuple[dict[str, int], Split | None, Split | None] | None:
    """``(load_counts, load_turn_counts, count_arm_turns)`` of the eval in ``folder``, its
    episode log read once; None when it logged no episodes."""
    loaded = load_episodes(folder)
    if loaded is None:
        return None
    episodes, physics = loaded
    return count_modes(episodes, physics), count_turns(episodes), count_arm_turns(episodes)


TURN_GROUPS = ("no turn needed", "turn needed")


ARM_TURN_GROUPS = (
    "no arm turns",
    "one arm turns",
    "both turn, cancelling",
    "both turn, not cancelling",
)


def _zr(result: EpisodeResult) -> dict[str, int]:
    grasp = result.grasp or {}  # logs without grasps (or without zr) count as unturned
    return {arm: int((grasp.get(arm) or {}).get("zr", 0)) for arm in ("left", "right")}


def _hole_arm(result: EpisodeResult) -> str:
    return "right" if result.peg_arm == "left" else "left"


def turn_needed(result: EpisodeResult) -> bool:
    """Whether the episode's ZR grasps leave the peg a quarter turn (or more) to correct."""
    zr = _zr(result)
    return quarter_turns(zr[result.peg_arm], zr[_hole_arm(result)], result.symmetry_order) != 0


def arm_turn_group(result: EpisodeResult) -> str:
    """The ``ARM_TURN_GROUPS`` entry of an episode under the paper rule: how many arms the
    expert turns (each arm with its own ``zr`` != 0), and whether the two turns cancel."""
    turns = turns_by_arm(_zr(result), result.peg_arm, result.symmetry_order, "paper")
    turning = sum(t != 0 for t in turns.values())
    if turning < 2:
        return ARM_TURN_GROUPS[turning]
    return ARM_TURN_GROUPS[3] if turn_needed(result) else ARM_TURN_GROUPS[2]


def _split(episodes: Sequence[EpisodeResult], groups: Sequence[str], group_of) -> Split:
    out = {}
    for group in groups:
        picked = [r for r in episodes if group_of(r) == group]
        out[group] = (sum(r.success for r in picked), len(picked))
    return out


def count_turns(episodes: Sequence[EpisodeResult]) -> Split | None:
    """``{group: (successes, episodes)}`` over ``TURN_GROUPS``; None when no episode needed
    a turn (no ZR in the grasps)."""
    if not any(turn_needed(r) for r in episodes):
        return None
    return _split(episodes, TURN_GROUPS, lambda r: TURN_GROUPS[int(turn_needed(r))])


def count_arm_turns(episodes: Sequence[EpisodeResult]) -> Split | None:
    """``{group: (successes, episodes)}`` over ``ARM_TURN_GROUPS`` for an eval under the paper
    rule (every episode logged ``align="paper"``); None for other rules, mixed logs, or when no
    arm turns (no ZR)."""
    if not episodes or any(r.align != "paper" for r in episodes):
        return None
    if all(arm_turn_group(r) == ARM_TURN_GROUPS[0] for r in episodes):
        return None
    return _split(episodes, ARM_TURN_GROUPS, arm_turn_group)


def never_turn(episodes: Sequence[EpisodeResult]) -> list[EpisodeResult]:
    """The same draws as a policy would end them that never twists a wrist and is otherwise
    perfect (kinematic physics): won exactly when no turn is needed. The baseline that
    ``turns_<N>`` tables set every learner against, computed from the task's draws alone."""
    return [dataclasses.replace(r, success=not turn_needed(r)) for r in episodes]


def load_turn_counts(folder: str | Path) -> dict[str, tuple[int, int]] | None:
    """``count_turns`` of the eval in ``folder``; None also when it logged no episodes."""
    return count_turns(read_jsonl(Path(folder) / "episodes.jsonl"))
