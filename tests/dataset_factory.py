"""A small synthetic dataset in geopeg's robomimic HDF5 layout (docs/DESIGN.md), for tests.

Learnable on purpose: each demo has a hidden goal ``g in [-1, 1]^2`` that is visible only
in the images (a red blob's position in ``top``, green/blue ones in the wrist views). Both
arms move smoothly from a random start pose to a goal-dependent pose (x/y ``0.1 * g`` from a
fixed point, yaw ``0.4 * g[1]`` rad), so ``actions[t] = proprio[min(t + 2, N - 1)]`` is a
function of the current proprio *and* the blob position: a policy that uses the images can
fit it on unseen demos, one that ignores them cannot.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from geopeg import geometry
from geopeg.envs.config import ENV_ID, ENV_VERSION

VIEWS = ("top", "left_wrist", "right_wrist")
START = {"left": np.array([-0.3, 0.0, 0.4]), "right": np.array([0.3, 0.0, 0.4])}


def _blob_images(centres: np.ndarray, size: int, colour: tuple[int, int, int]) -> np.ndarray:
    """uint8 ``(N, size, size, 3)``: a dark grey background with a soft disc at each
    ``centres (N, 2)`` (in [-1, 1] image coordinates)."""
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / (size - 1) * 2 - 1
    d2 = (xx[None] - centres[:, 0, None, None]) ** 2 + (yy[None] - centres[:, 1, None, None]) ** 2
    w = np.clip(1.5 - d2 / (0.2**2), 0, 1)[..., None]  # disc radius ~0.25 of the half-width
    img = 30 + w * (np.array(colour, np.float32) - 30)
    return img.astype(np.uint8)


def _demo(rng: np.random.Generator, length: int, size: int) -> tuple[dict, np.ndarray, np.ndarray]:
    goal = rng.uniform(-1, 1, size=2)
    s = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, length))  # smooth 0 -> 1
    proprio = np.zeros((length, 18))
    for i, arm in enumerate(("left", "right")):
        # Start poses are random and independent of the goal, so the proprio alone cannot
        # tell where the arm is heading: the images are needed to predict the actions.
        start = START[arm] + rng.uniform(-0.05, 0.05, 3)
        target = START[arm] + np.array([0.1 * goal[0], 0.1 * goal[1], -0.05])
        yaw0, yaw1 = rng.uniform(-0.3, 0.3), 0.4 * goal[1]
        base = geometry.rot_x(np.pi)  # gripper pointing down
        for t in range(length):
            pos = start + s[t] * (target - start)
            rot = geometry.rot_z(yaw0 + s[t] * (yaw1 - yaw0)) @ base
            proprio[t, 9 * i : 9 * i + 9] = np.concatenate([pos, geometry.matrix_to_6d(rot)])
    # The blob drifts slightly with the arm so the images change over the demo too.
    centres = np.tile(goal * 0.7, (length, 1)) + 0.05 * s[:, None]
    obs = {
        "top": _blob_images(centres, size, (230, 40, 40)),
        "left_wrist": _blob_images(-centres, size, (40, 220, 40)),
        "right_wrist": _blob_images(centres[:, ::-1], size, (40, 40, 230)),
        "proprio": proprio.astype(np.float32),
        "joints": rng.normal(0, 0.1, (length, 12)).astype(np.float32),
        "gripper": np.full((length, 2), 0.04, np.float32),
    }
    actions = proprio[np.minimum(np.arange(length) + 2, length - 1)].astype(np.float32)
    return obs, actions, goal


def make_dataset(
    path: str | Path,
    num_demos: int = 8,
    length: tuple[int, int] = (10, 16),
    size: int = 64,
    views: tuple[str, ...] = VIEWS,
    valid_fraction: float = 0.25,
    seed: int = 0,
) -> Path:
    """Write ``num_demos`` synthetic demos (lengths uniform in ``length``) to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    names = [f"demo_{i}" for i in range(num_demos)]
    env_kwargs = {"views": list(views), "image_size": size, "variation": "synthetic"}
    with h5py.File(path, "w") as f:
        f.attrs["geopeg_version"] = "test"
        f.attrs["git_commit"] = "unknown"
        f.attrs["num_failures"] = 0
        data = f.create_group("data")
        env_args = {"env_name": ENV_ID, "env_version": ENV_VERSION, "type": "geopeg"}
        data.attrs["env_args"] = json.dumps({**env_args, "env_kwargs": env_kwargs})
        total = 0
        for i, name in enumerate(names):
            n = int(rng.integers(length[0], length[1] + 1))
            obs, actions, goal = _demo(rng, n, size)
            obs = {k: v for k, v in obs.items() if k not in VIEWS or k in views}
            g = data.create_group(name)
            g.attrs.update(num_samples=n, seed=i, shape="circle", symmetry_order=4, peg_arm="left")
            g.attrs["grasp"] = json.dumps({"goal": goal.tolist()})
            g.create_dataset("actions", data=actions)
            g.create_dataset("rewards", data=np.zeros(n, np.float32))
            g.create_dataset("dones", data=(np.arange(n) == n - 1).astype(np.int64))
            for key, value in obs.items():
                g.create_dataset(f"obs/{key}", data=value)
                nxt = value[np.minimum(np.arange(n) + 1, n - 1)]
                g.create_dataset(f"next_obs/{key}", data=nxt)
            total += n
        data.attrs["total"] = total
        n_valid = max(1, int(round(valid_fraction * num_demos))) if num_demos > 1 else 0
        mask = f.create_group("mask")
        mask.create_dataset("train", data=np.array(names[n_valid:], dtype="S"))
        mask.create_dataset("valid", data=np.array(names[:n_valid], dtype="S"))
    return path
