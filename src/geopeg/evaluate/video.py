"""Rollout videos: the camera views side by side with a success/failure banner.

The file itself is written by :func:`geopeg.video.save_video` (MP4 or GIF).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from geopeg.errors import GeopegError
from geopeg.evaluate.results import EpisodeResult
from geopeg.sim.layout import VIEWS
from geopeg.video import pad_to_blocks, save_video

FPS = 10  # one policy step = 0.1 s
MIN_VIEW_PX = 224  # small training images are upscaled (nearest) so the video is watchable
BANNER_PX = 34
GREEN, RED = (30, 140, 60), (170, 30, 30)


def _upscale(img: np.ndarray, height: int) -> np.ndarray:
    k = max(1, int(np.ceil(height / img.shape[0])))
    return np.repeat(np.repeat(img, k, axis=0), k, axis=1) if k > 1 else img


def compose_frame(views: dict[str, np.ndarray], banner: str, ok: bool) -> np.ndarray:
    """uint8 (H + banner, sum W, 3): views in top/left/right order, banner (<= 2 lines) under."""
    from PIL import Image, ImageDraw

    imgs = [views[k] for k in VIEWS if k in views]
    if not imgs:
        raise GeopegError("no camera views in the observation; configure at least one view")
    h = max(max(i.shape[0] for i in imgs), MIN_VIEW_PX)
    imgs = [_upscale(np.asarray(i, dtype=np.uint8), h)[:h] for i in imgs]
    h = min(i.shape[0] for i in imgs)
    row = np.concatenate([i[:h] for i in imgs], axis=1)
    bar = Image.new("RGB", (row.shape[1], BANNER_PX), GREEN if ok else RED)
    draw = ImageDraw.Draw(bar)
    for k, line in enumerate(banner.split("\n")[:2]):
        draw.text((6, 4 + 14 * k), line, fill=(255, 255, 255))
    return pad_to_blocks(np.concatenate([row, np.asarray(bar)], axis=0))


def write_video(
    frames: Sequence[dict[str, np.ndarray]], path: str | Path, result: EpisodeResult
) -> Path:
    """Write an episode's frames as MP4 or GIF (by the path's suffix); returns the path."""
    verdict = "SUCCESS" if result.success else "FAILURE"
    images = []
    for t, views in enumerate(frames):
        text = (
            f"{verdict}  {result.shape} (order {result.symmetry_order})  step {t}/{result.steps}\n"
            f"final error {result.trans_err * 1000:.1f} mm, {np.degrees(result.rot_err):.1f} deg"
        )
        images.append(compose_frame(views, text, result.success))
    images += [images[-1]] * (FPS // 2)  # hold the last frame half a second
    return save_video(images, path, FPS)
