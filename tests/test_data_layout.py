"""Dataset layout (robomimic keys, shapes, dtypes, attrs), action derivation, seeds and
failure skipping, determinism, and the reading API."""

from __future__ import annotations

import dataclasses
import importlib.util
import json

import h5py
import numpy as np
import pytest

from fake_env import FakeEnvConfig, fake_collect_config
from geopeg import geometry as geo
from geopeg.data import (
    ENV_NAME,
    actions_from_proprio,
    collect_dataset,
    delta_actions,
    list_demos,
    load_env_args,
    read_demo,
    verify_dataset,
)
from geopeg.errors import GeopegError

HAVE_ENV = importlib.util.find_spec("geopeg.envs.peg_in_hole") is not None
VIEWS = ("top", "left_wrist", "right_wrist")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("layout") / "d.hdf5"
    collect_dataset(fake_collect_config(out, num_demos=12))
    return out


def test_every_key_shape_and_dtype(dataset):
    with h5py.File(dataset) as f:
        assert f.attrs["geopeg_version"] and f.attrs["git_commit"]
        assert int(f.attrs["num_failures"]) == 0
        data = f["data"]
        env_args = json.loads(data.attrs["env_args"])
        assert env_args["env_name"] == ENV_NAME == "geopeg/PegInHole-v2"
        assert env_args["env_version"] == 2
        assert env_args["type"] == "geopeg"
        assert FakeEnvConfig.from_dict(env_args["env_kwargs"]) == FakeEnvConfig(
            variation="XZTYZR", image_size=32
        )
        names = sorted(data, key=lambda n: int(n.split("_")[1]))
        assert names == [f"demo_{i}" for i in range(12)]
        total = 0
        for name in names:
            g = data[name]
            n = int(g.attrs["num_samples"])
            total += n
            assert 10 <= n <= 40
            assert g["actions"].shape == (n, 18) and g["actions"].dtype == np.float32
            assert g["rewards"].shape == (n,) and g["dones"].shape == (n,)
            assert g["dones"][-1] == 1 and g["dones"][:-1].sum() == 0
            assert g["rewards"][-1] == 1.0
            for grp in ("obs", "next_obs"):
                assert set(g[grp]) == {*VIEWS, "proprio", "joints", "gripper"}
                for v in VIEWS:
                    ds = g[grp][v]
                    assert ds.shape == (n, 32, 32, 3) and ds.dtype == np.uint8
                    assert ds.chunks == (1, 32, 32, 3) and ds.compression == "lzf"
                assert g[grp]["proprio"].shape == (n, 18)
                assert g[grp]["joints"].shape == (n, 12) and g[grp]["gripper"].shape == (n, 2)
                assert g[grp]["proprio"].dtype == np.float32
            for a in ("seed", "shape", "symmetry_order", "peg_arm"):
                assert a in g.attrs
            grasp = json.loads(g.attrs["grasp"])
            assert set(grasp) == {"left", "right"} and set(grasp["left"]) >= {
                "xt",
                "zt",
                "yr",
                "zr",
            }
            assert g.attrs["peg_arm"] in ("left", "right")
        assert int(data.attrs["total"]) == total
        train = [m.decode() for m in f["mask/train"][:]]
        valid = [m.decode() for m in f["mask/valid"][:]]
        assert f["mask/train"].dtype.kind == "S"
        assert len(valid) >= 1 and not set(train) & set(valid)
        assert sorted(train + valid) == sorted(names)


def test_actions_are_proprio_two_frames_ahead_and_next_obs_shifts(dataset):
    d = read_demo(dataset, "demo_3")
    p, n = d["obs"]["proprio"], len(d["actions"])
    for t in range(n):
        assert np.array_equal(d["actions"][t], p[min(t + 2, n - 1)])
    with h5py.File(dataset) as f:
        nxt = f["data/demo_3/next_obs/top"][:]
    assert np.array_equal(nxt[:-1], d["obs"]["top"][1:]) and np.array_equal(
        nxt[-1], d["obs"]["top"][-1]
    )
    # the delta form inverts back to the absolute actions
    delta = delta_actions(p, d["actions"])
    back = np.stack([geo.absolute_from_delta(a, b) for a, b in zip(p, delta, strict=True)])
    assert np.allclose(back, d["actions"], atol=1e-5)
    assert not np.allclose(delta[:, :3], d["actions"][:, :3])
    assert actions_from_proprio(p[:1]).shape == (1, 18)


def test_reading_api(dataset):
    assert list_demos(dataset) == [f"demo_{i}" for i in range(12)]
    train, valid = list_demos(dataset, "train"), list_demos(dataset, "valid")
    assert sorted(train + valid, key=lambda n: int(n[5:])) == list_demos(dataset)
    with pytest.raises(GeopegError, match="valid filter keys"):
        list_demos(dataset, "test")
    with pytest.raises(GeopegError, match="no demo"):
        read_demo(dataset, "demo_99")
    with pytest.raises(GeopegError, match="no obs"):
        read_demo(dataset, "demo_0", keys=["front"])
    assert load_env_args(dataset)["env_kwargs"]["image_size"] == 32
    assert verify_dataset(dataset) == []


def _arrays(path):
    out = {}
    with h5py.File(path) as f:

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[:]
            out[name + "@attrs"] = {
                k: v for k, v in obj.attrs.items() if k not in ("created_utc", "git_commit")
            }

        f.visititems(visit)
    return out


def test_same_seeds_give_identical_datasets(tmp_path, dataset):
    a = tmp_path / "a.hdf5"
    collect_dataset(fake_collect_config(a, num_demos=12))
    x, y = _arrays(a), _arrays(dataset)
    assert x.keys() == y.keys()
    for k in x:
        if isinstance(x[k], np.ndarray):
            assert np.array_equal(x[k], y[k]), k
        else:
            assert {kk: str(v) for kk, v in x[k].items()} == {kk: str(v) for kk, v in y[k].items()}
    b = tmp_path / "b.hdf5"
    collect_dataset(fake_collect_config(b, num_demos=3, seed=100))
    assert not np.array_equal(
        read_demo(b, "demo_0")["actions"][:5], read_demo(a, "demo_0")["actions"][:5]
    )


def test_failures_are_skipped_deterministically_and_counted(tmp_path):
    out = tmp_path / "f.hdf5"
    summary = collect_dataset(
        fake_collect_config(out, num_demos=6, env_config_entry="fake_env:FailingFakeEnvConfig")
    )
    with h5py.File(out) as f:
        seeds = [int(f[f"data/demo_{i}"].attrs["seed"]) for i in range(6)]
        assert seeds == [0, 1, 2, 4, 5, 6]  # every seed % 4 == 3 fails in this env
        assert int(f.attrs["num_failures"]) == 1 and list(f.attrs["failed_seeds"]) == [3]
    assert summary["failures"] == 1 and summary["new_demos"] == 6


def test_too_many_failures_is_a_clear_error(tmp_path):
    out = tmp_path / "g.hdf5"
    with pytest.raises(GeopegError, match="expert failed 2 attempts"):
        collect_dataset(
            fake_collect_config(
                out, num_demos=20, max_failures=1, env_config_entry="fake_env:FailingFakeEnvConfig"
            )
        )
    assert verify_dataset(out) == []  # the demos collected before the error are kept intact
    assert len(list_demos(out)) == 6


@pytest.mark.skipif(not HAVE_ENV, reason="geopeg.envs.peg_in_hole not built yet")
def test_real_env_dataset_round_trips_env_config(tmp_path):
    from geopeg.data import CollectConfig, load_env_config
    from geopeg.envs.config import EnvConfig

    out = tmp_path / "real.hdf5"
    cfg = CollectConfig(
        variation="YRZR",
        num_demos=2,
        out=out,
        image_size=16,
        physics="kinematic",
        shapes=("arrow", "plus"),
        progress=False,
    )
    collect_dataset(cfg)
    again = tmp_path / "again.hdf5"
    collect_dataset(dataclasses.replace(cfg, out=again))  # the real env is deterministic too
    for name in list_demos(out):
        a, b = read_demo(out, name), read_demo(again, name)
        assert all(np.array_equal(a["obs"][k], b["obs"][k]) for k in a["obs"])
    want = EnvConfig(
        variation="YRZR", image_size=16, physics="kinematic", objects=("arrow", "plus")
    )
    assert load_env_config(out) == want
    assert verify_dataset(out) == []
    d = read_demo(out, "demo_1")
    assert d["obs"]["top"].shape[1:] == (16, 16, 3) and d["attrs"]["shape"] in ("arrow", "plus")
