"""The peg-in-hole task, top to bottom: grasp model -> reset distribution -> turns -> targets
-> success.

Everything here is pure NumPy on ``(4, 4)`` transforms (the scene's layout comes from
``geopeg.sim.layout``, not from PyBullet); the env wires it to the scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geopeg import geometry as g
from geopeg.envs.config import ALIGN_RULES, EnvConfig
from geopeg.errors import GeopegError
from geopeg.objects import ObjectSpec, Shape, symmetric_inserts
from geopeg.sim.layout import ARMS, MEETING_POINT, R_INSERT

GRASP_OFFSET = 0.15  # m from the flange to the object centre along the approach axis
SUCCESS_TRANS = 0.01  # m (paper)
SUCCESS_ROT = math.radians(5.0)  # rad (paper)
SUCCESS_DEPTH = 0.017  # m of the 20 mm extrusion really in the pocket (contact mode)


# --- 1. the in-hand grasp ----------------------------------------------------------------
def grasp_transform(xt: float, zt: float, yr: float, zr: int) -> np.ndarray:
    """``T_ee_obj (4, 4)``: object centre 0.15 m (+zt) out along the approach, +Z facing out."""
    return g.make_transform([xt, 0.0, GRASP_OFFSET + zt], g.rot_y(yr) @ g.rot_z(zr * np.pi / 2))


# --- 2. the reset distribution -----------------------------------------------------------
@dataclass
class Episode:
    """What ``reset`` draws: the shape, which arm holds the peg, each arm's grasp."""

    shape: Shape
    peg_arm: str
    grasp: dict[str, dict[str, float | int]]  # arm -> {"xt", "zt", "yr", "zr"}

    @property
    def hole_arm(self) -> str:
        return "right" if self.peg_arm == "left" else "left"

    def t_ee_obj(self, arm: str) -> np.ndarray:
        gr = self.grasp[arm]
        return grasp_transform(gr["xt"], gr["zt"], gr["yr"], gr["zr"])


def sample_episode(rng: np.random.Generator, cfg: EnvConfig, shapes: list[Shape]) -> Episode:
    """Draw one episode. The draw order is fixed so that a seed always gives the same episode."""
    shape = shapes[int(rng.integers(len(shapes)))]
    peg_arm = cfg.peg_arm if cfg.peg_arm != "random" else ARMS[int(rng.integers(2))]
    var = cfg.grasp_variation()
    grasp = {}
    for arm in ARMS:
        u = rng.uniform(-1.0, 1.0, size=3)  # always drawn, so variations share a seed stream
        zr = int(rng.choice(shape.zr_turns))
        grasp[arm] = {
            "xt": float(u[0] * var.xt),
            "zt": float(u[1] * var.zt),
            "yr": float(u[2] * var.yr),
            "zr": zr if var.zr else 0,
        }
    return Episode(shape, peg_arm, grasp)


# --- 3. the quarter turns an episode asks for ---------------------------------------------
# Pure functions of logged integers too, so that a report classifies a logged episode by the
# same rule the task uses (``geopeg.report.failures``).
def quarter_turns(zr_peg: int, zr_hole: int, symmetry_order: int) -> int:
    """Quarter turns (``0 .. 4/order - 1``) between peg and hole as grasped. The arms face each
    other, so the pair fits with no wrist turn exactly when the two in-hand turns cancel up to
    the shape's symmetry: ``(zr_peg + zr_hole) mod (4 / order) == 0``."""
    return (int(zr_peg) + int(zr_hole)) % (4 // int(symmetry_order))


def turns_by_arm(
    zr: dict[str, int], peg_arm: str, symmetry_order: int, align: str
) -> dict[str, int]:
    """``{arm: quarter turns (mod symmetry) the expert's wrist makes}`` under a rule.

    ``paper``: each arm undoes its own object's in-hand turn, so an arm turns iff its own
    ``zr`` is not 0 (both turn when the two turns cancel). ``relative``: the hole arm keeps its
    turn and the peg arm makes the relative turn alone.
    """
    n = 4 // int(symmetry_order)
    if align == "paper":
        return {arm: int(zr[arm]) % n for arm in ARMS}
    if align == "relative":
        hole_arm = ARMS[1] if peg_arm == ARMS[0] else ARMS[0]
        return {hole_arm: 0, peg_arm: quarter_turns(zr[peg_arm], zr[hole_arm], symmetry_order)}
    raise GeopegError(f"unknown align rule {align!r}; valid: {', '.join(ALIGN_RULES)}")


def relative_turn(ep: Episode) -> int:
    """``quarter_turns`` of an episode: 0 when a policy that never twists a wrist can win it
    (under either alignment rule: success is the relative pose of peg and hole)."""
    zr = {arm: int(ep.grasp[arm]["zr"]) for arm in ARMS}
    return quarter_turns(zr[ep.peg_arm], zr[ep.hole_arm], ep.shape.symmetry_order)


def arm_turns(ep: Episode, align: str) -> dict[str, int]:
    """``turns_by_arm`` of an episode under ``align``."""
    zr = {arm: int(ep.grasp[arm]["zr"]) for arm in ARMS}
    return turns_by_arm(zr, ep.peg_arm, ep.shape.symmetry_order, align)


# --- 4. where the objects meet -----------------------------------------------------------
def hole_world(ep: Episode, spec: ObjectSpec, separation: float, align: str) -> np.ndarray:
    """World pose ``(4, 4)`` of the hole: face centre ``separation`` m before the meeting point.

    Any YR/XT/ZT offset is compensated, so the assembly axis is always the world Y axis. Under
    the ``paper`` rule the hole's arm also undoes the in-hand turn, so the hole always meets the
    peg in one canonical pose; under ``relative`` it keeps the turn it was grasped with.
    """
    turn = ep.grasp[ep.hole_arm]["zr"] if align == "relative" else 0
    rot = R_INSERT[ep.hole_arm] @ g.rot_z(turn * np.pi / 2)
    n = rot[:, 2]  # hole face normal, towards the peg arm
    return g.make_transform(MEETING_POINT - (separation + spec.cube / 2) * n, rot)


def insert_targets(
    ep: Episode, spec: ObjectSpec, separation: float, align: str
) -> dict[str, np.ndarray]:
    """World ee targets ``{arm: (4, 4)}`` making the objects coaxial, each face ``separation``
    m from the meeting point (0 = inserted).

    ``paper`` (the paper's code: fixed world poses of the *objects*, ``ee = T_world_obj @
    inv(T_ee_obj)``): the peg goes to the canonical insert of the canonical hole, so each
    arm's target is a function of its own grasp alone. ``relative``: among the symmetric
    inserts into the hole as grasped, the one needing the smallest turn of the peg arm away
    from its nominal insert orientation.
    """
    if align not in ALIGN_RULES:
        raise GeopegError(f"unknown align rule {align!r}; valid: {', '.join(ALIGN_RULES)}")
    t_hole = hole_world(ep, spec, separation, align)
    t_hole0 = hole_world(ep, spec, 0.0, align)
    shift = g.make_transform(separation * t_hole[:3, 2], np.eye(3))
    inv_peg = g.invert_transform(ep.t_ee_obj(ep.peg_arm))
    inserts = symmetric_inserts(ep.shape, spec)
    if align == "paper":
        inserts = inserts[:1]  # the canonical insert: no choice depends on the other arm
    best, best_angle = None, np.inf
    for ins in inserts:
        ee = shift @ t_hole0 @ ins @ inv_peg
        angle = float(g.rotation_angle(R_INSERT[ep.peg_arm].T @ ee[:3, :3]))
        if angle < best_angle - 1e-9:
            best, best_angle = ee, angle
    return {ep.hole_arm: t_hole @ g.invert_transform(ep.t_ee_obj(ep.hole_arm)), ep.peg_arm: best}


def targets_vec18(targets: dict[str, np.ndarray]) -> np.ndarray:
    """``[left vec9, right vec9]`` (18,) float64 from ``{arm: (4, 4)}``."""
    return np.concatenate([g.transform_to_vec9(targets[arm]) for arm in ARMS])


# --- 5. success ---------------------------------------------------------------------------
def evaluate(
    ep: Episode, spec: ObjectSpec, t_peg: np.ndarray, t_hole: np.ndarray, physics: str
) -> dict[str, float | bool]:
    """Paper's criterion on the block poses ``(4, 4)``: relative peg-in-hole transform within
    1 cm and 5 deg of any symmetric insert; in contact mode also >= 17 mm inserted."""
    rel = g.invert_transform(t_hole) @ t_peg
    errs = [g.pose_error(rel, ins) for ins in symmetric_inserts(ep.shape, spec)]
    trans_err, rot_err = min(errs, key=lambda e: e[1])
    # Peg centre sits at z = cube in the hole frame when fully in; depth counts back from there.
    depth = float(np.clip(spec.depth - (rel[2, 3] - spec.cube), 0.0, spec.depth))
    ok = trans_err < SUCCESS_TRANS and rot_err < SUCCESS_ROT
    if physics == "contact":
        ok = ok and depth >= SUCCESS_DEPTH
    return {
        "trans_err": float(trans_err),
        "rot_err": float(rot_err),
        "insertion_depth": depth,
        "is_success": bool(ok),
    }
