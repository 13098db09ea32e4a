"""The rollout videos of an evaluation's page: failures first, each captioned with its
episode, failure mode, shape, symmetry order and final errors, and how the video was made.

``geopeg eval``'s default (``--videos failures``) makes a video of every failure, up to its
``--video-cap``, and of two successes, by replaying each after the evaluation
(``geopeg.evaluate.replay``); the page says how many failures have a video, the cap, and
whether each replay reproduced the logged episode. Where there are no videos (a published
grid: videos are not committed) it says where they were written and how to make them.

A video is embedded as a data URI when it is at most ``EMBED_VIDEO_BYTES`` (1 MB) and the
page's embedded videos stay within ``EMBED_PAGE_BYTES`` (8 MB); larger ones are referenced
by a path relative to the page, so keep the eval folder beside the report.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from geopeg.evaluate.results import EpisodeResult
from geopeg.report import failures
from geopeg.report.html_parts import data_uri, esc
from geopeg.report.html_sources import EvalSource

EMBED_VIDEO_BYTES = 1_000_000
EMBED_PAGE_BYTES = 8_000_000


def episode_caption(r: EpisodeResult, mode: str) -> str:
    verdict = "success" if r.success else f"failure: {mode}"
    text = (
        f"Seed run {r.seed_run}, episode {r.index} (reset seed {r.episode_seed}): {r.shape} "
        f"(order {r.symmetry_order}), {verdict}; final error {r.trans_err * 1000:.1f} mm, "
        f"{math.degrees(r.rot_err):.1f} deg"
    )
    if r.video_replay == "same":
        return text + "; replayed after the evaluation: the same final state and outcome"
    if r.video_replay:
        return text + f"; WARNING: the replay is not this episode ({r.video_replay})"
    return text


def video_src(path: Path, page_dir: Path, budget: list[int]) -> str:
    """A data URI within the embedding budget, else the path relative to the page."""
    size = path.stat().st_size
    if size <= EMBED_VIDEO_BYTES and budget[0] + size <= EMBED_PAGE_BYTES:
        budget[0] += size
        mime = "image/gif" if path.suffix == ".gif" else "video/mp4"
        return data_uri(path.read_bytes(), mime)
    return Path(os.path.relpath(path.resolve(), page_dir.resolve())).as_posix()


def _no_videos(src: EvalSource) -> str:
    ev = src.eval_config.get("config", {})
    out, run = ev.get("out") or str(src.folder), ev.get("run") or "RUN"
    mode = ev.get("videos")
    made = (f" This evaluation made none (<code>--videos {esc(mode)}</code>)."
            if mode in ("none", 0) else "")  # fmt: skip
    cmd = (f"geopeg eval --run {run} --variation {src.label.get('variation')} "
           f"--checkpoint {ev.get('checkpoint', 'best')} --out {out}")  # fmt: skip
    return (
        "<p>No rollout videos here. Videos are not published with results (their size): "
        f"<code>geopeg eval</code> writes them to <code>{esc(out)}/videos/</code> on the "
        f"machine that runs it.{made} To make them where the run's checkpoints are: "
        f"<code>{esc(cmd)}</code>. By default it replays every failure (up to "
        "<code>--video-cap</code>, 24) and two successes; an <code>--out</code> that already "
        "holds the episodes runs none of them again.</p>"
    )


def _intro(src: EvalSource, shown: list[EpisodeResult]) -> str:
    ev = src.eval_config.get("config", {})
    failed = [r for r in src.episodes if not r.success]
    f_video = sum(not r.success for r in shown)
    s_video = len(shown) - f_video
    n = len(src.episodes)
    mode, cap = ev.get("videos"), ev.get("video_cap")
    if mode == "failures":
        which = (
            f"all {len(failed)}" if f_video == len(failed)
            else f"the first {f_video} (by seed run and episode)"
        )  # fmt: skip
        head = (f"Videos: {which} of the {len(failed)} failures (of {n} episodes; at most "
                f"{cap}, set by <code>geopeg eval --video-cap</code>) and {s_video} "
                "successes. ")  # fmt: skip
        same = sum(r.video_replay == "same" for r in shown)
        tail = (f"Each was replayed after the evaluation from its reset seed with the same "
                f"policy; {same} of {len(shown)} replays reproduce the logged final state and "
                "outcome (the caption says so).")  # fmt: skip
        return f"<p>{head}{tail}</p>"
    return (f"<p>{len(failed)} of {n} episodes failed; {f_video} failures and {s_video} "
            f"successes have a video, recorded while they ran (<code>--videos "
            f"{esc(mode)}</code>).</p>")  # fmt: skip


def gallery_section(src: EvalSource, page_dir: Path) -> str:
    with_video = [(r, src.video_file(r)) for r in src.episodes]
    with_video = [(r, p) for r, p in with_video if p is not None]
    if not with_video:
        return _no_videos(src)
    with_video.sort(key=lambda rp: (rp[0].success, rp[0].seed_run, rp[0].index))
    budget = [0]
    figs = []
    for k, (r, path) in enumerate(with_video):
        mode = failures.failure_mode(r, src.physics)
        caption = episode_caption(r, mode)
        vtt = f"WEBVTT\n\n00:00:00.000 --> 99:00:00.000\n{caption}\n".encode()
        url = esc(video_src(path, page_dir, budget))
        tag = f'<span class="tag {"ok" if r.success else "bad"}">{esc(mode)}</span> '
        if path.suffix == ".gif":
            media = f'<img src="{url}" alt="Rollout video. {esc(caption)}">'
        else:
            media = (
                f'<video controls muted loop preload="auto" playsinline src="{url}" '
                f'aria-describedby="ep-cap-{k}" data-episode="{r.seed_run}-{r.index}">'
                f'<track kind="captions" srclang="en" label="Episode" '
                f'src="{data_uri(vtt, "text/vtt")}"></video>'
            )
        figs.append(
            f'<figure>{media}<figcaption id="ep-cap-{k}">{tag}{esc(caption)}</figcaption></figure>'
        )
    intro = _intro(src, [r for r, _ in with_video])
    return f'{intro}<div class="gallery">{"".join(figs)}</div>'
