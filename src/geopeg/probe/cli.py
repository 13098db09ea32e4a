"""``geopeg probe``: parse a ProbeConfig, run it, print the table.

geopeg probe --out runs/probes/zr-84 [--views top] [--image-size 128] [--probes frozen trainable]
geopeg probe --out runs/probes/bc-mlp --run runs/zr/run   # the run's own encoder
"""

from __future__ import annotations

import tyro

from geopeg.probe.config import ProbeConfig
from geopeg.probe.runner import run_probe
from geopeg.probe.tables import to_markdown


def main(argv: list[str]) -> int:
    cfg = tyro.cli(ProbeConfig, args=argv)
    summary = run_probe(cfg)
    print(to_markdown(summary))
    print(
        f"probe: wrote {cfg.out}/ (summary.json, probe.md, probe.csv) in {summary['seconds']:.0f} s"
    )
    return 0
