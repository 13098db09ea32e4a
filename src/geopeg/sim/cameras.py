"""The three RGB cameras: a fixed top camera and one camera on each wrist.

- ``top``: 1.45 m above the table looking straight down at the meeting point, 45 deg vertical
  field of view (RealSense L515), image up = world +X, so the left arm is on the image left.
- ``left_wrist`` / ``right_wrist``: mounted ``WRIST_MOUNT`` in the ee frame (~0.15 m from the
  flange, above the gripper on the ee -X side), looking along the approach axis at a point
  0.5 m ahead, 60 deg field of view.

Images are square ``(size, size, 3)`` uint8, rendered directly at that size. TinyRenderer
(CPU, no system libraries) is the default; ``renderer="egl"`` loads PyBullet's EGL plugin.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from geopeg.errors import GeopegError
from geopeg.sim.layout import VIEWS

TOP_EYE = np.array([0.0, 0.0, 1.45])
TOP_TARGET = np.array([0.0, 0.0, 0.40])
TOP_FOV = 45.0
WRIST_FOV = 60.0
WRIST_MOUNT = np.array([-0.11, 0.0, 0.10])  # ee frame; |.| = 0.149 m
WRIST_LOOK = np.array([0.0, 0.0, 0.50])  # ee frame point the wrist camera looks at
NEAR, FAR = 0.02, 3.0


class Cameras:
    """Renders the configured views of one PyBullet client."""

    def __init__(self, cid: int, views: tuple[str, ...], size: int, renderer: str) -> None:
        unknown = [v for v in views if v not in VIEWS]
        if unknown:
            raise GeopegError(f"unknown view(s) {unknown}; valid views: {', '.join(VIEWS)}")
        self.cid, self.views, self.size = cid, tuple(views), int(size)
        self.renderer = p.ER_TINY_RENDERER
        if renderer == "egl":
            self._load_egl()
            self.renderer = p.ER_BULLET_HARDWARE_OPENGL
        elif renderer != "tiny":
            raise GeopegError(f"unknown renderer {renderer!r}; use 'tiny' or 'egl'")
        self.top_view = p.computeViewMatrix(TOP_EYE, TOP_TARGET, [1, 0, 0])
        self.top_proj = p.computeProjectionMatrixFOV(TOP_FOV, 1.0, NEAR, FAR)
        self.wrist_proj = p.computeProjectionMatrixFOV(WRIST_FOV, 1.0, NEAR, FAR)

    def _load_egl(self) -> None:
        import pkgutil

        egl = pkgutil.get_loader("eglRenderer")
        plugin = -1
        if egl is not None:
            plugin = p.loadPlugin(
                egl.get_filename(), "_eglRendererPlugin", physicsClientId=self.cid
            )
        if plugin < 0:
            raise GeopegError(
                "the PyBullet EGL renderer plugin could not be loaded (no EGL/GPU driver?); "
                "use renderer='tiny'"
            )

    def _image(self, view: tuple, proj: tuple) -> np.ndarray:
        _, _, rgba, _, _ = p.getCameraImage(
            self.size, self.size, view, proj, renderer=self.renderer, shadow=0,
            flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=self.cid,
        )  # fmt: skip
        return np.asarray(rgba, dtype=np.uint8).reshape(self.size, self.size, 4)[..., :3].copy()

    @staticmethod
    def wrist_view(t_world_ee: np.ndarray) -> tuple:
        """View matrix of a wrist camera on an ee at ``t_world_ee (4, 4)``."""
        rot, pos = t_world_ee[:3, :3], t_world_ee[:3, 3]
        eye = pos + rot @ WRIST_MOUNT
        target = pos + rot @ WRIST_LOOK
        return p.computeViewMatrix(eye, target, -rot[:, 0])  # image up = away from the gripper

    def render(self, ee: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``{view: (size, size, 3) uint8}`` for the configured views; ``ee`` = world ee poses."""
        out = {}
        for v in self.views:
            if v == "top":
                out[v] = self._image(self.top_view, self.top_proj)
            else:
                out[v] = self._image(self.wrist_view(ee[v.split("_")[0]]), self.wrist_proj)
        return out
