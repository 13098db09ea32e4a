"""Collection: demos per minute in-process (1 worker) and on 2 Ray workers, against the floor
"render + physics time of the same frames" measured in the same run.

Every figure comes from ``geopeg.data.collect.collect_dataset(CollectConfig)``, the real job (expert,
env, HDF5 shard writes, the final merge). One-off costs are excluded by pairing runs of two
sizes with the same seeds (:func:`benchmarks.common.marginal_rates`): the extra demos of the
bigger run are exactly the same frames every time, so ``(t_big - t_small)`` is their steady-state
cost, free of Ray actor start-up, imports and env construction. Ray itself is started once by
the suite before any timing.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import MethodTimer, Report, marginal_rates, ratio, scaling_ratio, summarize


def _collect(out: Path, workers: int, num_demos: int, size: int, physics: str) -> float:
    """Wall seconds of one collection job (fresh output file, seeds 0, 1, ...)."""
    from geopeg.data.collect import CollectConfig, collect_dataset

    cfg = CollectConfig(
        variation="XZTYZR",
        num_demos=num_demos,
        out=out,
        image_size=size,
        physics=physics,
        workers=workers,
        overwrite=True,
        progress=False,
    )
    t0 = time.perf_counter()
    collect_dataset(cfg)
    return time.perf_counter() - t0


def _timers():
    from geopeg.data.store import DemoWriter
    from geopeg.envs.peg_in_hole import PegInHoleEnv
    from geopeg.sim.scene import Scene

    return (
        MethodTimer(Scene, ("step", "render", "_load_pair")),
        MethodTimer(PegInHoleEnv, ("step", "reset")),
        MethodTimer(DemoWriter, ("append",)),
    )


def _timed_inprocess(out: Path, n: int, size: int, physics: str) -> dict[str, float]:
    """One in-process job and where its seconds went (MethodTimer around the real run)."""
    scene, env, writer = _timers()
    with scene, env, writer:
        t = _collect(out, 1, n, size, physics)
    s, env_s = scene.seconds, env.seconds["step"] + env.seconds["reset"]
    return {
        "total": t,
        "floor": s["step"] + s["render"],
        "render": s["render"],
        "physics": s["step"],
        "first load of each shape's bodies": s["_load_pair"],
        "env rest (IK, obs, info, reset)": env_s - s["step"] - s["render"] - s["_load_pair"],
        "HDF5 append": writer.seconds["append"],
        "rest (expert, stacking, job)": t - env_s - writer.seconds["append"],
    }


def run(
    sizes: tuple[int, int] = (4, 60),
    repeats: int = 3,
    image_size: int = 84,
    physics: str = "contact",
    use_ray: bool = True,
    floor_only_sizes: tuple[int, ...] = (),
) -> Report:
    """``sizes``: demos in the small and the big run of each pair (the difference is timed).
    ``floor_only_sizes``: further image sizes for which only the 1-worker floor ratio is
    measured (same demo counts)."""
    small, big = sizes
    rep = Report(
        "collection",
        meta={"variation": "XZTYZR", "image_size": image_size, "physics": physics,
              "views": 3, "demos_small_big": list(sizes), "repeats": repeats},
    )  # fmt: skip
    runs: dict[int, dict[str, list]] = {1: {"small": [], "big": []}, 2: {"small": [], "big": []}}
    split: dict[int, list[tuple[dict, dict]]] = {}
    worker_counts = (1, 2) if use_ray else (1,)
    with tempfile.TemporaryDirectory(prefix="geopeg-bench-collect-") as tmp:
        tmp = Path(tmp)
        for size in (image_size, *floor_only_sizes):
            _collect(tmp / "warmup.hdf5", 1, 1, size, physics)  # imports, shader caches
        for _ in range(repeats):
            for size in (image_size, *floor_only_sizes):
                for workers in worker_counts if size == image_size else (1,):
                    pair = []
                    for key, n in (("small", small), ("big", big)):
                        out = tmp / f"w{workers}_{key}.hdf5"
                        if workers == 1:
                            pair.append(_timed_inprocess(out, n, size, physics))
                            t = pair[-1]["total"]
                        else:
                            t = _collect(out, workers, n, size, physics)
                        if size == image_size:
                            runs[workers][key].append((n, t))
                    if workers == 1:
                        split.setdefault(size, []).append((pair[0], pair[1]))

    rates: dict[int, list[float]] = {}
    for workers in worker_counts:
        rates[workers], fixed = marginal_rates(runs[workers]["small"], runs[workers]["big"])
        label = "in-process" if workers == 1 else "Ray"
        rep.measures.append(
            summarize(f"collect, {workers} worker(s) ({label}), steady state", "demos/min",
                      [60 * r for r in rates[workers]])
        )  # fmt: skip
        rep.measures.append(
            summarize(f"collect, {workers} worker(s), fixed cost per job", "s", fixed,
                      note="start-up + env build (excluded above)")
        )  # fmt: skip
    one_off = "first load of each shape's bodies"
    for size, pairs in split.items():
        tag = f"{size} px, 1 worker"
        extra = {k: [(b[k] - a[k]) for a, b in pairs] for k in pairs[0][0]}
        for name in ("render", "physics", one_off, "env rest (IK, obs, info, reset)",
                     "HDF5 append", "rest (expert, stacking, job)"):  # fmt: skip
            rep.measures.append(
                summarize(
                    f"  per extra demo ({tag}): {name}",
                    "ms",
                    [1e3 * v / (big - small) for v in extra[name]],
                )
            )
        rep.measures.append(
            summarize(f"render+physics floor ({tag})", "demos/min",
                      [60 * (big - small) / f for f in extra["floor"]])
        )  # fmt: skip
        steady = [
            (t - o) / f
            for t, o, f in zip(extra["total"], extra[one_off], extra["floor"], strict=True)
        ]
        rep.ratios.append(ratio(f"collection time / render+physics floor ({tag})",
                                float(np.median(steady)), 1.3, at_most=True))  # fmt: skip
        with_load = [t / f for t, f in zip(extra["total"], extra["floor"], strict=True)]
        whole = [b["total"] / b["floor"] for _, b in pairs]
        rep.ratios += [
            ratio("  same, first shape loads included (context)", float(np.median(with_load))),
            ratio(f"  same, whole {big}-demo job incl. start-up (context)",
                  float(np.median(whole))),
        ]  # fmt: skip
    if use_ray:
        rep.ratios.append(scaling_ratio("collect 2 Ray workers / 1 worker (steady state)",
                                        rates[1], rates[2]))  # fmt: skip
    rep.notes += [
        f"steady state = (t({big} demos) - t({small} demos)) of jobs with the same seeds: "
        "excludes Ray actor start-up, imports, env construction; includes HDF5 writes "
        "and the shard merge per demo",
        "Ray is started once before timing (ray.init excluded); 1 worker runs in-process "
        "(CollectConfig.workers=1 never uses Ray)",
        "floor = Scene.step + Scene.render seconds (MethodTimer) inside the same 1-worker jobs;"
        " each worker builds every shape's meshes/URDFs once at start (env.preload, part of "
        "the fixed cost); the floor ratio would also subtract any Scene._load_pair left "
        "inside the demos",
    ]
    if not use_ray:
        rep.notes.append("Ray parts skipped (--no-ray)")
    return rep
