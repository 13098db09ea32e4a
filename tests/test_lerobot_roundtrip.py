"""HDF5 -> LeRobot v3.0 -> HDF5: vectors exact, images within the codec's loss, memory flat.

PSNR bound: every demo's view, decoded, is within PSNR >= 30 dB of the original (both codecs
at LeRobot's crf 30, yuv420p). Measured on this suite's images (a moving white square on
grey, 32 px) and on 84 px renders of the real env (6 ZR demos: worst 31.9 dB av1, 30.1 h264).
"""

from __future__ import annotations

import tracemalloc

import h5py
import numpy as np
import pytest

from dataset_factory import make_dataset
from geopeg.cli import main
from geopeg.data import list_demos, load_env_args, read_demo
from geopeg.data.lerobot import export_lerobot, import_lerobot
from geopeg.errors import GeopegError

PSNR_BOUND_DB = 30.0
VIEWS = ("top", "left_wrist", "right_wrist")


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float(10 * np.log10(255**2 / max(mse, 1e-12)))


def _stamp_frames(path, size: int) -> None:
    """Give every frame of every demo its own picture (a square whose place depends on the
    demo and the frame), so a decoded frame from the wrong time or episode is caught."""
    with h5py.File(path, "r+") as f:
        for d, name in enumerate(sorted(f["data"], key=lambda n: int(n.split("_")[1]))):
            for v, view in enumerate(VIEWS):
                imgs = np.full(f[f"data/{name}/obs/{view}"].shape, 60, np.uint8)
                for t in range(len(imgs)):
                    x, y = (4 * t + 7 * v) % (size - 8), (5 * d + 3 * t) % (size - 8)
                    imgs[t, y : y + 8, x : x + 8] = 255
                f[f"data/{name}/obs/{view}"][...] = imgs


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    path = make_dataset(tmp_path_factory.mktemp("rt") / "src.hdf5", num_demos=4, size=32)
    _stamp_frames(path, 32)
    return path


@pytest.mark.parametrize("codec", ["av1", "h264"])
def test_round_trip(source, tmp_path, codec):
    folder, back = tmp_path / "lerobot", tmp_path / "back.hdf5"
    argv = ["data", "export", str(source), "--out", str(folder), "--video-codec", codec]
    assert main([*argv, "--no-progress"]) == 0
    assert main(["data", "import", str(folder), "--out", str(back), "--no-progress"]) == 0
    names = list_demos(source)
    assert list_demos(back) == names
    assert list_demos(back, "valid") == list_demos(source, "valid")
    assert load_env_args(back) == load_env_args(source)
    for name in names:
        a, b = read_demo(source, name), read_demo(back, name)
        assert np.array_equal(a["actions"], b["actions"]) and b["actions"].dtype == np.float32
        for key in ("proprio", "joints", "gripper"):
            assert np.array_equal(a["obs"][key], b["obs"][key]), key
        assert np.array_equal(a["rewards"], b["rewards"]) and np.array_equal(a["dones"], b["dones"])
        assert {k: v for k, v in a["attrs"].items()} == b["attrs"]
        for view in VIEWS:
            x, y = a["obs"][view], b["obs"][view]
            assert x.shape == y.shape and y.dtype == np.uint8
            assert _psnr(x, y) >= PSNR_BOUND_DB, (name, view, _psnr(x, y))
            # each decoded frame is nearest to its own original, not a neighbour's
            for t in range(1, len(x)):
                assert _psnr(x[t], y[t]) > _psnr(x[t - 1], y[t]) + 3


def test_import_keeps_recorded_actions_and_refuses_bad_input(source, tmp_path):
    folder = tmp_path / "lerobot"
    export_lerobot(source, folder, progress=False)
    back = tmp_path / "back.hdf5"
    import_lerobot(folder, back, progress=False)
    with pytest.raises(GeopegError, match="already exists; pass --overwrite"):
        import_lerobot(folder, back, progress=False)
    with pytest.raises(GeopegError, match="does not exist or is not a folder"):
        import_lerobot(tmp_path / "nope", tmp_path / "x.hdf5", progress=False)
    (tmp_path / "empty").mkdir()
    with pytest.raises(GeopegError, match="not a LeRobot dataset folder"):
        import_lerobot(tmp_path / "empty", tmp_path / "x.hdf5", progress=False)
    info = (folder / "meta/info.json").read_text()
    (folder / "meta/info.json").write_text(info.replace('"v3.0"', '"v2.1"'))
    with pytest.raises(GeopegError, match="not v3.0"):
        import_lerobot(folder, tmp_path / "x.hdf5", progress=False)


def _peak_traced_mb(src, out) -> float:
    tracemalloc.start()
    try:
        export_lerobot(src, out, progress=False)
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


@pytest.mark.slow  # 8 s: two exports of growing size, measured; the roundtrips stay default
def test_export_memory_is_flat_in_the_number_of_demos(tmp_path):
    """Bound: the export's peak traced (Python + numpy) memory stays under 8 MB for a dataset
    whose images alone are 2.5x that, and grows by < 0.5 MB from 6 to 36 demos."""
    big = make_dataset(tmp_path / "big.hdf5", num_demos=36, length=(16, 20), size=64)
    small = make_dataset(tmp_path / "small.hdf5", num_demos=6, length=(16, 20), size=64)
    with h5py.File(big) as f:
        raw = sum(f[f"data/{n}/obs/{v}"].nbytes for n in f["data"] for v in VIEWS) / 2**20
    export_lerobot(small, tmp_path / "warm-up", progress=False)  # first-use imports, caches
    peak_small = _peak_traced_mb(small, tmp_path / "small")
    peak_big = _peak_traced_mb(big, tmp_path / "big")
    assert raw > 2.5 * 8
    assert peak_big < 8, peak_big
    assert peak_big - peak_small < 0.5, (peak_small, peak_big)
