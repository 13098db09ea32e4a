"""Training data in RAM: a robomimic-layout HDF5 file flattened into big arrays, and a
vectorised in-process sampler.

Images stay uint8 (resized once, at load, to the policy's ``image_size``): 1000 demos x 25
frames x 3 views at 84 px is ~1.6 GB. A batch is one fancy-index per array (no per-sample
Python, no worker processes: on two cores the model, not the sampler, is the bottleneck).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch

from geopeg.data.store import masked_demos, open_dataset, read_env_args
from geopeg.errors import GeopegError
from geopeg.policies.images import resize_uint8


@dataclass
class DemoArrays:
    """All frames of a dataset, demos concatenated in file order."""

    images: dict[str, np.ndarray]
    """view -> uint8 (N, S, S, 3)."""
    proprio: np.ndarray
    """float32 (N, 18)."""
    actions: np.ndarray
    """float32 (N, 18), absolute targets."""
    demo_start: np.ndarray
    """int64 (N,): index of the first frame of each frame's demo (for window padding)."""
    train_idx: np.ndarray
    """int64 frame indices of the train demos."""
    valid_idx: np.ndarray
    """int64 frame indices of the validation demos."""
    env_args: dict


def check_dataset(path: str | Path, views: tuple[str, ...]) -> dict:
    """Cheap structural check (no image reads); returns the dataset's ``env_args``.

    Raises a one-line GeopegError naming what is missing and what the file has."""
    with open_dataset(path) as f:
        return _check(f, Path(path), views)


def _check(f: h5py.File, path: Path, views: tuple[str, ...]) -> dict:
    env_args = read_env_args(f)
    train = masked_demos(f, "train")
    if not train:
        raise GeopegError(f"{path} has no complete demos in mask/train; split it (train/valid)")
    demo = f["data"][train[0]]
    obs_keys = sorted(demo["obs"].keys())
    for key in (*views, "proprio"):
        if key not in obs_keys:
            raise GeopegError(
                f"{path} has no obs/{key} (it has {', '.join(obs_keys)}); "
                f"choose --views from those or record the view"
            )
    if demo["actions"].shape[-1] != 18 or demo["obs/proprio"].shape[-1] != 18:
        raise GeopegError(f"{path}: actions and obs/proprio must be (N, 18)")
    return env_args


def load_dataset(path: str | Path, views: tuple[str, ...], image_size: int) -> DemoArrays:
    """Read the train and valid demos into RAM, images resized to ``image_size``."""
    with open_dataset(path) as f:
        env_args = _check(f, Path(path), views)
        train, valid = masked_demos(f, "train"), masked_demos(f, "valid")
        imgs: dict[str, list[np.ndarray]] = {v: [] for v in views}
        prop, act, start, split = [], [], [], []
        offset = 0
        for split_id, names in ((0, train), (1, valid)):
            for name in names:
                g = f["data"][name]
                n = g["actions"].shape[0]
                for v in views:
                    imgs[v].append(resize_uint8(g["obs"][v][()], image_size).numpy())
                prop.append(g["obs/proprio"][()].astype(np.float32))
                act.append(g["actions"][()].astype(np.float32))
                start.append(np.full(n, offset, np.int64))
                split.append(np.full(n, split_id, np.int8))
                offset += n
    split_all = np.concatenate(split)
    return DemoArrays(
        images={v: np.concatenate(imgs[v]) for v in views},
        proprio=np.concatenate(prop),
        actions=np.concatenate(act),
        demo_start=np.concatenate(start),
        train_idx=np.flatnonzero(split_all == 0),
        valid_idx=np.flatnonzero(split_all == 1),
        env_args=env_args,
    )


class Sampler:
    """Random training batches and fixed validation batches of windows of ``seq_len`` frames.

    A window ends at a frame and reaches ``seq_len - 1`` frames back, repeating the demo's
    first frame where it would start before the demo (robomimic's start padding)."""

    def __init__(self, data: DemoArrays, seq_len: int, batch_size: int, seed: int) -> None:
        self.data, self.seq_len, self.batch_size = data, seq_len, batch_size
        self.rng = np.random.default_rng(seed)

    def windows(self, ends: np.ndarray) -> np.ndarray:
        """Frame indices ``(B, T)`` of the windows ending at ``ends (B,)``."""
        back = np.arange(self.seq_len) - (self.seq_len - 1)
        return np.maximum(ends[:, None] + back[None], self.data.demo_start[ends][:, None])

    def batch(self, ends: np.ndarray) -> dict[str, torch.Tensor]:
        """Batch dict: views uint8 ``(B, T, S, S, 3)``, proprio/actions ``(B, T, 18)``."""
        idx = self.windows(ends)
        out = {v: torch.from_numpy(a[idx]) for v, a in self.data.images.items()}
        out["proprio"] = torch.from_numpy(self.data.proprio[idx])
        out["actions"] = torch.from_numpy(self.data.actions[idx])
        return out

    def sample(self) -> dict[str, torch.Tensor]:
        return self.batch(self.rng.choice(self.data.train_idx, size=self.batch_size))

    def valid_batches(self, max_frames: int) -> list[np.ndarray]:
        """Evenly spread validation frames (at most ``max_frames``) split into batches."""
        idx = self.data.valid_idx
        if len(idx) > max_frames:
            idx = idx[np.linspace(0, len(idx) - 1, max_frames).round().astype(int)]
        return [idx[i : i + self.batch_size] for i in range(0, len(idx), self.batch_size)]

    def state(self) -> str:
        return json.dumps(self.rng.bit_generator.state)

    def set_state(self, state: str) -> None:
        self.rng.bit_generator.state = json.loads(state)
