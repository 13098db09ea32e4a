"""Rotation representations and losses in torch, batched over leading dimensions.

Same conventions as :mod:`geopeg.geometry` (which is the NumPy reference these are tested
against): quaternions ``xyzw`` with ``w >= 0`` as the canonical sign, 6-D = first two
*columns* of R, ``[R[:, 0], R[:, 1]]``. Everything here is differentiable so the losses can
train a network, and works under bf16 autocast by computing in float32.
"""

from __future__ import annotations

import torch

from geopeg.geometry import quat_matrix_entries

_EPS = 1e-8


def quat_normalize(q: torch.Tensor) -> torch.Tensor:
    """Unit quaternions ``(..., 4)`` xyzw with the sign fixed so that ``w >= 0``."""
    q = q.float()
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    return torch.where(q[..., 3:4] < 0, -q, q)


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` from (not necessarily unit) quaternions ``(..., 4)``."""
    q = q.float()
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    m = torch.stack(quat_matrix_entries(*q.unbind(-1)), dim=-1)
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m: torch.Tensor) -> torch.Tensor:
    """Quaternions ``(..., 4)`` xyzw (``w >= 0``) from rotation matrices ``(..., 3, 3)``.

    Branch-free: each of the four candidate formulas is computed and the one with the
    largest denominator (the numerically stable one) is picked per element.
    """
    m = m.float()
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # 4*x^2, 4*y^2, 4*z^2, 4*w^2 up to the same factor
    diag = torch.stack(
        [1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22, 1 + m00 + m11 + m22],
        dim=-1,
    )
    s = 2 * diag.clamp_min(_EPS).sqrt()  # 4 * |component|
    r21_12, r02_20, r10_01 = (
        m[..., 2, 1] - m[..., 1, 2],
        m[..., 0, 2] - m[..., 2, 0],
        m[..., 1, 0] - m[..., 0, 1],
    )
    r01p, r02p, r12p = (
        m[..., 0, 1] + m[..., 1, 0],
        m[..., 0, 2] + m[..., 2, 0],
        m[..., 1, 2] + m[..., 2, 1],
    )
    cands = torch.stack(
        [
            torch.stack(
                [s[..., 0] / 4, r01p / s[..., 0], r02p / s[..., 0], r21_12 / s[..., 0]], -1
            ),
            torch.stack(
                [r01p / s[..., 1], s[..., 1] / 4, r12p / s[..., 1], r02_20 / s[..., 1]], -1
            ),
            torch.stack(
                [r02p / s[..., 2], r12p / s[..., 2], s[..., 2] / 4, r10_01 / s[..., 2]], -1
            ),
            torch.stack(
                [r21_12 / s[..., 3], r02_20 / s[..., 3], r10_01 / s[..., 3], s[..., 3] / 4], -1
            ),
        ],
        dim=-2,
    )  # (..., 4 candidates, 4)
    best = diag.argmax(dim=-1, keepdim=True)[..., None].expand(*diag.shape[:-1], 1, 4)
    return quat_normalize(cands.gather(-2, best).squeeze(-2))


def matrix_to_6d(m: torch.Tensor) -> torch.Tensor:
    """6-D rotation ``(..., 6)``: the first two columns of ``m (..., 3, 3)``."""
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def gram_schmidt(d6: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` (orthonormal, det +1) from any 6-D vectors ``(..., 6)``."""
    d6 = d6.float()
    a, b = d6[..., 0:3], d6[..., 3:6]
    c1 = a / a.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    b = b - (c1 * b).sum(-1, keepdim=True) * c1
    c2 = b / b.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    c3 = torch.linalg.cross(c1, c2, dim=-1)
    return torch.stack([c1, c2, c3], dim=-1)


def sixd_to_quat(d6: torch.Tensor) -> torch.Tensor:
    """Quaternions ``(..., 4)`` from 6-D vectors ``(..., 6)`` (via Gram-Schmidt)."""
    return matrix_to_quat(gram_schmidt(d6))


def quat_to_6d(q: torch.Tensor) -> torch.Tensor:
    """6-D vectors ``(..., 6)`` from quaternions ``(..., 4)``."""
    return matrix_to_6d(quat_to_matrix(q))


# --- losses (per element: shape (...) ; callers take the mean) -------------------


def frobenius_loss(r_pred: torch.Tensor, r_true: torch.Tensor) -> torch.Tensor:
    """Squared Frobenius distance ``(...)`` between rotation matrices ``(..., 3, 3)``."""
    return (r_pred.float() - r_true.float()).square().sum(dim=(-2, -1))


def geodesic_loss(r_pred: torch.Tensor, r_true: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Rotation angle ``(...)`` in radians of ``r_pred^T r_true`` (both ``(..., 3, 3)``).

    The cosine is clamped away from +-1 because d/dx acos(x) is infinite there; at the
    identity the loss is then ~sqrt(2 eps) instead of exactly 0.
    """
    rel = r_pred.float().transpose(-2, -1) @ r_true.float()
    cos = (rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2
    return torch.acos(cos.clamp(-1 + eps, 1 - eps))


# --- two-arm delta actions (torch twin of geometry.delta_from_absolute) --------


def delta_from_absolute(current18: torch.Tensor, target18: torch.Tensor) -> torch.Tensor:
    """Delta ``(..., 18)``: per arm ``xyz_t - xyz_c`` and the 6-D of ``R_t @ R_c^T``."""
    out = []
    for arm in (slice(0, 9), slice(9, 18)):
        cur, tgt = current18[..., arm].float(), target18[..., arm].float()
        r_c, r_t = gram_schmidt(cur[..., 3:9]), gram_schmidt(tgt[..., 3:9])
        out += [tgt[..., :3] - cur[..., :3], matrix_to_6d(r_t @ r_c.transpose(-2, -1))]
    return torch.cat(out, dim=-1)


def absolute_from_delta(current18: torch.Tensor, delta18: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`delta_from_absolute`: absolute ``(..., 18)`` targets."""
    out = []
    for arm in (slice(0, 9), slice(9, 18)):
        cur, d = current18[..., arm].float(), delta18[..., arm].float()
        r_c, r_d = gram_schmidt(cur[..., 3:9]), gram_schmidt(d[..., 3:9])
        out += [cur[..., :3] + d[..., :3], matrix_to_6d(r_d @ r_c)]
    return torch.cat(out, dim=-1)
