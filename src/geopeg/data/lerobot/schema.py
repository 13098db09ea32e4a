"""LeRobot v3.0 dataset layout: constants, the features dict, per-episode statistics.

Every constant here is copied from LeRobot's source (huggingface/lerobot, v3.0 codebase) so
that an exported folder opens with ``LeRobotDataset(repo_id, root=DIR)`` unchanged:

- ``src/lerobot/datasets/utils.py``: ``DEFAULT_CHUNK_SIZE`` (files per chunk folder),
  ``DEFAULT_DATA_FILE_SIZE_IN_MB``, ``DEFAULT_VIDEO_FILE_SIZE_IN_MB``, ``INFO_PATH``,
  ``STATS_PATH``, ``DEFAULT_TASKS_PATH``, the ``chunk-{:03d}/file-{:03d}`` path templates and
  ``update_chunk_file_indices``.
- ``src/lerobot/utils/constants.py``: ``DEFAULT_FEATURES`` (timestamp, frame_index,
  episode_index, index, task_index).
- ``src/lerobot/datasets/dataset_metadata.py``: ``CODEBASE_VERSION = "v3.0"``.
- ``src/lerobot/datasets/compute_stats.py``: the statistics (min, max, mean, std, count and
  the histogram quantiles q01/q10/q50/q90/q99) and how episodes aggregate.

Our keys map to LeRobot's in one place, :data:`KEYS` (export, import and the eval adapters'
observations all read it): ``proprio`` -> ``observation.state``, ``joints`` ->
``observation.joints``, ``gripper`` -> ``observation.gripper``, ``actions`` -> ``action``,
``rewards`` -> ``next.reward``, ``dones`` -> ``next.done``, and each camera ``<view>`` ->
``IMAGE_PREFIX + view`` = ``observation.images.<view>`` (a video feature).
"""

from __future__ import annotations

from typing import Any

import numpy as np

CODEBASE_VERSION = "v3.0"
DEFAULT_CHUNK_SIZE = 1000
DEFAULT_DATA_FILE_SIZE_IN_MB = 100
DEFAULT_VIDEO_FILE_SIZE_IN_MB = 200
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
CHUNK_FILE_PATTERN = "chunk-{chunk_index:03d}/file-{file_index:03d}"
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE_PATTERN + ".parquet"
DATA_PATH = "data/" + CHUNK_FILE_PATTERN + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE_PATTERN + ".mp4"
FPS = 10  # one policy step = 24 physics steps at 240 Hz
ROBOT_TYPE = "dual_ur5e"
DEFAULT_QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
# geopeg's own extras (LeRobot ignores files it does not know): env_args, masks, demo attrs.
GEOPEG_INFO_PATH = "meta/geopeg/info.json"
GEOPEG_EPISODES_PATH = "meta/geopeg/episodes.jsonl"

DEFAULT_FEATURES: dict[str, dict[str, Any]] = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
IMAGE_PREFIX = "observation.images."
# Our obs/dataset key -> LeRobot's feature key, for every column but the images.
KEYS = {
    "proprio": "observation.state",
    "joints": "observation.joints",
    "gripper": "observation.gripper",
    "actions": "action",
    "rewards": "next.reward",
    "dones": "next.done",
}
STATE, ACTION, REWARD, DONE = (KEYS[k] for k in ("proprio", "actions", "rewards", "dones"))
# (our obs key, LeRobot key) of the observation vectors, in the order they are written.
VECTOR_KEYS = tuple((k, KEYS[k]) for k in ("proprio", "joints", "gripper"))


def _vec9_names(arm: str) -> list[str]:
    # 6-D rotation = first two columns of R: R00, R10, R20, R01, R11, R21 (DESIGN.md).
    return [f"{arm}_{a}" for a in ("x", "y", "z", "r00", "r10", "r20", "r01", "r11", "r21")]


POSE_NAMES = _vec9_names("left") + _vec9_names("right")
_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
JOINT_NAMES = [f"{arm}_{j}" for arm in ("left", "right") for j in _JOINTS]
GRIPPER_NAMES = ["left_width", "right_width"]
NAMES = {STATE: POSE_NAMES, KEYS["joints"]: JOINT_NAMES, KEYS["gripper"]: GRIPPER_NAMES}


def task_string(shape: str, variation: str) -> str:
    """The natural-language task of a demo (LeRobot's ``tasks``), from shape and variation."""
    return f"insert the {shape} peg into the {shape} hole ({variation} grasp variation)"


def make_features(
    views: list[str], image_size: tuple[int, int], vector_dims: dict[str, int]
) -> dict[str, dict[str, Any]]:
    """LeRobot's ``features`` dict: user features, then ``DEFAULT_FEATURES`` (the order
    ``LeRobotDatasetMetadata.create`` builds). Images as ``[H, W, 3]`` with names
    ``["height", "width", "channels"]`` (``hw_to_dataset_features``); the ``info`` block of a
    video feature is filled in by :func:`geopeg.data.lerobot.video.video_info`."""
    features: dict[str, dict[str, Any]] = {}
    for key, dim in vector_dims.items():
        names = NAMES.get(key, [f"{key}_{i}" for i in range(dim)])
        features[key] = {"dtype": "float32", "shape": [dim], "names": names}
    features[ACTION] = {"dtype": "float32", "shape": [18], "names": list(POSE_NAMES)}
    features[REWARD] = {"dtype": "float32", "shape": [1], "names": None}
    features[DONE] = {"dtype": "bool", "shape": [1], "names": None}
    h, w = image_size
    for view in views:
        features[IMAGE_PREFIX + view] = {
            "dtype": "video",
            "shape": [h, w, 3],
            "names": ["height", "width", "channels"],
            "info": {},
        }
    return {**features, **{k: dict(v) for k, v in DEFAULT_FEATURES.items()}}


def update_chunk_file_indices(chunk: int, file: int, chunks_size: int) -> tuple[int, int]:
    """The next (chunk, file) index pair: ``chunks_size`` files per chunk folder."""
    return (chunk + 1, 0) if file == chunks_size - 1 else (chunk, file + 1)


# --- statistics (compute_stats.py) ---------------------------------------------------------


def estimate_num_samples(n: int, lo: int = 100, hi: int = 10_000, power: float = 0.75) -> int:
    """How many frames of an episode LeRobot samples for image statistics."""
    lo = min(lo, n)
    return max(lo, min(int(n**power), hi))


def sample_indices(n: int) -> np.ndarray:
    return np.round(np.linspace(0, n - 1, estimate_num_samples(n))).astype(int)


def _downsample(images: np.ndarray, target: int = 150, threshold: int = 300) -> np.ndarray:
    """``auto_downsample_height_width`` on (N, H, W, C) frames."""
    h, w = images.shape[1:3]
    if max(h, w) < threshold:
        return images
    step = int(w / target) if w > h else int(h / target)
    return images[:, ::step, ::step]


def _quantile(hist: np.ndarray, edges: np.ndarray, target: float) -> float:
    """``RunningQuantileStats._compute_single_quantile``: interpolate in a histogram."""
    cumsum = np.cumsum(hist)
    idx = int(np.searchsorted(cumsum, target))
    if idx == 0:
        return float(edges[0])
    if idx >= len(cumsum):
        return float(edges[-1])
    before = cumsum[idx - 1]
    inside = cumsum[idx] - before
    if inside == 0:
        return float(edges[idx])
    return float(edges[idx] + (target - before) / inside * (edges[idx + 1] - edges[idx]))


def vector_stats(batch: np.ndarray, bins: int = 5000) -> dict[str, np.ndarray]:
    """LeRobot's stats of ``batch (N, D)`` per dimension: ``RunningQuantileStats`` updated
    once (5000-bin histogram quantiles), or mean-valued quantiles when N < 2."""
    batch = batch.reshape(len(batch), -1)
    batch = batch.astype(np.result_type(batch.dtype, np.float32), copy=False)
    keys = [f"q{int(q * 100):02d}" for q in DEFAULT_QUANTILES]
    mean = batch.mean(axis=0)
    out = {"min": batch.min(axis=0), "max": batch.max(axis=0), "mean": mean}
    if len(batch) < 2:
        out.update(std=batch.std(axis=0), count=np.array([len(batch)]))
        return {**out, **{k: mean.copy() for k in keys}}
    out["std"] = np.sqrt(np.maximum(0, (batch**2).mean(axis=0) - mean**2))
    out["count"] = np.array([len(batch)])
    quantiles: list[list[float]] = [[] for _ in keys]
    for d in range(batch.shape[1]):
        edges = np.linspace(out["min"][d] - 1e-10, out["max"][d] + 1e-10, bins + 1)
        hist, _ = np.histogram(batch[:, d], bins=edges)
        for i, q in enumerate(DEFAULT_QUANTILES):
            quantiles[i].append(_quantile(hist, edges, q * len(batch)))
    return {**out, **{k: np.array(v) for k, v in zip(keys, quantiles, strict=True)}}


def image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Per-channel stats of uint8 ``frames (N, H, W, 3)`` as LeRobot keeps them: sampled
    frames, values / 255, shape (3, 1, 1); ``count`` is the number of frames sampled."""
    sampled = _downsample(frames[sample_indices(len(frames))])
    stats = vector_stats(sampled.reshape(-1, sampled.shape[-1]))
    out = {k: (v / 255.0).reshape(-1, 1, 1) for k, v in stats.items() if k != "count"}
    return {**out, "count": np.array([len(sampled)])}


def aggregate_stats(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``aggregate_feature_stats`` of two summaries: count-weighted mean, pooled variance,
    min/max, and a conservative envelope for quantiles (min below q50, max above)."""
    ca, cb = float(a["count"][0]), float(b["count"][0])
    total = ca + cb
    mean = (a["mean"] * ca + b["mean"] * cb) / total
    var = ((a["std"] ** 2 + (a["mean"] - mean) ** 2) * ca
           + (b["std"] ** 2 + (b["mean"] - mean) ** 2) * cb) / total  # fmt: skip
    out = {
        "min": np.minimum(a["min"], b["min"]),
        "max": np.maximum(a["max"], b["max"]),
        "mean": mean,
        "std": np.sqrt(var),
        "count": a["count"] + b["count"],
    }
    for key in a:
        if key.startswith("q") and key[1:].isdigit() and key in b:
            pick = np.minimum if int(key[1:]) <= 50 else np.maximum
            out[key] = pick(a[key], b[key])
    return out


def to_jsonable(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, Any]]:
    """``serialize_dict``: arrays to (nested) lists."""
    return {f: {k: np.asarray(v).tolist() for k, v in s.items()} for f, s in stats.items()}
