"""Import a LeRobot v3.0 dataset folder of this task into geopeg's HDF5 layout.

The way back from :func:`geopeg.data.lerobot.export_lerobot`, and for LeRobot datasets of
the peg-in-hole task recorded elsewhere, by the export's key map read backwards
(``schema.KEYS``): the state (18) and action (18, written as recorded) are required, joints,
gripper and reward are read when present, every image video becomes ``<view>`` frames
(decoded, so within the codec's loss). ``meta/geopeg/`` (written by the export) restores
env_args, masks and each demo's attrs; without it the env settings are EnvConfig's defaults
with the dataset's views and image size, and the demo attrs come from the task string.

Demo by demo, as the export: one episode in memory at a time (parquet read row group by row
group, video decoded forward).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from geopeg.data import ENV_NAME, ENV_VERSION, Demo, DemoWriter, open_dataset
from geopeg.data.lerobot import schema as S
from geopeg.data.lerobot.video import VideoFileReader
from geopeg.errors import GeopegError


@dataclasses.dataclass
class RecordedDemo(Demo):
    """A Demo whose actions are the recorded ones, not recomputed from proprio."""

    recorded_actions: np.ndarray | None = None

    @property
    def actions(self) -> np.ndarray:  # type: ignore[override]
        return np.asarray(self.recorded_actions, np.float32)


def read_info(root: Path) -> dict[str, Any]:
    """``meta/info.json`` of a LeRobot v3.0 folder, checked for what geopeg needs."""
    path = root / S.INFO_PATH
    if not root.is_dir():
        raise GeopegError(
            f"{root} does not exist or is not a folder; pass a LeRobot dataset folder"
        )
    if not path.is_file():
        raise GeopegError(f"{root} has no {S.INFO_PATH}; it is not a LeRobot dataset folder")
    try:
        info = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise GeopegError(f"{path} is not valid JSON ({err.msg}); re-export the dataset") from None
    if info.get("codebase_version") != S.CODEBASE_VERSION:
        raise GeopegError(
            f"{root} is LeRobot {info.get('codebase_version')!r}, not v3.0; convert it with "
            "LeRobot's convert_dataset_v21_to_v30 first"
        )
    feats = info.get("features", {})
    for key in (S.STATE, S.ACTION):
        if key not in feats or list(feats[key]["shape"]) != [18]:
            raise GeopegError(
                f"{root}: feature {key!r} must have shape [18] (both ee poses, xyz + 6-D); "
                "it is not a dataset of this task"
            )
    return info


def _episode_rows(root: Path) -> Iterator[dict[str, Any]]:
    """Episode metadata rows in episode order, without the stats columns."""
    files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not files:
        raise GeopegError(f"{root} has no meta/episodes/*/*.parquet; the dataset is incomplete")
    for path in files:
        pf = pq.ParquetFile(path)
        cols = [n for n in pf.schema_arrow.names if not n.startswith("stats/")]
        for batch in pf.iter_batches(columns=cols, batch_size=256):
            yield from batch.to_pylist()


class FrameReader:
    """One episode's rows of the data files, reading only the row groups that hold it."""

    def __init__(self, root: Path, template: str) -> None:
        self.root, self.template = root, template
        self.where: tuple[int, int] | None = None
        self.pf: pq.ParquetFile | None = None
        self.groups: list[tuple[int, int]] = []

    def read(self, chunk: int, file: int, episode: int, columns: list[str]) -> dict[str, Any]:
        if self.where != (chunk, file):
            path = self.root / self.template.format(chunk_index=chunk, file_index=file)
            if not path.is_file():
                raise GeopegError(f"{path} is missing; the LeRobot dataset is incomplete")
            self.pf, self.where = pq.ParquetFile(path), (chunk, file)
            col = self.pf.schema_arrow.names.index("episode_index")
            self.groups = []
            for g in range(self.pf.num_row_groups):
                st = self.pf.metadata.row_group(g).column(col).statistics
                known = st is not None and st.has_min_max
                self.groups.append((st.min, st.max) if known else (-1, sys.maxsize))
        assert self.pf is not None
        hit = [g for g, (lo, hi) in enumerate(self.groups) if lo <= episode <= hi]
        table = self.pf.read_row_groups(hit, columns=[*columns, "episode_index", "frame_index"])
        ep = table["episode_index"].to_numpy()
        table = table.filter(ep == episode)
        order = np.argsort(table["frame_index"].to_numpy(), kind="stable")
        out = {}
        for name in columns:
            arr = table[name].combine_chunks()
            if pa.types.is_fixed_size_list(arr.type) or pa.types.is_list(arr.type):
                values = arr.flatten().to_numpy(zero_copy_only=False).reshape(len(arr), -1)
            else:
                values = arr.to_numpy(zero_copy_only=False)
            out[name] = values[order]
        return out


def _default_env_args(info: dict[str, Any], views: list[str]) -> dict[str, Any]:
    from geopeg.envs.config import EnvConfig

    size = int(info["features"][S.IMAGE_PREFIX + views[0]]["shape"][0]) if views else 84
    cfg = dataclasses.replace(EnvConfig(), views=tuple(views), image_size=size)
    print(
        f"import: no {S.GEOPEG_INFO_PATH}; env settings are EnvConfig defaults with views "
        f"{views} at {size} px (check them before training)",
        file=sys.stderr,
    )
    return {"env_name": ENV_NAME, "env_version": ENV_VERSION, "type": "geopeg",
            "env_kwargs": cfg.to_dict()}  # fmt: skip


def _attrs_from_task(task: str) -> dict[str, Any]:
    words = task.split()  # "insert the <shape> peg into the <shape> hole (...)"
    return {"shape": words[2]} if len(words) > 2 and words[:2] == ["insert", "the"] else {}


def import_lerobot(
    src: str | Path, out: str | Path, *, overwrite: bool = False, progress: bool = True
) -> dict[str, Any]:
    """Write the LeRobot v3.0 folder ``src`` as a geopeg HDF5 dataset ``out``."""
    from tqdm.auto import tqdm

    from geopeg.data.lerobot.parquet import read_tasks

    root, out = Path(src), Path(out)
    info = read_info(root)
    feats = info["features"]
    views = [k[len(S.IMAGE_PREFIX):] for k, f in feats.items()
             if k.startswith(S.IMAGE_PREFIX) and f["dtype"] == "video"]  # fmt: skip
    vectors = [(ours, lr) for ours, lr in S.VECTOR_KEYS if lr in feats]
    columns = [lr for _, lr in vectors] + [S.ACTION] + ([S.REWARD] if S.REWARD in feats else [])
    extra_path = root / S.GEOPEG_INFO_PATH
    extra = json.loads(extra_path.read_text()) if extra_path.is_file() else {}
    env_args = extra.get("env_args") or _default_env_args(info, views)
    attrs_path = root / S.GEOPEG_EPISODES_PATH
    attr_lines = attrs_path.open() if attrs_path.is_file() else None
    tasks = read_tasks(root / S.TASKS_PATH) if (root / S.TASKS_PATH).is_file() else {}
    if out.exists() and not overwrite:
        raise GeopegError(f"{out} already exists; pass --overwrite to replace it or another --out")
    out.unlink(missing_ok=True)
    frames_reader = FrameReader(root, info.get("data_path", S.DATA_PATH))
    videos = {v: VideoFileReader(root, S.IMAGE_PREFIX + v, int(info["fps"])) for v in views}
    fraction = float(extra.get("mask_attrs", {}).get("valid_fraction", 0.1))
    frames = 0
    try:
        with DemoWriter(out, env_args, valid_fraction=fraction) as writer:
            rows = _episode_rows(root)
            for row in tqdm(rows, total=info.get("total_episodes"), desc="import lerobot",
                            unit="demo", disable=not progress):  # fmt: skip
                e, n = int(row["episode_index"]), int(row["length"])
                cols = frames_reader.read(
                    row["data/chunk_index"], row["data/file_index"], e, columns
                )
                if len(cols[S.ACTION]) != n:
                    raise GeopegError(
                        f"{root}: episode {e} has {len(cols[S.ACTION])} rows, length {n}"
                    )
                obs = {ours: cols[lr].astype(np.float32) for ours, lr in vectors}
                for v, reader in videos.items():
                    k = f"videos/{S.IMAGE_PREFIX}{v}"
                    obs[v] = reader.read(row[f"{k}/chunk_index"], row[f"{k}/file_index"],
                                         float(row[f"{k}/from_timestamp"]), n)  # fmt: skip
                line = json.loads(next(attr_lines)) if attr_lines else {}
                if line and line["episode_index"] != e:
                    raise GeopegError(
                        f"{attrs_path}: line for episode {line['episode_index']}, expected {e}"
                    )
                attrs = line.get("attrs") or _attrs_from_task((row.get("tasks") or [""])[0])
                rewards = cols.get(S.REWARD, np.zeros(n, np.float32)).astype(np.float32)
                seed = int(attrs.pop("seed", e))
                writer.append(RecordedDemo(seed=seed, obs=obs, rewards=rewards, attrs=attrs,
                                           recorded_actions=cols[S.ACTION]))  # fmt: skip
                frames += n
            for s in extra.get("root_attrs", {}).get("failed_seeds", []):
                writer.record_failure(int(s))
    finally:
        if attr_lines:
            attr_lines.close()
        for reader in videos.values():
            reader.close()
    if extra.get("masks"):
        _restore_masks(out, extra["masks"])
    return {"out": str(out), "demos": int(info.get("total_episodes", 0)), "frames": frames,
            "views": views, "tasks": len(tasks)}  # fmt: skip


def _restore_masks(out: Path, masks: dict[str, list[str]]) -> None:
    """Put back the source's mask/<key> lists (the writer spread its own)."""
    with open_dataset(out, "r+") as f:
        grp = f["mask"]
        for key, names in masks.items():
            if key in grp:
                del grp[key]
            grp.create_dataset(key, data=np.array(names, dtype="S16"), maxshape=(None,),
                               chunks=(256,), dtype="S16")  # fmt: skip
        f.flush()
