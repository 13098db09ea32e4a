"""Representation probe: the wall time of one ``geopeg probe`` at its defaults (84 px, the
three views, 4000 + 1000 resets, frozen + trainable probes), drawing the resets included,
against the issue's target of at most 5 minutes on two cores."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from benchmarks.common import Report, ratio, summarize

TARGET_S = 300.0


def run(num_train: int = 4000, num_test: int = 1000, steps: int = 1000, head_steps: int = 500,
        image_size: int = 84, repeats: int = 1) -> Report:  # fmt: skip
    """Time ``repeats`` probes, each drawing its resets afresh (an empty cache)."""
    import torch

    from geopeg.probe import ProbeConfig, run_probe

    rep = Report("probe", meta={"num_train": num_train, "num_test": num_test, "steps": steps,
                                "image_size": image_size, "threads": torch.get_num_threads()})  # fmt: skip
    whole, cpu, draw, frozen, trainable = [], [], [], [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            cfg = ProbeConfig(out=Path(tmp) / "out", cache=Path(tmp) / "cache",
                              num_train=num_train, num_test=num_test, steps=steps,
                              head_steps=head_steps, image_size=image_size, progress=False)  # fmt: skip
            t0, c0 = time.perf_counter(), time.process_time()
            summary = run_probe(cfg)
            whole.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        took = {r["probe"]: r["probe_s"] for r in summary["rows"]}
        frozen.append(took["frozen"])
        trainable.append(took["trainable"])
        draw.append(summary["seconds"] - frozen[-1] - trainable[-1])
    rep.measures += [
        summarize(f"geopeg probe, {image_size} px, 3 views, defaults (whole)", "s", whole),
        summarize(
            "  its process CPU time (all threads)",
            "s",
            cpu,
            note="what the load of a shared machine does not inflate",
        ),
        summarize("  draw + cache the labelled resets", "s", draw, note="the rest of the run"),
        summarize("  frozen probe (features + linear and mlp heads)", "s", frozen),
        summarize(f"  trainable probe ({steps} steps, then both heads)", "s", trainable),
    ]
    rep.ratios.append(ratio(f"probe wall time / {TARGET_S:.0f} s", max(whole) / TARGET_S, 1.0,
                            at_most=True))  # fmt: skip
    rep.notes += [
        "one `run_probe` per repeat with its defaults and an empty reset cache, so drawing "
        f"{num_train} + {num_test} resets is inside; torch threads as this process has them",
        "the target (<= 5 min on two cores) is the issue's; the ratio takes the slowest repeat",
    ]
    return rep
