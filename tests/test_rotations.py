"""Torch rotation utilities: round trips, Gram-Schmidt, losses, and agreement with the
NumPy reference in geopeg.geometry."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from geopeg import geometry
from geopeg.policies import rotations as R

finite = st.floats(-1.0, 1.0, allow_nan=False, width=64)
quats = arrays(np.float64, (4,), elements=finite).filter(lambda q: np.linalg.norm(q) > 0.1)


def _sin_between(d: np.ndarray) -> float:
    a, b = d[:3], d[3:]
    return float(np.linalg.norm(np.cross(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b)))


# Float32 Gram-Schmidt loses about eps32 / sin(angle between the two vectors) of
# orthogonality; inputs closer than ~3 degrees to parallel are degenerate (the env refuses
# them) and would only test float32's precision, not the code.
sixds = arrays(np.float64, (6,), elements=finite).filter(
    lambda d: min(np.linalg.norm(d[:3]), np.linalg.norm(d[3:])) > 0.1 and _sin_between(d) > 0.05
)


def t(x: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(x, dtype=torch.float32)


@settings(max_examples=200, deadline=None)
@given(quats)
def test_quat_matrix_round_trip(q):
    qn = geometry.quat_normalize(q)
    back = R.matrix_to_quat(R.quat_to_matrix(t(q))).double().numpy()
    # q and -q are the same rotation; both sides are canonicalised to w >= 0 except at w ~ 0.
    assert min(np.abs(back - qn).max(), np.abs(back + qn).max()) < 1e-4
    np.testing.assert_allclose(
        R.quat_to_matrix(t(q)).numpy(), geometry.quat_to_matrix(q), atol=1e-5
    )


@settings(max_examples=200, deadline=None)
@given(sixds)
def test_gram_schmidt_orthonormal_det_plus_one(d6):
    m = R.gram_schmidt(t(d6)).double().numpy()
    np.testing.assert_allclose(m.T @ m, np.eye(3), atol=1e-5)
    assert abs(np.linalg.det(m) - 1) < 1e-5
    np.testing.assert_allclose(m, geometry.gram_schmidt(d6), atol=1e-5)
    # 6-D of an orthonormalised matrix maps back to the same matrix.
    np.testing.assert_allclose(R.gram_schmidt(R.matrix_to_6d(t(m))).numpy(), m, atol=1e-5)


@settings(max_examples=100, deadline=None)
@given(quats)
def test_quat_6d_round_trip(q):
    back = R.sixd_to_quat(R.quat_to_6d(t(q))).double().numpy()
    qn = geometry.quat_normalize(q)
    assert min(np.abs(back - qn).max(), np.abs(back + qn).max()) < 1e-4


@settings(max_examples=100, deadline=None)
@given(quats, quats)
def test_losses_zero_at_identity_and_positive_elsewhere(q1, q2):
    m1, m2 = R.quat_to_matrix(t(q1)), R.quat_to_matrix(t(q2))
    assert float(R.frobenius_loss(m1, m1)) < 1e-10
    assert float(R.geodesic_loss(m1, m1)) < 3e-3  # sqrt(2 * eps) from the clamp
    angle = geometry.rotation_angle(geometry.quat_to_matrix(q1).T @ geometry.quat_to_matrix(q2))
    assert abs(float(R.geodesic_loss(m1, m2, eps=0.0)) - angle) < 2e-3
    # Frobenius distance of rotations = 8 sin^2(angle / 2) = 4 (1 - cos angle).
    assert abs(float(R.frobenius_loss(m1, m2)) - 4 * (1 - np.cos(angle))) < 1e-3


def test_geodesic_loss_has_finite_gradient_at_identity():
    d6 = torch.tensor([1.0, 0, 0, 0, 1, 0], requires_grad=True)
    R.geodesic_loss(R.gram_schmidt(d6), torch.eye(3)).backward()
    assert torch.isfinite(d6.grad).all()


def test_delta_matches_geometry_and_inverts():
    rng = np.random.default_rng(0)
    cur, tgt = [], []
    for _ in range(5):
        v = []
        for _ in range(2):
            m = geometry.quat_to_matrix(rng.normal(size=4))
            v.append(np.concatenate([rng.normal(size=3), geometry.matrix_to_6d(m)]))
        cur.append(np.concatenate(v))
        tgt.append(cur[-1] + 0.1 * rng.normal(size=18))
    cur, tgt = np.array(cur), np.array(tgt)
    delta = R.delta_from_absolute(t(cur), t(tgt)).double().numpy()
    for i in range(5):
        np.testing.assert_allclose(
            delta[i], geometry.delta_from_absolute(cur[i], tgt[i]), atol=1e-5
        )
    back = R.absolute_from_delta(t(cur), t(delta)).double().numpy()
    for i in range(5):
        expect = geometry.absolute_from_delta(cur[i], geometry.delta_from_absolute(cur[i], tgt[i]))
        np.testing.assert_allclose(back[i], expect, atol=1e-5)
