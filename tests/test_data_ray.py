"""Parallel collection on a local Ray runtime: 2 workers give the same demos as 1 (failures
skipped the same way), shards are merged in seed order, and an interrupted parallel job
(shards left behind) is merged and completed by --resume."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from fake_env import TESTS_DIR, fake_collect_config
from geopeg.data import list_demos, read_demo, verify_dataset
from geopeg.data.collect import ShardWorker, collect_dataset, shard_dir
from geopeg.data.store import make_env_args

pytest.importorskip("ray")
FAILING = "fake_env:FailingFakeEnvConfig"


def _seeds_and_failures(path):
    with h5py.File(path) as f:
        seeds = [int(f[f"data/{n}"].attrs["seed"]) for n in list_demos(path)]
        return seeds, sorted(int(s) for s in f.attrs["failed_seeds"])


def _same_demos(a, b):
    assert list_demos(a) == list_demos(b)
    for name in list_demos(a):
        x, y = read_demo(a, name), read_demo(b, name)
        assert x["attrs"]["seed"] == y["attrs"]["seed"]
        assert np.array_equal(x["actions"], y["actions"])
        for key in x["obs"]:
            assert np.array_equal(x["obs"][key], y["obs"][key]), (name, key)


@pytest.mark.slow  # real Ray: the default run keeps one such test, test_evaluate.py's
def test_two_ray_workers_match_one_worker(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", str(TESTS_DIR))  # Ray workers import the fake env
    one, two = tmp_path / "one.hdf5", tmp_path / "two.hdf5"
    collect_dataset(fake_collect_config(one, num_demos=9, env_config_entry=FAILING))
    summary = collect_dataset(
        fake_collect_config(two, num_demos=9, env_config_entry=FAILING, workers=2)
    )
    assert summary["new_demos"] == 9
    assert not shard_dir(two).exists()  # merged and cleaned up
    assert verify_dataset(two) == []
    assert (
        _seeds_and_failures(two)
        == _seeds_and_failures(one)
        == ([0, 1, 2, 4, 5, 6, 8, 9, 10], [3, 7])
    )
    _same_demos(one, two)


def test_resume_merges_shards_of_an_interrupted_parallel_job(tmp_path):
    out = tmp_path / "p.hdf5"
    cfg = fake_collect_config(out, num_demos=8, env_config_entry=FAILING)
    from geopeg.data.collect import env_config_from

    env_args = make_env_args(env_config_from(cfg).to_dict())
    shards = shard_dir(out)
    shards.mkdir()
    # What two workers killed mid-job leave: out-of-order seeds, a gap (seed 5), a failure.
    for k, seeds in enumerate([[0, 2, 3, 6], [1, 4]]):
        w = ShardWorker(cfg, str(shards / f"shard_{k}.hdf5"), env_args)
        for s in seeds:
            w.run(s)
        w.close()
    collect_dataset(fake_collect_config(out, num_demos=8, env_config_entry=FAILING, resume=True))
    assert not shards.exists() and verify_dataset(out) == []
    clean = tmp_path / "clean.hdf5"
    collect_dataset(fake_collect_config(clean, num_demos=8, env_config_entry=FAILING))
    assert (
        _seeds_and_failures(out) == _seeds_and_failures(clean) == ([0, 1, 2, 4, 5, 6, 8, 9], [3, 7])
    )
    _same_demos(out, clean)


@pytest.mark.slow
def test_real_env_two_workers_match_one_worker(tmp_path):
    pytest.importorskip("geopeg.envs.peg_in_hole")
    from geopeg.data.collect import CollectConfig

    def cfg(out, workers):
        return CollectConfig(
            variation="XZTYZR", num_demos=6, out=out, image_size=32, workers=workers, progress=False
        )

    one, two = tmp_path / "one.hdf5", tmp_path / "two.hdf5"
    collect_dataset(cfg(one, 1))
    collect_dataset(cfg(two, 2))
    assert verify_dataset(two) == []
    _same_demos(one, two)
