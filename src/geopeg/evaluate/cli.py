"""``geopeg eval``: parse an EvalConfig, score the run (``geopeg.evaluate.run.run_eval``)
and print the summary. What it writes: ``geopeg.evaluate.run``."""

from __future__ import annotations

from geopeg.evaluate.results import format_summary
from geopeg.evaluate.run import EvalConfig, run_eval


def main(argv: list[str]) -> int:
    import tyro

    cfg = tyro.cli(EvalConfig, args=argv)
    summary = run_eval(cfg)
    print(format_summary(summary))
    return 0
