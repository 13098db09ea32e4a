"""Export a geopeg HDF5 dataset to a LeRobot v3.0 dataset folder, demo by demo.

Layout written (paths from LeRobot's ``src/lerobot/datasets/utils.py``)::

    meta/info.json                              codebase_version v3.0, fps 10, features, totals
    meta/stats.json                             every feature's stats over the whole dataset
    meta/tasks.parquet                          task (index), task_index
    meta/episodes/chunk-000/file-000.parquet    one row per episode: index ranges, video
                                                timestamps, stats/<feature>/<stat>
    data/chunk-000/file-000.parquet             one row per frame, one row group per episode
    videos/observation.images.<view>/chunk-000/file-000.mp4
    meta/geopeg/info.json, episodes.jsonl       env_args, masks, demo attrs (for the way back)

Memory stays flat in the number of demos: one demo is in memory at a time, statistics are
aggregated as they come, episode rows are flushed every 10 episodes (LeRobot's
``metadata_buffer_size``) and video frames go straight to the encoder. The folder is built
under ``<out>.partial`` and renamed into place at the end, so a killed export leaves no
folder that looks complete.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from geopeg.data import list_demos, load_env_args, open_dataset, read_demo
from geopeg.data.lerobot import schema as S
from geopeg.data.lerobot.parquet import RollingParquetWriter, data_table, write_tasks
from geopeg.data.lerobot.video import DEFAULT_CODEC, VideoFileWriter, resolve_codec, video_info
from geopeg.errors import GeopegError
from geopeg.provenance import plain

EPISODE_BUFFER = 10  # LeRobotDatasetMetadata's metadata_buffer_size


def _prepare_out(out: Path, overwrite: bool) -> Path:
    if out.exists() and not overwrite:
        raise GeopegError(f"{out} already exists; pass --overwrite to replace it or another --out")
    if out.exists() and not out.is_dir():
        raise GeopegError(f"{out} is a file, not a dataset folder; remove it or pick another --out")
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    return partial


def _source_layout(src: Path) -> tuple[dict[str, Any], list[str], list[str], dict[str, Any]]:
    """(env_args, demo names, camera views, root/mask metadata) of a geopeg dataset."""
    env_args = load_env_args(src)  # one-line GeopegError if missing or not a geopeg dataset
    names = list_demos(src)
    if not names:
        raise GeopegError(f"{src} has no complete demos; collect some with `geopeg collect`")
    with open_dataset(src) as f:
        obs = f["data"][names[0]]["obs"]
        if "proprio" not in obs:
            raise GeopegError(f"{src}/{names[0]} has no obs/proprio; not a geopeg dataset")
        order = list(env_args.get("env_kwargs", {}).get("views", [])) + sorted(obs)
        views = [k for k in dict.fromkeys(order) if k in obs and obs[k].ndim == 4]
        masks = {k: [plain(m) for m in f["mask"][k][()]] for k in f.get("mask", {})}
        meta = {
            "root_attrs": {k: plain(v) for k, v in f.attrs.items()},
            "masks": masks,
            "mask_attrs": {k: plain(v) for k, v in f["mask"].attrs.items()} if "mask" in f else {},
            "vector_dims": {
                lr: int(obs[ours].shape[1]) for ours, lr in S.VECTOR_KEYS if ours in obs
            },
            "image_size": list(obs[views[0]].shape[1:3]) if views else [0, 0],
        }
    return env_args, names, views, meta


def _episode_stats(cols: dict[str, np.ndarray], images: dict[str, np.ndarray]) -> dict:
    stats = {key: S.vector_stats(value) for key, value in cols.items()}
    stats.update({key: S.image_stats(frames) for key, frames in images.items()})
    return stats


@dataclasses.dataclass(frozen=True)
class _Options:
    """How to write: the codec (asked for, and the encoder it resolved to) and the file sizes."""

    repo_id: str | None
    video_codec: str
    encoder: str
    progress: bool
    chunks_size: int
    data_file_size_in_mb: float
    video_file_size_in_mb: float


def export_lerobot(
    src: str | Path,
    out: str | Path,
    *,
    repo_id: str | None = None,
    video_codec: str = DEFAULT_CODEC,
    overwrite: bool = False,
    progress: bool = True,
    chunks_size: int = S.DEFAULT_CHUNK_SIZE,
    data_file_size_in_mb: float = S.DEFAULT_DATA_FILE_SIZE_IN_MB,
    video_file_size_in_mb: float = S.DEFAULT_VIDEO_FILE_SIZE_IN_MB,
) -> dict[str, Any]:
    """Write ``src`` (.hdf5) as a LeRobot v3.0 folder ``out``; returns a summary dict."""
    src, out = Path(src), Path(out)
    encoder = resolve_codec(video_codec)  # bad options fail before any I/O
    opts = _Options(repo_id, video_codec, encoder, progress, chunks_size,
                    data_file_size_in_mb, video_file_size_in_mb)  # fmt: skip
    env_args, names, views, meta = _source_layout(src)
    root = _prepare_out(out, overwrite)
    try:
        summary = _write(src, out, root, env_args, names, views, meta, opts)
    except BaseException:
        shutil.rmtree(root, ignore_errors=True)  # no half-written folder left behind
        raise
    if out.exists():
        shutil.rmtree(out)
    root.rename(out)
    return summary


def _write(
    src: Path, out: Path, root: Path, env_args: dict[str, Any], names: list[str],
    views: list[str], meta: dict[str, Any], opts: _Options,
) -> dict[str, Any]:  # fmt: skip
    """The folder under ``root``: the demos one by one (:class:`_Episodes`), then the meta."""
    from tqdm.auto import tqdm

    variation = str(env_args.get("env_kwargs", {}).get("variation", "unknown"))
    features = S.make_features(views, tuple(meta["image_size"]), meta["vector_dims"])
    episodes = _Episodes(root, views, features, opts)
    try:
        for e, name in enumerate(
            tqdm(names, desc="export lerobot", unit="demo", disable=not opts.progress)
        ):
            episodes.add(e, name, read_demo(src, name), variation)
        episodes.flush()
    finally:
        episodes.close()
    for view, key in episodes.keys.items():
        features[key]["info"] = video_info(episodes.videos[view].first_path, opts.encoder)
    _write_meta(root, features, episodes, len(names), bool(views), opts)
    extra = {"repo_id": opts.repo_id or out.name, "source": src.name, "env_args": env_args,
             "video_codec": opts.video_codec,
             **{k: meta[k] for k in ("root_attrs", "masks", "mask_attrs")}}  # fmt: skip
    (root / S.GEOPEG_INFO_PATH).write_text(json.dumps(extra, indent=2) + "\n")
    return {"out": str(out), "episodes": len(names), "frames": episodes.frames,
            "tasks": len(episodes.tasks), "views": views, "encoder": opts.encoder}  # fmt: skip


class _Episodes:
    """The per-episode files, written demo by demo: data rows, one video per view, episode
    rows (flushed every ``EPISODE_BUFFER``), the demos' attrs; statistics summed as they come."""

    def __init__(
        self, root: Path, views: list[str], features: dict[str, Any], opts: _Options
    ) -> None:
        self.features, self.keys = features, {view: S.IMAGE_PREFIX + view for view in views}
        self.videos = {
            view: VideoFileWriter(
                root, key, opts.encoder, S.FPS, opts.video_file_size_in_mb, opts.chunks_size
            )  # fmt: skip
            for view, key in self.keys.items()
        }
        mb, chunks = opts.data_file_size_in_mb, opts.chunks_size
        self.data = RollingParquetWriter(root, S.DATA_PATH, mb, chunks)
        self.episodes = RollingParquetWriter(root, S.EPISODES_PATH, mb, chunks)
        self.tasks: dict[str, int] = {}
        self.totals: dict[str, Any] = {}
        self.rows: list[dict[str, Any]] = []
        self.frames = 0
        (root / S.GEOPEG_EPISODES_PATH).parent.mkdir(parents=True)
        self.attrs_file = (root / S.GEOPEG_EPISODES_PATH).open("w")

    def add(self, e: int, name: str, demo: dict[str, Any], variation: str) -> None:
        """Episode ``e``: its data rows, video frames, episode row, stats and attrs line."""
        attrs = {k: plain(v) for k, v in demo["attrs"].items() if k != "num_samples"}
        task = S.task_string(str(attrs.get("shape", "unknown")), variation)
        cols = _columns(demo, e, self.frames, self.tasks.setdefault(task, len(self.tasks)))
        images = {key: demo["obs"][view] for view, key in self.keys.items()}
        stats = _episode_stats(cols, images)
        chunk, file = self.data.write(data_table(cols, self.features))
        n = len(cols[S.ACTION])
        row: dict[str, Any] = {
            "episode_index": e,
            "tasks": [task],
            "length": n,
            "data/chunk_index": chunk,
            "data/file_index": file,
            "dataset_from_index": self.frames,
            "dataset_to_index": self.frames + n,
        }
        for view, key in self.keys.items():
            row.update(self.videos[view].add_episode(images[key]))
        for feat, st in stats.items():
            row.update({f"stats/{feat}/{k}": np.asarray(v).tolist() for k, v in st.items()})
        self.rows.append(row)
        if len(self.rows) >= EPISODE_BUFFER:
            self.episodes.write_rows(self.rows)
            self.rows = []
        self.totals = {
            f: S.aggregate_stats(self.totals[f], s) if f in self.totals else s
            for f, s in stats.items()
        }
        self.attrs_file.write(json.dumps({"episode_index": e, "demo": name, "attrs": attrs}) + "\n")
        self.frames += n

    def flush(self) -> None:
        """Write the episode rows still buffered."""
        if self.rows:
            self.episodes.write_rows(self.rows)
            self.rows = []

    def close(self) -> None:
        self.attrs_file.close()
        for writer in (*self.videos.values(), self.data, self.episodes):
            writer.close()


def _columns(demo: dict[str, Any], e: int, first: int, task_index: int) -> dict[str, np.ndarray]:
    """Episode ``e``'s data columns in LeRobot's keys; its frames are ``first, first + 1, ...``
    of the dataset."""
    n = len(demo["actions"])
    cols = {lr: demo["obs"][ours] for ours, lr in S.VECTOR_KEYS if ours in demo["obs"]}
    cols[S.ACTION] = demo["actions"]
    cols[S.REWARD] = np.asarray(demo["rewards"], np.float32)
    cols[S.DONE] = np.asarray(demo["dones"]).astype(bool)
    cols["timestamp"] = (np.arange(n) / S.FPS).astype(np.float32)
    cols["frame_index"] = np.arange(n, dtype=np.int64)
    cols["episode_index"] = np.full(n, e, np.int64)
    cols["index"] = np.arange(first, first + n, dtype=np.int64)
    cols["task_index"] = np.full(n, task_index, np.int64)
    return cols


def _write_meta(
    root: Path, features: dict[str, Any], episodes: _Episodes, total: int, videos: bool,
    opts: _Options,
) -> None:  # fmt: skip
    """``meta/info.json`` (features, totals, layout), ``meta/stats.json``, ``meta/tasks``."""
    info = {
        "codebase_version": S.CODEBASE_VERSION,
        "fps": S.FPS,
        "features": features,
        "total_episodes": total,
        "total_frames": episodes.frames,
        "total_tasks": len(episodes.tasks),
        "chunks_size": opts.chunks_size,
        "data_files_size_in_mb": opts.data_file_size_in_mb,
        "video_files_size_in_mb": opts.video_file_size_in_mb,
        "data_path": S.DATA_PATH,
        "video_path": S.VIDEO_PATH if videos else None,
        "robot_type": S.ROBOT_TYPE,
        "splits": {"train": f"0:{total}"},
    }
    write_tasks(root / S.TASKS_PATH, episodes.tasks)
    (root / S.INFO_PATH).write_text(json.dumps(info, indent=4) + "\n")
    (root / S.STATS_PATH).write_text(json.dumps(S.to_jsonable(episodes.totals), indent=4) + "\n")
