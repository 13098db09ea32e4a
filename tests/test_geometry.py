import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from geopeg import geometry as g

quats = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


@settings(max_examples=100, deadline=None)
@given(quats)
def test_quat_matrix_6d_round_trip(q):
    q = g.quat_normalize(np.array(q))
    m = g.quat_to_matrix(q)
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-9)
    q2 = g.matrix_to_quat(m)
    assert np.allclose(q2, q, atol=1e-7) or np.allclose(q2, -q, atol=1e-7)  # q ~ -q
    assert np.allclose(g.gram_schmidt(g.matrix_to_6d(m)), m, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=6, max_size=6))
def test_gram_schmidt_is_rotation(v):
    v = np.array(v)
    if g.rot6d_is_degenerate(v, tol=1e-3):
        return
    r = g.gram_schmidt(v)
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-8)
    assert np.isclose(np.linalg.det(r), 1.0, atol=1e-8)


def test_delta_round_trip():
    rng = np.random.default_rng(0)
    cur = np.concatenate(
        [
            np.concatenate(
                [rng.normal(size=3), g.matrix_to_6d(g.quat_to_matrix(rng.normal(size=4)))]
            )
            for _ in range(2)
        ]
    )
    tgt = np.concatenate(
        [
            np.concatenate(
                [rng.normal(size=3), g.matrix_to_6d(g.quat_to_matrix(rng.normal(size=4)))]
            )
            for _ in range(2)
        ]
    )
    d = g.delta_from_absolute(cur, tgt)
    assert np.allclose(g.absolute_from_delta(cur, d), tgt, atol=1e-9)


def test_interpolation_endpoints_and_midpoint():
    t0 = g.make_transform([0, 0, 0], np.eye(3))
    t1 = g.make_transform([1, 2, 3], g.rot_z(np.pi / 2))
    assert np.allclose(g.interpolate_transform(t0, t1, 0.0), t0)
    assert np.allclose(g.interpolate_transform(t0, t1, 1.0), t1)
    mid = g.interpolate_transform(t0, t1, 0.5)
    assert np.allclose(mid[:3, :3], g.rot_z(np.pi / 4))
    trans, rot = g.pose_error(mid, t1)
    assert np.isclose(rot, np.pi / 4) and np.isclose(trans, np.linalg.norm([0.5, 1, 1.5]))
