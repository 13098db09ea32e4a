"""One Ray pool helper (geopeg.parallel) with one runtime_env for every parallel stage, and
explicit per-episode seeding in rollouts (not "torch only if something imported it")."""

from __future__ import annotations

import ast
import subprocess
import sys
import types
from pathlib import Path

import pytest

import geopeg
from fake_env import TESTS_DIR
from geopeg import parallel

SRC = Path(geopeg.__file__).parent


def test_runtime_env_carries_pythonpath_and_hash_seed(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", "/some/where")
    monkeypatch.delenv("PYTHONHASHSEED", raising=False)
    assert parallel.runtime_env() == {
        "env_vars": {"PYTHONHASHSEED": "0", "PYTHONPATH": "/some/where"}
    }
    monkeypatch.setenv("PYTHONHASHSEED", "7")  # the driver's own choice wins
    monkeypatch.delenv("PYTHONPATH")
    assert parallel.runtime_env() == {"env_vars": {"PYTHONHASHSEED": "7"}}


class _FakeRay(types.ModuleType):
    def __init__(self, initialized: bool = False) -> None:
        super().__init__("ray")
        self.inits: list[dict] = []
        self.shutdowns = 0
        self._up = initialized

    def is_initialized(self) -> bool:
        return self._up

    def init(self, **kwargs) -> None:
        self.inits.append(kwargs)
        self._up = True

    def shutdown(self) -> None:
        self.shutdowns += 1
        self._up = False


@pytest.mark.parametrize("address", [None, "ray://head:10001"])
def test_pool_starts_with_the_runtime_env_local_or_remote(monkeypatch, address):
    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.setenv("PYTHONPATH", "/x")
    with parallel.ray_pool(3, address, log_to_driver=False) as ray:
        assert ray is fake and fake.shutdowns == 0
    (kwargs,) = fake.inits
    assert kwargs["runtime_env"] == parallel.runtime_env() and kwargs["log_to_driver"] is False
    assert kwargs.get("address") == address
    assert kwargs.get("num_cpus") == (None if address else 3)
    assert fake.shutdowns == 1


def test_pool_leaves_a_callers_ray_alone_and_shuts_down_on_error(monkeypatch):
    fake = _FakeRay(initialized=True)
    monkeypatch.setitem(sys.modules, "ray", fake)
    with parallel.ray_pool(2):
        pass
    assert fake.inits == [] and fake.shutdowns == 0
    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    with pytest.raises(RuntimeError), parallel.ray_pool(2):
        raise RuntimeError("a worker failed")
    assert fake.shutdowns == 1


def test_missing_ray_is_a_one_line_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(geopeg.errors.GeopegError, match="pip install 'geopeg\\[ray\\]'"):
        with parallel.ray_pool(2):
            pass


def _ray_uses(path: Path) -> list[str]:
    """``import ray`` / ``ray.init(...)`` / ``ray.shutdown()`` in one source file."""
    tree = ast.parse(path.read_text())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import) and any(a.name == "ray" for a in node.names):
            found.append(f"{path.name}:{node.lineno} import ray")
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id == "ray"
            and node.attr in ("init", "shutdown")
        ):
            found.append(f"{path.name}:{node.lineno} ray.{node.attr}")
    return found


def test_only_the_helper_starts_ray():
    uses = [u for p in sorted(SRC.rglob("*.py")) if p.name != "parallel.py" for u in _ray_uses(p)]
    assert uses == [], "start Ray through geopeg.parallel.ray_pool"


@pytest.mark.slow
def test_real_workers_see_pythonpath_and_hash_seed(monkeypatch):
    pytest.importorskip("ray")
    monkeypatch.setenv("PYTHONPATH", str(TESTS_DIR))
    monkeypatch.delenv("PYTHONHASHSEED", raising=False)
    with parallel.ray_pool(1) as ray:

        @ray.remote(num_cpus=1)
        def probe() -> tuple[str | None, str | None, bool]:
            import importlib.util
            import os

            found = importlib.util.find_spec("fake_env") is not None
            return os.environ.get("PYTHONHASHSEED"), os.environ.get("PYTHONPATH"), found

        seed, path, importable = ray.get(probe.remote())
    assert seed == "0" and str(TESTS_DIR) in (path or "") and importable


# A policy that imports torch only inside act(): the old rollout seeded torch only if torch
# was already imported, so the first episode's draws differed from a re-run of the same seed.
_SEEDING = """
import sys
sys.path.insert(0, sys.argv[1])
from fake_env import FakePegEnv
from geopeg.evaluate.rollout import run_episode

class LazyTorchPolicy:
    def __init__(self):
        self.draws = []
    def reset(self):
        pass
    def act(self, obs):
        import random
        import numpy as np
        import torch
        self.draws.append((torch.rand(1).item(), random.random(), np.random.rand()))
        return obs["proprio"]

assert "torch" not in sys.modules
env = FakePegEnv()
first, second = LazyTorchPolicy(), LazyTorchPolicy()
run_episode(first, env, seed_run=0, index=0, max_steps=2)
run_episode(second, env, seed_run=0, index=0, max_steps=2)
assert first.draws == second.draws, (first.draws, second.draws)
print("same")
"""


def test_rollout_seeds_torch_random_and_numpy_explicitly():
    res = subprocess.run(
        [sys.executable, "-c", _SEEDING, str(TESTS_DIR)],
        capture_output=True,
        text=True,
        env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"},
    )
    assert res.returncode == 0 and res.stdout.strip() == "same", res.stderr[-2000:]
