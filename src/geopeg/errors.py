"""The one exception type for bad input: its message is a single line that says
what was wrong and how to fix it. The CLI prints it without a traceback."""

from __future__ import annotations


class GeopegError(ValueError):
    """Bad input (config, file, argument). ``str(err)`` is one actionable line."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))
