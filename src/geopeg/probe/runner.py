"""``run_probe``: labelled resets -> each probe -> ``summary.json`` and the table.

Writes, under ``--out``: ``config.json`` (the flags, what they resolved to, provenance and
the machine), ``probes/<probe>.json`` (each probe's rows, written when it finishes: a re-run
keeps them and runs only the rest), ``summary.json`` (every row, the chance levels, the
counts), ``probe.md`` and ``probe.csv``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from geopeg.errors import GeopegError
from geopeg.paths import check_output_dir
from geopeg.policies import ENCODERS, PolicyModule
from geopeg.probe import SUMMARY_KIND, metrics, tables
from geopeg.probe.config import ProbeConfig, Resolved, resolve, resolved_dict
from geopeg.probe.features import encoder_stack, extract, image_dim, run_policy
from geopeg.probe.heads import Heads, Tasks, fit_predict, predict_features, train_end_to_end
from geopeg.probe.labels import LabelledSet, hold_out_scenes, load_split
from geopeg.provenance import provenance, save_config
from geopeg.train.precision import choose_amp, choose_device, machine_info

# Flags that do not change the numbers: they may differ when a probe folder is re-run.
RESUME_FREE = frozenset({"out", "probes", "threads", "progress", "cache", "device", "amp"})
# Flags only the trainable probe reads: a folder's other probes are kept when they change.
TRAINABLE_ONLY = ("steps", "batch_size", "lr", "shift_pad")


@dataclasses.dataclass
class Job:
    """Everything one probe needs."""

    cfg: ProbeConfig
    resolved: Resolved
    train: LabelledSet
    test: LabelledSet
    tasks: Tasks
    device: torch.device
    precision: str
    log: Callable[[str], None]


def _row(job: Job, probe: str, encoder: str, head: str | None, **extra: Any) -> dict[str, Any]:
    # Each row says when and from which commit it was computed: a re-run keeps the row but
    # rewrites config.json, whose provenance is then the re-run's.
    when = {k: v for k, v in provenance().items() if k in ("git_commit", "created_utc")}
    return {"probe": probe, "encoder": encoder, "head": head, "status": "ok",
            "computed": when, **extra}  # fmt: skip


def _describe(job: Job, probe: str) -> str:
    s = job.resolved.stack
    name = f"{s.encoder}" + (f" w{s.encoder_width}" if s.encoder == "resnet18-slim" else "")
    if probe == "run":
        lab = job.resolved.run_label
        return f"{lab.get('policy') or 'policy'} run's {name}, frozen"
    if probe == "trainable":
        return f"{name}, trained on the labels"
    return f"{name} ({'pretrained' if ENCODERS[s.encoder][1] else 'random init'}), frozen"


def _head_rows(job: Job, model: PolicyModule, probe: str, t0: float) -> list[dict[str, Any]]:
    """Features of both splits, then each head fitted on the training ones and scored."""
    cfg = job.cfg
    x_train = extract(model, job.train, job.precision, job.device)
    x_test = extract(model, job.test, job.precision, job.device)
    feat_s = time.perf_counter() - t0
    job.log(f"probe: {probe}: features ({x_train.shape[1]} per reset) in {feat_s:.0f} s")
    rows = []
    for kind in cfg.heads:
        t1 = time.perf_counter()
        pred = fit_predict(x_train, job.train.labels, x_test, job.tasks, kind, cfg.hidden,
                           cfg.head_steps, cfg.seed)  # fmt: skip
        scores = metrics.score(pred, job.test)
        rows.append(_row(job, probe, _describe(job, probe), kind, scores=scores,
                         feature_dim=int(x_train.shape[1]), features_s=round(feat_s, 1),
                         seconds=round(feat_s + time.perf_counter() - t1, 1)))  # fmt: skip
    return rows


def _unavailable(job: Job, probe: str, err: GeopegError) -> list[dict[str, Any]] | None:
    """A pretrained encoder without weights (none given, none found) is a row saying so."""
    if not ENCODERS[job.resolved.stack.encoder][1] or job.cfg.encoder_weights is not None:
        return None
    job.log(f"probe: {probe}: {job.resolved.stack.encoder}: weights not available ({err})")
    return [{**_row(job, probe, _describe(job, probe), None), "status": "weights not available",
             "reason": str(err)}]  # fmt: skip


def _frozen(job: Job) -> list[dict[str, Any]]:
    t0 = time.perf_counter()
    try:
        stack = encoder_stack(job.resolved.stack, job.cfg.seed, trainable=False)
    except GeopegError as err:
        rows = _unavailable(job, "frozen", err)
        if rows is None:
            raise
        return rows
    return _head_rows(job, stack.to(job.device), "frozen", t0)


def _run(job: Job) -> list[dict[str, Any]]:
    t0 = time.perf_counter()
    policy = run_policy(Path(job.resolved.run_label["checkpoint"])).to(job.device)
    return _head_rows(job, policy, "run", t0)


def _trainable(job: Job) -> list[dict[str, Any]]:
    cfg, t0 = job.cfg, time.perf_counter()
    try:
        stack = encoder_stack(job.resolved.stack, cfg.seed, trainable=True)
    except GeopegError as err:
        rows = _unavailable(job, "trainable", err)
        if rows is None:
            raise
        return rows
    stack = stack.to(job.device, memory_format=torch.channels_last)  # what CPU convs prefer
    heads = Heads(image_dim(stack), job.tasks.out_dims(), cfg.hidden).to(job.device)

    def log(step: int, loss: float) -> None:
        if step % 250 == 0 or step == cfg.steps:
            job.log(f"probe: trainable: step {step}/{cfg.steps}, loss {loss:.3f}, "
                    f"{time.perf_counter() - t0:.0f} s")  # fmt: skip

    history = train_end_to_end(stack, heads, job.train, job.tasks, cfg.steps, cfg.batch_size,
                               cfg.lr, job.precision, cfg.seed, log)  # fmt: skip
    train_s = time.perf_counter() - t0
    x_test = extract(stack, job.test, job.precision, job.device)
    scores = metrics.score(predict_features(heads, x_test, job.tasks), job.test)
    own = _row(job, "trainable", _describe(job, "trainable"), "its own mlp (end to end)",
               scores=scores, steps=cfg.steps, batch_size=cfg.batch_size,
               train_s=round(train_s, 1), seconds=round(time.perf_counter() - t0, 1),
               loss=history)  # fmt: skip
    # The trained encoder under the frozen probes' heads too, comparable with the other rows.
    return [own, *_head_rows(job, stack, "trainable", time.perf_counter())]


PROBE_RUNNERS: dict[str, Callable[[Job], list[dict[str, Any]]]] = {
    "frozen": _frozen,
    "run": _run,
    "trainable": _trainable,
}


def resume_key(cfg: ProbeConfig, r: Resolved) -> dict[str, Any]:
    """The settings a probe folder's numbers depend on."""
    flags = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)
             if f.name not in RESUME_FREE}  # fmt: skip
    return json.loads(json.dumps({"flags": flags, **r.key()}, default=str))


def _split_key(key: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(what every probe depends on, what the trainable probe alone depends on)``."""
    common = {**key, "flags": {k: v for k, v in key.get("flags", {}).items()
                               if k not in TRAINABLE_ONLY}}  # fmt: skip
    common["stack"] = {k: v for k, v in key.get("stack", {}).items() if k != "shift_pad"}
    own = {k: key.get("flags", {}).get(k) for k in TRAINABLE_ONLY if k != "shift_pad"}
    return common, {**own, "shift_pad": key.get("stack", {}).get("shift_pad")}


def _differ(out: Path, old: dict[str, Any], new: dict[str, Any], what: str) -> None:
    if old == new:
        return
    was, now = old.get("flags", old), new.get("flags", new)
    diff = sorted(k for k in {*was, *now} if was.get(k) != now.get(k))
    diff += [k for k in ("env", "stack", "run") if k in new and old.get(k) != new.get(k)]
    raise GeopegError(f"{out} holds {what} with different {', '.join(diff) or 'settings'}; "
                      "pass another --out or delete that folder")  # fmt: skip


def _saved_key(out: Path) -> dict[str, Any] | None:
    try:
        return json.loads((out / "config.json").read_text()).get("resume_key")
    except (OSError, json.JSONDecodeError):
        return None


def _kept(out: Path, probe: str, trainable_key: dict, saved: dict | None) -> list | None:
    """The rows of ``probe`` an earlier run wrote, if any; a trainable probe's only if it
    trained with the same steps, batch, learning rate and shift."""
    path = out / "probes" / f"{probe}.json"
    if not path.is_file():
        return None
    rows = json.loads(path.read_text())
    if probe == "trainable" and rows:
        # Rows written before they carried their key: config.json's key of that run.
        was = rows[0].get("trainable_key") or (_split_key(saved)[1] if saved else None)
        if was is not None:
            _differ(out, was, trainable_key, "a trainable probe")
    return rows


def run_probe(cfg: ProbeConfig, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run ``cfg``'s probes, write the probe folder; returns the summary."""
    log = log or ((lambda line: print(line, flush=True)) if cfg.progress else (lambda _: None))
    if cfg.out is None:
        raise GeopegError("give --out DIR (the probe folder to write)")
    out = check_output_dir(cfg.out, "--out")
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    r = resolve(cfg)
    device = choose_device(cfg.device)
    precision, why = choose_amp(cfg.amp, device)
    key = resume_key(cfg, r)
    saved = _saved_key(out)
    if saved is not None:
        _differ(out, _split_key(saved)[0], _split_key(key)[0], "a probe")
    trainable_key = _split_key(key)[1]
    save_config(cfg, out / "config.json", resolved=resolved_dict(r), resume_key=key,
                runtime={"device": str(device), "amp": precision, "amp_reason": why,
                         "machine": machine_info()})  # fmt: skip
    t0 = time.perf_counter()
    train = load_split(r.env, "train", cfg.num_train, cfg.cache, log)
    test = load_split(r.env, "test", cfg.num_test, cfg.cache, log)
    if cfg.split == "scenes":
        train, test = hold_out_scenes(train, test, seed=cfg.seed)
        log(f"probe: scenes held out: {len(train)} training and {len(test)} held-out resets")
    job = Job(cfg, r, train, test, Tasks.from_labels(train.labels), device, precision, log)
    rows = []
    for probe in r.probes:
        path = out / "probes" / f"{probe}.json"
        kept = _kept(out, probe, trainable_key, saved)
        if kept is not None:
            log(f"probe: {probe}: kept from {path}")
            rows += kept
            continue
        t1 = time.perf_counter()
        got = PROBE_RUNNERS[probe](job)
        for row in got:  # the whole probe's wall time, drawing excluded (its rows share it)
            row["probe_s"] = round(time.perf_counter() - t1, 1)
            if probe == "trainable":
                row["trainable_key"] = trainable_key
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(got, indent=2) + "\n")
        rows += got
    summary = make_summary(job, rows, time.perf_counter() - t0)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "probe.md").write_text(tables.to_markdown(summary))
    (out / "probe.csv").write_text(tables.to_csv(summary))
    return summary


def make_summary(job: Job, rows: list[dict[str, Any]], seconds: float) -> dict[str, Any]:
    """summary.json: what was probed, on which resets, every row and the chance levels."""
    env = job.resolved.env
    return {
        "kind": SUMMARY_KIND,
        "settings": {
            "variation": env.variation,
            "views": list(env.views),
            "image_size": env.image_size,
            "split": job.cfg.split,
            "num_train": len(job.train),
            "num_test": len(job.test),
            "encoder": job.resolved.stack.to_dict(),
            "run": job.resolved.run_label or None,
            "amp": job.precision,
        },  # fmt: skip
        "tasks": {"classes": job.tasks.classes, "factors": job.tasks.factors},
        "counts": metrics.counts(job.train, job.test),
        "chance": metrics.chance(job.train, job.test),
        "rows": rows,
        "seconds": round(seconds, 1),
        "train_class_balance": {
            k: np.bincount(job.train.labels[k]).tolist() for k in job.tasks.classes
        },  # fmt: skip
    }
