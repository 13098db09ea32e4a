"""Ray for the parallel stages (collection, evaluation, the benchmark grid): one way to start
it and one way to hand it work.

    with ray_pool(num_cpus=4, address=None) as ray, ActorPool(ray, Worker, [(a,), (b,)]) as pool:
        pool.run(items, lambda actor, item: actor.run.remote(item), on_result)

:func:`run_tasks` is the one scheduler: it submits work items as places free up (an actor
each, or any number of remote tasks), waits for them one at a time and calls back on each
result in the driver as it arrives, in completion order. :class:`ActorPool` starts the actors
it runs on and closes them. Collection runs seeds on one actor per shard, evaluation runs
episodes on one actor per env + policy, the grid runs cells as remote tasks whose dataset
argument is the ObjectRef of their collect task.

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
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, TypeVar

from geopeg.errors import GeopegError

__all__ = ["ActorPool", "import_ray", "ray_pool", "run_tasks", "runtime_env"]

T = TypeVar("T")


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


def run_tasks(
    ray: Any,
    items: Iterable[T] | Callable[[], T | None],
    submit: Callable[[Any, T], Any],
    on_result: Callable[[T, Any], None],
    *,
    slots: Sequence[Any] | None = None,
    on_error: Callable[[T, BaseException], None] | None = None,
    drain_s: float | None = None,
) -> None:
    """Run work items on Ray, calling ``on_result(item, value)`` for each as it finishes.

    ``items``: the work (never None), or a function that gives the next item or None when
    there is none for now; it is asked again after every result (collection's seed plan
    hands out another seed when an attempt fails). ``submit(slot, item)`` starts one item and
    returns its ObjectRef; its arguments may be ObjectRefs of other tasks (the grid's cells
    take their dataset's), which Ray resolves before the item starts. ``slots``: where items
    run, each holding one at a time (an actor listed twice holds two; a freed slot goes to the
    back of the queue); None submits every item at once with slot None, for remote tasks that
    Ray queues on its resources.

    Callbacks run in the driver, in completion order. A failed item raises its own exception
    (unwrapped from Ray's ``RayTaskError``), as does an exception from ``on_result``; nothing
    more is submitted, and with ``drain_s`` the items in flight get that many seconds to
    finish first (so that no worker is stopped mid-write). With ``on_error``, a failed item's
    exception goes there instead and the others go on.
    """
    pull = items if callable(items) else _puller(items)
    free = None if slots is None else deque(slots)
    pending: dict[Any, tuple[Any, T]] = {}

    def fill() -> None:
        while free is None or free:
            item = pull()
            if item is None:
                return
            slot = None if free is None else free.popleft()
            pending[submit(slot, item)] = (slot, item)

    try:
        fill()
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            slot, item = pending.pop(ref)
            if free is not None:
                free.append(slot)
            try:
                value = ray.get(ref)
            except Exception as err:
                cause = _own_error(err)
                if on_error is None:
                    raise cause from (None if cause is err else err)
                on_error(item, cause)
            else:
                on_result(item, value)
            fill()
    finally:
        if pending and drain_s is not None:
            ray.wait(list(pending), num_returns=len(pending), timeout=drain_s)


def _puller(items: Iterable[T]) -> Callable[[], T | None]:
    it = iter(items)
    return lambda: next(it, None)


def _own_error(err: BaseException) -> BaseException:
    """The exception a task raised, out of the ``RayTaskError`` that carries it to the driver
    (and out of the ``ActorDiedError`` around that, when an actor's constructor raised)."""
    while isinstance(cause := getattr(err, "cause", None), BaseException) and cause is not err:
        err = cause
    return err


class ActorPool:
    """Ray actors of one class, one per argument tuple, closed (``close()``) at the end.

    ``run`` hands them work through :func:`run_tasks`. A class without ``close`` is left to
    Ray's shutdown. Creating the actors does not wait for them; :meth:`ready` does.
    """

    def __init__(
        self, ray: Any, cls: type, args: Sequence[tuple[Any, ...]], num_cpus: float = 1
    ) -> None:
        self.ray = ray
        actor_cls = ray.remote(num_cpus=num_cpus)(cls)
        self.actors = [actor_cls.remote(*a) for a in args]
        self._closes = hasattr(cls, "close")

    def __enter__(self) -> ActorPool:
        return self

    def __exit__(self, exc_type: type | None, *exc: object) -> None:
        if exc_type is None:
            self.close()
            return
        with contextlib.suppress(Exception):  # the error that ended the work is the one to see
            self.close()

    def ready(self) -> None:
        """Wait until every actor is built (its ``__init__`` done)."""
        self.ray.get([a.__ray_ready__.remote() for a in self.actors])

    def run(
        self,
        items: Iterable[T] | Callable[[], T | None],
        call: Callable[[Any, T], Any],
        on_result: Callable[[T, Any], None],
        *,
        per_actor: int = 1,
        drain_s: float | None = None,
    ) -> None:
        """:func:`run_tasks` over the actors, ``per_actor`` items queued on each at a time."""
        slots = [a for a in self.actors for _ in range(per_actor)]
        run_tasks(self.ray, items, call, on_result, slots=slots, drain_s=drain_s)

    def close(self) -> None:
        """Call every actor's ``close()`` (after the work queued on it) and wait for them."""
        actors, self.actors = self.actors, []
        if actors and self._closes:
            self.ray.get([a.close.remote() for a in actors])
