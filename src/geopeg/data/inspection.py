"""``geopeg data info / verify / view``: summaries, integrity checks and demo videos."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from geopeg.data.layout import DEMO_RE, actions_from_proprio, demo_index
from geopeg.data.locking import open_dataset
from geopeg.data.reader import failed_seeds, read_demo, read_env_args, scan
from geopeg.data.repair import repair_file
from geopeg.errors import GeopegError
from geopeg.sim.layout import VIEWS
from geopeg.video import save_video

REQUIRED_ATTRS = ("seed", "shape", "symmetry_order", "peg_arm", "grasp")
VECTOR_DIMS = {"proprio": 18, "joints": 12, "gripper": 2}


def _first_line(err: BaseException) -> str:
    return (str(err).splitlines() or [type(err).__name__])[0]


def _check_demo(name: str, grp: h5py.Group, obs_keys: set[str] | None) -> list[str]:
    """Problems of one complete demo (reads every dataset, so checksums are checked)."""
    n = int(grp.attrs["num_samples"])
    bad = [f"{name}: missing attr {a!r}" for a in REQUIRED_ATTRS if a not in grp.attrs]
    if "grasp" in grp.attrs:
        try:
            json.loads(grp.attrs["grasp"])
        except (TypeError, ValueError):
            bad.append(f"{name}: attr 'grasp' is not JSON")
    try:
        actions, rewards, dones = grp["actions"][:], grp["rewards"][:], grp["dones"][:]
        obs = {k: grp["obs"][k][:] for k in grp["obs"]}
        nxt = {k: grp["next_obs"][k][:] for k in grp["next_obs"]}
    except (OSError, KeyError, RuntimeError) as err:
        return bad + [f"{name}: unreadable data ({_first_line(err)})"]
    if actions.shape != (n, 18) or actions.dtype != np.float32:
        bad.append(f"{name}: actions {actions.shape} {actions.dtype}, expected ({n}, 18) float32")
    elif not np.all(np.isfinite(actions)):
        bad.append(f"{name}: actions contain NaN/inf")
    if rewards.shape != (n,) or dones.shape != (n,) or (n and dones[-1] != 1):
        bad.append(f"{name}: rewards/dones must be ({n},) with dones[-1] == 1")
    if obs_keys is not None and set(obs) != obs_keys:
        bad.append(f"{name}: obs keys {sorted(obs)} differ from demo_0's {sorted(obs_keys)}")
    if set(nxt) != set(obs):
        bad.append(f"{name}: next_obs keys {sorted(nxt)} differ from obs keys {sorted(obs)}")
    shift = np.minimum(np.arange(n) + 1, n - 1)
    for key, arr in obs.items():
        if key in VECTOR_DIMS:
            if arr.shape != (n, VECTOR_DIMS[key]) or arr.dtype != np.float32:
                bad.append(
                    f"{name}: obs/{key} {arr.shape} {arr.dtype}, expected "
                    f"({n}, {VECTOR_DIMS[key]}) float32"
                )
        elif arr.dtype != np.uint8 or arr.ndim != 4 or arr.shape[0] != n or arr.shape[3] != 3:
            bad.append(f"{name}: obs/{key} {arr.shape} {arr.dtype}, expected ({n}, H, W, 3) uint8")
        if key in nxt and not np.array_equal(nxt[key], arr[shift]):
            bad.append(f"{name}: next_obs/{key} is not obs/{key} shifted by one frame")
    if (
        "proprio" in obs
        and actions.shape == (n, 18)
        and not np.allclose(actions, actions_from_proprio(obs["proprio"]), atol=1e-6)
    ):
        bad.append(f"{name}: actions are not the proprio of frame min(t + 2, N - 1)")
    return bad


def verify_dataset(path: str | Path) -> list[str]:
    """Every integrity problem of a dataset as one line each (empty list: the file is good)."""
    try:
        f = open_dataset(path)
    except GeopegError as err:
        return [str(err)]
    with f:
        bad: list[str] = []
        try:
            env_args = read_env_args(f)
            if not {"env_name", "env_version", "type", "env_kwargs"} <= set(env_args):
                bad.append("data.attrs['env_args'] lacks env_name/env_version/type/env_kwargs")
        except GeopegError as err:
            bad.append(str(err))
        bad += [
            f"root attr {a!r} missing"
            for a in ("geopeg_version", "git_commit", "num_failures")
            if a not in f.attrs
        ]
        try:
            done, half = scan(f)
        except (OSError, RuntimeError, KeyError) as err:
            return bad + [f"data group unreadable ({_first_line(err)})"]
        bad += [
            f"{n}: half-written (no num_samples); `verify --repair` or `collect --resume` drops it"
            for n in half
        ]
        bad += [f"data/{n}: not a demo_<i> name" for n in f["data"] if not DEMO_RE.match(n)]
        if [demo_index(n) for n in done] != list(range(len(done))):
            bad.append("demo names are not consecutive demo_0..demo_{n-1}")
        obs_keys, seeds, total = None, [], 0
        for name in done:
            grp = f["data"][name]
            bad += _check_demo(name, grp, obs_keys)
            obs_keys = obs_keys if obs_keys is not None else set(grp["obs"])
            seeds.append(int(grp.attrs.get("seed", -1)))
            total += int(grp.attrs["num_samples"])
        if len(set(seeds)) != len(seeds):
            dup = sorted(s for s, c in Counter(seeds).items() if c > 1)
            bad.append(f"duplicate seeds: {dup[:10]}")
        if int(f["data"].attrs.get("total", -1)) != total:
            bad.append(
                f"data.attrs['total'] = {f['data'].attrs.get('total')} but demos hold "
                f"{total} samples (stale after an interruption; `verify --repair` fixes it)"
            )
        bad += _check_masks(f, done)
        fails = failed_seeds(f)
        if int(f.attrs.get("num_failures", -1)) != len(fails):
            bad.append("num_failures differs from the number of failed_seeds")
        if set(fails) & set(seeds):
            bad.append("some seeds are recorded both as a demo and as a failure")
        return bad


def repair_dataset(path: str | Path) -> list[str]:
    """Drop half-written demos and rebuild totals and masks in place; one line per change."""
    with open_dataset(path, "r+") as f:
        if "data" not in f:
            raise GeopegError(f"{path} has no 'data' group; it cannot be repaired")
        return repair_file(f)


def _check_masks(f: h5py.File, done: list[str]) -> list[str]:
    if "mask" not in f or not all(k in f["mask"] for k in ("train", "valid")):
        return ["mask/train or mask/valid missing"]
    try:
        train = [m.decode() for m in f["mask"]["train"][:]]
        valid = [m.decode() for m in f["mask"]["valid"][:]]
    except (OSError, RuntimeError) as err:
        return [f"masks unreadable ({_first_line(err)})"]
    bad = []
    if set(train) & set(valid):
        bad.append("mask/train and mask/valid overlap")
    if sorted(train + valid, key=demo_index) != done:
        bad.append(
            "mask/train + mask/valid do not list exactly the complete demos (stale after "
            "an interruption; `verify --repair` fixes it)"
        )
    return bad


def dataset_info(path: str | Path) -> dict[str, Any]:
    """Counts by shape / symmetry order, frames per demo, image size, failures, sizes."""
    with open_dataset(path) as f:
        env_args = read_env_args(f)
        done, half = scan(f)
        grps = [f["data"][n] for n in done]
        frames = np.array([int(g.attrs["num_samples"]) for g in grps])
        obs = grps[0]["obs"] if grps else {}
        shapes = {k: list(obs[k].shape[1:]) for k in obs}
        obs_bytes = {k: sum(g["obs"][k].id.get_storage_size() for g in grps) for k in obs}
        return {
            "file": str(path),
            "file_bytes": Path(path).stat().st_size,
            "variation": env_args["env_kwargs"].get("variation"),
            "physics": env_args["env_kwargs"].get("physics"),
            "demos": len(done),
            "half_written": len(half),
            "samples": int(frames.sum()),
            "failures": int(f.attrs.get("num_failures", 0)),
            "frames_min": int(frames.min()) if len(frames) else 0,
            "frames_mean": float(frames.mean()) if len(frames) else 0.0,
            "frames_max": int(frames.max()) if len(frames) else 0,
            "by_shape": dict(sorted(Counter(str(g.attrs["shape"]) for g in grps).items())),
            "by_symmetry_order": {
                str(k): v
                for k, v in sorted(Counter(int(g.attrs["symmetry_order"]) for g in grps).items())
            },
            "by_peg_arm": dict(sorted(Counter(str(g.attrs["peg_arm"]) for g in grps).items())),
            "obs_shapes": shapes,
            "obs_stored_bytes": obs_bytes,
            "masks": {k: int(f["mask"][k].shape[0]) for k in f["mask"]} if "mask" in f else {},
            "geopeg_version": str(f.attrs.get("geopeg_version", "")),
            "git_commit": str(f.attrs.get("git_commit", "")),
            "env_kwargs": env_args["env_kwargs"],
        }


def format_info(info: dict[str, Any]) -> str:
    mb = 1 / 2**20
    lines = [
        f"{info['file']}: {info['demos']} demos, {info['samples']} samples, "
        f"{info['failures']} failed attempts, {info['file_bytes'] * mb:.1f} MiB",
        f"variation {info['variation']}, physics {info['physics']}, geopeg "
        f"{info['geopeg_version']} ({info['git_commit']})",
        f"frames per demo: min {info['frames_min']}, mean {info['frames_mean']:.1f}, "
        f"max {info['frames_max']}",
        "by shape: " + ", ".join(f"{k} {v}" for k, v in info["by_shape"].items()),
        "by symmetry order: "
        + ", ".join(f"{k}: {v}" for k, v in info["by_symmetry_order"].items()),
        "peg arm: " + ", ".join(f"{k} {v}" for k, v in info["by_peg_arm"].items()),
        "masks: " + ", ".join(f"{k} {v}" for k, v in info["masks"].items()),
    ]
    lines += [
        f"obs/{k}: {info['obs_shapes'][k]} per frame, "
        f"{info['obs_stored_bytes'][k] * mb:.2f} MiB stored"
        for k in info["obs_shapes"]
    ]
    if info["half_written"]:
        lines.append(f"{info['half_written']} half-written demo(s): run collect --resume")
    return "\n".join(lines)


def write_video(
    path: str | Path, demo: str | int, out: str | Path, fps: int = 10, min_height: int = 224
) -> Path:
    """The demo's views side by side (top, left wrist, right wrist) as .mp4 or .gif."""
    name = demo if isinstance(demo, str) else f"demo_{demo}"
    d = read_demo(path, name)
    views = [v for v in VIEWS if v in d["obs"]] or [k for k, v in d["obs"].items() if v.ndim == 4]
    if not views:
        raise GeopegError(f"{path}/{name} has no image observations to show")
    frames = np.concatenate([d["obs"][v] for v in views], axis=2)  # (N, H, W * views, 3)
    scale = max(1, -(-min_height // frames.shape[1]))
    frames = frames.repeat(scale, axis=1).repeat(scale, axis=2)
    return save_video(list(frames), out, fps)
