"""BC-RNN's config: a window of ``seq_len`` frames, an action at every step of it."""

from __future__ import annotations

from dataclasses import dataclass

from geopeg.errors import GeopegError
from geopeg.policies.bc import BCConfig
from geopeg.policies.config import Window, register_config


@register_config("bc-rnn")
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

    def window(self) -> Window:
        # robomimic's BC-RNN: the targets are the actions of the window's own frames.
        return Window(self.seq_len, -(self.seq_len - 1), self.seq_len)

    def validate(self) -> None:
        super().validate()
        if self.seq_len < 1:
            raise GeopegError(f"seq_len={self.seq_len} must be >= 1 for bc-rnn")
