"""geopeg.sim: UR5e kinematics, the generated URDF, reachability and the cameras."""

import itertools

import numpy as np
import pybullet as p
import pytest

from geopeg import geometry as g
from geopeg.envs import task
from geopeg.envs.config import ALIGN_RULES
from geopeg.errors import GeopegError
from geopeg.objects.bodies import ObjectSpec
from geopeg.objects.shapes import make_shape
from geopeg.sim import layout as L
from geopeg.sim import scene as S
from geopeg.sim import ur5e
from geopeg.sim.cameras import TOP_EYE, TOP_FOV, TOP_TARGET, Cameras


def test_ik_recovers_random_joints():
    rng = np.random.default_rng(0)
    for _ in range(300):
        q = rng.uniform(-np.pi, np.pi, 6)
        t = ur5e.fk(q)
        sols = ur5e.ik_all(t)
        assert len(sols) >= 1
        for s in sols:
            assert np.allclose(ur5e.fk(s), t, atol=1e-6)
        assert np.allclose(ur5e.ik_nearest(t, q), q, atol=1e-6)


def test_ik_out_of_reach_is_none():
    assert ur5e.ik_nearest(g.make_transform([2.0, 0, 0], np.eye(3)), np.zeros(6)) is None


@pytest.fixture(scope="module")
def scene():
    sc = S.Scene(ObjectSpec(), "contact", views=("top", "left_wrist"), image_size=32)
    yield sc
    sc.close()


def test_urdf_flange_matches_dh_fk(scene):
    rng = np.random.default_rng(1)
    for _ in range(10):
        for arm in L.ARMS:
            scene.q[arm] = rng.uniform(-np.pi, np.pi, 6)
            scene._set_arm(arm, scene.q[arm])
            tr, rot = g.pose_error(scene.ee_pose(arm), scene.flange_pose_sim(arm))
            assert tr < 1e-6 and rot < 1e-6


def test_render_sizes_and_views(scene):
    scene.reset(make_shape("plus"), "left", {a: task.grasp_transform(0, 0, 0, 0) for a in L.ARMS})
    ims = scene.render()
    assert set(ims) == {"top", "left_wrist"}
    for im in ims.values():
        assert im.shape == (32, 32, 3) and im.dtype == np.uint8 and im.std() > 0


def test_unknown_view_and_renderer_rejected():
    with pytest.raises(GeopegError, match="unknown view"):
        Cameras(0, ("side",), 32, "tiny")
    with pytest.raises(GeopegError, match="renderer"):
        Cameras(0, ("top",), 32, "vulkan")


def _project_top(points: np.ndarray) -> np.ndarray:
    """Pixel coordinates in [0, 1]^2 of world points (N, 3) in the top camera."""
    view = np.array(p.computeViewMatrix(TOP_EYE, TOP_TARGET, [1, 0, 0])).reshape(4, 4).T
    proj = np.array(p.computeProjectionMatrixFOV(TOP_FOV, 1.0, 0.02, 3.0)).reshape(4, 4).T
    h = proj @ view @ np.c_[points, np.ones(len(points))].T
    return ((h[:2] / h[3]).T + 1) / 2


def _extreme_episodes(shape_name: str, n: int = 12):
    """``n`` episodes drawn from the corners of the XZTYZR grasp ranges (both peg arms)."""
    shape = make_shape(shape_name)
    r = np.radians(11.25)
    combos = list(
        itertools.product(
            L.ARMS, (-0.01, 0.01), (-0.01, 0.01), (-r, r), shape.zr_turns, shape.zr_turns
        )
    )
    rng = np.random.default_rng(0)
    for i in rng.choice(len(combos), n, replace=False):
        peg_arm, xt, zt, yr, zl, zr = combos[i]
        grasp = {
            "left": {"xt": xt, "zt": zt, "yr": yr, "zr": zl},
            "right": {"xt": -xt, "zt": -zt, "yr": -yr, "zr": zr},
        }
        yield task.Episode(shape, peg_arm, grasp)


def test_show_align_insert_reachable_with_margin_and_visible():
    spec = ObjectSpec()
    corners = np.array(list(itertools.product((-0.04, 0.04), repeat=3)))
    for ep, align in itertools.product(_extreme_episodes("arrow"), ALIGN_RULES):
        poses = {"show": {a: L.show_ee(a) for a in L.ARMS}}
        for sep in (0.0, 0.15, 0.17):  # 0.17: the align pose plus 2 cm margin
            poses[sep] = task.insert_targets(ep, spec, sep, align)
        for name, targets in poses.items():
            for arm, t in targets.items():
                for dx in itertools.product((-0.02, 0.02), repeat=3):  # jitter + margin
                    shifted = g.make_transform(t[:3, 3] + np.array(dx), t[:3, :3])
                    q = L.world_ik(arm, shifted, L.show_joints(arm))
                    assert q is not None, (name, arm, dx)
                    assert np.all(np.abs(q) < ur5e.LIMITS - 0.2)
                obj = t @ ep.t_ee_obj(arm)
                uv = _project_top((obj[:3, :3] @ corners.T).T + obj[:3, 3])
                assert np.all((uv > 0.02) & (uv < 0.98)), (name, arm)


def test_blocks_follow_grip_in_contact_mode(scene):
    t = {a: task.grasp_transform(0.005, -0.005, 0.1, 1) for a in L.ARMS}
    scene.reset(make_shape("key"), "right", t)
    target = {a: scene.q[a] + 0.2 for a in L.ARMS}
    for _ in range(3):
        scene.step(target)
    scene.step({a: scene.q[a] for a in L.ARMS})  # settle
    for arm in L.ARMS:
        tr, rot = g.pose_error(scene.body_pose(scene.held[arm]), scene.ee_pose(arm) @ t[arm])
        assert tr < 2e-3 and rot < 0.02


def test_urdf_loads_for_any_line_length(tmp_path):
    # Regression: PyBullet's reader failed on the whole URDF written as one ~9 kB line.
    from geopeg.sim.robot_urdf import ur5e_gripper_urdf

    text = ur5e_gripper_urdf()
    assert max(len(line) for line in text.splitlines()) < 400
    f = tmp_path / "arm.urdf"
    f.write_text(text)
    c = p.connect(p.DIRECT)
    try:
        assert p.loadURDF(str(f), physicsClientId=c) >= 0
    finally:
        p.disconnect(c)
