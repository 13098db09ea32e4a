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
from geopeg.errors import GeopegError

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
from geopeg.evaluate.rollout import evaluate_episode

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
evaluate_episode(first, env, seed_run=0, index=0, max_steps=2)
evaluate_episode(second, env, seed_run=0, index=0, max_steps=2)
assert first.draws == second.draws, (first.draws, second.draws)
print("same")
"""


def test_rollout_seeds_torch_random_and_numpy_explicitly():
    res = subprocess.run(
        [sys.executable, "-c", _SEEDING, str(TESTS_DIR)],
        capture_output=True,
        text=True,
        # the geopeg this test imports (a checkout on PYTHONPATH wins over an installed one)
        env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin", "PYTHONPATH": str(SRC.parent)},
    )
    assert res.returncode == 0 and res.stdout.strip() == "same", res.stderr[-2000:]


class _TaskError(Exception):
    """What Ray raises in the driver for a failed task: the task's own exception as .cause."""

    def __init__(self, cause: BaseException) -> None:
        super().__init__(f"task failed: {cause!r}")
        self.cause = cause


class _ClockRay:
    """A fake Ray on a clock: an item submitted at time t finishes at t + its duration, and
    ``wait`` returns the first to finish. ``outcome`` maps an item to its value (or an
    exception it raises)."""

    def __init__(self, durations: dict, outcome=lambda item: item * 10) -> None:
        self.durations, self.outcome = durations, outcome
        self.now, self.finish, self.refs = 0.0, {}, {}
        self.running: dict = {}  # slot -> items on it now
        self.peak: dict = {}  # slot -> most items on it at once
        self.submitted: list = []
        self.drained: tuple | None = None

    def submit(self, slot, item):
        ref = object()
        self.finish[ref], self.refs[ref] = self.now + self.durations[item], (slot, item)
        self.running.setdefault(slot, []).append(item)
        self.peak[slot] = max(self.peak.get(slot, 0), len(self.running[slot]))
        self.submitted.append((self.now, slot, item))
        return ref

    def wait(self, refs, num_returns, timeout=None):
        if num_returns > 1:  # the drain after an error
            self.drained = (sorted(self.refs[r][1] for r in refs), timeout)
            return refs, []
        ref = min(refs, key=self.finish.__getitem__)
        self.now = max(self.now, self.finish[ref])
        slot, item = self.refs[ref]
        self.running[slot].remove(item)
        return [ref], [r for r in refs if r is not ref]

    def get(self, ref):
        value = self.outcome(self.refs[ref][1])
        if isinstance(value, BaseException):
            raise _TaskError(value)
        return value


def test_scheduler_calls_back_in_completion_order_one_item_per_slot():
    ray = _ClockRay({0: 5, 1: 1, 2: 1, 3: 1, 4: 3})
    seen = []
    parallel.run_tasks(ray, range(5), ray.submit, lambda i, v: seen.append((ray.now, i, v)),
                       slots=["a", "b"])  # fmt: skip
    # a runs 0 (0-5); b runs 1 (0-1), 2 (1-2), 3 (2-3), 4 (3-6): callbacks as each finishes
    assert seen == [(1, 1, 10), (2, 2, 20), (3, 3, 30), (5, 0, 0), (6, 4, 40)]
    when_where = [(t, s) for t, s, _ in ray.submitted]
    assert when_where == [(0, "a"), (0, "b"), (1, "b"), (2, "b"), (3, "b")]
    assert ray.peak == {"a": 1, "b": 1}


def test_scheduler_asks_a_work_function_again_after_each_result():
    """Collection's seed plan: nothing more for now while enough attempts are in flight, more
    when one fails (here odd items "fail" and need a replacement)."""
    ray = _ClockRay({i: 1 + i % 3 for i in range(20)}, outcome=lambda i: i % 2 == 0)
    wins, in_flight, nxt = [], set(), iter(range(20))

    def pull():
        if len(wins) + len(in_flight) >= 4:
            return None
        in_flight.add(item := next(nxt))
        return item

    def record(item, ok):
        in_flight.discard(item)
        if ok:
            wins.append(item)

    parallel.run_tasks(ray, pull, ray.submit, record, slots=["a", "a", "b", "b"])
    assert sorted(wins) == [0, 2, 4, 6] and not in_flight
    submitted = [i for *_, i in ray.submitted]
    assert submitted == list(range(len(submitted))) and ray.peak == {"a": 2, "b": 2}


def test_a_failed_item_raises_its_own_error_and_drains_the_rest():
    boom = GeopegError("seed 2: the env exploded")
    ray = _ClockRay({i: 1 if i == 2 else 9 for i in range(6)},
                    outcome=lambda i: boom if i == 2 else i)  # fmt: skip
    seen = []
    with pytest.raises(GeopegError) as info:
        parallel.run_tasks(ray, range(6), ray.submit, lambda i, v: seen.append(i),
                           slots=["a", "b", "c"], drain_s=120)  # fmt: skip
    assert info.value is boom and isinstance(info.value.__cause__, _TaskError)
    assert seen == [] and [i for *_, i in ray.submitted] == [0, 1, 2]  # nothing more started
    assert ray.drained == ([0, 1], 120)  # in-flight items got their time to finish


def test_an_error_in_the_callback_stops_the_work_like_a_failed_item():
    ray = _ClockRay({i: 1 for i in range(4)})

    def stop(item, value):
        raise GeopegError(f"limit reached at {item}")

    with pytest.raises(GeopegError, match="limit reached at 0"):
        parallel.run_tasks(ray, range(4), ray.submit, stop, slots=["a", "b"])
    assert ray.drained is None  # no drain_s: nothing waited for


def test_remote_tasks_all_start_at_once_and_failures_can_be_collected():
    """The grid: no slots (Ray queues the tasks), a failed cell reported, the others go on."""
    ray = _ClockRay({i: 4 - i for i in range(4)},
                    outcome=lambda i: ValueError(f"cell {i}") if i == 1 else i)  # fmt: skip
    done, failed = [], []
    parallel.run_tasks(ray, range(4), ray.submit, lambda i, v: done.append(i),
                       on_error=lambda i, err: failed.append((i, str(err))))  # fmt: skip
    assert {t for t, *_ in ray.submitted} == {0} and {s for _, s, _ in ray.submitted} == {None}
    assert done == [3, 2, 0] and failed == [(1, "cell 1")]


class _Worker:
    def __init__(self, scale: int) -> None:
        self.scale = scale

    def run(self, x: int) -> tuple[int, int]:
        if x < 0:
            raise GeopegError(f"negative item {x}")
        return x, x * self.scale

    def close(self) -> None:
        pass


@pytest.mark.slow  # real Ray: the default run keeps one such test, test_evaluate.py's
def test_actor_pool_on_real_ray_runs_items_and_raises_the_workers_error():
    ray = pytest.importorskip("ray")
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with parallel.ray_pool(2) as ray, parallel.ActorPool(ray, _Worker, [(1,), (1,)]) as pool:
        pool.ready()
        got = []
        pool.run(range(6), lambda a, x: a.run.remote(x), lambda x, v: got.append(v), per_actor=2)
        assert sorted(got) == [(x, x) for x in range(6)]
        with pytest.raises(GeopegError, match="negative item -1"):
            pool.run([3, -1, 4], lambda a, x: a.run.remote(x), lambda x, v: None, drain_s=30)
