"""`geopeg data export --format lerobot`: the v3.0 schema, checked against LeRobot's source.

Each expectation names the LeRobot file (huggingface/lerobot, v3.0 codebase) it comes from.
"""

from __future__ import annotations

import json

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from dataset_factory import make_dataset
from geopeg.cli import main
from geopeg.data import list_demos, read_demo
from geopeg.data.lerobot import export_lerobot
from geopeg.errors import GeopegError

VIEWS = ("top", "left_wrist", "right_wrist")
STATS = {
    "min",
    "max",
    "mean",
    "std",
    "count",
    "q01",
    "q10",
    "q50",
    "q90",
    "q99",
}  # compute_stats.py


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("export")
    src = make_dataset(tmp / "src.hdf5", num_demos=3, length=(10, 16), size=32)
    out = tmp / "lerobot"
    assert main(["data", "export", str(src), "--out", str(out), "--no-progress"]) == 0
    return src, out


def _info(out):
    return json.loads((out / "meta/info.json").read_text())


def test_info_json_fields(exported):
    src, out = exported
    info = _info(out)
    lengths = [len(read_demo(src, n)["actions"]) for n in list_demos(src)]
    # utils.py DatasetInfo: exactly these fields (tools is dropped when None by to_dict).
    assert set(info) == {
        "codebase_version", "fps", "features", "total_episodes", "total_frames", "total_tasks",
        "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "data_path",
        "video_path", "robot_type", "splits",
    }  # fmt: skip
    assert info["codebase_version"] == "v3.0"  # dataset_metadata.py CODEBASE_VERSION
    assert info["fps"] == 10
    assert info["total_episodes"] == 3 and info["total_frames"] == sum(lengths)
    assert info["total_tasks"] == 1  # every synthetic demo is a circle
    # utils.py DEFAULT_CHUNK_SIZE, DEFAULT_DATA_FILE_SIZE_IN_MB, DEFAULT_VIDEO_FILE_SIZE_IN_MB
    assert (info["chunks_size"], info["data_files_size_in_mb"], info["video_files_size_in_mb"]) == (
        1000, 100, 200,
    )  # fmt: skip
    # utils.py DEFAULT_DATA_PATH / DEFAULT_VIDEO_PATH
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert (
        info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    )
    assert info["splits"] == {"train": "0:3"}  # dataset_metadata.py save_episode


def test_features(exported):
    feats = _info(exported[1])["features"]
    # utils/constants.py DEFAULT_FEATURES come last, in this order (dataset_metadata.py create).
    assert list(feats)[-5:] == ["timestamp", "frame_index", "episode_index", "index", "task_index"]
    assert feats["timestamp"] == {"dtype": "float32", "shape": [1], "names": None}
    for key in ("frame_index", "episode_index", "index", "task_index"):
        assert feats[key] == {"dtype": "int64", "shape": [1], "names": None}
    state, action = feats["observation.state"], feats["action"]
    assert state["dtype"] == "float32" and state["shape"] == [18] and len(state["names"]) == 18
    assert state["names"][:3] == ["left_x", "left_y", "left_z"] and action["shape"] == [18]
    for view in VIEWS:
        ft = feats[f"observation.images.{view}"]
        # utils/feature_utils.py hw_to_dataset_features: (H, W, 3), names height/width/channels
        assert ft["dtype"] == "video" and ft["shape"] == [32, 32, 3]
        assert ft["names"] == ["height", "width", "channels"]
        # video_utils.py get_video_info (stream keys) + configs/video.py VideoEncoderConfig fields
        info = ft["info"]
        assert info["video.codec"] == "av1" and info["video.pix_fmt"] == "yuv420p"
        assert (info["video.height"], info["video.width"], info["video.fps"]) == (32, 32, 10)
        assert info["video.channels"] == 3 and info["has_audio"] is False
        assert (info["video.g"], info["video.crf"], info["video.preset"]) == (2, 30, 12)
        assert info["video.fast_decode"] == 0 and info["video.video_backend"] == "pyav"
        assert info["video.extra_options"] == {} and info["is_depth_map"] is False


def test_data_parquet_columns_and_values(exported):
    src, out = exported
    feats = _info(out)["features"]
    table = pq.read_table(out / "data/chunk-000/file-000.parquet")
    # dataset_writer.py writes every non-video feature, in features order.
    assert table.column_names == [k for k, f in feats.items() if f["dtype"] != "video"]
    schema = table.schema
    # feature_utils.py get_hf_features_from_features: shape (1,) -> Value, (D,) -> fixed length
    assert schema.field("observation.state").type == pa.list_(pa.float32(), 18)
    assert schema.field("action").type == pa.list_(pa.float32(), 18)
    assert schema.field("timestamp").type == pa.float32()
    for key in ("frame_index", "episode_index", "index", "task_index"):
        assert schema.field(key).type == pa.int64()
    assert b"huggingface" in schema.metadata
    frame_index = table["frame_index"].to_numpy()
    # dataset_writer.py add_frame: timestamp = frame_index / fps
    np.testing.assert_allclose(table["timestamp"].to_numpy(), frame_index / 10, rtol=1e-6)
    assert np.array_equal(table["index"].to_numpy(), np.arange(table.num_rows))
    # one row group per episode (io_utils.py write_table_one_row_group_per_episode)
    assert pq.ParquetFile(out / "data/chunk-000/file-000.parquet").num_row_groups == 3
    ep = table["episode_index"].to_numpy()
    for e, name in enumerate(list_demos(src)):
        demo = read_demo(src, name)
        rows = table.filter(pa.array(ep == e))
        state = np.stack(rows["observation.state"].to_numpy(zero_copy_only=False))
        assert np.array_equal(state, demo["obs"]["proprio"])
        assert np.array_equal(rows["frame_index"].to_numpy(), np.arange(len(state)))


def test_episodes_parquet(exported):
    src, out = exported
    feats = _info(out)["features"]
    table = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet")
    cols = table.column_names
    # dataset_metadata.py save_episode + dataset_writer.py _save_episode_data/_save_episode_video
    head = ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
            "dataset_from_index", "dataset_to_index"]  # fmt: skip
    assert cols[: len(head)] == head
    assert cols[-2:] == ["meta/episodes/chunk_index", "meta/episodes/file_index"]
    assert table.schema.field("tasks").type == pa.list_(pa.string())
    for view in VIEWS:
        for k in ("chunk_index", "file_index", "from_timestamp", "to_timestamp"):
            assert f"videos/observation.images.{view}/{k}" in cols
    for key in feats:  # stats/<feature>/<stat> for every feature, videos included
        assert {c.split("/")[-1] for c in cols if c.startswith(f"stats/{key}/")} == STATS
    rows = table.to_pylist()
    lengths = [len(read_demo(src, n)["actions"]) for n in list_demos(src)]
    ends = np.cumsum(lengths)
    for e, row in enumerate(rows):
        assert row["episode_index"] == e and row["length"] == lengths[e]
        assert (
            row["dataset_from_index"] == ends[e] - lengths[e] and row["dataset_to_index"] == ends[e]
        )
        assert row["tasks"] == [
            "insert the circle peg into the circle hole (synthetic grasp variation)"
        ]
        for view in VIEWS:
            k = f"videos/observation.images.{view}"
            assert row[f"{k}/from_timestamp"] == pytest.approx((ends[e] - lengths[e]) / 10)
            assert row[f"{k}/to_timestamp"] == pytest.approx(ends[e] / 10)
        mean = np.array(row["stats/observation.images.top/mean"])
        assert mean.shape == (3, 1, 1) and np.all((mean >= 0) & (mean <= 1))  # compute_stats.py
        assert row["stats/observation.state/count"] == [lengths[e]]
    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert tasks.column_names == ["task_index", "task"]  # io_utils.py write_tasks (pandas index)
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]


def test_video_frame_counts_and_timestamps(exported):
    src, out = exported
    total = sum(len(read_demo(src, n)["actions"]) for n in list_demos(src))
    for view in VIEWS:
        with av.open(str(out / f"videos/observation.images.{view}/chunk-000/file-000.mp4")) as f:
            stream = f.streams.video[0]
            times = [float(fr.pts * stream.time_base) for fr in f.decode(stream)]
        assert len(times) == total  # all episodes of a view in one file, one frame per row
        np.testing.assert_allclose(times, np.arange(total) / 10, atol=1e-4)


def test_stats_json_aggregates_episodes(exported):
    src, out = exported
    stats = json.loads((out / "meta/stats.json").read_text())
    proprio = np.concatenate([read_demo(src, n)["obs"]["proprio"] for n in list_demos(src)])
    s = stats["observation.state"]
    assert set(s) == STATS and s["count"] == [len(proprio)]
    np.testing.assert_allclose(s["mean"], proprio.mean(0), atol=1e-5)
    np.testing.assert_allclose(s["std"], proprio.std(0), atol=1e-5)
    np.testing.assert_allclose(s["min"], proprio.min(0), atol=1e-7)
    assert np.array(stats["observation.images.top"]["std"]).shape == (3, 1, 1)


def test_files_roll_over_past_the_size_limits(tmp_path):
    src = make_dataset(tmp_path / "src.hdf5", num_demos=4, length=(10, 12), size=32)
    out = tmp_path / "small_files"
    export_lerobot(src, out, progress=False, chunks_size=2, data_file_size_in_mb=0.004,
                   video_file_size_in_mb=0.004)  # fmt: skip
    rows = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    where = [(r["data/chunk_index"], r["data/file_index"]) for r in rows]
    assert len(set(where)) > 1 and where == sorted(where)
    assert (1, 0) in where or max(f for _, f in where) <= 1  # chunks_size 2: file-001 -> chunk-001
    for r in rows:
        path = (
            out / f"data/chunk-{r['data/chunk_index']:03d}/file-{r['data/file_index']:03d}.parquet"
        )
        eps = pq.read_table(path)["episode_index"].to_numpy()
        assert (eps == r["episode_index"]).sum() == r["length"]
        k = "videos/observation.images.top"
        vpath = out / f"{k}/chunk-{r[f'{k}/chunk_index']:03d}/file-{r[f'{k}/file_index']:03d}.mp4"
        with av.open(str(vpath)) as f:
            st = f.streams.video[0]
            t = [float(fr.pts * st.time_base) for fr in f.decode(st)]
        inside = [
            x for x in t if r[f"{k}/from_timestamp"] - 1e-4 <= x < r[f"{k}/to_timestamp"] - 1e-4
        ]
        assert len(inside) == r["length"]


def test_h264_and_bad_input(tmp_path, capsys):
    src = make_dataset(tmp_path / "src.hdf5", num_demos=1, size=32)
    export_lerobot(src, tmp_path / "h264", video_codec="h264", progress=False)
    info = _info(tmp_path / "h264")
    assert info["features"]["observation.images.top"]["info"]["video.codec"] == "h264"
    with pytest.raises(GeopegError, match="already exists; pass --overwrite"):
        export_lerobot(src, tmp_path / "h264", progress=False)
    with pytest.raises(GeopegError, match="unknown video codec 'vp9'; valid: av1"):
        export_lerobot(src, tmp_path / "x", video_codec="vp9", progress=False)
    with pytest.raises(GeopegError, match="does not exist"):
        export_lerobot(tmp_path / "missing.hdf5", tmp_path / "y", progress=False)
    (tmp_path / "junk.hdf5").write_bytes(b"not hdf5")
    with pytest.raises(GeopegError, match="not HDF5"):
        export_lerobot(tmp_path / "junk.hdf5", tmp_path / "z", progress=False)
    assert not (tmp_path / "x").exists() and not (tmp_path / "z").exists()
    argv = ["data", "export", str(src), "--out", str(tmp_path / "w"), "--format", "rlds"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown export format 'rlds'" in err and "\n" not in err
