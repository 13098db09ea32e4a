"""`geopeg collect` and `geopeg data info|verify|view` through the real CLI dispatcher."""

from __future__ import annotations

import json

import imageio.v2 as imageio
import pytest

from geopeg.cli import main
from geopeg.data import list_demos, read_demo

FAKE = ["--env-entry", "fake_env:FakePegEnv", "--env-config-entry", "fake_env:FakeEnvConfig"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "zr_5.hdf5"
    argv = [
        "collect",
        "--variation",
        "ZR",
        "--num-demos",
        "5",
        "--out",
        str(out),
        "--image-size",
        "32",
        "--views",
        "top",
        "left_wrist",
        "right_wrist",
        "--no-progress",
        *FAKE,
    ]
    assert main(argv) == 0
    return out


def test_collect_writes_dataset_and_resolved_config(dataset):
    assert len(list_demos(dataset)) == 5
    saved = json.loads(dataset.with_name("zr_5.collect.json").read_text())
    assert saved["config"]["num_demos"] == 5 and saved["config"]["variation"] == "ZR"
    assert saved["env_args"]["env_kwargs"]["image_size"] == 32
    assert saved["provenance"]["git_commit"]


def test_collect_refuses_to_overwrite(dataset, capsys):
    argv = [
        "collect",
        "--num-demos",
        "5",
        "--out",
        str(dataset),
        "--image-size",
        "32",
        "--no-progress",
        *FAKE,
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "already exists" in err and "--resume" in err and "\n" not in err
    assert len(list_demos(dataset)) == 5


def test_info_prints_counts(dataset, capsys):
    assert main(["data", "info", str(dataset)]) == 0
    out = capsys.readouterr().out
    assert "5 demos" in out and "variation ZR" in out and "frames per demo: min" in out
    assert main(["data", "info", str(dataset), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert sum(info["by_shape"].values()) == 5 and info["frames_min"] <= info["frames_max"]
    assert info["obs_shapes"]["top"] == [32, 32, 3]


def test_verify_ok(dataset, capsys):
    assert main(["data", "verify", str(dataset)]) == 0
    assert "OK" in capsys.readouterr().out


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_view_writes_three_views_side_by_side(dataset, tmp_path, suffix, capsys):
    out = tmp_path / f"demo{suffix}"
    assert main(["data", "view", str(dataset), "--demo", "1", "--out", str(out)]) == 0
    frames = imageio.mimread(out)
    n = len(read_demo(dataset, "demo_1")["actions"])
    if suffix == ".mp4":
        assert len(frames) == n
    else:  # GIF writers merge identical consecutive frames; the duration still covers all
        from PIL import Image, ImageSequence

        with Image.open(out) as im:
            ms = sum(f.info["duration"] for f in ImageSequence.Iterator(im))
        assert 1 < len(frames) <= n and abs(ms - 100 * n) <= n
    h, w = frames[0].shape[:2]
    assert w >= 3 * h - 16  # three square views in a row (mp4 pads to 16 px blocks)


def test_view_bad_suffix_and_demo(dataset, tmp_path, capsys):
    assert main(["data", "view", str(dataset), "--out", str(tmp_path / "x.avi")]) == 2
    assert "mp4 or .gif" in capsys.readouterr().err
    assert main(["data", "view", str(dataset), "--demo", "9"]) == 2
    assert "no demo" in capsys.readouterr().err
