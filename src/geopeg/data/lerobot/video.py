"""MP4 video files of LeRobot v3.0, written and read with PyAV.

As LeRobot v3.0 does, every episode of one camera goes into the same file, one after the
other, and a new file starts (``update_chunk_file_indices``) when the next episode would take
the file past ``video_files_size_in_mb``. Episode e of a file occupies
``[from_timestamp, to_timestamp)`` there, frame k at ``from_timestamp + k / fps``.

Encoder settings follow LeRobot's ``VideoEncoderConfig`` defaults (src/lerobot/configs/video.py):
``libsvtav1``, ``yuv420p``, GOP ``g=2``, ``crf=30``, ``preset=12``, ``fast-decode=0``;
``h264`` (libx264 in PyAV's wheels) takes the same ``g``/``crf``. The feature ``info`` block
is LeRobot's ``get_video_info`` (src/lerobot/datasets/video_utils.py): stream-derived
``video.*`` keys plus the encoder fields.
"""

from __future__ import annotations

import os
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from geopeg.data.lerobot.schema import VIDEO_PATH, update_chunk_file_indices
from geopeg.errors import GeopegError

# --video-codec choice -> PyAV encoder name. "av1" is LeRobot's alias for libsvtav1.
CODECS = {"av1": "libsvtav1", "libsvtav1": "libsvtav1", "libaom-av1": "libaom-av1", "h264": "h264"}
DEFAULT_CODEC = "av1"
PIX_FMT = "yuv420p"
GOP, CRF, SVTAV1_PRESET = 2, 30, 12
TIMESTAMP_TOLERANCE_S = 1e-4  # LeRobotDataset's default tolerance_s


def _av():
    import av

    return av


def resolve_codec(name: str) -> str:
    """PyAV encoder for a ``--video-codec`` choice; one-line GeopegError if unknown or if
    this PyAV build lacks the encoder."""
    if name not in CODECS:
        raise GeopegError(f"unknown video codec {name!r}; valid: {', '.join(CODECS)}")
    encoder = CODECS[name]
    try:
        _av().Codec(encoder, "w")
    except Exception:  # noqa: BLE001 (PyAV raises several types for a missing encoder)
        raise GeopegError(
            f"video codec {name!r} needs the {encoder} encoder, which this PyAV build lacks; "
            "pass --video-codec h264 (libx264 ships with PyAV's wheels)"
        ) from None
    return encoder


def encoder_fields(encoder: str) -> dict[str, Any]:
    """``dataclasses.asdict(VideoEncoderConfig(vcodec=encoder))`` minus ``vcodec``."""
    return {
        "pix_fmt": PIX_FMT,
        "g": GOP,
        "crf": CRF,
        "preset": SVTAV1_PRESET if encoder == "libsvtav1" else None,
        "fast_decode": 0,
        "video_backend": "pyav",
        "extra_options": {},
    }


def codec_options(encoder: str) -> dict[str, str]:
    """``VideoEncoderConfig.get_codec_options(as_strings=True)`` for the default config."""
    opts = {"g": str(GOP), "crf": str(CRF)}
    if encoder == "libsvtav1":
        opts.update({"preset": str(SVTAV1_PRESET), "svtav1-params": "fast-decode=0"})
    return opts


def video_info(path: Path, encoder: str) -> dict[str, Any]:
    """The feature ``info`` block LeRobot writes, probed from an encoded file."""
    with _av().open(str(path), "r") as f:
        s = f.streams.video[0]
        info: dict[str, Any] = {
            "video.height": s.height,
            "video.width": s.width,
            "video.codec": s.codec.canonical_name,
            "video.pix_fmt": s.pix_fmt,
            "video.fps": int(s.base_rate),
            "video.channels": 3,
            "has_audio": len(f.streams.audio) > 0,
        }
    for key, value in encoder_fields(encoder).items():
        info.setdefault(f"video.{key}", value)
    info["is_depth_map"] = False
    return info


class VideoFileWriter:
    """Streams one camera's episodes into ``videos/<key>/chunk-XXX/file-YYY.mp4`` files."""

    def __init__(
        self, root: Path, key: str, encoder: str, fps: int, size_mb: float, chunks_size: int
    ) -> None:
        self.root, self.key, self.encoder, self.fps = root, key, encoder, fps
        self.limit = size_mb * 1024**2
        self.chunks_size = chunks_size
        self.chunk, self.file = 0, 0
        self.container: Any = None
        self.stream: Any = None
        self.frames = 0  # frames in the current file
        self.bytes = 0  # encoded bytes in the current file (packets muxed so far)
        self.first_path: Path | None = None

    def path(self) -> Path:
        rel = VIDEO_PATH.format(video_key=self.key, chunk_index=self.chunk, file_index=self.file)
        return self.root / rel

    def _open(self, h: int, w: int) -> None:
        av = _av()
        path = self.path()
        path.parent.mkdir(parents=True, exist_ok=True)
        os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints a banner per file otherwise
        self.container = av.open(str(path), "w")
        self.stream = self.container.add_stream(
            self.encoder, self.fps, options=codec_options(self.encoder)
        )
        self.stream.pix_fmt, self.stream.width, self.stream.height = PIX_FMT, w, h
        self.frames, self.bytes = 0, 0
        self.first_path = self.first_path or path

    def _mux(self, packets: Any) -> None:
        for packet in packets:
            self.bytes += packet.size
            self.container.mux(packet)

    def _close_file(self) -> None:
        if self.container is not None:
            self._mux(self.stream.encode(None))
            self.container.close()
            self.container = None

    def add_episode(self, frames: np.ndarray) -> dict[str, Any]:
        """Append uint8 ``frames (N, H, W, 3)``; returns the episode's ``videos/<key>/*``
        metadata (chunk_index, file_index, from_timestamp, to_timestamp)."""
        n, h, w = frames.shape[:3]
        if h % 2 or w % 2:
            raise GeopegError(f"{self.key}: {h}x{w} images; yuv420p video needs even sides")
        if self.container is not None and self.frames:
            # LeRobot's rule: roll over when this episode would take the file past the limit
            # (its size estimated from the file's average bytes per frame so far).
            if self.bytes + self.bytes / self.frames * n >= self.limit:
                self._close_file()
                self.chunk, self.file = update_chunk_file_indices(
                    self.chunk, self.file, self.chunks_size
                )
        if self.container is None:
            self._open(h, w)
        start = self.frames
        av = _av()
        for img in frames:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
            frame.pts, frame.time_base = self.frames, Fraction(1, self.fps)
            self._mux(self.stream.encode(frame))
            self.frames += 1
        k = f"videos/{self.key}"
        return {
            f"{k}/chunk_index": self.chunk,
            f"{k}/file_index": self.file,
            f"{k}/from_timestamp": start / self.fps,
            f"{k}/to_timestamp": self.frames / self.fps,
        }

    def close(self) -> None:
        self._close_file()


class VideoFileReader:
    """Reads episodes back from one camera's files, decoding forward (episodes in order)."""

    def __init__(self, root: Path, key: str, fps: int) -> None:
        self.root, self.key, self.fps = root, key, fps
        self.where: tuple[int, int] | None = None
        self.container: Any = None
        self.frames: Any = None
        self.time_base: Fraction | None = None
        self.last_t = -1.0

    def _open(self, chunk: int, file: int) -> None:
        self.close()
        rel = VIDEO_PATH.format(video_key=self.key, chunk_index=chunk, file_index=file)
        path = self.root / rel
        if not path.is_file():
            raise GeopegError(f"{path} is missing; the LeRobot dataset is incomplete")
        self.container = _av().open(str(path), "r")
        stream = self.container.streams.video[0]
        self.time_base = stream.time_base
        self.frames = self.container.decode(stream)
        self.where, self.last_t = (chunk, file), -1.0

    def read(self, chunk: int, file: int, from_ts: float, n: int) -> np.ndarray:
        """uint8 (n, H, W, 3): the frames at ``from_ts + k / fps``, k = 0..n-1."""
        tol = TIMESTAMP_TOLERANCE_S
        if self.where != (chunk, file) or self.last_t >= from_ts - tol:
            self._open(chunk, file)
        out = []
        for frame in self.frames:
            t = float(frame.pts * self.time_base)
            self.last_t = t
            want = from_ts + len(out) / self.fps
            if t < want - tol:
                continue
            if abs(t - want) > tol:
                raise GeopegError(
                    f"videos/{self.key}: no frame at t={want:.4f}s (next is {t:.4f}s); "
                    "the video does not match meta/episodes"
                )
            out.append(frame.to_ndarray(format="rgb24"))
            if len(out) == n:
                return np.stack(out)
        raise GeopegError(
            f"videos/{self.key}: file {chunk}/{file} ends after {len(out)} of {n} frames "
            f"from t={from_ts:.4f}s; the video does not match meta/episodes"
        )

    def close(self) -> None:
        if self.container is not None:
            self.container.close()
            self.container = None
