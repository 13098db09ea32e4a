"""The ``geopeg`` command line: one subcommand per stage of the data's path.

Each subcommand lives next to the code it drives and is imported only when
it is called, so ``geopeg --help`` stays fast and an optional extra that one
command needs (Ray, open_clip) is never imported by another.

Every failure a user can cause ends in one line on stderr: a ``GeopegError`` (bad input,
raised by the stages), an argument error (tyro's boxed message, condensed here), or a closed
pipe (``geopeg data info F | head``: a quiet exit). Anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import re
import sys
from collections.abc import Iterator
from typing import Any

# name -> ("module:function", one-line help). Each function takes argv (list[str]).
COMMANDS: dict[str, tuple[str, str]] = {
    "objects": (
        "geopeg.objects.cli:main",
        "Peg/hole object pairs: export meshes+URDFs, contact sheet.",
    ),
    "collect": ("geopeg.data.cli:collect_main", "Record scripted-expert demonstrations to HDF5."),
    "data": (
        "geopeg.data.cli:data_main",
        "Inspect and convert datasets: info, verify, view, export, import.",
    ),
    "train": ("geopeg.train.cli:main", "Train a policy on a dataset."),
    "eval": ("geopeg.evaluate.cli:main", "Roll out a trained policy and score it."),
    "probe": ("geopeg.probe.cli:main", "Probe what an encoder's features hold of the grasp."),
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

SIGPIPE_EXIT = 141  # what a shell reports for a command stopped by a closed pipe (128 + 13)
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _usage() -> str:
    lines = ["usage: geopeg <command> [options]", "", "commands:"]
    lines += [f"  {name:<11} {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "Run 'geopeg <command> --help' for a command's options."]
    return "\n".join(lines)


def import_pybullet_quietly() -> None:
    """Import PyBullet once with file descriptor 2 pointed at /dev/null: its C extension
    prints a "pybullet build time" banner to stderr at import, which would make every error
    message two lines. Later ``import pybullet`` statements find the loaded module."""
    if "pybullet" in sys.modules:
        return
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            with contextlib.suppress(ImportError):  # a command that needs it says so itself
                import pybullet  # noqa: F401
    finally:
        os.dup2(saved, 2)
        os.close(saved)


class _HeldStderr:
    """Stands in for ``sys.stderr`` while a subcommand runs: holds back a boxed message
    (tyro prints argument errors as a box, then exits with code 2) so that it can be
    printed as one line instead; everything else passes straight through."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.held: list[str] = []

    def write(self, text: str) -> int:
        if _is_box(text) or (self.held and not text.strip()):
            self.held.append(text)
            return len(text)
        self.release()
        return self.stream.write(text)

    def release(self) -> None:
        """Write what was held (it was not an argument error after all)."""
        if self.held:
            self.stream.write("".join(self.held))
            self.held.clear()

    def flush(self) -> None:
        self.stream.flush()

    def __getattr__(self, name: str) -> Any:  # isatty, fileno, encoding ... (tqdm asks)
        return getattr(self.stream, name)


def _is_box(text: str) -> bool:
    """Whether ``text`` is one of tyro's error boxes: drawn with box characters on a UTF-8
    console, with spaces and dashes elsewhere; both end in the "full helptext" hint."""
    plain = _ANSI.sub("", text)
    return plain.lstrip().startswith("╭") or "For full helptext" in plain


def condense_box(box: str) -> str:
    """tyro's boxed argument error as one line: the box's sections joined by "; ", each
    without its indented descriptions and without the "For full helptext" footer."""
    lines = [ln.rstrip() for ln in _ANSI.sub("", box).splitlines() if ln.strip()]
    if not lines:
        return "bad arguments"
    title = lines[0].strip().strip("╭╮─ ")  # the top border (or, without box characters,
    sections: list[list[str]] = [[]]  # the first line) carries the title
    for line in lines[1:]:
        stripped = line.strip()
        inner = stripped[1:-1] if stripped.startswith("│") else line
        if not inner.strip() or stripped.startswith("╰"):
            continue
        if set(inner.strip()) <= {"─", "-"}:
            sections.append([])
        else:
            sections[-1].append(inner)
    parts = []
    for section in sections:
        if not section or section[0].strip().startswith(("For full", "Argument helptext")):
            continue
        base = min(len(s) - len(s.lstrip()) for s in section)
        kept = [s.strip() for s in section if len(s) - len(s.lstrip()) - base < 8]
        parts.append(" ".join(kept))
    return "; ".join(p for p in parts if p) or title or "bad arguments"


class _ArgumentError(Exception):
    """An argument error already printed as one line (exit code 2)."""


@contextlib.contextmanager
def _one_line_argument_errors(name: str) -> Iterator[None]:
    """Turn tyro's boxed argument error (SystemExit 2 after a box on stderr) into one line."""
    real, held = sys.stderr, _HeldStderr(sys.stderr)
    sys.stderr = held
    try:
        yield
    except SystemExit as exit_:
        sys.stderr = real
        if exit_.code not in (0, None) and held.held:
            box = "".join(held.held)
            print(f"geopeg {name}: error: {condense_box(box)} (see geopeg {name} --help)",
                  file=real)  # fmt: skip
            raise _ArgumentError from None
        held.release()
        raise
    finally:
        if sys.stderr is held:
            sys.stderr = real
            held.release()


def _quiet_broken_pipe() -> int:
    """The reader of our stdout went away (``| head``): stop without a traceback, and point
    stdout at /dev/null so the interpreter's final flush does not raise again."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    return SIGPIPE_EXIT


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
    # Commands write figures to files: no GUI backend (a user's own MPLBACKEND wins).
    os.environ.setdefault("MPLBACKEND", "Agg")
    import_pybullet_quietly()
    module_name, func_name = COMMANDS[name][0].split(":")
    func = getattr(importlib.import_module(module_name), func_name)
    sys.argv = [f"geopeg {name}", *rest]  # so tyro's --help names the subcommand
    try:
        with _one_line_argument_errors(name):
            return int(func(rest) or 0)
    except KeyboardInterrupt:
        print("geopeg: interrupted; completed work is kept (re-run with --resume)", file=sys.stderr)
        return 130
    except _ArgumentError:
        return 2
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except GeopegError as err:
        # From a Ray worker it arrives as RayTaskError(GeopegError), whose text is the
        # worker's traceback; its cause is the one-line error itself.
        cause = getattr(err, "cause", None)
        print(f"geopeg {name}: error: {cause if isinstance(cause, GeopegError) else err}",
              file=sys.stderr)  # fmt: skip
        return 2


from geopeg.errors import GeopegError  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main())
