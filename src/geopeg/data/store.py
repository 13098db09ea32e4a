"""Demonstration datasets in robomimic's HDF5 layout (DESIGN.md), written demo by demo.

Layout::

    /                       attrs geopeg_version, git_commit, num_failures, failed_seeds
    /data                   attrs total (samples, robomimic's meaning), num_demos, env_args (JSON)
    /data/demo_<i>          attrs num_samples, seed, shape, symmetry_order, peg_arm, grasp (JSON)
        actions (N, 18) float32     ee poses (proprio) of frame min(t + 2, N - 1), absolute
        rewards (N,) float32, dones (N,) int64
        obs/<key>, next_obs/<key>   env observation keys; images uint8 (N, H, W, 3)
    /mask/train, /mask/valid        demo names as bytes (S16)

A demo has N recorded frames: the reset observation and one per env step, ending with the
frame where the env reported success. ``next_obs[t]`` is frame ``min(t + 1, N - 1)``;
``rewards[t]`` is the env reward of the step leaving frame t (the last repeats the final one).

Crash safety: a demo is assembled in memory, then written in one burst with ``num_samples``
set last, then ``total``, masks and a flush. A demo without ``num_samples`` (process killed
mid-write) is "half-written": :func:`repair` drops it and rebuilds totals and masks; readers
skip it. Every dataset is chunked with a Fletcher-32 checksum so ``verify`` finds corruption.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import re
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from geopeg import geometry as geo
from geopeg.errors import GeopegError

ENV_NAME = "geopeg/PegInHole-v0"
ENV_VERSION = 0
ACTION_AHEAD = 2
MASK_DTYPE = "S16"
DEMO_RE = re.compile(r"^demo_(\d+)$")


def actions_from_proprio(proprio: np.ndarray, ahead: int = ACTION_AHEAD) -> np.ndarray:
    """Paper's actions (N, 18): row t = ``proprio[min(t + ahead, N - 1)]`` (absolute)."""
    proprio = np.asarray(proprio)
    idx = np.minimum(np.arange(len(proprio)) + ahead, len(proprio) - 1)
    return proprio[idx].astype(np.float32)


def delta_actions(proprio: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Delta form (N, 18) of absolute ``actions`` (N, 18) relative to ``proprio`` (N, 18),
    per :func:`geopeg.geometry.delta_from_absolute` (the env's ``action_mode="delta"``)."""
    return np.stack(
        [geo.delta_from_absolute(p, a) for p, a in zip(proprio, actions, strict=True)]
    ).astype(np.float32)


def is_valid_index(i: int, fraction: float) -> bool:
    """Whether demo index ``i`` goes to ``mask/valid``: an even spread, stable as demos are
    appended (about ``fraction`` of any prefix, the first at index ~ 0.5/fraction)."""
    return math.floor((i + 1) * fraction + 0.5) > math.floor(i * fraction + 0.5)


def make_env_args(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """robomimic's ``env_args`` for geopeg (``env_kwargs`` = ``EnvConfig.to_dict()``)."""
    return {
        "env_name": ENV_NAME,
        "env_version": ENV_VERSION,
        "type": "geopeg",
        "env_kwargs": env_kwargs,
    }


@dataclasses.dataclass
class Demo:
    """One successful episode in memory: frames (N, ...) per observation key."""

    seed: int
    obs: dict[str, np.ndarray]
    rewards: np.ndarray
    attrs: dict[str, Any]

    @property
    def num_samples(self) -> int:
        return int(len(self.obs["proprio"]))

    @property
    def actions(self) -> np.ndarray:
        return actions_from_proprio(self.obs["proprio"])


# --- opening and scanning -----------------------------------------------------------


def _open_locked(path: Path, mode: str, wait_s: float = 10.0) -> h5py.File:
    """h5py.File, coping with HDF5's file lock: a reader of a file being written reads
    anyway (info/verify while collecting); a writer waits for readers to let go."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            return h5py.File(path, mode)
        except OSError as err:
            if "lock" not in str(err):
                raise
            if mode == "r":
                return h5py.File(path, mode, locking=False)
            if time.monotonic() > deadline:
                raise GeopegError(
                    f"{path} is open in another process (a running collection?); "
                    "wait for it or stop it first"
                ) from None
            time.sleep(0.05)


def open_dataset(path: str | Path, mode: str = "r") -> h5py.File:
    """Open a dataset; a missing, truncated or non-HDF5 file is a one-line GeopegError."""
    path = Path(path)
    if mode == "r" and not path.is_file():
        raise GeopegError(f"dataset {path} does not exist; collect it with `geopeg collect`")
    try:
        f = _open_locked(path, mode)
    except (OSError, ValueError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise GeopegError(
            f"cannot open dataset {path} (truncated or not HDF5: {first}); "
            "run `geopeg data verify` or re-collect it"
        ) from None
    if "data" not in f and mode == "r":
        f.close()
        raise GeopegError(f"{path} has no 'data' group; it is not a geopeg/robomimic dataset")
    return f


def demo_index(name: str) -> int:
    m = DEMO_RE.match(name)
    return int(m.group(1)) if m else -1


def _is_complete(grp: h5py.Group) -> bool:
    try:
        n = int(grp.attrs["num_samples"])
        return (
            all(k in grp for k in ("actions", "rewards", "dones", "obs", "next_obs"))
            and grp["actions"].shape[0] == n
        )
    except (KeyError, OSError, RuntimeError):
        return False


def scan(f: h5py.File) -> tuple[list[str], list[str]]:
    """(complete demo names sorted by index, half-written ones) in an open file."""
    names = sorted((n for n in f["data"] if demo_index(n) >= 0), key=demo_index)
    done = [n for n in names if _is_complete(f["data"][n])]
    return done, [n for n in names if n not in done]


def read_env_args(f: h5py.File) -> dict[str, Any]:
    try:
        return json.loads(f["data"].attrs["env_args"])
    except (KeyError, TypeError, ValueError):
        raise GeopegError(
            f"{f.filename}: data.attrs['env_args'] is missing or not JSON; "
            "the file is not a complete geopeg dataset"
        ) from None


def failed_seeds(f: h5py.File) -> list[int]:
    return [int(s) for s in f.attrs.get("failed_seeds", np.zeros(0, np.int64))]


def demo_seeds(f: h5py.File, names: Iterable[str]) -> list[int]:
    return [int(f["data"][n].attrs["seed"]) for n in names]


def _write_masks(f: h5py.File, names: list[str], fraction: float) -> None:
    """(Re)create mask/train and mask/valid from the complete demos, in index order."""
    if "mask" in f:
        del f["mask"]
    grp = f.create_group("mask")
    valid = [n for i, n in enumerate(names) if is_valid_index(i, fraction)]
    train = [n for n in names if n not in valid]
    for key, items in (("train", train), ("valid", valid)):
        grp.create_dataset(
            key,
            data=np.array(items, dtype=MASK_DTYPE),
            maxshape=(None,),
            chunks=(256,),
            dtype=MASK_DTYPE,
        )
    grp.attrs["valid_fraction"] = fraction


def _append_mask(f: h5py.File, key: str, name: str) -> None:
    ds = f["mask"][key]
    ds.resize((ds.shape[0] + 1,))
    ds[-1] = name.encode()


def _init_file(f: h5py.File, env_args: dict[str, Any], fraction: float) -> None:
    from geopeg.provenance import provenance

    prov = provenance()
    f.attrs["geopeg_version"] = prov["geopeg_version"]
    f.attrs["git_commit"] = prov["git_commit"]
    f.attrs["created_utc"] = prov["created_utc"]
    f.attrs["num_failures"] = 0
    f.attrs["failed_seeds"] = np.zeros(0, np.int64)
    data = f.create_group("data")
    data.attrs["total"] = 0
    data.attrs["num_demos"] = 0
    data.attrs["env_args"] = json.dumps(env_args, sort_keys=True)
    _write_masks(f, [], fraction)


def repair(f: h5py.File) -> list[str]:
    """Drop half-written demos, renumber to demo_0..demo_{n-1}, rebuild total and masks.
    Returns one line per change (empty when the file was consistent)."""
    done, half = scan(f)
    notes = [f"dropped half-written {n}" for n in half]
    for n in half:
        del f["data"][n]
    for i, n in enumerate(done):
        if n != f"demo_{i}":
            f["data"].move(n, f"demo_{i}")
            notes.append(f"renamed {n} to demo_{i}")
    names = [f"demo_{i}" for i in range(len(done))]
    total = sum(int(f["data"][n].attrs["num_samples"]) for n in names)
    fraction = float(f["mask"].attrs.get("valid_fraction", 0.1)) if "mask" in f else 0.1
    masks_ok = (
        "mask" in f
        and all(k in f["mask"] for k in ("train", "valid"))
        and sorted(
            [m.decode() for k in ("train", "valid") for m in f["mask"][k][:]], key=demo_index
        )
        == names
    )
    if not masks_ok or notes:
        _write_masks(f, names, fraction)
        notes += [] if masks_ok else ["rebuilt mask/train and mask/valid"]
    if int(f["data"].attrs.get("total", -1)) != total or int(
        f["data"].attrs.get("num_demos", -1)
    ) != len(names):
        f["data"].attrs["total"], f["data"].attrs["num_demos"] = total, len(names)
        notes.append(f"set total={total}, num_demos={len(names)}")
    f.flush()
    return notes


# --- writing ------------------------------------------------------------------------


def _frames_dataset(grp: h5py.Group, key: str, arr: np.ndarray) -> None:
    if arr.dtype == np.uint8 and arr.ndim == 4:  # images: one frame per chunk, lzf
        grp.create_dataset(
            key, data=arr, chunks=(1, *arr.shape[1:]), compression="lzf", fletcher32=True
        )
    else:
        grp.create_dataset(key, data=arr, chunks=arr.shape, fletcher32=True)


def write_demo(data: h5py.Group, name: str, demo: Demo, mark_complete: bool = True) -> int:
    """Write ``demo`` as ``data/<name>``; ``num_samples`` (the completion mark) goes last,
    or is left to the caller with ``mark_complete=False`` (to flush the data first)."""
    n = demo.num_samples
    grp = data.create_group(name)
    grp.create_dataset("actions", data=demo.actions, chunks=(n, 18), fletcher32=True)
    rewards = np.asarray(demo.rewards, np.float32)
    dones = np.zeros(n, np.int64)
    dones[-1] = 1
    grp.create_dataset("rewards", data=rewards, chunks=(n,), fletcher32=True)
    grp.create_dataset("dones", data=dones, chunks=(n,), fletcher32=True)
    nxt = np.minimum(np.arange(n) + 1, n - 1)
    obs, next_obs = grp.create_group("obs"), grp.create_group("next_obs")
    for key in sorted(demo.obs):
        _frames_dataset(obs, key, demo.obs[key])
        _frames_dataset(next_obs, key, demo.obs[key][nxt])
    grp.attrs["seed"] = int(demo.seed)
    for key, value in demo.attrs.items():
        grp.attrs[key] = json.dumps(value, sort_keys=True) if isinstance(value, dict) else value
    if mark_complete:
        grp.attrs["num_samples"] = n
    return n


class DemoWriter:
    """Appends demos to one dataset file, flushing after each (see the module docstring).

    ``DemoWriter(path, env_args)`` creates a new file (refusing an existing one);
    ``DemoWriter(path, env_args, resume=True)`` opens an existing one, repairs it and checks
    that it was collected with the same ``env_args``.
    """

    def __init__(
        self,
        path: str | Path,
        env_args: dict[str, Any],
        *,
        resume: bool = False,
        valid_fraction: float = 0.1,
    ) -> None:
        self.path = Path(path)
        self.repairs: list[str] = []
        if resume and self.path.exists():
            self.f = open_dataset(self.path, "r+")
            if "data" not in self.f:
                self.f.close()
                raise GeopegError(f"{self.path} has no 'data' group; move it away and re-collect")
            have = read_env_args(self.f)
            if have != json.loads(json.dumps(env_args, sort_keys=True)):
                self.f.close()
                raise GeopegError(
                    f"{self.path} was collected with other settings "
                    f"({have.get('env_kwargs')}); resume with the same options "
                    "or write to a new --out"
                )
            self.repairs = repair(self.f)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                self.f = h5py.File(self.path, "w-")
            except (OSError, FileExistsError):
                raise GeopegError(
                    f"{self.path} already exists; pass --resume to continue it "
                    "or --overwrite to replace it"
                ) from None
            _init_file(self.f, env_args, valid_fraction)
            self.f.flush()
        self.fraction = float(self.f["mask"].attrs["valid_fraction"])
        self.names, _ = scan(self.f)
        self.seeds = demo_seeds(self.f, self.names)
        self.failed = failed_seeds(self.f)

    def append(self, demo: Demo) -> str:
        """Write one successful demo and make the file consistent on disk."""
        i = len(self.names)
        name = f"demo_{i}"
        data = self.f["data"]
        try:
            n = write_demo(data, name, demo, mark_complete=False)
            # Data on disk before the completion mark: a demo with num_samples is whole.
            self.f.flush()
            data[name].attrs["num_samples"] = n
            data.attrs["total"] = int(data.attrs["total"]) + n
            data.attrs["num_demos"] = i + 1
            _append_mask(self.f, "valid" if is_valid_index(i, self.fraction) else "train", name)
            self.f.flush()
        except BaseException:  # Ctrl-C mid-write: leave the file as it was before this demo
            with contextlib.suppress(Exception):
                repair(self.f)
            raise
        self.names.append(name)
        self.seeds.append(int(demo.seed))
        return name

    def record_failure(self, seed: int) -> None:
        """Count a failed attempt (its seed is kept so that --resume does not redo it)."""
        self.failed.append(int(seed))
        self.f.attrs["failed_seeds"] = np.array(self.failed, np.int64)
        self.f.attrs["num_failures"] = len(self.failed)
        self.f.flush()

    def close(self) -> None:
        if self.f.id.valid:
            self.f.close()

    def __enter__(self) -> DemoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- reading API (used by training and evaluation) -----------------------------------


def load_env_args(path: str | Path) -> dict[str, Any]:
    """The dataset's robomimic ``env_args`` dict."""
    with open_dataset(path) as f:
        return read_env_args(f)


def load_env_config(path: str | Path) -> Any:
    """The ``EnvConfig`` the dataset was collected with (``EnvConfig.from_dict``)."""
    from geopeg.envs.config import EnvConfig

    return EnvConfig.from_dict(load_env_args(path)["env_kwargs"])


def list_demos(path: str | Path, filter_key: str | None = None) -> list[str]:
    """Complete demo names in index order; ``filter_key`` ("train", "valid") uses mask/."""
    with open_dataset(path) as f:
        done, _ = scan(f)
        if filter_key is None:
            return done
        if "mask" not in f or filter_key not in f["mask"]:
            have = sorted(f["mask"]) if "mask" in f else []
            raise GeopegError(f"{path} has no mask/{filter_key}; valid filter keys: {have}")
        return masked_demos(f, filter_key)


def masked_demos(f: h5py.File, filter_key: str) -> list[str]:
    """The complete demos listed in ``mask/<filter_key>`` of an open file, in mask order
    (half-written ones left out); ``[]`` if the file has no such mask."""
    if "mask" not in f or filter_key not in f["mask"]:
        return []
    keep = set(scan(f)[0])
    names = [m.decode() if isinstance(m, bytes) else str(m) for m in f["mask"][filter_key][()]]
    return [n for n in names if n in keep]


def read_demo(path: str | Path, name: str, keys: Iterable[str] | None = None) -> dict[str, Any]:
    """One demo as a dict: ``actions``, ``rewards``, ``dones``, ``obs`` {key: array},
    ``attrs`` (grasp parsed from JSON). ``keys`` limits the observation keys read."""
    with open_dataset(path) as f:
        if name not in f["data"]:
            raise GeopegError(f"{path} has no demo {name!r}; it has {len(f['data'])} demos")
        grp = f["data"][name]
        obs_keys = list(grp["obs"]) if keys is None else list(keys)
        missing = [k for k in obs_keys if k not in grp["obs"]]
        if missing:
            raise GeopegError(f"{path}/{name} has no obs {missing}; it has {list(grp['obs'])}")
        attrs = {k: (json.loads(v) if k == "grasp" else v) for k, v in grp.attrs.items()}
        try:
            return {
                "actions": grp["actions"][:],
                "rewards": grp["rewards"][:],
                "dones": grp["dones"][:],
                "obs": {k: grp["obs"][k][:] for k in obs_keys},
                "attrs": attrs,
            }
        except OSError as err:
            raise GeopegError(
                f"{path}/{name} is corrupt ({str(err).splitlines()[0]}); run `geopeg data verify`"
            ) from None
