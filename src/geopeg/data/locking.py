"""Opening dataset files, coping with HDF5's file lock.

HDF5 locks a file while it is open: a writer excludes everyone, a reader excludes writers.
A lock conflict is recognised by its error type (``BlockingIOError``, errno ``EAGAIN`` /
``EWOULDBLOCK``), never by the wording of the message: HDF5's message for a truncated file
mentions ``sblock`` (the superblock), which a substring test for "lock" mistook for a lock.
"""

from __future__ import annotations

import errno
import time
from pathlib import Path

import h5py

from geopeg.errors import GeopegError

_LOCK_ERRNOS = {errno.EAGAIN, errno.EWOULDBLOCK}

__all__ = ["is_lock_error", "open_dataset", "open_locked"]


def is_lock_error(err: BaseException) -> bool:
    """Whether an error from ``h5py.File`` means "another process holds the file lock"."""
    return isinstance(err, BlockingIOError) or (
        isinstance(err, OSError) and err.errno in _LOCK_ERRNOS
    )


def open_locked(path: str | Path, mode: str, wait_s: float = 10.0) -> h5py.File:
    """``h5py.File(path, mode)``, coping with the lock: a reader of a file being written reads
    anyway (info/verify while collecting); a writer waits up to ``wait_s`` for readers to let
    go, then raises a one-line GeopegError. Any other error propagates at once."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            return h5py.File(path, mode)
        except OSError as err:
            if not is_lock_error(err):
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
        if path.is_dir():
            raise GeopegError(f"dataset {path} is a folder; give the .hdf5 file inside it")
        raise GeopegError(f"dataset {path} does not exist; collect it with `geopeg collect`")
    try:
        f = open_locked(path, mode)
    except (OSError, ValueError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise GeopegError(
            f"cannot open dataset {path} (truncated or not HDF5: {first}); such a file "
            "cannot be repaired: re-collect it, or restore it from a copy"
        ) from None
    if "data" not in f and mode == "r":
        f.close()
        raise GeopegError(f"{path} has no 'data' group; it is not a geopeg/robomimic dataset")
    return f
