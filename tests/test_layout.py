"""The scene layout is NumPy-only and lazy: the task imports no PyBullet, importing solves no
IK, derived poses are cached and read-only, and the scene puts the arms where it says."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from geopeg import geometry as g
from geopeg.sim import layout as L
from geopeg.sim import ur5e

# Run in a fresh interpreter: this test process may already have imported PyBullet.
_PROBE = """
import sys
import geopeg.sim.ur5e as ur5e
calls = []
real = ur5e.ik_nearest
ur5e.ik_nearest = lambda *a: calls.append(1) or real(*a)
import geopeg.envs.task, geopeg.envs.config, geopeg.sim.layout
assert "pybullet" not in sys.modules, "the task/config/layout import pulled in pybullet"
import geopeg.sim.scene, geopeg.envs.peg_in_hole
assert not calls, f"importing solved IK {len(calls)} times"
geopeg.sim.layout.show_joints("left")
assert calls, "show_joints did not go through IK"
print("ok")
"""


def test_task_imports_no_pybullet_and_no_import_solves_ik():
    res = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


def test_modules_keep_no_loop_variables_or_import_time_results():
    from geopeg.sim import scene

    for mod in (L, scene):
        leftovers = [n for n in vars(mod) if n in ("_t", "_arr", "arm", "SHOW_JOINTS")]
        assert not leftovers, (mod.__name__, leftovers)


def test_show_joints_cached_read_only_and_reach_the_show_pose():
    for arm in L.ARMS:
        q = L.show_joints(arm)
        assert q is L.show_joints(arm)  # computed once
        with pytest.raises(ValueError):
            q[0] = 0.0
        tr, rot = g.pose_error(L.world_fk(arm, q), L.show_ee(arm))
        assert tr < 1e-9 and rot < 1e-9
        assert np.all(np.abs(q) <= ur5e.LIMITS)


def test_shared_layout_arrays_are_read_only():
    for arr in (L.MEETING_POINT, L.R_INSERT["left"], L.arm_base("right"), L.arm_base_inv("left")):
        with pytest.raises(ValueError):
            arr[0] = 1.0
    assert np.allclose(L.arm_base("left") @ L.arm_base_inv("left"), np.eye(4))
    with pytest.raises(ValueError, match="unknown arm"):
        L.arm_base("middle")


def test_bases_face_the_centre_and_inserts_approach_each_other():
    for arm, sign in (("left", 1.0), ("right", -1.0)):
        base = L.arm_base(arm)
        assert np.allclose(base[:3, 3], [0.0, sign * L.BASE_Y, 0.0])
        r = L.R_INSERT[arm]
        assert np.allclose(r.T @ r, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
        assert np.allclose(r[:, 2], [0.0, -sign, 0.0])  # approach towards the other arm


def test_scene_starts_at_the_layout_show_pose():
    from geopeg.objects import ObjectSpec
    from geopeg.sim.scene import Scene

    sc = Scene(ObjectSpec(), "kinematic", views=("top",), image_size=8)
    try:
        for arm in L.ARMS:
            assert np.array_equal(sc.q[arm], L.show_joints(arm))
            tr, rot = g.pose_error(sc.flange_pose_sim(arm), L.show_ee(arm))
            assert tr < 1e-5 and rot < 1e-5
    finally:
        sc.close()
