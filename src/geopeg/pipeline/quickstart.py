"""``geopeg quickstart``: the main job end to end on a small embedded default.

collect expert demos -> train a policy with the CPU preset -> evaluate it -> report.

The job is one benchmark cell: the grid's stage functions (``geopeg.pipeline.cells``:
``run_collect``, then ``run_cell`` to train and evaluate) do the work, so it resumes as a
cell does. Re-running the command after an interruption continues the collection, the
training run and the evaluation where they stopped (each stage's own resume check), and a
stage whose marker is written (``<data>.DONE.json``, ``TRAINED``, ``DONE.json``) is not
redone. ``quickstart.json`` keeps the job's settings: a folder made with others is refused
(``geopeg.resume``), as a grid folder is.

    <out>/quickstart.json        the job's settings + provenance
    <out>/<variation>_<N>.hdf5   the demos (and .collect.json, .DONE.json beside it)
    <out>/run/                   the geopeg.train run folder
    <out>/eval/                  the evaluation (episodes.jsonl, summary.json, videos/)
    <out>/report/                geopeg.report over eval/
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


# Settings that change nothing the job computes: they may differ when it is run again.
RESUME_FREE = frozenset({"out", "workers", "videos", "progress"})


def _check_same_job(cfg: QuickstartConfig, saved: Path) -> None:
    """Resuming is only sound for the same job: refuse a folder made with other settings."""
    if not saved.is_file():
        return
    from geopeg.provenance import config_to_dict
    from geopeg.resume import refuse_differences

    try:
        old = json.loads(saved.read_text())["config"]
    except (json.JSONDecodeError, KeyError) as err:
        raise GeopegError(
            f"{saved} is unreadable ({err}); delete it or choose another --out"
        ) from None
    refuse_differences(
        f"{saved.parent} holds a quickstart with other settings",
        old,
        json.loads(json.dumps(config_to_dict(cfg))),
        free=RESUME_FREE,
        fix="choose another --out (or delete that folder to start over)",
    )


class _Stages:
    """The numbered stage lines and their times; the cell's log starts the evaluation's."""

    def __init__(self) -> None:
        self.t0: float | None = None

    def start(self, n: int, title: str) -> None:
        self.end()
        print(f"\n[{n}/4] {title}", file=sys.stderr, flush=True)
        self.t0 = time.perf_counter()

    def end(self) -> None:
        if self.t0 is not None:
            print(
                f"      done in {time.perf_counter() - self.t0:.0f} s", file=sys.stderr, flush=True
            )
        self.t0 = None


def _collect_config(cfg: QuickstartConfig, data: Path):
    from geopeg.data import CollectConfig

    return CollectConfig(variation=cfg.variation, num_demos=cfg.num_demos, out=data,
                         image_size=cfg.image_size, physics=cfg.physics, workers=cfg.workers,
                         seed=cfg.seed, progress=cfg.progress)  # fmt: skip


def _train_config(cfg: QuickstartConfig, data: Path, run: Path):
    from geopeg.train import cpu_preset

    tcfg = cpu_preset()
    model = dataclasses.replace(tcfg.model, image_size=cfg.image_size)
    steps = cfg.steps if cfg.steps is not None else tcfg.steps
    return dataclasses.replace(tcfg, data=data, out=run, seed=cfg.seed, steps=steps,
                               progress=cfg.progress, model=model)  # fmt: skip


def _eval_config(cfg: QuickstartConfig, run: Path, out: Path):
    from geopeg.evaluate import EvalConfig

    return EvalConfig(run=run, variation=cfg.variation, episodes=cfg.episodes,
                      seeds=tuple(cfg.seeds), workers=cfg.workers, videos=cfg.videos, out=out,
                      model_name="quickstart (cpu preset)", num_demos=cfg.num_demos)  # fmt: skip


def run_quickstart(cfg: QuickstartConfig) -> dict:
    """Run (or resume) the quickstart job; returns the evaluation summary."""
    from geopeg.evaluate import format_summary
    from geopeg.pipeline.cells import run_cell, run_collect
    from geopeg.provenance import save_config
    from geopeg.report import results_report

    out = Path(cfg.out)
    _check_same_job(cfg, out / "quickstart.json")
    out.mkdir(parents=True, exist_ok=True)
    save_config(cfg, out / "quickstart.json")
    t_all, stages = time.perf_counter(), _Stages()

    stages.start(1, f"collect {cfg.num_demos} expert demos ({cfg.variation}, {cfg.physics})")
    data = out / f"{cfg.variation.lower()}_{cfg.num_demos}.hdf5"
    marker = data.with_name(data.stem + ".DONE.json")
    run_collect(_collect_config(cfg, data), marker)
    done = json.loads(marker.read_text())
    print(f"      {json.dumps({k: done[k] for k in ('new_demos', 'failures')})}", file=sys.stderr)

    def log(msg: str) -> None:
        if msg.startswith("eval"):
            stages.start(3, f"evaluate on {cfg.episodes} x {len(cfg.seeds)} episodes")
        else:
            print(f"      {msg}", file=sys.stderr, flush=True)

    stages.start(2, "train a policy (cpu preset)")
    run_dir, eval_out = out / "run", out / "eval"
    tcfg = _train_config(cfg, data, run_dir)
    cell = run_cell(
        out, tcfg, _eval_config(cfg, run_dir, eval_out),
        {"policy": tcfg.model.policy, "encoder": tcfg.model.encoder,
         "variation": cfg.variation, "num_demos": cfg.num_demos},
        log=log,
    )  # fmt: skip
    result = json.loads(Path(cell["summary"]).read_text())

    stages.start(4, "report")
    report = results_report([eval_out], out / "report", html=True)
    stages.end()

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
