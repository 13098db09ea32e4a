"""Success numbers as flat *entries* (model, variation, demos, mean, std), from any source.

Sources: the paper's CSVs (``src/geopeg/assets/paper_results/``, wide: one row per model,
headers like ``"XT (100)"`` = variation (number of demonstrations)), the same wide format
written by ``geopeg report`` (optionally with ``"XT (100) std"`` columns), and
``summary.json`` files from ``geopeg eval`` (found recursively under a directory).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
from collections.abc import Iterable, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from geopeg.envs.config import PAPER_VARIATIONS
from geopeg.errors import GeopegError
from geopeg.paths import read_error
from geopeg.policies import ENCODERS, POLICIES, encoder_display, is_paper_policy, policy_display

VARIATION_ORDER = PAPER_VARIATIONS
# Typos in the paper's own headers, mapped to the variation they mean.
VARIATION_ALIASES = {"YZTYZR": "XZTYZR", "YZR": "YRZR"}

# The paper's row order (Tables I/II) and display names.
PAPER_MODELS = (
    "Non-pretrained ResNet-18",
    "Non-pretrained ResNet-50",
    "ImageNet ResNet-50",
    "R3M ResNet-50",
    "CLIP ResNet-50",
    "ImageNet ViT-B/16",
    "CLIP ViT-B/16",
    "MAE ViT-B/16",
)

_HEADER = re.compile(r"^\s*(?P<var>[A-Za-z0-9]+?)\s*\((?P<n>\d+)\)\s*(?P<std>std)?\s*$")


@dataclasses.dataclass(frozen=True)
class Entry:
    """One success number: a table cell before it is placed in a table."""

    model: str
    """Row label: model display name (or object set / shape)."""
    variation: str
    """Column label: task variation (or any other header, e.g. training steps)."""
    num_demos: int | None
    mean: float
    std: float | None = None
    source: str = "ours"
    """"ours" or "paper"."""
    policy: str | None = None
    """Policy that produced the number (geopeg.policies name; the paper's are all bc-mlp)."""
    paper_row: str | None = None
    """The paper's row this number is compared with: its encoder's (geopeg.policies.ENCODERS
    ``paper_row``), the paper's own row for the paper's numbers; None: no such row."""


def paper_csv_names() -> list[str]:
    root = resources.files("geopeg") / "assets" / "paper_results"
    return sorted(p.name.removesuffix(".csv") for p in root.iterdir() if p.name.endswith(".csv"))


def paper_csv_path(name: str) -> Path:
    """Path of a bundled paper CSV by name (``top_view``, ``wrist_view``, ...)."""
    names = paper_csv_names()
    if name.removesuffix(".csv") not in names:
        raise GeopegError(f"no paper table {name!r}; valid names: {', '.join(names)}")
    root = resources.files("geopeg") / "assets" / "paper_results"
    return Path(str(root / f"{name.removesuffix('.csv')}.csv"))


def display_model(name: str) -> str:
    """An encoder key (``resnet18-slim``, ...) as its registry entry names it
    (geopeg.policies.ENCODERS); any other model name (``--model-name``) as is."""
    return encoder_display(name)


def display_row(model: str, policy: str | None) -> str:
    """Row label of a model under a policy: ``"ResNet-18 (slim), Diffusion Policy"``; the
    paper's policy (BC-MLP) keeps the plain model name, so its rows line up with the paper's."""
    if is_paper_policy(policy):
        return model
    return f"{model}, {policy_display(policy)}"


def summary_row(summary: dict[str, Any]) -> str:
    """Row label of an eval summary: its model's display name, with its policy unless BC-MLP."""
    label = summary["label"]
    return display_row(display_model(str(label.get("model") or "model")), label.get("policy"))


def encoder_paper_row(encoder: str | None) -> str | None:
    """The paper's row an encoder key is compared with (its ENCODERS entry's ``paper_row``)."""
    entry = ENCODERS.get(encoder or "")
    return entry.paper_row if entry else None


def _known_rows() -> dict[str, tuple[str | None, str | None]]:
    """Row label -> (paper row, policy) for every label the registries give an encoder under
    a policy: how a row of a results CSV (written by geopeg report) finds its keys again."""
    return {
        display_row(entry.display, policy): (entry.paper_row, policy)
        for entry in ENCODERS.values()
        for policy in POLICIES
    }


def parse_header(header: str) -> tuple[str, int | None, bool]:
    """``"XT (100)"`` -> ("XT", 100, False); ``"XT (100) std"`` -> (.., True); else (h, None, False)."""
    m = _HEADER.match(header)
    if not m:
        return header.strip(), None, False
    var = m["var"].upper()
    return VARIATION_ALIASES.get(var, var), int(m["n"]), bool(m["std"])


def format_header(variation: str, num_demos: int | None) -> str:
    return variation if num_demos is None else f"{variation} ({num_demos})"


def _float(text: str, where: str) -> float:
    try:
        return float(text) if text.strip() not in ("", "-", "–") else math.nan
    except ValueError as err:
        raise GeopegError(f"{where}: {text!r} is not a number; fix the CSV") from err


def load_wide_csv(path: str | Path, source: str = "paper") -> list[Entry]:
    """Entries of a paper-format CSV (first column = row label, then variation (demos))."""
    path = Path(path)
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        raise GeopegError(f"{path} has no data rows; expected a header and one row per model")
    header = rows[0]
    cols = [parse_header(h) for h in header[1:]]
    known = _known_rows()
    out: list[Entry] = []
    for r, row in enumerate(rows[1:], start=2):
        if not row or not row[0].strip():
            continue
        stds = {
            (v, n): _float(x, f"{path}:{r}")
            for (v, n, s), x in zip(cols, row[1:], strict=False)
            if s
        }
        for (var, n, is_std), text in zip(cols, row[1:], strict=False):
            if is_std:
                continue
            mean = _float(text, f"{path}:{r}")
            if math.isnan(mean):
                continue
            std = stds.get((var, n))
            model = row[0].strip()
            # The paper's rows are their own keys; ours find theirs by the registries' labels.
            paper, policy = (model, None) if source == "paper" else known.get(model, (None, None))
            out.append(Entry(model, var, n, mean, std, source, policy, paper))
    return out


def load_paper(name: str) -> list[Entry]:
    """The bundled paper table ``name`` (see ``paper_csv_names()``) as entries."""
    return load_wide_csv(paper_csv_path(name), source="paper")


def summary_kind(path: str | Path) -> str | None:
    """The ``kind`` a summary.json declares (a probe's: ``geopeg.probe.SUMMARY_KIND``); None
    for an evaluation's, which declares none (and for a file that cannot be read as JSON)."""
    try:
        d = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return d.get("kind") if isinstance(d, dict) else None


def find_summaries(paths: Iterable[str | Path], kind: str | None = None) -> list[Path]:
    """summary.json files of ``kind`` (default: evaluations'), given directly or found
    recursively under directories."""
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found += [s for s in sorted(p.rglob("summary.json")) if summary_kind(s) == kind]
        elif p.is_file() and p.suffix == ".json" and summary_kind(p) == kind:
            found.append(p)
        elif not p.exists():
            raise GeopegError(f"{p} does not exist; pass eval output folders or summary.json files")
    return found


def load_summary(path: str | Path) -> dict[str, Any]:
    try:
        d = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise read_error(path, err, "eval summary", "re-run geopeg eval on its folder") from None
    if not isinstance(d, dict) or "success" not in d or "label" not in d:
        raise GeopegError(f"{path} is not an eval summary (no 'success'/'label'); use geopeg eval")
    return d


def summary_entry(summary: dict[str, Any]) -> Entry:
    label = summary["label"]
    demos = label.get("num_demos")
    policy = label.get("policy")
    return Entry(
        model=summary_row(summary),
        variation=str(label.get("variation")),
        num_demos=None if demos is None else int(demos),
        mean=float(summary["success"]["mean"]),
        std=float(summary["success"]["std"]),
        source="ours",
        policy=None if policy is None else str(policy),
        paper_row=encoder_paper_row(label.get("encoder") or label.get("model")),
    )


def load_results(paths: Sequence[str | Path]) -> tuple[list[Entry], list[dict[str, Any]]]:
    """Entries from result CSVs and eval summaries, plus the summaries themselves."""
    entries: list[Entry] = []
    summaries: list[dict[str, Any]] = []
    for p in map(Path, paths):
        if p.suffix == ".csv":
            entries += load_wide_csv(p, source="ours")
    json_like = [p for p in map(Path, paths) if p.suffix != ".csv"]
    seen: dict[tuple[str, str, int | None], Path] = {}
    for s in find_summaries(json_like):
        summaries.append(load_summary(s))
        entries.append(summary_entry(summaries[-1]))
        key = (entries[-1].model, entries[-1].variation, entries[-1].num_demos)
        if key in seen:  # two numbers for one table cell: refuse rather than pick one
            raise GeopegError(
                f"{seen[key]} and {s} both hold {key[0]} / {key[1]} / {key[2]} demos; pass only "
                "one of them or tell them apart with geopeg eval --model-name"
            )
        seen[key] = s
    if not entries:
        raise GeopegError(f"no results found in {', '.join(map(str, paths))}; run geopeg eval")
    return entries, summaries


def model_order(models: Iterable[str]) -> list[str]:
    """Paper models first in the paper's order, others in first-seen order."""
    seen = list(dict.fromkeys(models))
    known = [m for m in PAPER_MODELS if m in seen]
    return known + [m for m in seen if m not in PAPER_MODELS]


def variation_order(variations: Iterable[str]) -> list[str]:
    seen = list(dict.fromkeys(variations))
    known = [v for v in VARIATION_ORDER if v in seen]
    return known + [v for v in seen if v not in VARIATION_ORDER]
