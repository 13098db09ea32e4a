"""The one exception type for bad input: its message is a single line that says
what was wrong and how to fix it. The CLI prints it without a traceback."""

from __future__ import annotations


class GeopegError(ValueError):
    """Bad input (config, file, argument). ``str(err)`` is one actionable line."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


DEBUG_ENV = "GEOPEG_DEBUG"
"""Set to 1 to see the full traceback of an error raised by the user's own code (an eval
adapter) instead of its one-line summary."""


def debug_enabled() -> bool:
    """Whether ``$GEOPEG_DEBUG`` asks for full tracebacks (set, and not 0)."""
    import os

    return os.environ.get(DEBUG_ENV, "").strip() not in ("", "0")


def user_code_error(who: str, call: str, err: BaseException) -> GeopegError:
    """One line for an exception raised inside the user's code: which object (``who``), the
    call that failed, the exception's type and message, and how to see the traceback."""
    text = " ".join(str(err).split())[:300] or "(no message)"
    return GeopegError(
        f"{who}: {call} raised {type(err).__name__}: {text}; fix it there "
        f"({DEBUG_ENV}=1 shows the full traceback)"
    )
