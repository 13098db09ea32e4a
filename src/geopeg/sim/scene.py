"""The dual-UR5e PyBullet scene: common base, two arms with grippers, a peg/hole pair, cameras.

Where things stand (arm bases, the meeting point, the show pose) is ``geopeg.sim.layout``,
which needs no PyBullet; this module builds and steps the PyBullet world from it.

Arms are driven as ideal joint-position servos: each physics substep the joints are set to
the next point of a straight joint-space path towards the IK target (at most ``pi`` rad/s per
joint), so proprioception is exact and deterministic. What differs between the two modes is
the blocks:

- ``contact``: the blocks are dynamic bodies held by fixed constraints of finite strength
  (``GRIP_FORCE``) at their in-hand pose; only peg and hole collide (convex pieces), so an
  insertion really happens, or the blocks jam and slip in the hand.
- ``kinematic``: the blocks are placed at ``ee @ T_ee_obj`` each step and never collide; no
  physics steps are run at all (the paper's protocol).

Gravity is zero: the arms are servoed kinematically and the blocks are always held, so gravity
would only sag the blocks in their grip constraints.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from geopeg import geometry as g
from geopeg.objects import ObjectSpec, Shape, export_pair, load_body
from geopeg.sim import ur5e
from geopeg.sim.cameras import Cameras
from geopeg.sim.layout import ARMS, BASE_Y, DT, SUBSTEPS, VIEWS, arm_base, show_joints, world_fk
from geopeg.sim.robot_urdf import FINGER_MAX, joint_names, ur5e_gripper_urdf

GRIP_FORCE = 60.0  # N: max force of each grip constraint (finite, so a jammed block slips)
BLOCK_FRICTION = 0.3
COLLISION_MARGIN = 0.0002  # m; Bullet's default hull margin would eat ~2 mm of depth and clearance
_ZERO_VEL = [[0.0]] * 6


@dataclass
class _Pair:
    shape: Shape
    peg: int
    hole: int


class Scene:
    """One PyBullet client (DIRECT) holding the whole scene. Bodies are loaded once."""

    def __init__(
        self,
        spec: ObjectSpec,
        physics: str = "contact",
        views: tuple[str, ...] = VIEWS,
        image_size: int = 224,
        renderer: str = "tiny",
    ) -> None:
        self.spec, self.physics = spec, physics
        self.cid = p.connect(p.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="geopeg_scene_")
        c = self.cid
        p.setTimeStep(DT, physicsClientId=c)
        p.setGravity(0, 0, 0, physicsClientId=c)
        p.setPhysicsEngineParameter(
            numSolverIterations=50, deterministicOverlappingPairs=1, physicsClientId=c
        )
        self._table()
        urdf = Path(self._tmp.name) / "ur5e_2f85.urdf"
        urdf.write_text(ur5e_gripper_urdf())
        self.arm_ids: dict[str, int] = {}
        for arm in ARMS:
            pos, quat = g.transform_to_pose(arm_base(arm))
            body = p.loadURDF(str(urdf), pos, quat, useFixedBase=True, physicsClientId=c)
            self.arm_ids[arm] = body
            for link in range(-1, p.getNumJoints(body, physicsClientId=c)):
                p.setCollisionFilterGroupMask(body, link, 0, 0, physicsClientId=c)
        names = {
            p.getJointInfo(self.arm_ids["left"], j, physicsClientId=c)[1].decode(): j
            for j in range(p.getNumJoints(self.arm_ids["left"], physicsClientId=c))
        }
        self.arm_joints = [names[n] for n in joint_names()]
        self.finger_joints = [names["left_finger_joint"], names["right_finger_joint"]]
        self.flange_link = names["flange_joint"]
        self.q = {arm: show_joints(arm).copy() for arm in ARMS}
        self.width = {arm: 2 * FINGER_MAX for arm in ARMS}
        self._pairs: dict[str, _Pair] = {}
        self.pair: _Pair | None = None
        self.held: dict[str, int] = {}  # arm -> block body id
        self.t_ee_obj: dict[str, np.ndarray] = {}
        self._constraints: list[int] = []
        self._inertial: dict[int, np.ndarray] = {}
        self.cameras = Cameras(c, views, image_size, renderer)
        for arm in ARMS:
            self._set_arm(arm, self.q[arm])

    # ------------------------------------------------------------------ building
    def _table(self) -> None:
        # A narrow common base beam under both arms rather than a full table: TinyRenderer's
        # cost is dominated by filled pixels, and a table filling every view doubled it.
        c = self.cid
        half = [0.12, BASE_Y + 0.15, 0.02]
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.5, 0.45, 1], physicsClientId=c
        )
        self.table = p.createMultiBody(0, -1, vis, basePosition=[0, 0, -half[2]], physicsClientId=c)

    def preload(self, shapes: list[Shape]) -> None:
        """Build and load every shape's bodies now (a one-off per process) instead of at each
        shape's first reset, so that a long-running worker's per-episode cost is steady."""
        for shape in shapes:
            self._load_pair(shape)

    def _load_pair(self, shape: Shape) -> _Pair:
        """Load (once per shape) the peg and hole bodies; they stay cached, parked out of view."""
        if shape.label in self._pairs:
            return self._pairs[shape.label]
        paths = export_pair(shape, self.spec, Path(self._tmp.name) / "objects")
        ids = []
        for key in ("peg_urdf", "hole_urdf"):
            body, _ = load_body(paths[key], self.cid, collision_margin=COLLISION_MARGIN)
            p.changeDynamics(
                body, -1, lateralFriction=BLOCK_FRICTION, linearDamping=0.0,
                angularDamping=0.0, physicsClientId=self.cid,
            )  # fmt: skip
            info = p.getDynamicsInfo(body, -1, physicsClientId=self.cid)
            # PyBullet's base pose is the inertial frame; keep link -> inertial to convert.
            self._inertial[body] = g.make_transform(info[3], info[4])
            ids.append(body)
        pair = _Pair(shape, ids[0], ids[1])
        self._pairs[shape.label] = pair
        self._park(pair)
        return pair

    def _park(self, pair: _Pair) -> None:
        for k, body in enumerate((pair.peg, pair.hole)):
            p.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=self.cid)
            self._set_body(body, g.make_transform([5.0 + len(self._pairs), k, -5.0], np.eye(3)))

    # ------------------------------------------------------------------ state
    def _set_arm(
        self, arm: str, q: np.ndarray, qd: np.ndarray | None = None, fingers: bool = True
    ) -> None:
        body, c = self.arm_ids[arm], self.cid
        vel = _ZERO_VEL if qd is None else np.asarray(qd, np.float64).reshape(6, 1).tolist()
        p.resetJointStatesMultiDof(
            body, self.arm_joints, np.asarray(q, np.float64).reshape(6, 1).tolist(), vel,
            physicsClientId=c,
        )  # fmt: skip
        if fingers:
            half = self.width[arm] / 2
            p.resetJointStatesMultiDof(
                body, self.finger_joints, [[half], [half]], [[0.0], [0.0]], physicsClientId=c
            )

    def _set_body(self, body: int, t_world_link: np.ndarray) -> None:
        pos, quat = g.transform_to_pose(t_world_link @ self._inertial[body])
        p.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=self.cid)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)

    def body_pose(self, body: int) -> np.ndarray:
        """World pose ``(4, 4)`` of a block's link frame (cube centre, feature face +Z)."""
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=self.cid)
        return g.make_transform(pos, quat) @ g.invert_transform(self._inertial[body])

    def ee_pose(self, arm: str) -> np.ndarray:
        """World ee (flange) pose ``(4, 4)`` from the current joints (exact FK)."""
        return world_fk(arm, self.q[arm])

    def flange_pose_sim(self, arm: str) -> np.ndarray:
        """The flange pose as PyBullet computes it (to check the URDF against ``ur5e.fk``)."""
        st = p.getLinkState(
            self.arm_ids[arm], self.flange_link, computeForwardKinematics=True,
            physicsClientId=self.cid,
        )  # fmt: skip
        return g.make_transform(st[4], st[5])

    def reset(self, shape: Shape, peg_arm: str, t_ee_obj: dict[str, np.ndarray]) -> None:
        """Arms at the show joints, the shape's blocks in hand at ``t_ee_obj[arm]`` (4, 4)."""
        c = self.cid
        for cid in self._constraints:
            p.removeConstraint(cid, physicsClientId=c)
        self._constraints = []
        if self.pair is not None:
            self._park(self.pair)
        self.pair = self._load_pair(shape)
        hole_arm = "right" if peg_arm == "left" else "left"
        self.held = {peg_arm: self.pair.peg, hole_arm: self.pair.hole}
        self.t_ee_obj = {arm: np.asarray(t_ee_obj[arm], dtype=np.float64) for arm in ARMS}
        self.width = {arm: self.spec.cube for arm in ARMS}
        for arm in ARMS:
            self.q[arm] = show_joints(arm).copy()
            self._set_arm(arm, self.q[arm])
            body = self.held[arm]
            self._set_body(body, self.ee_pose(arm) @ self.t_ee_obj[arm])
        if self.physics == "contact":
            # Only the two blocks collide, with each other.
            for body in (self.pair.peg, self.pair.hole):
                p.setCollisionFilterGroupMask(body, -1, 1, 1, physicsClientId=c)
            for arm in ARMS:
                self._constraints.append(self._grip(arm))

    def _grip(self, arm: str) -> int:
        """Fixed constraint flange -> block inertial frame at the in-hand pose, finite force."""
        body = self.held[arm]
        t = self.t_ee_obj[arm] @ self._inertial[body]
        pos, quat = g.transform_to_pose(t)
        cid = p.createConstraint(
            self.arm_ids[arm], self.flange_link, body, -1, p.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=pos, childFramePosition=[0, 0, 0],
            parentFrameOrientation=quat, physicsClientId=self.cid,
        )  # fmt: skip
        p.changeConstraint(cid, maxForce=GRIP_FORCE, erp=0.8, physicsClientId=self.cid)
        return cid

    # ------------------------------------------------------------------ stepping
    def step(self, q_target: dict[str, np.ndarray]) -> None:
        """One policy step: joints move straight to ``q_target`` (velocity-limited)."""
        q0 = {arm: self.q[arm].copy() for arm in ARMS}
        dq = {}
        for arm in ARMS:
            d = np.asarray(q_target[arm], dtype=np.float64) - q0[arm]
            # Uniform scaling keeps the joint-space path straight under the velocity limit.
            scale = np.max(np.abs(d)) / (ur5e.MAX_VELOCITY * DT * SUBSTEPS)
            dq[arm] = d / max(1.0, scale)
        if self.physics == "kinematic":
            for arm in ARMS:
                self.q[arm] = q0[arm] + dq[arm]
                self._set_arm(arm, self.q[arm])
                self._set_body(self.held[arm], self.ee_pose(arm) @ self.t_ee_obj[arm])
            return
        for k in range(1, SUBSTEPS + 1):
            for arm in ARMS:
                self.q[arm] = q0[arm] + dq[arm] * (k / SUBSTEPS)
                self._set_arm(arm, self.q[arm], dq[arm] / (DT * SUBSTEPS), fingers=False)
            p.stepSimulation(physicsClientId=self.cid)
        for arm in ARMS:
            self.q[arm] = q0[arm] + dq[arm]
            self._set_arm(arm, self.q[arm])  # servo at rest at the end of the step

    def block_poses(self) -> dict[str, np.ndarray]:
        """World poses ``(4, 4)`` of the ``"peg"`` and ``"hole"`` link frames."""
        assert self.pair is not None, "call reset() first"
        return {"peg": self.body_pose(self.pair.peg), "hole": self.body_pose(self.pair.hole)}

    def render(self) -> dict[str, np.ndarray]:
        """One uint8 ``(H, W, 3)`` image per configured view."""
        return self.cameras.render({arm: self.ee_pose(arm) for arm in ARMS})

    def close(self) -> None:
        if self.cid is not None and p.isConnected(self.cid):
            p.disconnect(self.cid)
        self.cid = None
        self._tmp.cleanup()
