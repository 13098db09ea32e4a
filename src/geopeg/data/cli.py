"""``geopeg collect`` and ``geopeg data {info,verify,view,export,import}``."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Annotated, ClassVar

import tyro

from geopeg.data.collect import CollectConfig, collect_dataset
from geopeg.validate import COUNT, NON_NEGATIVE_INT, Limits, check_fields


def collect_main(argv: list[str]) -> int:
    """Record scripted-expert demonstrations (see CollectConfig for the options)."""
    cfg = tyro.cli(CollectConfig, args=argv)
    summary = collect_dataset(cfg)
    print(
        f"{summary['out']}: +{summary['new_demos']} demos ({summary['demos']} in the file), "
        f"{summary['failures']} failures, "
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

    LIMITS: ClassVar[Limits] = {"demo": NON_NEGATIVE_INT, "fps": COUNT}

    def __post_init__(self) -> None:
        check_fields(self)


@dataclasses.dataclass
class ExportArgs:
    """Export a dataset to LeRobot's v3.0 format (parquet + mp4), demo by demo."""

    file: Annotated[Path, tyro.conf.Positional]
    """Dataset (.hdf5)."""
    out: Path
    """Output folder (the LeRobot dataset root, e.g. for LeRobotDataset(repo_id, root=OUT))."""
    format: str = "lerobot"
    """Target format (only lerobot: LeRobot codebase v3.0)."""
    repo_id: str | None = None
    """Hub-style name recorded with the export (default: the folder name)."""
    video_codec: str = "av1"
    """av1 (libsvtav1, LeRobot's default), libaom-av1, or h264 (libx264)."""
    overwrite: bool = False
    """Replace an existing --out folder."""
    progress: bool = True
    """Show a progress bar."""


@dataclasses.dataclass
class ImportArgs:
    """Import a LeRobot v3.0 dataset folder of this task into an HDF5 dataset."""

    dir: Annotated[Path, tyro.conf.Positional]
    """LeRobot dataset folder (has meta/info.json)."""
    out: Path
    """Output dataset (.hdf5)."""
    overwrite: bool = False
    """Replace an existing --out file."""
    progress: bool = True
    """Show a progress bar."""


def _export(args: ExportArgs) -> int:
    from geopeg.data.lerobot import export_lerobot
    from geopeg.errors import GeopegError

    if args.format != "lerobot":
        raise GeopegError(f"unknown export format {args.format!r}; valid: lerobot")
    s = export_lerobot(args.file, args.out, repo_id=args.repo_id, video_codec=args.video_codec,
                       overwrite=args.overwrite, progress=args.progress)  # fmt: skip
    print(f"wrote {s['out']}: LeRobot v3.0, {s['episodes']} episodes, {s['frames']} frames, "
          f"{s['tasks']} tasks, views {s['views']} ({s['encoder']})")  # fmt: skip
    return 0


def _import(args: ImportArgs) -> int:
    from geopeg.data.lerobot import import_lerobot

    s = import_lerobot(args.dir, args.out, overwrite=args.overwrite, progress=args.progress)
    print(f"wrote {s['out']}: {s['demos']} demos, {s['frames']} frames, views {s['views']}")
    return 0


# ``geopeg data <name>`` -> its arguments (the READMEs list them; a test compares)
DATA_SUBCOMMANDS: dict[str, type] = {
    "info": InfoArgs, "verify": VerifyArgs, "view": ViewArgs, "export": ExportArgs,
    "import": ImportArgs,
}  # fmt: skip


def data_main(argv: list[str]) -> int:
    """Inspect datasets (info, verify, view) and convert them (export, import)."""
    from geopeg.data.inspection import (
        dataset_info,
        format_info,
        repair_dataset,
        verify_dataset,
        write_video,
    )

    args = tyro.extras.subcommand_cli_from_dict(DATA_SUBCOMMANDS, args=argv, prog="geopeg data")
    if isinstance(args, ExportArgs):
        return _export(args)
    if isinstance(args, ImportArgs):
        return _import(args)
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
    from geopeg.paths import check_output_file

    path = write_video(args.file, args.demo, check_output_file(args.out), fps=args.fps)
    print(f"wrote {path}")
    return 0
