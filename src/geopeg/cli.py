"""The ``geopeg`` command line: one subcommand per stage of the data's path.

Each subcommand lives next to the code it drives and is imported only when
it is called, so ``geopeg --help`` stays fast and an optional extra that one
command needs (Ray, open_clip) is never imported by another.
"""

from __future__ import annotations

import importlib
import sys

# name -> ("module:function", one-line help). Each function takes argv (list[str]).
COMMANDS: dict[str, tuple[str, str]] = {
    "objects": (
        "geopeg.objects.cli:main",
        "Peg/hole object pairs: export meshes+URDFs, contact sheet.",
    ),
    "collect": ("geopeg.data.cli:collect_main", "Record scripted-expert demonstrations to HDF5."),
    "data": ("geopeg.data.cli:data_main", "Inspect datasets: info, verify, view."),
    "train": ("geopeg.train.cli:main", "Train a policy on a dataset."),
    "eval": ("geopeg.evaluate.cli:main", "Roll out a trained policy and score it."),
    "report": ("geopeg.report.cli:main", "Success tables (Markdown/CSV/LaTeX) and plots."),
    "benchmark": (
        "geopeg.pipeline.grid:main",
        "Run a named grid: collect -> train -> eval -> report.",
    ),
    "quickstart": (
        "geopeg.pipeline.quickstart:main",
        "The main job end to end on a small default.",
    ),
}


def _usage() -> str:
    lines = ["usage: geopeg <command> [options]", "", "commands:"]
    lines += [f"  {name:<11} {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "Run 'geopeg <command> --help' for a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if argv[0] == "--version":
        from geopeg import __version__

        print(__version__)
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(
            f"geopeg: unknown command {name!r}; valid commands: {', '.join(COMMANDS)}",
            file=sys.stderr,
        )
        return 2
    module_name, func_name = COMMANDS[name][0].split(":")
    func = getattr(importlib.import_module(module_name), func_name)
    sys.argv = [f"geopeg {name}", *rest]  # so tyro's --help names the subcommand
    try:
        return int(func(rest) or 0)
    except KeyboardInterrupt:
        print("geopeg: interrupted; completed work is kept (re-run with --resume)", file=sys.stderr)
        return 130
    except GeopegError as err:
        print(f"geopeg {name}: error: {err}", file=sys.stderr)
        return 2


from geopeg.errors import GeopegError  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
