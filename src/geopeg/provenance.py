"""What every dataset, checkpoint and result records about where it came from."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import platform
import subprocess
from pathlib import Path
from typing import Any

import geopeg


def git_commit() -> str:
    """The geopeg source tree's git commit (``+dirty`` if modified), or ``unknown``."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        if sha.returncode != 0:
            return "unknown"
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        )
        return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def cpu_model() -> str:
    """This machine's CPU model (Linux: /proc/cpuinfo), else what ``platform`` says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def provenance() -> dict[str, str]:
    """geopeg version, git commit, Python and host, and a UTC timestamp."""
    return {
        "geopeg_version": geopeg.__version__,
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "host": platform.node(),
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


def plain(value: Any) -> Any:
    """Any nested value as JSON-able Python data: dataclasses and dicts -> dicts (str keys),
    lists/tuples/arrays -> lists, numpy scalars -> Python scalars, bytes -> str, paths -> str
    (env ``info``, HDF5 attributes, configs)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "tolist") and hasattr(value, "dtype"):  # numpy, without importing it
        return plain(value.tolist())
    return value


def config_to_dict(cfg: Any) -> Any:
    """A dataclass config (nested, tuples, paths) as plain JSON-able data."""
    return plain(cfg)


def save_config(cfg: Any, path: str | Path, **extra: Any) -> Path:
    """Write the resolved config plus provenance as JSON next to an artefact."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"config": config_to_dict(cfg), "provenance": provenance(), **extra}
    path.write_text(json.dumps(payload, indent=2, sort_keys=False) + "\n")
    return path
