"""Writing frames to a video file: the one writer behind ``geopeg data view`` (a demo's
views) and the rollout videos of ``geopeg eval`` (views with a result banner).

MP4 goes through imageio-ffmpeg (libx264; frames padded to a multiple of 16 pixels so the
encoder does not rescale them), GIF through Pillow. imageio is imported only when writing.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from geopeg.errors import GeopegError

SUFFIXES = (".mp4", ".gif")


def pad_to_blocks(frame: np.ndarray, block: int = 16) -> np.ndarray:
    """uint8 ``(H, W, 3)`` padded (black, bottom/right) to multiples of ``block`` pixels."""
    pad_h, pad_w = -frame.shape[0] % block, -frame.shape[1] % block
    return np.pad(frame, ((0, pad_h), (0, pad_w), (0, 0))) if pad_h or pad_w else frame


def save_video(frames: Sequence[np.ndarray], path: str | Path, fps: int) -> Path:
    """Write uint8 ``(H, W, 3)`` frames (all one size) as ``.mp4`` or ``.gif`` (by the
    suffix) at ``fps`` frames per second; returns the path."""
    path = Path(path)
    if path.suffix.lower() not in SUFFIXES:
        raise GeopegError(f"video {path} must end in .mp4 or .gif")
    if not fps >= 1:
        raise GeopegError(
            f"cannot write {path} at {fps} frames/s; give a rate >= 1 (e.g. --fps 10)"
        )
    if not len(frames):
        raise GeopegError(f"no frames to write to {path}")
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        imageio.mimsave(path, list(frames), duration=1000 / fps, loop=0)
        return path
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=16) as w:
        for frame in frames:
            w.append_data(pad_to_blocks(np.asarray(frame, dtype=np.uint8)))
    return path
