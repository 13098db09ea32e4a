"""``geopeg collect`` and ``geopeg data {info,verify,view}``."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Annotated

import tyro

from geopeg.data.collect import CollectConfig, collect


def collect_main(argv: list[str]) -> int:
    """Record scripted-expert demonstrations (see CollectConfig for the options)."""
    cfg = tyro.cli(CollectConfig, args=argv)
    summary = collect(cfg)
    print(
        f"{summary['out']}: +{summary['new_demos']} demos, {summary['failures']} failures, "
        f"{summary['seconds']:.1f} s ({summary['demos_per_s']:.2f} demos/s)"
    )
    return 0


@dataclasses.dataclass
class InfoArgs:
    """Counts by shape and symmetry order, frames per demo, sizes."""

    file: Annotated[Path, tyro.conf.Positional]
    """Dataset (.hdf5)."""
    json: bool = False
    """Print JSON instead of text."""


@dataclasses.dataclass
class VerifyArgs:
    """Check integrity: layout, shapes, dtypes, checksums, masks, totals (exit 1 if bad)."""

    file: Annotated[Path, tyro.conf.Positional]
    """Dataset (.hdf5)."""
    repair: bool = False
    """First drop half-written demos and rebuild totals/masks (after an interruption)."""


@dataclasses.dataclass
class ViewArgs:
    """Write a video of one demo's views side by side (.mp4 or .gif)."""

    file: Annotated[Path, tyro.conf.Positional]
    """Dataset (.hdf5)."""
    demo: int = 0
    """Demo index (demo_<K>)."""
    out: Path = Path("demo.mp4")
    """Output video (.mp4 or .gif)."""
    fps: int = 10
    """Frames per second (policy rate is 10 Hz)."""


def data_main(argv: list[str]) -> int:
    """Inspect datasets: info, verify, view."""
    from geopeg.data.inspection import (
        dataset_info,
        format_info,
        repair_dataset,
        verify_dataset,
        write_video,
    )

    args = tyro.extras.subcommand_cli_from_dict(
        {"info": InfoArgs, "verify": VerifyArgs, "view": ViewArgs}, args=argv, prog="geopeg data"
    )
    if isinstance(args, InfoArgs):
        info = dataset_info(args.file)
        print(json.dumps(info, indent=2) if args.json else format_info(info))
        return 0
    if isinstance(args, VerifyArgs):
        if args.repair:
            for line in repair_dataset(args.file):
                print(f"{args.file}: repaired: {line}")
        problems = verify_dataset(args.file)
        for line in problems:
            print(f"{args.file}: {line}", file=sys.stderr)
        if problems:
            print(f"{args.file}: BAD ({len(problems)} problem(s))", file=sys.stderr)
            return 1
        print(f"{args.file}: OK")
        return 0
    path = write_video(args.file, args.demo, args.out, fps=args.fps)
    print(f"wrote {path}")
    return 0
