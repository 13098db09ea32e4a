"""Ray for the parallel stages (collection, evaluation, the benchmark grid): one way to start it.

    with ray_pool(num_cpus=4, address=None) as ray:
        actor = ray.remote(num_cpus=1)(Worker)
        ...

Every worker process gets the same ``runtime_env`` (:func:`runtime_env`): the driver's
``PYTHONPATH``, so that a module the driver imports from there (a custom ``--env-entry``, the
test suite's fake env) imports in the workers too, and ``PYTHONHASHSEED`` (the driver's, else
``0``), so that workers behave alike from run to run. Ray is imported only when a pool starts.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Iterator
from typing import Any

from geopeg.errors import GeopegError

__all__ = ["import_ray", "ray_pool", "runtime_env"]


def import_ray() -> Any:
    """The ``ray`` module, or a one-line GeopegError saying how to get it."""
    try:
        import ray
    except ImportError:
        raise GeopegError(
            "parallel workers need Ray, which is not installed: pip install 'geopeg[ray]', "
            "or use --workers 1"
        ) from None
    return ray


def runtime_env() -> dict[str, Any]:
    """The ``runtime_env`` every geopeg Ray job starts its workers with (module docstring)."""
    env_vars = {"PYTHONHASHSEED": os.environ.get("PYTHONHASHSEED", "0")}
    if os.environ.get("PYTHONPATH"):
        env_vars["PYTHONPATH"] = os.environ["PYTHONPATH"]
    return {"env_vars": env_vars}


@contextlib.contextmanager
def ray_pool(
    num_cpus: int, address: str | None = None, *, log_to_driver: bool = True
) -> Iterator[Any]:
    """Ray for the duration of the block, yielding the ``ray`` module.

    Starts a local runtime with ``num_cpus`` CPUs (no dashboard), or joins the cluster at
    ``address``, with :func:`runtime_env`, and shuts it down at the end. If the caller has
    already initialised Ray, that runtime is used as it is and left running.
    """
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        t0 = time.perf_counter()
        kwargs: dict[str, Any] = {"runtime_env": runtime_env(), "log_to_driver": log_to_driver}
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=int(num_cpus), include_dashboard=False, **kwargs)
        print(f"ray: started in {time.perf_counter() - t0:.1f}s", file=sys.stderr)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()
