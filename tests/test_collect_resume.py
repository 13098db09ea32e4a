"""`collect --resume` continues only a file of the same settings (seed, expert, frame limit,
env), refusing in one line that names the differing option, and counts what the file gained."""

from __future__ import annotations

import json
import shutil

import h5py
import pytest

from fake_env import fake_collect_config
from geopeg.cli import main
from geopeg.data import collect_dataset, list_demos, verify_dataset
from geopeg.data.collect import ShardWorker, env_config_from, shard_dir
from geopeg.data.layout import SETTINGS_ATTR, make_env_args
from geopeg.data.resume import collect_settings
from geopeg.errors import GeopegError
from geopeg.expert import ExpertConfig

FAILING = "fake_env:FailingFakeEnvConfig"


@pytest.fixture()
def four(tmp_path):
    out = tmp_path / "four.hdf5"
    collect_dataset(fake_collect_config(out, num_demos=4))
    return out


def _state(out):
    """What a refused resume must leave untouched: the file's demos and its .collect.json."""
    return list_demos(out), out.with_name(out.stem + ".collect.json").read_text()


@pytest.mark.parametrize(
    "change, flag",
    [
        ({"seed": 10}, "--seed 0 saved, 10 requested"),
        ({"max_frames": 30}, "--max-frames 40 saved, 30 requested"),
        ({"expert": ExpertConfig(jitter=0.005)}, "--expert.jitter 0.01 saved, 0.005 requested"),
        ({"valid_fraction": 0.2}, "--valid-fraction"),
        ({"variation": "ZR"}, "--variation 'XZTYZR' saved, 'ZR' requested"),
    ],
)
def test_resume_with_other_settings_refuses_and_names_them(four, change, flag):
    before = _state(four)
    with pytest.raises(GeopegError) as err:
        collect_dataset(fake_collect_config(four, num_demos=6, resume=True, **change))
    msg = str(err.value)
    assert flag in msg and "\n" not in msg and "new --out" in msg
    assert _state(four) == before  # nothing written, .collect.json not rewritten


def test_cli_resume_with_another_seed_is_one_line(four, capsys):
    rc = main([
        "collect", "--variation", "XZTYZR", "--num-demos", "6", "--out", str(four),
        "--image-size", "32", "--no-progress", "--env-entry", "fake_env:FakePegEnv",
        "--env-config-entry", "fake_env:FakeEnvConfig", "--resume", "--seed", "5",
    ])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1 and "--seed 0 saved, 5 requested" in err


def test_same_settings_resume_counts_what_the_file_gained(four, capsys):
    rc = main([
        "collect", "--variation", "XZTYZR", "--num-demos", "5", "--out", str(four),
        "--image-size", "32", "--no-progress", "--env-entry", "fake_env:FakePegEnv",
        "--env-config-entry", "fake_env:FakeEnvConfig", "--resume",
    ])  # fmt: skip
    assert rc == 0 and ": +1 demos (5 in the file), 0 failures" in capsys.readouterr().out
    summary = collect_dataset(fake_collect_config(four, num_demos=6, resume=True))
    assert (summary["new_demos"], summary["demos"], summary["failures"]) == (1, 6, 0)
    assert verify_dataset(four) == [] and len(list_demos(four)) == 6
    with h5py.File(four) as f:
        assert json.loads(f.attrs[SETTINGS_ATTR]) == collect_settings(
            fake_collect_config(four, num_demos=6)
        )
    again = collect_dataset(fake_collect_config(four, num_demos=6, resume=True, workers=1))
    assert (again["new_demos"], again["demos"]) == (0, 6)


def test_demos_dropped_by_the_merge_are_not_counted(tmp_path):
    """A killed parallel job left seeds 0-3 and 7 (4-6 were in flight): resuming to 6 demos
    attempts 4 and 5, and the merge drops 7; the summary says +2, not +3."""
    out = tmp_path / "p.hdf5"
    cfg = fake_collect_config(out, num_demos=8)
    env_args = make_env_args(env_config_from(cfg).to_dict())
    shard_dir(out).mkdir()
    w = ShardWorker(cfg, str(shard_dir(out) / "shard_0.hdf5"), env_args)
    for s in (0, 1, 2, 3, 7):
        w.run(s)
    w.close()
    summary = collect_dataset(fake_collect_config(out, num_demos=6, resume=True))
    assert (summary["new_demos"], summary["demos"]) == (2, 6)
    with h5py.File(out) as f:
        assert [int(f[f"data/{n}"].attrs["seed"]) for n in list_demos(out)] == list(range(6))


def test_shards_with_other_settings_are_refused_too(tmp_path):
    out = tmp_path / "s.hdf5"
    cfg = fake_collect_config(out, num_demos=4, seed=3)
    env_args = make_env_args(env_config_from(cfg).to_dict())
    shard_dir(out).mkdir()
    ShardWorker(cfg, str(shard_dir(out) / "shard_0.hdf5"), env_args).close()
    with pytest.raises(
        GeopegError,
        match="shard_0.hdf5 was collected with other settings .--seed 3 saved, 0 requested",
    ):
        collect_dataset(fake_collect_config(out, num_demos=4, resume=True, seed=0))


def test_file_without_recorded_settings_uses_its_collect_json(four, tmp_path):
    with h5py.File(four, "r+") as f:  # what geopeg wrote before settings were recorded
        del f.attrs[SETTINGS_ATTR]
    with pytest.raises(GeopegError, match="--seed 0 saved, 2 requested"):
        collect_dataset(fake_collect_config(four, num_demos=5, resume=True, seed=2))
    assert collect_dataset(fake_collect_config(four, num_demos=5, resume=True))["new_demos"] == 1
    orphan = tmp_path / "orphan.hdf5"
    shutil.copy(four, orphan)  # no settings attr, and no orphan.collect.json beside it
    with pytest.raises(GeopegError, match="records no collection settings"):
        collect_dataset(fake_collect_config(orphan, num_demos=6, resume=True))
