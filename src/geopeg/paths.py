"""Output paths checked where a config is resolved, before any work starts.

A read-only folder or a file where a folder belongs would otherwise surface minutes later
as an ``OSError`` traceback from deep inside a stage; here it is one line naming the path
and a fix. Nothing is created: the stages make their folders when they write.
"""

from __future__ import annotations

import os
from pathlib import Path

from geopeg.errors import GeopegError


def _nearest_existing(path: Path) -> Path:
    """``path`` or its closest ancestor that exists (the folder a mkdir would start in)."""
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_creatable(path: Path, flag: str) -> None:
    """The folders above ``path`` are folders (not files) and the first existing one is
    writable, so ``path.parent.mkdir(parents=True)`` and creating ``path`` can succeed."""
    base = _nearest_existing(path.parent)
    if not base.is_dir():
        raise GeopegError(
            f"{flag} {path}: {base} is a file, not a folder; remove it or choose another {flag}"
        )
    if not os.access(base, os.W_OK | os.X_OK):
        raise GeopegError(
            f"{flag} {path}: folder {base} is not writable; choose a writable {flag} "
            "or fix the folder's permissions"
        )


def check_output_file(path: str | Path, flag: str = "--out") -> Path:
    """``path`` as a file to write (or replace): not a folder, its folder creatable and
    writable. Returns it as a Path; raises one-line GeopegError otherwise."""
    path = Path(path)
    if path.is_dir():
        raise GeopegError(
            f"{flag} {path} is a folder; give a file path inside it (e.g. {path / 'out'}...)"
        )
    if path.exists() and not os.access(path, os.W_OK):
        raise GeopegError(f"{flag} {path} is not writable; choose another {flag} or chmod it")
    _check_creatable(path, flag)
    return path


def check_output_dir(path: str | Path, flag: str = "--out") -> Path:
    """``path`` as a folder to write into: not an existing file, creatable, and writable
    if it exists. Returns it as a Path; raises one-line GeopegError otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise GeopegError(
            f"{flag} {path} is a file, not a folder; choose a folder path or remove the file"
        )
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise GeopegError(
                f"{flag} {path}: folder is not writable; choose a writable {flag} "
                "or fix its permissions"
            )
        return path
    _check_creatable(path, flag)
    return path


def read_error(path: str | Path, err: BaseException, what: str, fix: str) -> GeopegError:
    """A one-line GeopegError for a file that exists but cannot be read as ``what``:
    ``<path> is not a readable <what> (<library's reason>); <fix>``."""
    reason = " ".join(str(err).split())[:160]
    if len(reason) < 20:  # e.g. the weights-only unpickler's bare ``KeyError: 101``
        reason = f"{type(err).__name__}: {reason}" if reason else type(err).__name__
    return GeopegError(f"{path} is not a readable {what} ({reason}); {fix}")
