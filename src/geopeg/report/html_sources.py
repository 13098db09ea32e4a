"""What an HTML report page is built from: one evaluation folder and the files around it.

An *eval source* is a ``summary.json`` with, when present, its ``episodes.jsonl`` and
``eval_config.json`` beside it, and the training run's ``config.json`` / ``env_args.json``
(found through the summary's label, else as ``../run`` next to the eval folder: the
quickstart and grid layouts). Missing files leave their part of the page empty; they never
stop the report.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from geopeg.evaluate.results import EpisodeResult, read_jsonl
from geopeg.policies import policy_display
from geopeg.provenance import cpu_model
from geopeg.report.entries import (
    display_model,
    find_summaries,
    load_summary,
    summary_row,
)
from geopeg.report.failures import eval_physics


@dataclasses.dataclass
class EvalSource:
    """One evaluation and the files it came from."""

    summary_path: Path
    summary: dict[str, Any]
    episodes: list[EpisodeResult]
    eval_config: dict[str, Any]
    run_config: dict[str, Any]
    env_args: dict[str, Any]
    run_dir: Path | None = None
    """The training run's folder where it was found (metrics.jsonl lives there)."""

    @property
    def folder(self) -> Path:
        return self.summary_path.parent

    @property
    def label(self) -> dict[str, Any]:
        return self.summary.get("label", {})

    @property
    def model(self) -> str:
        return display_model(str(self.label.get("model") or "model"))

    @property
    def row(self) -> str:
        """The row label the report's tables give this evaluation (model, policy unless BC-MLP)."""
        return summary_row(self.summary)

    @property
    def physics(self) -> str:
        return eval_physics(self.eval_config, self.env_args.get("env_kwargs"))

    @property
    def max_steps(self) -> int | None:
        return self.eval_config.get("config", {}).get("max_steps")

    def title(self) -> str:
        lab = self.label
        demos = lab.get("num_demos")
        pol = lab.get("policy")
        policy = f", {policy_display(pol)}" if pol else ""
        return f"{self.model}{policy} on {lab.get('variation')}" + (
            f" ({demos} demos)" if demos is not None else ""
        )

    def video_file(self, result: EpisodeResult) -> Path | None:
        """The episode's video: the recorded path, else the same name under ``videos/``
        beside the summary (an eval folder that was moved or copied)."""
        if not result.video:
            return None
        recorded = Path(result.video)
        for p in (recorded, self.folder / "videos" / recorded.name):
            if p.is_file():
                return p
        return None


def _json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, json.JSONDecodeError):
        return {}


def _run_folder(summary_path: Path, label: dict[str, Any]) -> Path | None:
    candidates = [Path(str(label["run"]))] if label.get("run") else []
    candidates.append(summary_path.parent.parent / "run")
    for c in candidates:
        if (c / "config.json").is_file() or (c / "env_args.json").is_file():
            return c
    return None


def load_source(summary_path: Path) -> EvalSource:
    summary = load_summary(summary_path)
    folder = summary_path.parent
    run = _run_folder(summary_path, summary.get("label", {}))
    return EvalSource(
        summary_path=summary_path,
        summary=summary,
        episodes=read_jsonl(folder / "episodes.jsonl"),
        eval_config=_json(folder / "eval_config.json"),
        run_config=_json(run / "config.json") if run else {},
        env_args=_json(run / "env_args.json") if run else {},
        run_dir=run,
    )


def load_sources(results: Sequence[str | Path]) -> list[EvalSource]:
    """Eval sources of every summary.json under ``results`` (CSV files are skipped: they
    carry numbers only, no episodes)."""
    paths = [Path(p) for p in results if Path(p).suffix != ".csv"]
    return [load_source(p) for p in find_summaries(paths)]


def curve_sources(results: Sequence[str | Path]) -> list[EvalSource]:
    """The learning-curve points of a grid whose ``cells/`` (or root) is among ``results``:
    the evaluations under its ``curves/<cell>/step_<N>/``."""
    found: dict[Path, None] = {}
    for p in map(Path, results):
        for c in (p / "curves", p.parent / "curves"):
            if c.is_dir() and p.resolve() != c.resolve():
                found.setdefault(c.resolve())
    return [load_source(s) for c in found for s in find_summaries([c])]


def find_grid_config(results: Sequence[str | Path]) -> dict[str, Any]:
    """The grid.json of a benchmark whose cells/ (or root) folder is among ``results``."""
    for p in map(Path, results):
        for c in (p / "grid.json", p.parent / "grid.json"):
            if c.is_file():
                return _json(c)
    return {}


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "eval"


def page_names(sources: Sequence[EvalSource]) -> list[str]:
    """A distinct file name per source (model-policy-variation-demos, numbered on a clash)."""
    names: list[str] = []
    for s in sources:
        lab = s.label
        base = slug("-".join(str(lab.get(k)) for k in ("model", "policy", "variation", "num_demos")
                             if lab.get(k) is not None))  # fmt: skip
        name, k = base, 2
        while name in names:
            name, k = f"{base}-{k}", k + 1
        names.append(name)
    return [f"{n}.html" for n in names]


def machine() -> str:
    return f"{cpu_model()}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}"
