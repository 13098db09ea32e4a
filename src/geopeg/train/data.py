"""Training data in RAM: a robomimic-layout HDF5 file flattened into big arrays, and a
vectorised in-process sampler that serves each policy's declared window.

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

from geopeg.data.locking import open_dataset
from geopeg.data.reader import masked_demos, read_env_args
from geopeg.errors import GeopegError
from geopeg.policies import Window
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
    demo_end: np.ndarray
    """int64 (N,): index of the last frame of each frame's demo (for action-chunk padding)."""
    train_idx: np.ndarray
    """int64 frame indices of the train demos."""
    valid_idx: np.ndarray
    """int64 frame indices of the validation demos."""
    env_args: dict
    turns: np.ndarray | None = None
    """int64 (N, 2): the in-hand quarter turn (zr) of the left and right object in each frame's
    demo (its recorded grasp); None when a demo records no grasp."""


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
    _check_lengths(f, path, [*train, *masked_demos(f, "valid")])
    return env_args


MIN_DEMO_FRAMES = 2
"""A demo needs one transition: a 1-frame demo's only action is its own pose (actions[t] =
proprio[min(t + 2, N - 1)]), so it teaches standing still, whatever the policy's window."""


def _check_lengths(f: h5py.File, path: Path, names: list[str]) -> None:
    """Refuse demos too short to train on, naming them (the first few) and the fix."""
    short = [(n, f["data"][n]["actions"].shape[0]) for n in names]
    short = [(n, k) for n, k in short if k < MIN_DEMO_FRAMES]
    if short:
        listed = ", ".join(f"{n} ({k} frame{'s' if k != 1 else ''})" for n, k in short[:5])
        more = f" and {len(short) - 5} more" if len(short) > 5 else ""
        raise GeopegError(
            f"{path}: {len(short)} demo(s) shorter than {MIN_DEMO_FRAMES} frames: {listed}{more}; "
            "drop them from mask/train and mask/valid, or re-collect the dataset"
        )


def load_dataset(path: str | Path, views: tuple[str, ...], image_size: int) -> DemoArrays:
    """Read the train and valid demos into RAM, images resized to ``image_size``."""
    with open_dataset(path) as f:
        env_args = _check(f, Path(path), views)
        train, valid = masked_demos(f, "train"), masked_demos(f, "valid")
        imgs: dict[str, list[np.ndarray]] = {v: [] for v in views}
        prop, act, start, end, split, turns = [], [], [], [], [], []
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
                end.append(np.full(n, offset + n - 1, np.int64))
                split.append(np.full(n, split_id, np.int8))
                turns.append(np.tile(_demo_turns(g), (n, 1)))
                offset += n
    split_all = np.concatenate(split)
    return DemoArrays(
        images={v: np.concatenate(imgs[v]) for v in views},
        proprio=np.concatenate(prop),
        actions=np.concatenate(act),
        demo_start=np.concatenate(start),
        demo_end=np.concatenate(end),
        train_idx=np.flatnonzero(split_all == 0),
        valid_idx=np.flatnonzero(split_all == 1),
        env_args=env_args,
        turns=None if any(t.min() < 0 for t in turns) else np.concatenate(turns),
    )


def _demo_turns(g: h5py.Group) -> np.ndarray:
    """``[zr_left, zr_right]`` int64 from a demo's ``grasp`` attr; -1s when it has none."""
    try:
        grasp = json.loads(g.attrs["grasp"])
        return np.array([int(grasp[arm]["zr"]) for arm in ("left", "right")], np.int64)
    except (KeyError, TypeError, ValueError):
        return np.array([-1, -1], np.int64)


class Sampler:
    """Random training batches and fixed validation batches of what a policy's
    :class:`~geopeg.policies.Window` declares, around a current frame ``t`` of a demo.

    Observations ``t - obs_steps + 1 .. t`` repeat the demo's first frame where they would
    start before it (robomimic's / LeRobot's start padding); actions ``t + action_start``
    onwards repeat the demo's first / last action outside it, and ``action_is_pad`` flags
    those steps so a policy's loss can leave them out (LeRobot's ``action_is_pad``)."""

    def __init__(self, data: DemoArrays, window: Window, batch_size: int, seed: int) -> None:
        if window.obs_steps < 1 or window.action_steps < 1:
            raise GeopegError(f"a sampler window needs >= 1 observation and action: {window}")
        self.data, self.window, self.batch_size = data, window, batch_size
        self.rng = np.random.default_rng(seed)

    def obs_indices(self, frames: np.ndarray) -> np.ndarray:
        """Frame indices ``(B, obs_steps)`` of the observation history of ``frames (B,)``."""
        back = np.arange(self.window.obs_steps) - (self.window.obs_steps - 1)
        return np.maximum(frames[:, None] + back[None], self.data.demo_start[frames][:, None])

    def action_indices(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Frame indices ``(B, action_steps)`` of the action targets (clamped into the demo)
        and ``is_pad (B, action_steps)``: True where the step lies outside the demo."""
        w = self.window
        raw = frames[:, None] + w.action_start + np.arange(w.action_steps)[None]
        lo = self.data.demo_start[frames][:, None]
        hi = self.data.demo_end[frames][:, None]
        return np.clip(raw, lo, hi), (raw < lo) | (raw > hi)

    def batch(self, frames: np.ndarray) -> dict[str, torch.Tensor]:
        """Batch dict: views uint8 ``(B, To, S, S, 3)``, proprio ``(B, To, 18)``, actions
        ``(B, Ta, 18)`` and ``action_is_pad`` bool ``(B, Ta)``."""
        frames = np.asarray(frames, dtype=np.int64)
        idx = self.obs_indices(frames)
        act, pad = self.action_indices(frames)
        out = {v: torch.from_numpy(a[idx]) for v, a in self.data.images.items()}
        out["proprio"] = torch.from_numpy(self.data.proprio[idx])
        out["actions"] = torch.from_numpy(self.data.actions[act])
        out["action_is_pad"] = torch.from_numpy(pad)
        if self.data.turns is not None:
            out["turns"] = torch.from_numpy(self.data.turns[frames])  # (B, 2)
        return out

    def sample(self) -> dict[str, torch.Tensor]:
        return self.batch(self.rng.choice(self.data.train_idx, size=self.batch_size))

    def valid_batches(self, max_frames: int) -> list[np.ndarray]:
        """Evenly spread validation frames (at most ``max_frames``, each the current frame of
        one sample) split into batches."""
        idx = self.data.valid_idx
        if len(idx) > max_frames:
            idx = idx[np.linspace(0, len(idx) - 1, max_frames).round().astype(int)]
        return [idx[i : i + self.batch_size] for i in range(0, len(idx), self.batch_size)]

    def state(self) -> str:
        return json.dumps(self.rng.bit_generator.state)

    def set_state(self, state: str) -> None:
        self.rng.bit_generator.state = json.loads(state)
