"""Writing datasets demo by demo, crash-safely.

A demo is assembled in memory, then written in one burst with ``num_samples`` (the completion
mark) set last, then ``total``, masks and a flush. A demo without ``num_samples`` (process
killed mid-write) is half-written: :func:`geopeg.data.repair.repair_file` drops it and readers
skip it. Every dataset is chunked with a Fletcher-32 checksum so ``verify`` finds corruption.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from geopeg.data.layout import SETTINGS_ATTR, Demo, is_valid_index
from geopeg.data.locking import open_dataset
from geopeg.data.reader import demo_seeds, failed_seeds, read_env_args, scan
from geopeg.data.repair import append_mask, repair_file, write_masks
from geopeg.envs.config import legacy_kwargs
from geopeg.errors import GeopegError

__all__ = ["DemoWriter", "canonical", "init_file", "write_demo"]


def canonical(value: Any) -> Any:
    """``value`` as it reads back from the file's JSON (tuples become lists, keys strings)."""
    return json.loads(json.dumps(value, sort_keys=True))


def init_file(
    f: h5py.File,
    env_args: dict[str, Any],
    fraction: float,
    settings: dict[str, Any] | None = None,
) -> None:
    """Create the empty skeleton of a dataset in a new file: root attrs (provenance, the
    collection ``settings`` if given), an empty ``data`` group with ``env_args``, masks."""
    from geopeg.provenance import provenance

    prov = provenance()
    f.attrs["geopeg_version"] = prov["geopeg_version"]
    f.attrs["git_commit"] = prov["git_commit"]
    f.attrs["created_utc"] = prov["created_utc"]
    f.attrs["num_failures"] = 0
    f.attrs["failed_seeds"] = np.zeros(0, np.int64)
    if settings is not None:
        f.attrs[SETTINGS_ATTR] = json.dumps(settings, sort_keys=True)
    data = f.create_group("data")
    data.attrs["total"] = 0
    data.attrs["num_demos"] = 0
    data.attrs["env_args"] = json.dumps(env_args, sort_keys=True)
    write_masks(f, [], fraction)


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


def comparable_env_args(have: dict[str, Any], want: dict[str, Any]) -> dict[str, Any]:
    """A file's ``env_args`` in today's form, to compare with ``want``: a v1 file's demos were
    made under the relative rule (say so, not "None"), and a file from before shape lists
    were recorded is taken to have today's list."""
    have = {**have, "env_kwargs": legacy_kwargs(have)}
    if "shapes" in want:
        have.setdefault("shapes", want["shapes"])
    return have


class DemoWriter:
    """Appends demos to one dataset file, flushing after each (see the module docstring).

    ``DemoWriter(path, env_args)`` creates a new file (refusing an existing one);
    ``DemoWriter(path, env_args, resume=True)`` opens an existing one, repairs it and checks
    that it was collected with the same ``env_args``. ``settings`` (the collection settings
    every demo shares: seed, max_frames, expert, ...) are recorded in a new file; comparing
    them on resume is the caller's job (``geopeg.data.collect``), which names what differs.
    """

    def __init__(
        self,
        path: str | Path,
        env_args: dict[str, Any],
        *,
        resume: bool = False,
        valid_fraction: float = 0.1,
        settings: dict[str, Any] | None = None,
    ) -> None:
        self.path = Path(path)
        self.repairs: list[str] = []
        if resume and self.path.exists():
            self.f = open_dataset(self.path, "r+")
            if "data" not in self.f:
                self.f.close()
                raise GeopegError(f"{self.path} has no 'data' group; move it away and re-collect")
            have = comparable_env_args(read_env_args(self.f), canonical(env_args))
            if have != canonical(env_args):
                self.f.close()
                raise GeopegError(
                    f"{self.path} was collected with other settings "
                    f"({have.get('env_kwargs')}); resume with the same options "
                    "or write to a new --out"
                )
            self.repairs = repair_file(self.f)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                self.f = h5py.File(self.path, "w-")
            except (OSError, FileExistsError):
                raise GeopegError(
                    f"{self.path} already exists; pass --resume to continue it "
                    "or --overwrite to replace it"
                ) from None
            init_file(self.f, env_args, valid_fraction, settings)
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
            append_mask(self.f, "valid" if is_valid_index(i, self.fraction) else "train", name)
            self.f.flush()
        except BaseException:  # Ctrl-C mid-write: leave the file as it was before this demo
            with contextlib.suppress(Exception):
                repair_file(self.f)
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
