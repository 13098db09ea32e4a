"""The conditional 1-D UNet of Diffusion Policy (Chi et al.; as LeRobot's port): residual
conv blocks over the time axis of an action chunk, each FiLM-modulated by the diffusion-step
embedding concatenated with the observation features."""

from __future__ import annotations

import math

import torch
from torch import nn


class SinusoidalPosEmb(nn.Module):
    """Diffusion step ``(B,)`` -> sinusoidal embedding ``(B, dim)``."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freq = torch.exp(torch.arange(half, device=x.device) * -(math.log(10000) / (half - 1)))
        emb = x.float()[:, None] * freq[None]
        return torch.cat([emb.sin(), emb.cos()], dim=-1)


def _conv_block(cin: int, cout: int, kernel: int, groups: int) -> nn.Sequential:
    """Conv1d -> GroupNorm -> Mish."""
    return nn.Sequential(
        nn.Conv1d(cin, cout, kernel, padding=kernel // 2), nn.GroupNorm(groups, cout), nn.Mish()
    )


class CondResBlock(nn.Module):
    """Two conv blocks with FiLM (scale and bias per channel from ``cond``) between them."""

    def __init__(
        self, cin: int, cout: int, cond_dim: int, kernel: int, groups: int, film_scale: bool
    ) -> None:
        super().__init__()
        self.film_scale, self.cout = film_scale, cout
        self.conv1 = _conv_block(cin, cout, kernel, groups)
        self.cond = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * cout if film_scale else cout))
        self.conv2 = _conv_block(cout, cout, kernel, groups)
        self.residual = nn.Conv1d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """x ``(B, cin, T)``, cond ``(B, cond_dim)`` -> ``(B, cout, T)``."""
        out = self.conv1(x)
        film = self.cond(cond).unsqueeze(-1)
        if self.film_scale:
            out = film[:, : self.cout] * out + film[:, self.cout :]
        else:
            out = out + film
        return self.conv2(out) + self.residual(x)


class ConditionalUnet1d(nn.Module):
    """``forward(x (B, T, A), step (B,), cond (B, C)) -> (B, T, A)``."""

    def __init__(
        self,
        action_dim: int,
        cond_dim: int,
        down_dims: tuple[int, ...],
        kernel: int = 5,
        groups: int = 8,
        step_dim: int = 128,
        film_scale: bool = True,
    ) -> None:
        super().__init__()
        self.step_encoder = nn.Sequential(
            SinusoidalPosEmb(step_dim),
            nn.Linear(step_dim, 4 * step_dim),
            nn.Mish(),
            nn.Linear(4 * step_dim, step_dim),
        )
        c = step_dim + cond_dim
        kw = {"cond_dim": c, "kernel": kernel, "groups": groups, "film_scale": film_scale}
        in_out = list(zip((action_dim, *down_dims[:-1]), down_dims, strict=True))
        self.down = nn.ModuleList()
        for i, (cin, cout) in enumerate(in_out):
            last = i == len(in_out) - 1
            self.down.append(
                nn.ModuleList(
                    [
                        CondResBlock(cin, cout, **kw),
                        CondResBlock(cout, cout, **kw),
                        nn.Identity() if last else nn.Conv1d(cout, cout, 3, 2, 1),
                    ]
                )
            )
        mid = down_dims[-1]
        self.mid = nn.ModuleList([CondResBlock(mid, mid, **kw), CondResBlock(mid, mid, **kw)])
        self.up = nn.ModuleList()
        for cout, cin in reversed(in_out[1:]):
            self.up.append(
                nn.ModuleList(
                    [
                        CondResBlock(2 * cin, cout, **kw),  # 2x: the encoder's skip connection
                        CondResBlock(cout, cout, **kw),
                        nn.ConvTranspose1d(cout, cout, 4, 2, 1),
                    ]
                )
            )
        self.final = nn.Sequential(
            _conv_block(down_dims[0], down_dims[0], kernel, groups),
            nn.Conv1d(down_dims[0], action_dim, 1),
        )

    def forward(self, x: torch.Tensor, step: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        x = x.transpose(1, 2)  # (B, A, T): channels first for Conv1d
        c = torch.cat([self.step_encoder(step), cond], dim=-1)
        skips = []
        for res1, res2, down in self.down:
            x = res2(res1(x, c), c)
            skips.append(x)
            x = down(x)
        for block in self.mid:
            x = block(x, c)
        for res1, res2, up in self.up:
            x = up(res2(res1(torch.cat([x, skips.pop()], dim=1), c), c))
        return self.final(x).transpose(1, 2)
