"""The paper's two policy heads on top of :class:`geopeg.policies.core.Policy`.

BC-MLP: per-frame features -> MLP ``hidden`` (paper: [1024, 1024]) -> action.
BC-RNN: features of the ``seq_len`` most recent frames (paper: 10) -> LSTM
``rnn_layers x rnn_hidden`` (paper: 2 x 1024) -> action at every step (robomimic's BC-RNN).
"""

from __future__ import annotations

import torch
from torch import nn

from geopeg.policies.core import Policy


class BCMLP(Policy):
    """Behaviour cloning with an MLP head; sees one frame (``seq_len = 1``)."""

    seq_len = 1

    def _build_head(self, in_dim: int, out_dim: int) -> None:
        layers: list[nn.Module] = []
        for width in self.cfg.hidden:
            layers += [nn.Linear(in_dim, width), nn.ReLU()]
            in_dim = width
        layers.append(nn.Linear(in_dim, out_dim))
        self.head = nn.Sequential(*layers)

    def _head(self, feats: torch.Tensor) -> torch.Tensor:
        return self.head(feats)  # (B, T, F) -> (B, T, out)


class BCRNN(Policy):
    """Behaviour cloning with an LSTM over a window of frames."""

    def _build_head(self, in_dim: int, out_dim: int) -> None:
        self.seq_len = self.cfg.seq_len
        self.rnn = nn.LSTM(in_dim, self.cfg.rnn_hidden, self.cfg.rnn_layers, batch_first=True)
        self.out = nn.Linear(self.cfg.rnn_hidden, out_dim)

    def _head(self, feats: torch.Tensor) -> torch.Tensor:
        # The LSTM runs in float32 under autocast (on CPU bf16 LSTMs are slow and less exact).
        with torch.autocast(feats.device.type, enabled=False):
            hidden, _ = self.rnn(feats.float())
        return self.out(hidden)
