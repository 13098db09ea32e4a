"""Rigid-body geometry in NumPy, shared by every stage.

Conventions (the whole package uses them):
- units are metres and radians;
- quaternions are ``xyzw`` (PyBullet's order);
- a pose is ``(pos (3,), quat (4,))`` or a homogeneous matrix ``(4, 4)``;
- the 6-D rotation is the first two *columns* of the rotation matrix,
  ``[R[:, 0], R[:, 1]]`` flattened to ``(6,)`` (Zhou et al., 2019);
- a "vec9" pose is ``xyz + 6-D`` and the two-arm vector is
  ``[left vec9, right vec9]`` of shape ``(18,)``.

Everything accepts leading batch dimensions: ``(..., 4)`` quaternions,
``(..., 3, 3)`` matrices, ``(..., 6)`` 6-D vectors.
"""

from __future__ import annotations

from typing import Any

import numpy as np

_EPS = 1e-12


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(..., 4)`` xyzw, sign fixed so that ``w >= 0``."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)
    return np.where(q[..., 3:4] < 0, -q, q)


def quat_matrix_entries(x: Any, y: Any, z: Any, w: Any) -> list[Any]:
    """The nine entries (row-major) of the rotation matrix of the unit quaternion xyzw, for
    numpy arrays and torch tensors alike (arithmetic only): one formula for both."""
    return [
        1 - 2 * (y * y + z * z),
        2 * (x * y - z * w),
        2 * (x * z + y * w),
        2 * (x * y + z * w),
        1 - 2 * (x * x + z * z),
        2 * (y * z - x * w),
        2 * (x * z - y * w),
        2 * (y * z + x * w),
        1 - 2 * (x * x + y * y),
    ]


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from quaternions ``(..., 4)`` xyzw."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)
    m = np.stack(quat_matrix_entries(q[..., 0], q[..., 1], q[..., 2], q[..., 3]), axis=-1)
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Quaternions ``(..., 4)`` xyzw (``w >= 0``) from rotation matrices ``(..., 3, 3)``.

    Uses the numerically stable branch on the largest diagonal term.
    """
    m = np.asarray(m, dtype=np.float64)
    batch = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    out = np.empty((m.shape[0], 4))
    for i, r in enumerate(m):
        tr = r[0, 0] + r[1, 1] + r[2, 2]
        if tr > 0:
            s = np.sqrt(tr + 1.0) * 2
            out[i] = [
                (r[2, 1] - r[1, 2]) / s,
                (r[0, 2] - r[2, 0]) / s,
                (r[1, 0] - r[0, 1]) / s,
                s / 4,
            ]
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
            out[i] = [
                s / 4,
                (r[0, 1] + r[1, 0]) / s,
                (r[0, 2] + r[2, 0]) / s,
                (r[2, 1] - r[1, 2]) / s,
            ]
        elif r[1, 1] > r[2, 2]:
            s = np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
            out[i] = [
                (r[0, 1] + r[1, 0]) / s,
                s / 4,
                (r[1, 2] + r[2, 1]) / s,
                (r[0, 2] - r[2, 0]) / s,
            ]
        else:
            s = np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
            out[i] = [
                (r[0, 2] + r[2, 0]) / s,
                (r[1, 2] + r[2, 1]) / s,
                s / 4,
                (r[1, 0] - r[0, 1]) / s,
            ]
    return quat_normalize(out.reshape(batch + (4,)))


def matrix_to_6d(m: np.ndarray) -> np.ndarray:
    """6-D rotation ``(..., 6)``: first two columns of ``m (..., 3, 3)``, column-major."""
    m = np.asarray(m, dtype=np.float64)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def gram_schmidt(d6: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from any 6-D vectors ``(..., 6)``.

    Column 1 is the normalised first 3-vector, column 2 the second made
    orthogonal to it, column 3 their cross product, so ``det = +1``.
    """
    d6 = np.asarray(d6, dtype=np.float64)
    a, b = d6[..., 0:3], d6[..., 3:6]
    c1 = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), _EPS)
    b = b - np.sum(c1 * b, axis=-1, keepdims=True) * c1
    c2 = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), _EPS)
    c3 = np.cross(c1, c2)
    return np.stack([c1, c2, c3], axis=-1)


def rot6d_is_degenerate(d6: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """True where a 6-D vector ``(..., 6)`` has no well-defined rotation."""
    d6 = np.asarray(d6, dtype=np.float64)
    a, b = d6[..., 0:3], d6[..., 3:6]
    return np.linalg.norm(np.cross(a, b), axis=-1) < tol


def axis_angle_to_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation ``(3, 3)`` by ``angle`` radians about ``axis (3,)`` (Rodrigues)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / max(np.linalg.norm(axis), _EPS)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def rot_x(a: float) -> np.ndarray:
    """Rotation ``(3, 3)`` about x by ``a`` radians."""
    return axis_angle_to_matrix([1.0, 0.0, 0.0], a)


def rot_y(a: float) -> np.ndarray:
    """Rotation ``(3, 3)`` about y by ``a`` radians."""
    return axis_angle_to_matrix([0.0, 1.0, 0.0], a)


def rot_z(a: float) -> np.ndarray:
    """Rotation ``(3, 3)`` about z by ``a`` radians."""
    return axis_angle_to_matrix([0.0, 0.0, 1.0], a)


def rotation_angle(m: np.ndarray) -> np.ndarray:
    """Angle in radians ``(...)`` of rotation matrices ``(..., 3, 3)``."""
    m = np.asarray(m, dtype=np.float64)
    cos = (np.trace(m, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def make_transform(pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Homogeneous ``(4, 4)`` from ``pos (3,)`` and a ``(3, 3)`` matrix or ``(4,)`` quaternion."""
    rot = np.asarray(rot, dtype=np.float64)
    if rot.shape == (4,):
        rot = quat_to_matrix(rot)
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = np.asarray(pos, dtype=np.float64)
    return t


def invert_transform(t: np.ndarray) -> np.ndarray:
    """Inverse of a rigid ``(4, 4)`` transform."""
    t = np.asarray(t, dtype=np.float64)
    inv = np.eye(4)
    inv[:3, :3] = t[:3, :3].T
    inv[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return inv


def transform_to_pose(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(pos (3,), quat (4,) xyzw)`` from a ``(4, 4)`` transform."""
    t = np.asarray(t, dtype=np.float64)
    return t[:3, 3].copy(), matrix_to_quat(t[:3, :3])


def transform_to_vec9(t: np.ndarray) -> np.ndarray:
    """``xyz + 6-D`` vector ``(9,)`` from a ``(4, 4)`` transform."""
    t = np.asarray(t, dtype=np.float64)
    return np.concatenate([t[:3, 3], matrix_to_6d(t[:3, :3])])


def vec9_to_transform(v: np.ndarray) -> np.ndarray:
    """``(4, 4)`` transform from an ``xyz + 6-D`` vector ``(9,)`` (Gram-Schmidt applied)."""
    v = np.asarray(v, dtype=np.float64)
    return make_transform(v[:3], gram_schmidt(v[3:9]))


def pose_error(t_a: np.ndarray, t_b: np.ndarray) -> tuple[float, float]:
    """Translation (m) and rotation (rad) distance between two ``(4, 4)`` transforms."""
    t_a, t_b = np.asarray(t_a), np.asarray(t_b)
    trans = float(np.linalg.norm(t_a[:3, 3] - t_b[:3, 3]))
    rot = float(rotation_angle(t_a[:3, :3].T @ t_b[:3, :3]))
    return trans, rot


def slerp_matrix(r0: np.ndarray, r1: np.ndarray, s: float) -> np.ndarray:
    """Geodesic interpolation between rotations ``(3, 3)`` at fraction ``s`` in [0, 1]."""
    rel = np.asarray(r0).T @ np.asarray(r1)
    angle = float(rotation_angle(rel))
    if angle < 1e-9:
        return np.asarray(r0, dtype=np.float64).copy()
    if np.pi - angle < 1e-6:
        # Axis from the symmetric part when the turn is (nearly) a half turn.
        w, v = np.linalg.eigh((rel + rel.T) / 2)
        axis = v[:, np.argmax(w)]
    else:
        axis = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    return np.asarray(r0) @ axis_angle_to_matrix(axis, s * angle)


def interpolate_transform(t0: np.ndarray, t1: np.ndarray, s: float) -> np.ndarray:
    """Straight-line position and geodesic rotation between two ``(4, 4)`` poses."""
    t0, t1 = np.asarray(t0), np.asarray(t1)
    return make_transform(
        (1 - s) * t0[:3, 3] + s * t1[:3, 3], slerp_matrix(t0[:3, :3], t1[:3, :3], s)
    )


# --- two-arm 18-D vectors ------------------------------------------------------


def split_arms(v18: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(..., 18)`` -> left ``(..., 9)``, right ``(..., 9)``."""
    v18 = np.asarray(v18)
    return v18[..., :9], v18[..., 9:18]


def delta_from_absolute(current18: np.ndarray, target18: np.ndarray) -> np.ndarray:
    """Delta action ``(18,)``: per arm ``target_xyz - current_xyz`` (world frame) and the
    6-D of ``R_delta = R_target @ R_current.T`` (a world-frame rotation)."""
    out = []
    for cur, tgt in zip(split_arms(current18), split_arms(target18), strict=True):
        r_cur, r_tgt = gram_schmidt(cur[3:9]), gram_schmidt(tgt[3:9])
        out.append(np.concatenate([tgt[:3] - cur[:3], matrix_to_6d(r_tgt @ r_cur.T)]))
    return np.concatenate(out)


def absolute_from_delta(current18: np.ndarray, delta18: np.ndarray) -> np.ndarray:
    """Inverse of :func:`delta_from_absolute`: the absolute 18-D target."""
    out = []
    for cur, d in zip(split_arms(current18), split_arms(delta18), strict=True):
        r_cur, r_d = gram_schmidt(cur[3:9]), gram_schmidt(d[3:9])
        out.append(np.concatenate([cur[:3] + d[:3], matrix_to_6d(r_d @ r_cur)]))
    return np.concatenate(out)
