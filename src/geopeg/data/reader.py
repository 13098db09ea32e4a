"""Reading datasets: which demos are complete, their settings, one demo's arrays.

Training and evaluation use :func:`list_demos`, :func:`read_demo`, :func:`load_env_args` and
:func:`load_env_config`; the functions taking an open ``h5py.File`` serve the other modules
(writer, repair, merge, inspection) and readers that keep one file open.
A demo without ``num_samples`` is half-written (a process was killed while writing it):
every reader here skips it.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from geopeg.data.layout import SETTINGS_ATTR, demo_index
from geopeg.data.locking import open_dataset
from geopeg.errors import GeopegError

__all__ = [
    "demo_seeds",
    "failed_seeds",
    "is_complete",
    "list_demos",
    "load_env_args",
    "load_env_config",
    "masked_demos",
    "read_demo",
    "read_env_args",
    "read_settings",
    "scan",
]


def is_complete(data: h5py.Group, name: str) -> bool:
    """Whether ``data/<name>`` is a whole demo (``num_samples`` set, every dataset there)."""
    try:
        grp = data[name]
        n = int(grp.attrs["num_samples"])
        return (
            all(k in grp for k in ("actions", "rewards", "dones", "obs", "next_obs"))
            and grp["actions"].shape[0] == n
        )
    except (KeyError, OSError, RuntimeError):
        # KeyError/OSError also when a reader (locking=False) catches a writer mid-demo.
        return False


def scan(f: h5py.File) -> tuple[list[str], list[str]]:
    """(complete demo names sorted by index, half-written ones) in an open file."""
    names = sorted((n for n in f["data"] if demo_index(n) >= 0), key=demo_index)
    done = [n for n in names if is_complete(f["data"], n)]
    return done, [n for n in names if n not in done]


def read_env_args(f: h5py.File) -> dict[str, Any]:
    """The file's robomimic ``env_args`` (a one-line GeopegError if missing or not JSON)."""
    try:
        return json.loads(f["data"].attrs["env_args"])
    except (KeyError, TypeError, ValueError):
        raise GeopegError(
            f"{f.filename}: data.attrs['env_args'] is missing or not JSON; "
            "the file is not a complete geopeg dataset"
        ) from None


def read_settings(f: h5py.File) -> dict[str, Any] | None:
    """The collection settings recorded in the file (seed, max_frames, expert, ...), or None
    for a file written before they were recorded."""
    if SETTINGS_ATTR not in f.attrs:
        return None
    try:
        return json.loads(f.attrs[SETTINGS_ATTR])
    except (TypeError, ValueError):
        raise GeopegError(
            f"{f.filename}: attr {SETTINGS_ATTR!r} is not JSON; re-collect into a new --out"
        ) from None


def failed_seeds(f: h5py.File) -> list[int]:
    """Seeds of the failed attempts recorded in an open file."""
    return [int(s) for s in f.attrs.get("failed_seeds", np.zeros(0, np.int64))]


def demo_seeds(f: h5py.File, names: Iterable[str]) -> list[int]:
    """The ``seed`` attr of each named demo."""
    return [int(f["data"][n].attrs["seed"]) for n in names]


def load_env_args(path: str | Path) -> dict[str, Any]:
    """The dataset's robomimic ``env_args`` dict."""
    with open_dataset(path) as f:
        return read_env_args(f)


def load_env_config(path: str | Path) -> Any:
    """The ``EnvConfig`` the dataset was collected with (``EnvConfig.from_dict``)."""
    from geopeg.envs.config import EnvConfig

    return EnvConfig.from_record(load_env_args(path))


def list_demos(path: str | Path, filter_key: str | None = None) -> list[str]:
    """Complete demo names in index order; ``filter_key`` ("train", "valid") uses mask/."""
    with open_dataset(path) as f:
        try:
            done, _ = scan(f)
        except (RuntimeError, KeyError, OSError) as err:
            # Read without the lock while a collection appends: HDF5 has no consistent view
            # of metadata a writer is changing (no SWMR), so this read can meet a torn one.
            raise GeopegError(
                f"{path} changed while it was read ({type(err).__name__}); a collection is "
                "writing it: read it again in a moment"
            ) from None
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
