"""URDF text for one UR5e arm (from its DH table) with a 2F-85-like parallel gripper.

Geometry is primitives only (boxes and a few cylinders) sized like the real links, because
TinyRenderer time grows with the triangle count. Frames:

- ``link1``..``link6``: DH frames after each joint rotation; joint ``k`` turns about the z
  axis of ``link{k-1}`` (``base_link`` for k = 1), exactly as ``ur5e.fk`` computes;
- ``flange``: DH frame 6, the ee/tool frame (+Z out of the flange);
- ``left_finger`` / ``right_finger``: prismatic along the flange +Y / -Y; joint value = half
  the jaw opening (0 to 0.0425 m, i.e. a 0 - 85 mm stroke).
"""

from __future__ import annotations

from geopeg.sim import ur5e

# Link widths (m): shoulder/upper arm thick, forearm and wrists thinner, like the UR5e.
_WIDTH = [0.12, 0.09, 0.075, 0.075, 0.075, 0.075]
_HOUSING = [(0.06, 0.14), (0.065, 0.15), (0.05, 0.12), (0.045, 0.11), (0.045, 0.11), (0.045, 0.1)]
ARM_RGBA = "0.72 0.76 0.80 1"
JOINT_RGBA = "0.22 0.32 0.52 1"
GRIPPER_RGBA = "0.15 0.15 0.17 1"
FINGER_RGBA = "0.35 0.35 0.38 1"
# Fixed material names: one per colour (a name reused with another colour confuses PyBullet).
_MATERIAL = {ARM_RGBA: "arm", JOINT_RGBA: "joint", GRIPPER_RGBA: "gripper", FINGER_RGBA: "finger"}

GRIPPER_BODY_LENGTH = 0.085  # flange to finger base along +Z
FINGER_LENGTH = 0.075  # tips at 0.16 m: short of the feature face for any grasp (>= 0.171 m)
FINGER_MAX = 0.0425  # half of the 85 mm stroke


def _origin(xyz, rpy=(0.0, 0.0, 0.0)) -> str:
    return (
        f'<origin xyz="{xyz[0]:.10g} {xyz[1]:.10g} {xyz[2]:.10g}" '
        f'rpy="{rpy[0]:.10g} {rpy[1]:.10g} {rpy[2]:.10g}"/>'
    )


def _shape(kind: str, size, xyz, rgba: str, rpy=(0.0, 0.0, 0.0)) -> str:
    geo = (
        f'<box size="{size[0]:.10g} {size[1]:.10g} {size[2]:.10g}"/>'
        if kind == "box"
        else f'<cylinder radius="{size[0]:.10g}" length="{size[1]:.10g}"/>'
    )
    org = _origin(xyz, rpy)
    return (
        f'<visual>{org}<geometry>{geo}</geometry><material name="{_MATERIAL[rgba]}">'
        f'<color rgba="{rgba}"/></material></visual>'
        f"<collision>{org}<geometry>{geo}</geometry></collision>"
    )


def _inertial(mass: float, size, xyz) -> str:
    sx, sy, sz = size
    ixx, iyy, izz = (
        mass / 12 * (sy**2 + sz**2),
        mass / 12 * (sx**2 + sz**2),
        mass / 12 * (sx**2 + sy**2),
    )
    return (
        f'<inertial>{_origin(xyz)}<mass value="{mass:.10g}"/>'
        f'<inertia ixx="{ixx:.10g}" iyy="{iyy:.10g}" izz="{izz:.10g}" ixy="0" ixz="0" iyz="0"/>'
        "</inertial>"
    )


def _arm_link(k: int) -> str:
    """Link ``k`` (0-based DH row): joint housing at its origin + the segments to joint k+1."""
    d, a, w = ur5e.D[k], ur5e.A[k], _WIDTH[k]
    r, length = _HOUSING[k]
    parts = [_shape("cyl", (r, length), (0, 0, 0), JOINT_RGBA)]
    if abs(d) > 1e-9:
        parts.append(_shape("box", (w, w, abs(d)), (0, 0, d / 2), ARM_RGBA))
    if abs(a) > 1e-9:
        parts.append(_shape("box", (abs(a), w, w), (a / 2, 0, d), ARM_RGBA))
    size = (max(abs(a), w), w, max(abs(d), w))
    inertial = _inertial(ur5e.MASSES[k], size, (a / 2, 0, d / 2))
    return f'<link name="link{k + 1}">{inertial}{"".join(parts)}</link>'


def _revolute(k: int) -> str:
    """Joint ``k`` (0-based): its origin is the fixed part of DH row k-1 (Tz d, Tx a, Rx alpha)."""
    parent = "base_link" if k == 0 else f"link{k}"
    if k == 0:
        org = _origin((0, 0, 0))
    else:
        org = _origin((ur5e.A[k - 1], 0, ur5e.D[k - 1]), (ur5e.ALPHA[k - 1], 0, 0))
    lim = ur5e.LIMITS[k]
    return (
        f'<joint name="joint{k + 1}" type="revolute"><parent link="{parent}"/>'
        f'<child link="link{k + 1}"/>{org}<axis xyz="0 0 1"/>'
        f'<limit lower="{-lim:.10g}" upper="{lim:.10g}" effort="{ur5e.TORQUES[k]:.10g}" '
        f'velocity="{ur5e.MAX_VELOCITY:.10g}"/></joint>'
    )


def _finger(side: str, sign: float) -> str:
    size = (0.022, 0.012, FINGER_LENGTH)
    xyz = (0, sign * size[1] / 2, FINGER_LENGTH / 2)  # inner face at the joint origin
    link = (
        f'<link name="{side}_finger">{_inertial(0.05, size, xyz)}'
        f"{_shape('box', size, xyz, FINGER_RGBA)}</link>"
    )
    joint = (
        f'<joint name="{side}_finger_joint" type="prismatic"><parent link="gripper"/>'
        f'<child link="{side}_finger"/>{_origin((0, 0, GRIPPER_BODY_LENGTH))}'
        f'<axis xyz="0 {sign:.0f} 0"/><limit lower="0" upper="{FINGER_MAX}" effort="100" '
        'velocity="0.15"/></joint>'
    )
    return link + joint


def ur5e_gripper_urdf() -> str:
    """The URDF document (str) of one UR5e + gripper; base_link frame = DH base frame."""
    base_size = (0.15, 0.15, 0.02)
    base = (
        f'<link name="base_link">{_inertial(4.0, base_size, (0, 0, 0.01))}'
        f"{_shape('box', base_size, (0, 0, 0.01), JOINT_RGBA)}</link>"
    )
    links = "".join(_arm_link(k) + _revolute(k) for k in range(6))
    flange = (
        f'<link name="flange">{_inertial(0.01, (0.01, 0.01, 0.01), (0, 0, 0))}</link>'
        '<joint name="flange_joint" type="fixed"><parent link="link6"/><child link="flange"/>'
        f"{_origin((0, 0, ur5e.D[5]))}</joint>"
    )
    body_size = (0.06, 0.11, GRIPPER_BODY_LENGTH)
    gripper = (
        f'<link name="gripper">{_inertial(0.9, body_size, (0, 0, body_size[2] / 2))}'
        f"{_shape('box', body_size, (0, 0, body_size[2] / 2), GRIPPER_RGBA)}</link>"
        '<joint name="gripper_joint" type="fixed"><parent link="flange"/>'
        f'<child link="gripper"/>{_origin((0, 0, 0))}</joint>'
    )
    fingers = _finger("left", 1.0) + _finger("right", -1.0)
    doc = f'<?xml version="1.0"?><robot name="ur5e_2f85">{base}{links}{flange}{gripper}{fingers}</robot>'
    # One element per line: PyBullet's URDF reader fails on very long lines (~8 kB).
    return doc.replace("><", ">\n<")


def joint_names() -> list[str]:
    """The six arm joint names in order."""
    return [f"joint{k + 1}" for k in range(6)]
