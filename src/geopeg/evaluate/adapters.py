"""External policies (LeRobot-style) scored by geopeg's evaluation protocol.

The adapter protocol: an object with ``act(obs: dict) -> np.ndarray (18,)`` and, optionally,
``reset()`` (called at the start of every episode). ``obs`` uses LeRobot's keys and layout,
as a LeRobot policy sees one frame of a dataset exported by ``geopeg data export``:

- ``observation.state``: float32 (18,), both ee poses ``[left xyz + 6-D, right xyz + 6-D]``
- ``observation.joints`` float32 (12,), ``observation.gripper`` float32 (2,)
- ``observation.images.<view>``: float32 (3, H, W) in [0, 1] (CHW, RGB), one per env view
- ``task``: the episode's task string, as in the export's ``meta/tasks.parquet``. It names
  the shape, which the paper's policies must infer from the images: a policy conditioned on
  it is told more than they were.

The action is the env's: absolute ee targets ``[left vec9, right vec9]`` in the world frame.
``geopeg eval --adapter SPEC`` builds the adapter in every rollout worker from ``SPEC`` =
``package.module:Class`` or ``path/to/file.py:Class`` (with ``--adapter-arg X`` passed to
the constructor, e.g. a checkpoint folder) and scores it like a run's checkpoint: same seeds,
episodes, step limit, files. An adapter may define ``bind_env(env)`` to see the env itself;
that is privileged (scripted baselines, tests), not for a learned policy.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import sys
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from geopeg.errors import GeopegError, debug_enabled, user_code_error
from geopeg.sim.layout import VIEWS


class Adapter(Protocol):
    def act(self, obs: dict[str, Any]) -> np.ndarray: ...


def lerobot_obs(obs: dict[str, np.ndarray], task: str) -> dict[str, Any]:
    """One env observation in LeRobot's keys (the export's map, ``data.lerobot.schema``):
    vectors float32, images (3, H, W) in [0, 1]."""
    from geopeg.data.lerobot.schema import IMAGE_PREFIX, VECTOR_KEYS

    out: dict[str, Any] = {lr: np.asarray(obs[k], np.float32) for k, lr in VECTOR_KEYS if k in obs}
    for view in VIEWS:
        if view in obs:
            img = np.asarray(obs[view])  # (H, W, 3) uint8
            out[IMAGE_PREFIX + view] = img.transpose(2, 0, 1).astype(np.float32) / 255.0
    out["task"] = task
    return out


class AdapterPolicy:
    """A ``geopeg.envs.Policy`` (``act(obs)``, ``reset()``) around an adapter: converts each env
    observation to LeRobot's layout and checks the action.

    The adapter is user code: an exception from its ``act``, ``reset`` or ``bind_env`` is one
    line naming the adapter, the call and the exception (``errors.user_code_error``), or,
    with ``debug`` (``GEOPEG_DEBUG=1``), the exception itself with its full traceback."""

    def __init__(self, adapter: Any, variation: str, debug: bool = False) -> None:
        if not callable(getattr(adapter, "act", None)):
            raise GeopegError(f"{type(adapter).__name__} has no act(obs); it is not an adapter")
        self.adapter, self.variation, self.task, self.debug = adapter, variation, "", debug

    def _call(self, method: str, *args: Any) -> Any:
        if isinstance(self.adapter, _Unbuilt):
            raise self.adapter.error
        try:
            return getattr(self.adapter, method)(*args)
        except Exception as err:
            if self.debug:
                raise
            raise user_code_error(
                f"adapter {type(self.adapter).__name__}", f"{method}()", err
            ) from None

    def bind_env(self, env: Any) -> None:
        if hasattr(self.adapter, "bind_env"):
            self._call("bind_env", env)

    def on_reset(self, info: dict[str, Any]) -> None:
        from geopeg.data.lerobot.schema import task_string

        self.task = task_string(str(info.get("shape", "unknown")), self.variation)

    def reset(self) -> None:
        if hasattr(self.adapter, "reset"):
            self._call("reset")

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        action = np.asarray(self._call("act", lerobot_obs(obs, self.task)), np.float32)
        action = action.reshape(-1) if action.size == 18 else action  # (1, 18) from a batch
        if action.shape != (18,) or not np.all(np.isfinite(action)):
            name = type(self.adapter).__name__
            raise GeopegError(f"{name}.act returned {action.shape}; expected finite (18,)")
        return action


def load_adapter_class(spec: str) -> type:
    """The class named by ``module:Class`` or ``path/to/file.py:Class``."""
    target, sep, name = spec.rpartition(":")
    if not sep or not target or not name:
        raise GeopegError(f"adapter {spec!r}: expected module:Class or path/to/file.py:Class")
    if target.endswith(".py"):
        path = Path(target)
        if not path.is_file():
            raise GeopegError(f"adapter file {path} does not exist; pass path/to/file.py:Class")
        module_spec = importlib.util.spec_from_file_location(f"geopeg_adapter_{path.stem}", path)
        assert module_spec is not None and module_spec.loader is not None
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[module_spec.name] = module  # dataclasses and pickling look it up there
        _user_code(f"adapter file {path}", "importing it", module_spec.loader.exec_module, module)
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as err:
            raise GeopegError(f"adapter module {target!r} cannot be imported ({err})") from None
        except Exception as err:
            if debug_enabled():
                raise
            raise user_code_error(f"adapter module {target}", "importing it", err) from None
    if not hasattr(module, name):
        raise GeopegError(f"adapter {spec!r}: {target} has no {name!r}")
    return getattr(module, name)


def _user_code(who: str, call: str, fn: Any, *args: Any) -> Any:
    """``fn(*args)`` where ``fn`` runs the user's code: one-line GeopegError if it raises
    (the exception itself with ``GEOPEG_DEBUG=1``)."""
    try:
        return fn(*args)
    except Exception as err:
        if debug_enabled():
            raise
        raise user_code_error(who, call, err) from None


class _Unbuilt:
    """Stands in for an adapter whose constructor raised: the error is raised at the first
    episode's ``reset`` instead. A Ray actor whose constructor raises dies, and the driver
    sees a multi-line ActorDiedError; an error from a method arrives as itself."""

    def __init__(self, error: GeopegError) -> None:
        self.error = error

    def reset(self) -> None:
        raise self.error

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        raise self.error


def make_adapter_policy(
    spec: str, arg: str | None, variation: str, debug: bool = False
) -> AdapterPolicy:
    """Build the adapter (``Class()`` or ``Class(arg)``) wrapped as a geopeg policy; what
    each rollout worker calls. ``debug``: the driver's ``GEOPEG_DEBUG`` (workers may not see
    its environment): an exception in the adapter's constructor then keeps its traceback."""
    cls = load_adapter_class(spec)
    call = f"{cls.__name__}({'' if arg is None else repr(arg)})"
    try:
        adapter = cls() if arg is None else cls(arg)
    except Exception as err:
        if debug:
            raise
        error = user_code_error(f"adapter {spec}", call, err)
        return AdapterPolicy(_Unbuilt(error), variation)
    return AdapterPolicy(adapter, variation, debug)


def load_env_args(path: Path) -> dict[str, Any]:
    """robomimic env_args from a dataset (.hdf5), a LeRobot export folder (its
    meta/geopeg/info.json), a run folder or an env_args.json."""
    from geopeg.data.lerobot.schema import GEOPEG_INFO_PATH

    path = Path(path)
    if path.suffix in (".hdf5", ".h5"):
        from geopeg.data import load_env_args as from_dataset

        return from_dataset(path)
    for candidate in (path, path / "env_args.json", path / GEOPEG_INFO_PATH):
        if candidate.is_file():
            data = json.loads(candidate.read_text())
            if "env_kwargs" in data.get("env_args", data):
                return data.get("env_args", data)
    raise GeopegError(
        f"{path} has no env settings; pass --env-from a dataset .hdf5, a LeRobot export "
        "folder or an env_args.json"
    )


def adapter_setup(cfg: Any) -> tuple[Any, Any, Path, dict[str, Any], dict[str, Any]]:
    """``geopeg eval --adapter``: (env config, policy factory, out folder, resume key, label)
    for ``geopeg.evaluate.run``'s scoring, from an ``EvalConfig``."""
    import dataclasses
    import functools

    from geopeg.envs.config import EnvConfig
    from geopeg.evaluate.run_folder import note_shape_drift

    source = cfg.env_from or cfg.run
    if source is None:
        raise GeopegError("--adapter needs --env-from DATASET (.hdf5, LeRobot export folder)")
    env_args = load_env_args(Path(source))
    env_cfg = EnvConfig.from_record(env_args)
    note_shape_drift(env_args)  # as for a run: the recorded shape list, said so
    changes = {"variation": cfg.variation, "physics": cfg.physics, "max_steps": cfg.max_steps}
    changes = {k: v for k, v in changes.items() if v is not None}
    env_cfg = EnvConfig.from_dict(dataclasses.replace(env_cfg, **changes).to_dict())
    load_adapter_class(cfg.adapter)  # a bad spec fails here, not in every worker
    name = cfg.adapter.rpartition(":")[2]
    out = Path(cfg.out) if cfg.out else Path("eval") / f"{name}-{env_cfg.variation}"
    policy = functools.partial(
        make_adapter_policy, cfg.adapter, cfg.adapter_arg, env_cfg.variation, debug_enabled()
    )
    key = {"adapter": cfg.adapter, "adapter_arg": cfg.adapter_arg, "env": env_cfg.to_dict(),
           "max_steps": cfg.max_steps}  # fmt: skip
    label = {"model": cfg.model_name or name, "encoder": None, "policy": cfg.adapter,
             "variation": env_cfg.variation, "num_demos": cfg.num_demos,
             "run": cfg.adapter_arg, "checkpoint": None}  # fmt: skip
    return env_cfg, policy, out, key, label


class ExampleAdapter:
    """The protocol in a few lines: holds both arms where they are. A LeRobot policy's
    adapter has the same shape: build the policy in ``__init__(checkpoint)``, add a batch
    dimension to each array of ``obs`` (and ``torch.from_numpy``) in ``act``, call the
    policy's ``select_action`` and return its (18,) action; ``reset()`` clears its queue."""

    def __init__(self, checkpoint: str | None = None) -> None:
        self.checkpoint = checkpoint

    def reset(self) -> None:
        self.steps = 0

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        for key, value in obs.items():
            if key.startswith("observation.images.") and (value.ndim != 3 or value.shape[0] != 3):
                raise GeopegError(f"{key} has shape {value.shape}; expected (3, H, W)")
        self.steps += 1
        return np.asarray(obs["observation.state"], np.float32).copy()
