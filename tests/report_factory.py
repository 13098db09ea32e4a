"""Eval folders for the HTML report tests, made without a simulator or a policy, and a tiny
HTML tree to inspect what the report wrote.

``make_eval(folder, ...)`` writes what ``geopeg eval`` writes (episodes.jsonl, summary.json,
eval_config.json, videos/*.mp4 through geopeg's own video writer) for a list of episodes
chosen to cover every failure mode, plus a run folder beside it (config.json,
env_args.json).
"""

from __future__ import annotations

import json
import math
from html.parser import HTMLParser
from pathlib import Path

import numpy as np

from geopeg.evaluate.results import EpisodeResult, append_jsonl, summarize
from geopeg.evaluate.video import write_video

# (shape, order, success, trans_err m, rot_err rad, depth m): one episode per failure mode
# and some successes, spread over two seed runs by position (even -> seed 0, odd -> 100).
EPISODES = [
    ("circle", 4, True, 0.002, math.radians(1.0), 0.019),
    ("key", 1, False, 0.09, math.radians(12.0), 0.0),  # wrong turn
    ("plus", 4, False, 0.021, math.radians(2.0), 0.008),  # lateral miss (18 mm off axis)
    ("minus", 2, False, 0.0121, math.radians(1.0), 0.008),  # jam: stalled in the pocket
    ("key", 1, False, 0.08, math.radians(2.0), 0.0),  # timeout: never reached the hole
    ("circle", 4, True, 0.003, math.radians(0.5), 0.018),
    ("plus", 4, True, 0.004, math.radians(2.5), 0.0175),
]


def make_eval(
    folder: Path,
    model: str = "resnet18-slim",
    variation: str = "XT",
    num_demos: int = 100,
    videos: int = 3,
    episodes: list[tuple] | None = None,
    policy: str = "bc-mlp",
) -> Path:
    """Write an eval folder (and ``<folder>/../run``); returns its summary.json path."""
    folder.mkdir(parents=True, exist_ok=True)
    run = folder.parent / "run"
    results = []
    for k, (shape, order, ok, trans, rot, depth) in enumerate(episodes or EPISODES):
        seed_run, index = (0, k // 2) if k % 2 == 0 else (100, k // 2)
        r = EpisodeResult(
            seed_run=seed_run, index=index, episode_seed=10_000_000 + 1000 * seed_run + index,
            shape=shape, symmetry_order=order, peg_arm="left",
            grasp={"left": {"xt": 0.0, "zt": 0.0, "yr": 0.0, "zr": 0}, "right": {}},
            success=ok, trans_err=trans, rot_err=rot, steps=12 if ok else 60,
            insertion_depth=depth,
        )  # fmt: skip
        if k < videos:
            frames = [{"top": np.full((32, 32, 3), 40 * t, np.uint8)} for t in range(6)]
            name = f"seed{seed_run}_ep{index:03d}_{'success' if ok else 'failure'}.mp4"
            r.video = str(write_video(frames, folder / "videos" / name, r))
        append_jsonl(folder / "episodes.jsonl", r)
        results.append(r)
    label = {"model": model, "encoder": model, "policy": policy, "variation": variation,
             "num_demos": num_demos, "run": str(run), "checkpoint": "best"}  # fmt: skip
    summary = summarize(results, label=label)
    (folder / "summary.json").write_text(json.dumps(summary, indent=2))
    env = {"variation": variation, "physics": "contact", "max_steps": 60, "image_size": 32}
    cfg = {"config": {"seeds": [0, 100], "episodes": 4, "max_steps": 60, "checkpoint": "best"},
           "provenance": {"geopeg_version": "0.1.0", "git_commit": "abc1234", "host": "box",
                          "python": "3.11.7", "created_utc": "2026-12-16T00:00:00+00:00"},
           "env_config": env, "label": label}  # fmt: skip
    (folder / "eval_config.json").write_text(json.dumps(cfg))
    run.mkdir(parents=True, exist_ok=True)
    train = {"data": "data/xt_100.hdf5", "preset": "cpu", "steps": 5000, "batch_size": 32,
             "model": {"policy": "bc-mlp", "encoder": model}}  # fmt: skip
    (run / "config.json").write_text(json.dumps({"config": train}))
    env_args = {"env_name": "geopeg/PegInHole-v1", "env_version": 1, "env_kwargs": env}
    (run / "env_args.json").write_text(json.dumps(env_args))
    return folder / "summary.json"


class Node:
    def __init__(self, tag: str, attrs: dict[str, str], parent: Node | None) -> None:
        self.tag, self.attrs, self.parent = tag, attrs, parent
        self.children: list[Node] = []
        self.items: list[Node | str] = []  # children and text in document order

    def text(self) -> str:
        """All text under this node in document order, whitespace collapsed."""
        parts = [i if isinstance(i, str) else i.text() for i in self.items]
        return " ".join(" ".join(parts).split())

    def find_all(self, tag: str) -> list[Node]:
        out = [c for c in self.children if c.tag == tag]
        for c in self.children:
            out += c.find_all(tag)
        return out

    def by_id(self, ident: str) -> Node:
        for n in self._walk():
            if n.attrs.get("id") == ident:
                return n
        raise AssertionError(f"no element with id {ident!r}")

    def _walk(self):
        for c in self.children:
            yield c
            yield from c._walk()


VOID = {"meta", "img", "br", "hr", "link", "input", "source", "track", "col", "wbr"}


class _Builder(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.root = Node("#root", {}, None)
        self.cur = self.root

    def handle_starttag(self, tag, attrs):
        node = Node(tag, {k: v or "" for k, v in attrs}, self.cur)
        self.cur.children.append(node)
        self.cur.items.append(node)
        if tag not in VOID:
            self.cur = node

    def handle_endtag(self, tag):
        n = self.cur
        while n is not None and n.tag != tag:
            n = n.parent
        if n is None:
            raise AssertionError(f"</{tag}> closes nothing")
        self.cur = n.parent or self.root

    def handle_data(self, data):
        self.cur.items.append(data)


def parse_html(text: str) -> Node:
    b = _Builder()
    b.feed(text)
    b.close()
    assert b.cur is b.root, f"unclosed <{b.cur.tag}>"
    return b.root


def table_rows(table: Node) -> dict[str, list[str]]:
    """Body rows of a table: row header text -> the other cells' text."""
    out = {}
    for tr in table.find_all("tbody")[0].find_all("tr"):
        head = tr.find_all("th")[0].text()
        out[head] = [td.text() for td in tr.find_all("td")]
    return out
