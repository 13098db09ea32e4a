"""Where everything stands in the dual-UR5e scene: pure NumPy, no PyBullet, no work at import.

World frame: Z up, top of the common base beam at z = 0. The left arm stands at ``+Y``, the
right arm at ``-Y``, both facing the centre; the objects meet at ``MEETING_POINT`` between
them, with the assembly axis along world Y. The task (``geopeg.envs.task``) and the scene
(``geopeg.sim.scene``) both read the layout from here.

Derived poses (arm bases, the "show" joints, which need IK) are computed on first use and
cached; the cached arrays are read-only, so a caller's in-place edit fails instead of moving
an arm for everyone.
"""

from __future__ import annotations

import functools

import numpy as np

from geopeg import geometry as g
from geopeg.sim import ur5e


def _frozen(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only: shared layout arrays must not be edited in place by a caller."""
    a.setflags(write=False)
    return a


ARMS = ("left", "right")
VIEWS = ("top", "left_wrist", "right_wrist")  # camera views, in observation/display order
DT = 1.0 / 240.0  # s per physics step
SUBSTEPS = 24  # one policy step = 24 physics steps at 240 Hz (10 Hz control)
MEETING_POINT = _frozen(np.array([0.0, 0.0, 0.40]))
BASE_Y = 0.75  # arm bases at (0, +-BASE_Y, 0)
# Nominal ee orientations at the insert: approach along the assembly axis towards the other
# arm, ee X pointing down (the wrist camera sits above the gripper), jaws horizontal.
R_INSERT = {
    "left": _frozen(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])),
    "right": _frozen(np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])),
}
# "show": both grippers pointing up at the top camera, objects facing it.
SHOW_EE_POS = {
    "left": _frozen(np.array([0.0, 0.25, 0.40])),
    "right": _frozen(np.array([0.0, -0.25, 0.40])),
}
# Seed joints that pick the elbow-up, wrist-out IK branch for the show pose.
SHOW_SEED = _frozen(np.array([0.27, -2.2, -1.5, 2.13, 1.57, 1.3]))


def _check_arm(arm: str) -> None:
    if arm not in ARMS:
        raise ValueError(f"unknown arm {arm!r}; use 'left' or 'right'")


@functools.cache
def arm_base(arm: str) -> np.ndarray:
    """World pose ``(4, 4)`` of an arm's base: at ``(0, +-BASE_Y, 0)``, facing the centre
    (read-only, built once: every FK/IK call needs it)."""
    _check_arm(arm)
    sign = 1.0 if arm == "left" else -1.0
    return _frozen(g.make_transform([0.0, sign * BASE_Y, 0.0], g.rot_z(-sign * np.pi / 2)))


@functools.cache
def arm_base_inv(arm: str) -> np.ndarray:
    """Inverse ``(4, 4)`` of :func:`arm_base` (read-only)."""
    return _frozen(g.invert_transform(arm_base(arm)))


def show_ee(arm: str) -> np.ndarray:
    """World ee pose ``(4, 4)`` of the show configuration (approach +Z, up to the camera)."""
    _check_arm(arm)
    sign = 1.0 if arm == "left" else -1.0
    # Turn the insert orientation about the jaw axis (world X) to point the approach up.
    return g.make_transform(SHOW_EE_POS[arm], g.rot_x(sign * -np.pi / 2) @ R_INSERT[arm])


def world_ik(arm: str, t_world_ee: np.ndarray, q_now: np.ndarray) -> np.ndarray | None:
    """Nearest in-limits joints ``(6,)`` putting ``arm``'s ee at a world pose, or None."""
    return ur5e.ik_nearest(arm_base_inv(arm) @ t_world_ee, q_now)


def world_fk(arm: str, q: np.ndarray) -> np.ndarray:
    """World ee (flange) pose ``(4, 4)`` of ``arm`` at joints ``q (6,)`` (exact FK)."""
    return arm_base(arm) @ ur5e.fk(q)


@functools.cache
def show_joints(arm: str) -> np.ndarray:
    """Joints ``(6,)`` of the show configuration (read-only; solved by IK on first use)."""
    q = world_ik(arm, show_ee(arm), SHOW_SEED)
    if q is None:  # pragma: no cover - fixed geometry
        raise RuntimeError(f"show pose of the {arm} arm is unreachable")
    return _frozen(np.array(q, dtype=np.float64))
