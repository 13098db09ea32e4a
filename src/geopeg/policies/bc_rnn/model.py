"""BC-RNN: features of a window ``(B, T, F)`` -> LSTM -> raw action at every step."""

from __future__ import annotations

import torch
from torch import nn

from geopeg.policies.bc import BCPolicy
from geopeg.policies.bc_rnn.config import BCRNNConfig


class BCRNN(BCPolicy):
    """Behaviour cloning with an LSTM over a window of frames; ``act`` reads the last step."""

    cfg: BCRNNConfig

    def _build_head(self, in_dim: int, out_dim: int) -> None:
        self.rnn = nn.LSTM(in_dim, self.cfg.rnn_hidden, self.cfg.rnn_layers, batch_first=True)
        self.out = nn.Linear(self.cfg.rnn_hidden, out_dim)

    def _head(self, feats: torch.Tensor) -> torch.Tensor:
        # The LSTM runs in float32 under autocast (on CPU bf16 LSTMs are slow and less exact).
        with torch.autocast(feats.device.type, enabled=False):
            hidden, _ = self.rnn(feats.float())
        return self.out(hidden)
