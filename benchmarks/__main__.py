"""``python -m benchmarks [--quick] [--only sim,collect,train,eval] [--json out.json]``.

Measures every stage on the machine it runs on and prints one table per section plus a JSON
file. Figures are medians over repeats with min and max; the ratios (each against a figure of
the same run) are what to compare across machines and loads.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import tyro

from benchmarks import collect, evaluate, sim, train
from benchmarks.common import Report, machine


@dataclasses.dataclass
class BenchConfig:
    """Time simulation, collection, training and evaluation against their floors."""

    only: str = "sim,collect,train,eval"
    """Comma-separated sections to run: sim, collect, train, eval; also probe and videos (the
    seconds failure videos add to 120 episodes: ~7 min of CPU), which run only when named."""
    quick: bool = False
    """Tiny sizes and one repeat: checks that every benchmark runs (figures are meaningless)."""
    no_ray: bool = False
    """Skip the Ray worker-scaling parts (collect and eval then run 1 worker in-process)."""
    json: Path = Path("results/benchmarks.json")
    """Where to write every figure, ratio and note, with the machine's load."""
    repeats: int = 3
    """Repeats of each collection / evaluation pair (the median is reported)."""
    threads: int = 0
    """torch intra-op threads of this process (training, latency); 0 = torch's default.
    Ray workers always use one thread each."""


def _sim(cfg: BenchConfig, ray_address: str | None) -> Report:
    return sim.run(sizes=(84,), episodes=1) if cfg.quick else sim.run(episodes=cfg.repeats)


def _collect(cfg: BenchConfig, ray_address: str | None) -> Report:
    use_ray = ray_address is not None
    if cfg.quick:
        return collect.run(sizes=(2, 4), repeats=1, use_ray=use_ray)
    return collect.run(repeats=cfg.repeats, use_ray=use_ray, floor_only_sizes=(224,))


def _train(cfg: BenchConfig, ray_address: str | None) -> Report:
    if cfg.quick:
        return train.run(sizes=(84,), batch=2, windows=1, per=1, num_demos=10, rounds=1)
    return train.run(num_demos=10, windows=3, per=2, rounds=3)


def _eval(cfg: BenchConfig, ray_address: str | None) -> Report:
    if cfg.quick:
        return evaluate.run(sizes=(2, 4), repeats=1, max_steps=2, latency_sizes=(84,),
                            latency_repeats=2, ray_address=ray_address)  # fmt: skip
    return evaluate.run(repeats=cfg.repeats, ray_address=ray_address)


def _videos(cfg: BenchConfig, ray_address: str | None) -> Report:
    from benchmarks import videos  # not run by default: --only videos

    if cfg.quick:
        return videos.run(demos=3, steps=4, batch=4, image_size=32, episodes=2, seeds=(0,))
    return videos.run()


def _probe(cfg: BenchConfig, ray_address: str | None) -> Report:
    from benchmarks import probe  # not run by default (~4-5 min on 2 cores): --only probe

    if cfg.quick:
        return probe.run(num_train=20, num_test=10, steps=2, head_steps=5, image_size=32)
    return probe.run()


SECTIONS: dict[str, Callable[[BenchConfig, str | None], Report]] = {
    "sim": _sim,
    "collect": _collect,
    "train": _train,
    "eval": _eval,
    "probe": _probe,
    "videos": _videos,
}


def _sections(only: str) -> list[str]:
    from geopeg.errors import GeopegError

    names = [s.strip() for s in only.split(",") if s.strip()]
    bad = [s for s in names if s not in SECTIONS]
    if bad or not names:
        raise GeopegError(f"unknown --only section(s) {bad}; valid: {', '.join(SECTIONS)}")
    return names


def _start_ray() -> tuple[str, float]:
    """Start a local Ray once for every section (its start-up is excluded from all figures)."""
    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    return ray.get_runtime_context().gcs_address, time.perf_counter() - t0


def run(cfg: BenchConfig) -> dict:
    """Run the chosen sections; returns (and writes to ``cfg.json``) the results."""
    names = _sections(cfg.only)
    if cfg.threads:
        import torch

        torch.set_num_threads(cfg.threads)
    from geopeg.train.precision import machine_line

    result: dict = {"machine_start": machine(), "config": dataclasses.asdict(cfg)}
    print(f"machine: {machine_line(result['machine_start'])}", flush=True)
    result["config"]["json"] = str(cfg.json)
    ray_address, ray_start = None, None
    needs_ray = not cfg.no_ray and any(n in ("collect", "eval") for n in names)
    if needs_ray:
        ray_address, ray_start = _start_ray()
        result["ray_init_s_excluded"] = round(ray_start, 2)
        print(f"ray started in {ray_start:.1f} s (excluded from every figure)", flush=True)
    reports = []
    try:
        for name in names:
            t0 = time.perf_counter()
            rep = SECTIONS[name](cfg, ray_address)
            rep.meta["section_wall_s"] = round(time.perf_counter() - t0, 1)
            rep.meta["loadavg_after"] = [round(x, 2) for x in os.getloadavg()]
            rep.print()
            sys.stdout.flush()
            reports.append(rep)
    finally:
        if needs_ray:
            import ray

            ray.shutdown()
    result["machine_end"] = machine()
    result["sections"] = [r.to_dict() for r in reports]
    cfg.json.parent.mkdir(parents=True, exist_ok=True)
    cfg.json.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {cfg.json}")
    return result


def main(argv: list[str] | None = None) -> None:
    from geopeg.errors import GeopegError

    cfg = tyro.cli(BenchConfig, args=argv)
    try:
        run(cfg)
    except GeopegError as err:
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
