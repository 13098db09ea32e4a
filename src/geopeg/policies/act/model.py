"""ACT: a transformer encoder over observation tokens and a decoder whose ``chunk_size``
learnt queries become a chunk of normalised actions ``(B, chunk_size, 18)``.

Tokens (sequence-first, as LeRobot's port): ``[latent, proprio, one per view]`` with learnt
position embeddings. Each view is one token: the shared encoders give a vector per image
(spatial-softmax keypoints for the slim ResNet) rather than the feature-map pixels of ACT's
own ResNet, so any encoder of geopeg plugs in. Training: a CVAE encoder reads
``[cls, proprio, action chunk]`` (padded steps masked out of its attention) and gives the
latent; the loss is the L1 error over non-padded steps plus ``kl_weight`` x KL. Inference:
latent = 0 (the prior's mean).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from geopeg.errors import GeopegError
from geopeg.policies.act.config import ACTConfig
from geopeg.policies.core import PolicyModule


def sinusoid_table(n: int, dim: int) -> torch.Tensor:
    """Fixed 1-D position encodings ``(n, dim)`` (Attention Is All You Need)."""
    pos = torch.arange(n, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    table = torch.zeros(n, dim)
    table[:, 0::2] = torch.sin(pos * freq)
    table[:, 1::2] = torch.cos(pos * freq)[:, : dim // 2]
    return table


class EncoderLayer(nn.Module):
    """Post-norm self-attention layer; position embeddings are added to queries and keys."""

    def __init__(self, cfg: ACTConfig) -> None:
        super().__init__()
        d = cfg.dim_model
        self.attn = nn.MultiheadAttention(d, cfg.n_heads, dropout=cfg.dropout)
        self.ff = nn.Sequential(
            nn.Linear(d, cfg.dim_feedforward),
            nn.ReLU(),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.dim_feedforward, d),
        )
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.drop1, self.drop2 = nn.Dropout(cfg.dropout), nn.Dropout(cfg.dropout)

    def forward(
        self, x: torch.Tensor, pos: torch.Tensor, pad: torch.Tensor | None = None
    ) -> torch.Tensor:
        q = x + pos
        x = self.norm1(x + self.drop1(self.attn(q, q, x, key_padding_mask=pad)[0]))
        return self.norm2(x + self.drop2(self.ff(x)))


class DecoderLayer(nn.Module):
    """Post-norm self-attention over the queries, then cross-attention to the encoder."""

    def __init__(self, cfg: ACTConfig) -> None:
        super().__init__()
        d = cfg.dim_model
        self.self_attn = nn.MultiheadAttention(d, cfg.n_heads, dropout=cfg.dropout)
        self.cross_attn = nn.MultiheadAttention(d, cfg.n_heads, dropout=cfg.dropout)
        self.ff = nn.Sequential(
            nn.Linear(d, cfg.dim_feedforward),
            nn.ReLU(),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.dim_feedforward, d),
        )
        self.norms = nn.ModuleList([nn.LayerNorm(d) for _ in range(3)])
        self.drops = nn.ModuleList([nn.Dropout(cfg.dropout) for _ in range(3)])

    def forward(
        self, x: torch.Tensor, mem: torch.Tensor, mem_pos: torch.Tensor, pos: torch.Tensor
    ) -> torch.Tensor:
        q = x + pos
        x = self.norms[0](x + self.drops[0](self.self_attn(q, q, x)[0]))
        x = self.norms[1](x + self.drops[1](self.cross_attn(x + pos, mem + mem_pos, mem)[0]))
        return self.norms[2](x + self.drops[2](self.ff(x)))


class ACTPolicy(PolicyModule):
    """Action Chunking Transformer with a CVAE over action chunks."""

    cfg: ACTConfig
    stat_names = ("proprio_mean", "proprio_std", "pos_min", "pos_max")

    def _build(self, in_dim: int) -> None:
        cfg, d = self.cfg, self.cfg.dim_model
        nv = len(cfg.views)
        self.view_dim = (in_dim - (18 if cfg.use_proprio else 0)) // max(nv, 1)
        if nv:
            self.view_proj = nn.Linear(self.view_dim, d)
        if cfg.use_proprio:
            self.proprio_proj = nn.Linear(18, d)
        self.latent_proj = nn.Linear(cfg.latent_dim, d)
        self.n_tokens = 1 + int(cfg.use_proprio) + nv
        self.token_pos = nn.Embedding(self.n_tokens, d)
        self.encoder = nn.ModuleList([EncoderLayer(cfg) for _ in range(cfg.n_encoder_layers)])
        self.decoder = nn.ModuleList([DecoderLayer(cfg) for _ in range(cfg.n_decoder_layers)])
        self.query_pos = nn.Embedding(cfg.chunk_size, d)
        self.action_head = nn.Linear(d, 18)
        if cfg.use_vae:
            self.vae_cls = nn.Embedding(1, d)
            self.vae_proprio = nn.Linear(18, d)
            self.vae_action = nn.Linear(18, d)
            self.vae_encoder = nn.ModuleList(
                [EncoderLayer(cfg) for _ in range(cfg.n_vae_encoder_layers)]
            )
            self.vae_out = nn.Linear(d, 2 * cfg.latent_dim)
            table = sinusoid_table(2 + cfg.chunk_size, d)[:, None]  # (S, 1, D)
            self.register_buffer("vae_pos", table, persistent=False)
        for layers in (self.encoder, self.decoder):
            for p in layers.parameters():
                if p.dim() > 1:
                    nn.init.xavier_uniform_(p)  # as ACT's original code
        self._queue: deque[np.ndarray] = deque()
        self._ensemble: tuple[torch.Tensor, torch.Tensor] | None = None

    def _reset(self) -> None:
        self._queue, self._ensemble = deque(), None

    def _latent(self, feats: torch.Tensor, batch: dict) -> tuple[torch.Tensor, ...]:
        """Latent ``(B, L)`` and its posterior (mu, log sigma^2), or zeros at inference."""
        b = feats.shape[0]
        if not (self.cfg.use_vae and self.training):
            z = torch.zeros(b, self.cfg.latent_dim, device=feats.device)
            return z, None, None
        actions = self.encode_actions(self._get(batch, "actions").float())  # (B, C, 18)
        pad = self._pad_mask(batch, tuple(actions.shape[:2]))
        proprio = self._get(batch, "proprio").float().reshape(b, -1, 18)[:, -1]
        proprio = (proprio - self.stat_proprio_mean) / self.stat_proprio_std
        tokens = torch.cat(
            [
                self.vae_cls.weight.expand(b, -1)[None],
                self.vae_proprio(proprio)[None],
                self.vae_action(actions).transpose(0, 1),
            ]
        )  # (2 + C, B, D)
        mask = torch.cat([torch.zeros(b, 2, dtype=torch.bool, device=pad.device), pad], dim=1)
        x = tokens
        for layer in self.vae_encoder:
            x = layer(x, self.vae_pos, mask)
        mu, log_var = self.vae_out(x[0]).chunk(2, dim=-1)
        return mu + (0.5 * log_var).exp() * torch.randn_like(mu), mu, log_var

    def _chunk(self, feats: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
        """Features ``(B, F)`` of the current frame + latent ``(B, L)`` -> ``(B, C, 18)``."""
        cfg = self.cfg
        tokens = [self.latent_proj(latent)]
        if cfg.use_proprio:
            tokens.append(self.proprio_proj(feats[:, -18:]))
        nv = len(cfg.views)
        if nv:
            views = feats[:, : nv * self.view_dim].reshape(-1, nv, self.view_dim)
            tokens += list(self.view_proj(views).transpose(0, 1))
        x = torch.stack(tokens)  # (N, B, D)
        pos = self.token_pos.weight[:, None]
        for layer in self.encoder:
            x = layer(x, pos)
        q_pos = self.query_pos.weight[:, None]  # (C, 1, D)
        y = torch.zeros(cfg.chunk_size, x.shape[1], cfg.dim_model, device=x.device, dtype=x.dtype)
        for layer in self.decoder:
            y = layer(y, x, pos, q_pos)
        return self.action_head(y).transpose(0, 1)  # (B, C, 18)

    def loss(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """``loss`` = L1 over non-padded chunk steps (normalised actions) + kl_weight * KL."""
        self._check_stats()
        feats = self.features(batch)[:, -1].float()
        actions = self._get(batch, "actions").float()
        if actions.ndim != 3 or actions.shape[1] != self.cfg.chunk_size:
            raise GeopegError(
                f"act needs actions (B, {self.cfg.chunk_size}, 18), got {tuple(actions.shape)}"
                "; build batches with geopeg.train.data.Sampler(data, policy.window, ...)"
            )
        latent, mu, log_var = self._latent(feats, batch)
        pred = self._chunk(feats, latent).float()
        valid = (~self._pad_mask(batch, tuple(actions.shape[:2])))[..., None].expand_as(pred)
        err = F.l1_loss(pred, self.encode_actions(actions), reduction="none")
        l1 = (err * valid).sum() / valid.sum().clamp_min(1)
        out = {"l1_loss": l1.detach()}
        loss = l1
        if mu is not None:
            kld = (-0.5 * (1 + log_var - mu.square() - log_var.exp())).sum(-1).mean()
            out["kld_loss"] = kld.detach()
            loss = l1 + self.cfg.kl_weight * kld
        return {"loss": loss, **out}

    def _act(self, history: torch.Tensor, obs: dict[str, np.ndarray]) -> np.ndarray:
        cfg = self.cfg
        if cfg.temporal_ensemble_coeff is None:
            if not self._queue:
                feats = history[:, -1].float()
                chunk = self._chunk(feats, self._latent(feats, {})[0])[0]
                todo = self.decode_actions(chunk[: cfg.n_action_steps])
                self._queue.extend(todo.double().cpu().numpy())
            return self._queue.popleft()
        feats = history[:, -1].float()
        chunk = self._chunk(feats, self._latent(feats, {})[0])[0]  # (C, 18) normalised
        return self.decode_actions(self._ensembled(chunk)).double().cpu().numpy()

    def _ensembled(self, chunk: torch.Tensor) -> torch.Tensor:
        """ACT's temporal ensemble (LeRobot's online form): every step's running weighted
        mean over all chunks predicted for it, weights ``exp(-coeff * i)`` with i = 0 for
        the oldest prediction; returns the current step's (normalised) action ``(18,)``."""
        c = self.cfg.chunk_size
        w = torch.exp(-self.cfg.temporal_ensemble_coeff * torch.arange(c, device=chunk.device))
        cum = torch.cumsum(w, 0)
        if self._ensemble is None:
            avg, count = chunk.clone(), torch.ones(c, dtype=torch.long, device=chunk.device)
        else:
            avg, count = self._ensemble  # (C - 1, 18), (C - 1,)
            k = count[:, None]
            avg = (avg * cum[k - 1] + chunk[:-1] * w[k]) / cum[k]
            avg = torch.cat([avg, chunk[-1:]])
            count = torch.cat([(count + 1).clamp(max=c), count.new_ones(1)])
        self._ensemble = (avg[1:], count[1:])
        return avg[0]
