"""Merge dataset files (the main file and worker shards) into one, in seed order.

Demo ``i`` of the result is the ``i``-th smallest successful seed across the sources, so the
same seeds give the same file whatever the number of workers. With ``num_demos`` set and
reached, only the first ``num_demos`` successes are kept, and only the failures below the
last kept seed are counted (exactly what a single sequential worker would have recorded).
The result is written to a temporary name and renamed over ``out`` (never a half file).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from geopeg.data.locking import open_dataset
from geopeg.data.reader import demo_seeds, failed_seeds, read_env_args, scan
from geopeg.data.repair import write_masks
from geopeg.data.resume import comparable_env_args, refuse_if_different
from geopeg.data.writer import init_file
from geopeg.errors import GeopegError


def collect_outcomes(
    sources: list[Path], env_args: dict[str, Any] | None = None
) -> tuple[dict[int, tuple[Path, str]], set[int]]:
    """``({seed: (file, demo name)}, failed seeds)`` over the existing ``sources``; with
    ``env_args``, a source collected with other ones is a one-line error naming them."""
    found: dict[int, tuple[Path, str]] = {}
    failures: set[int] = set()
    for src in sources:
        if not src.exists():
            continue
        with open_dataset(src) as f:
            if env_args is not None:
                have = comparable_env_args(read_env_args(f), env_args)
                refuse_if_different(src, "env settings", have, env_args)
            done, _ = scan(f)
            for seed, name in zip(demo_seeds(f, done), done, strict=True):
                found.setdefault(seed, (src, name))
            failures |= set(failed_seeds(f))
    return found, failures - set(found)


def merge(
    sources: list[Path],
    out: Path,
    env_args: dict[str, Any],
    num_demos: int | None,
    valid_fraction: float = 0.1,
    settings: dict[str, Any] | None = None,
) -> int:
    """Write every complete demo of ``sources`` (in seed order) to ``out``, recording the
    collection ``settings`` if given; returns the number of demos written."""
    found, failures = collect_outcomes(sources, env_args)
    seeds = sorted(found)
    if num_demos is not None and len(seeds) >= num_demos:
        seeds = seeds[:num_demos]
        failures = {s for s in failures if seeds and s < seeds[-1]}
    tmp = out.with_name(out.name + ".merging")
    tmp.unlink(missing_ok=True)
    handles: dict[Path, h5py.File] = {}
    try:
        with contextlib.ExitStack() as stack, h5py.File(tmp, "w") as g:
            init_file(g, env_args, valid_fraction, settings)
            total = 0
            for i, seed in enumerate(seeds):
                src, name = found[seed]
                if src not in handles:
                    handles[src] = stack.enter_context(open_dataset(src))
                f = handles[src]
                f.copy(f["data"][name], g["data"], name=f"demo_{i}")
                total += int(f["data"][name].attrs["num_samples"])
            names = [f"demo_{i}" for i in range(len(seeds))]
            g["data"].attrs["total"], g["data"].attrs["num_demos"] = total, len(names)
            write_masks(g, names, valid_fraction)
            g.attrs["failed_seeds"] = np.array(sorted(failures), np.int64)
            g.attrs["num_failures"] = len(failures)
        os.replace(tmp, out)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise GeopegError(f"merging into {out} failed: {str(err).splitlines()[0]}") from None
    return len(seeds)
