"""Labelled observations: N resets of a variation, each reset's images at the chosen views
and size, and the grasp factors that produced them.

Resets only (``env.reset(seed=s)``, never ``step``): 5000 resets at 84 px take about a
minute on one core. The training and held-out resets use disjoint seed ranges
(``TRAIN_SEED_BASE + i`` and ``TEST_SEED_BASE + i``), far from the seeds that collection
(0, 1, ...) and evaluation (10_000_000 + 1000 * run + i) use.

A split is cached under ``<cache>/<key>/`` (key: a hash of the env settings that decide the
resets, the seed range and ``LABEL_VERSION``; the views are not part of it): ``labels.npz``,
``settings.json`` and one ``<view>.npy`` (uint8 ``(N, H, W, 3)``) per view, drawn the first
time it is asked for. Files are written whole (temp file, then rename), so an interrupted
draw leaves nothing half-written.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np

from geopeg.envs import task
from geopeg.envs.config import EnvConfig
from geopeg.errors import GeopegError
from geopeg.sim.layout import ARMS

LABEL_VERSION = 1  # bump when what a label means changes: old cache entries are then unused
TRAIN_SEED_BASE = 20_000_000
TEST_SEED_BASE = 21_000_000
SPLITS = {"train": TRAIN_SEED_BASE, "test": TEST_SEED_BASE}

# name -> number of classes. ``turn``: quarter turns between peg and hole as grasped, mod the
# shape's symmetry (``task.relative_turn``: 0 = no wrist turn; what decides ZR success).
# ``zr_<arm>``: that arm's own in-hand turn (its expert turn under the paper rule).
CLASS_LABELS: dict[str, int] = {"turn": 4, "peg_arm": 2, "zr_left": 4, "zr_right": 4}
# Continuous grasp factors of each arm (metres, metres, radians).
FACTOR_LABELS: tuple[str, ...] = tuple(f"{f}_{arm}" for arm in ARMS for f in ("xt", "zt", "yr"))
TURN_CLASSES = ("turn", "zr_left", "zr_right")  # classes that live mod the shape's symmetry


def default_cache() -> Path:
    """``$GEOPEG_PROBE_CACHE``, else ``~/.cache/geopeg/probes``."""
    return Path(os.environ.get("GEOPEG_PROBE_CACHE") or "~/.cache/geopeg/probes").expanduser()


@dataclasses.dataclass
class LabelledSet:
    """One split: ``images`` {view: uint8 ``(N, H, W, 3)``}, ``labels`` {name: ``(N,)``}
    (every name of ``CLASS_LABELS`` and ``FACTOR_LABELS``, plus ``order``, the shape's
    symmetry order), ``shapes`` ``(N,)`` names and ``seeds`` ``(N,)``."""

    images: dict[str, np.ndarray]
    labels: dict[str, np.ndarray]
    shapes: np.ndarray
    seeds: np.ndarray
    rows: np.ndarray | None = None
    """The rows of ``images`` this set holds (a ``subset``'s); None: all of them."""

    def __len__(self) -> int:
        return len(self.seeds)

    def frames(self, view: str, idx: np.ndarray) -> np.ndarray:
        """uint8 ``(B, H, W, 3)`` images of ``view`` of this set's resets ``idx`` (sorted)."""
        return np.asarray(self.images[view][idx if self.rows is None else self.rows[idx]])

    def subset(self, idx: np.ndarray) -> LabelledSet:
        """The resets ``idx`` (sorted) of this set; the images stay where they are."""
        rows = idx if self.rows is None else self.rows[idx]
        labels = {k: v[idx] for k, v in self.labels.items()}
        return LabelledSet(self.images, labels, self.shapes[idx], self.seeds[idx], rows)


SPLIT_RULES = ("seeds", "scenes")


def scene_keys(data: LabelledSet) -> list[tuple]:
    """Each reset's scene as far as the turns go: ``(shape, peg arm, zr_left, zr_right)``."""
    cols = (data.shapes, data.labels["peg_arm"], data.labels["zr_left"], data.labels["zr_right"])
    return list(zip(*(c.tolist() for c in cols), strict=True))


def hold_out_scenes(
    train: LabelledSet, test: LabelledSet, fraction: float = 0.25, seed: int = 0
) -> tuple[LabelledSet, LabelledSet]:
    """``(train, test)`` split by scene: of each (shape, peg arm)'s pairs of in-hand turns,
    ``fraction`` (rounded; none where a shape has one pair, as order-4 shapes do) is held
    out; training keeps the resets of the other pairs, the test the resets of those held out.
    A probe then reads the turn of turn combinations it never saw, as a policy trained on a
    hundred demos must at most of ZR's 156 scenes."""
    pairs: dict[tuple, set[tuple]] = {}
    for shape, arm, zl, zr in scene_keys(train) + scene_keys(test):
        pairs.setdefault((shape, arm), set()).add((zl, zr))
    rng = np.random.default_rng(seed)
    held: set[tuple] = set()
    for group, turns in sorted(pairs.items()):
        turns_sorted = sorted(turns)
        k = int(round(fraction * len(turns_sorted)))
        for i in rng.choice(len(turns_sorted), size=k, replace=False):
            held.add((*group, *turns_sorted[i]))
    keep = np.array([key not in held for key in scene_keys(train)])
    take = np.array([key in held for key in scene_keys(test)])
    if not take.any():
        raise GeopegError("--split scenes holds out no scene here (every shape has one turn "
                          "pair: a variation without ZR?); use --split seeds")  # fmt: skip
    return train.subset(np.flatnonzero(keep)), test.subset(np.flatnonzero(take))


def reset_labels(episode: task.Episode) -> dict[str, float | int]:
    """The labels of one reset's episode (see ``CLASS_LABELS`` / ``FACTOR_LABELS``)."""
    own = task.arm_turns(episode, "paper")  # each arm's own zr, mod the shape's symmetry
    row: dict[str, float | int] = {
        "turn": task.relative_turn(episode),
        "peg_arm": ARMS.index(episode.peg_arm),
        "order": episode.shape.symmetry_order,
        **{f"zr_{arm}": own[arm] for arm in ARMS},
    }
    for name in FACTOR_LABELS:
        factor, arm = name.split("_")
        row[name] = float(episode.grasp[arm][factor])
    return row


def split_key(env_cfg: EnvConfig, split: str, n: int) -> dict:
    """What decides a split's resets and labels (everything but the views)."""
    env = {k: v for k, v in env_cfg.to_dict().items() if k != "views"}
    return {"version": LABEL_VERSION, "split": split, "first_seed": SPLITS[split], "n": n,
            "env": env}  # fmt: skip


def _key_hash(key: dict) -> str:
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def draw_resets(
    env_cfg: EnvConfig,
    seeds: Sequence[int],
    progress: Callable[[int], None] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """Reset an env of ``env_cfg`` at each seed: ``(images {view: (N, H, W, 3)}, labels
    {name: (N,)}, shapes (N,))``. ``progress(i)`` is called after each reset."""
    from geopeg.evaluate.rollout import make_env

    env = make_env(env_cfg)
    n, s = len(seeds), env_cfg.image_size
    images = {v: np.empty((n, s, s, 3), np.uint8) for v in env_cfg.views}
    rows, shapes = [], []
    try:
        for i, seed in enumerate(seeds):
            obs, _ = env.reset(seed=int(seed))
            for v in env_cfg.views:
                images[v][i] = obs[v]
            rows.append(reset_labels(env.episode))
            shapes.append(env.episode.shape.name)
            if progress is not None:
                progress(i)
    finally:
        env.close()
    labels = {k: np.array([r[k] for r in rows]) for k in rows[0]} if rows else {}
    return images, labels, np.array(shapes)


def _save(path: Path, write: Callable[[BinaryIO], None]) -> None:
    """Write ``path`` whole: into a temp file beside it, then rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("wb") as f:
        write(f)
    os.replace(tmp, path)


def load_split(
    env_cfg: EnvConfig,
    split: str,
    n: int,
    cache: Path | None = None,
    log: Callable[[str], None] = print,
) -> LabelledSet:
    """The ``split`` ("train" or "test") of ``n`` resets at ``env_cfg``'s views and size,
    from the cache or drawn (then cached)."""
    if split not in SPLITS:
        raise GeopegError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")
    if n < 1:
        raise GeopegError(f"a {split} split needs at least 1 reset; got {n}")
    key = split_key(env_cfg, split, n)
    folder = (cache or default_cache()) / _key_hash(key)
    seeds = np.arange(SPLITS[split], SPLITS[split] + n)
    missing = [v for v in env_cfg.views if not (folder / f"{v}.npy").is_file()]
    have_labels = (folder / "labels.npz").is_file()
    if missing or not have_labels:
        draw_cfg = dataclasses.replace(env_cfg, views=tuple(missing or env_cfg.views[:1]))
        log(f"probe: drawing {n} {split} resets ({', '.join(draw_cfg.views)}, "
            f"{env_cfg.image_size} px) into {folder}")  # fmt: skip
        images, labels, shapes = draw_resets(draw_cfg, seeds)
        folder.mkdir(parents=True, exist_ok=True)
        if have_labels:
            _check_same_labels(folder, labels)
        else:
            _save(folder / "labels.npz",
                  lambda f: np.savez(f, shapes=shapes, seeds=seeds, **labels))  # fmt: skip
            (folder / "settings.json").write_text(json.dumps(key, indent=2) + "\n")
        for v in missing:
            _save(folder / f"{v}.npy", lambda f, v=v: np.save(f, images[v]))
    with np.load(folder / "labels.npz") as z:
        labels = {k: z[k] for k in z.files if k not in ("shapes", "seeds")}
        shapes, stored = z["shapes"], z["seeds"]
    imgs = {v: np.load(folder / f"{v}.npy", mmap_mode="r") for v in env_cfg.views}
    if not np.array_equal(stored, seeds) or any(a.shape[0] != n for a in imgs.values()):
        raise GeopegError(f"probe cache {folder} does not match its settings; delete that folder")
    return LabelledSet(imgs, labels, shapes, seeds)


def _check_same_labels(folder: Path, labels: dict[str, np.ndarray]) -> None:
    """A view drawn later must come from the very resets the cached labels describe."""
    with np.load(folder / "labels.npz") as z:
        same = all(np.array_equal(z[k], v) for k, v in labels.items())
    if not same:
        raise GeopegError(
            f"probe cache {folder}: new resets do not reproduce its labels (the env changed "
            "since it was drawn?); delete that folder and run again"
        )
