"""BC-RNN's config: a window of ``seq_len`` frames, an action at every step of it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from geopeg.policies.bc import BCConfig
from geopeg.policies.config import Window
from geopeg.validate import COUNT, Limits


@dataclass
class BCRNNConfig(BCConfig):
    """Behaviour cloning with an LSTM over a window of frames (paper: 2 x 1024 over 10)."""

    policy: str = "bc-rnn"
    """Policy kind (see geopeg.policies.POLICIES)."""
    rnn_hidden: int = 1024
    """LSTM hidden size."""
    rnn_layers: int = 2
    """LSTM layers."""
    seq_len: int = 10
    """Frames of history (training windows and act() history)."""

    LIMITS: ClassVar[Limits] = {"rnn_hidden": COUNT, "rnn_layers": COUNT, "seq_len": COUNT}

    def window(self) -> Window:
        # robomimic's BC-RNN: the targets are the actions of the window's own frames.
        return Window(self.seq_len, -(self.seq_len - 1), self.seq_len)
