"""``geopeg quickstart``: the main job end to end on a small embedded default.

collect expert demos -> train a policy with the CPU preset -> evaluate it -> report.

Every stage is resumable: re-running the command after an interruption continues the
collection, the training run and the evaluation where they stopped (each stage's own
``--resume`` machinery), so nothing finished is ever redone or lost.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal

from geopeg.envs.config import VARIATIONS
from geopeg.errors import GeopegError
from geopeg.validate import COUNT, IMAGE_SIZE, SEED, Limit, Limits, check_fields


@dataclass
class QuickstartConfig:
    """Collect -> train -> evaluate -> report, sized for a 2-core CPU machine."""

    out: Path = Path("quickstart")
    """Folder for the dataset, the run, the evaluation and the report."""
    variation: str = "XT"
    """Task variation to collect, train and evaluate on."""
    num_demos: int = 200
    """Expert demonstrations to collect."""
    image_size: int = 84
    """Square camera image size in pixels."""
    physics: str = "contact"
    """Physics mode: contact (peg and hole collide) or kinematic (the paper's protocol)."""
    steps: int | None = None
    """Training steps (default: the cpu preset's)."""
    episodes: int = 40
    """Evaluation episodes per seed run."""
    seeds: tuple[int, ...] = (0, 100, 200)
    """Evaluation seed runs (the paper's protocol: 0 100 200, mean +- std over them)."""
    workers: int = 2
    """Parallel workers for collection and evaluation (Ray when > 1)."""
    videos: int | Literal["all", "failures", "none"] = "failures"
    """Rollout videos (geopeg eval --videos): failures = every failed episode (up to 24) and
    two successes, replayed with rendering on after the evaluation; all, none, or K."""
    seed: int = 0
    """Collection and training seed."""
    progress: bool = True
    """Show progress bars."""

    LIMITS: ClassVar[Limits] = {
        "num_demos": Limit(integer=True, ge=2), "image_size": IMAGE_SIZE, "steps": COUNT.or_none(),
        "episodes": COUNT, "seeds": SEED, "workers": COUNT, "seed": SEED,
        "videos": Limit(integer=True, ge=0, also=("all", "failures", "none")),
    }  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self)  # before the job's folder is made
        if self.variation not in VARIATIONS:  # custom too: the quickstart sets no ranges
            raise GeopegError(
                f"unknown variation {self.variation!r} for the quickstart; valid: "
                f"{', '.join(VARIATIONS)} (custom ranges: geopeg collect --variation custom)"
            )


# Settings that change what the job computes; the others (progress, workers, videos) do not.
_JOB_KEYS = ("variation", "num_demos", "image_size", "physics", "steps", "episodes", "seeds",
             "seed")  # fmt: skip


def _check_same_job(cfg: QuickstartConfig, saved: Path) -> None:
    """Resuming is only sound for the same job: refuse a folder made with other settings."""
    if not saved.is_file():
        return
    from geopeg.provenance import config_to_dict

    try:
        old = json.loads(saved.read_text())["config"]
    except (json.JSONDecodeError, KeyError) as err:
        raise GeopegError(
            f"{saved} is unreadable ({err}); delete it or choose another --out"
        ) from None
    new = config_to_dict(cfg)
    diff = [f"{k} {old.get(k)!r} -> {new[k]!r}" for k in _JOB_KEYS if old.get(k) != new[k]]
    if diff:
        raise GeopegError(
            f"{saved.parent} holds a quickstart with other settings ({'; '.join(diff)}); "
            "choose another --out, or delete that folder to start over"
        )


def _stage(n: int, title: str) -> float:
    print(f"\n[{n}/4] {title}", file=sys.stderr, flush=True)
    return time.perf_counter()


def _done(t0: float) -> None:
    print(f"      done in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)


def run_quickstart(cfg: QuickstartConfig) -> dict:
    """Run (or resume) the quickstart job; returns the evaluation summary."""
    from geopeg.data import CollectConfig, collect_dataset
    from geopeg.evaluate import EvalConfig, format_summary, run_eval
    from geopeg.provenance import save_config
    from geopeg.report import results_report
    from geopeg.train import cpu_preset, train

    out = Path(cfg.out)
    _check_same_job(cfg, out / "quickstart.json")
    out.mkdir(parents=True, exist_ok=True)
    save_config(cfg, out / "quickstart.json")
    t_all = time.perf_counter()

    t0 = _stage(1, f"collect {cfg.num_demos} expert demos ({cfg.variation}, {cfg.physics})")
    data = out / f"{cfg.variation.lower()}_{cfg.num_demos}.hdf5"
    summary = collect_dataset(
        CollectConfig(
            variation=cfg.variation,
            num_demos=cfg.num_demos,
            out=data,
            image_size=cfg.image_size,
            physics=cfg.physics,
            workers=cfg.workers,
            seed=cfg.seed,
            resume=data.exists() or (data.parent / f"{data.stem}.shards").exists(),
            progress=cfg.progress,
        )
    )
    print(
        f"      {json.dumps({k: summary[k] for k in ('new_demos', 'failures')})}", file=sys.stderr
    )
    _done(t0)

    t0 = _stage(2, "train a policy (cpu preset)")
    run_dir = out / "run"
    tcfg = cpu_preset()
    tcfg = dataclasses.replace(
        tcfg,
        data=data,
        out=run_dir,
        seed=cfg.seed,
        steps=cfg.steps if cfg.steps is not None else tcfg.steps,
        resume=(run_dir / "checkpoints" / "last").is_dir(),
        progress=cfg.progress,
    )
    tcfg.model = dataclasses.replace(tcfg.model, image_size=cfg.image_size)
    train(tcfg)
    _done(t0)

    t0 = _stage(3, f"evaluate on {cfg.episodes} x {len(cfg.seeds)} episodes")
    eval_out = out / "eval"
    result = run_eval(
        EvalConfig(
            run=run_dir,
            variation=cfg.variation,
            episodes=cfg.episodes,
            seeds=tuple(cfg.seeds),
            workers=cfg.workers,
            videos=cfg.videos,
            out=eval_out,
            model_name="quickstart (cpu preset)",
            num_demos=cfg.num_demos,
        )
    )
    _done(t0)

    t0 = _stage(4, "report")
    report = results_report([eval_out], out / "report", html=True)
    _done(t0)

    print("\n" + format_summary(result))
    # The paper's objects x variations table (mean +- std over the seed runs), as written.
    for table in sorted((out / "report").glob("objects_*.md")):
        print("\n" + table.read_text().strip())
    print(f"\nreport: {report}")
    print(f"html:   {report.parent / 'report.html'}")
    print(f"videos: {eval_out / 'videos'}")
    print(f"total:  {time.perf_counter() - t_all:.0f} s")
    return result


def main(argv: list[str]) -> int:
    import tyro

    run_quickstart(tyro.cli(QuickstartConfig, args=argv))
    return 0
