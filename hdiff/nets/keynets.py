"""Denoisers for a short set of key states (the upper level's target), ``(B, L, c) -> (B, L, c)``.

Both see the diffusion step ``i`` and a condition vector ``cond`` (B, k) (the encoded task:
start and goal, or initial joints and blocks) at every key, not only as a global bias:

* :class:`KeyMLP` flattens the L keys, concatenates ``[x, emb(i), cond]`` and maps them
  through residual Mish blocks (LayerNorm) back to L·c values; every output key depends
  on every input key and on the condition.
* :class:`KeyTransformer` embeds each key as a token, adds a learned position embedding
  and ``W [emb(i), cond]`` to every token (and prepends it as a token of its own), then
  runs pre-norm Transformer encoder layers (Lu et al. 2025 found transformer denoisers
  ahead of UNets for diffusion planners).

The output layer starts at zero, so an untrained denoiser predicts ε̂ = 0.
"""

from __future__ import annotations

import torch
from torch import nn

from hdiff.nets.unet import SinusoidalEmbedding


def _zero(layer: nn.Linear) -> nn.Linear:
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)
    return layer


class _ResBlock(nn.Module):
    def __init__(self, width: int):
        super().__init__()
        self.net = nn.Sequential(nn.LayerNorm(width), nn.Linear(width, width), nn.Mish(),
                                 nn.Linear(width, width))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return h + self.net(h)


def _check(length: int, channels: int, cond_dim: int, width: int) -> None:
    if min(length, channels, width) < 1 or cond_dim < 0:
        raise ValueError(f"key denoiser needs positive length, channels and width, got "
                         f"length={length}, channels={channels}, width={width}, "
                         f"cond_dim={cond_dim}")


class KeyMLP(nn.Module):
    """MLP denoiser over the flattened key set (see the module docstring)."""

    def __init__(self, length: int, channels: int, cond_dim: int, hidden: int = 256,
                 n_blocks: int = 3, time_dim: int = 32):
        super().__init__()
        _check(length, channels, cond_dim, hidden)
        self.length, self.channels = length, channels
        self.time = SinusoidalEmbedding(time_dim)
        self.inp = nn.Linear(length * channels + time_dim + cond_dim, hidden)
        self.blocks = nn.Sequential(*[_ResBlock(hidden) for _ in range(n_blocks)])
        self.out = nn.Sequential(nn.LayerNorm(hidden), nn.Mish(),
                                 _zero(nn.Linear(hidden, length * channels)))

    def forward(self, x: torch.Tensor, i: torch.Tensor, cond: torch.Tensor | None = None
                ) -> torch.Tensor:
        b = x.shape[0]
        parts = [x.reshape(b, -1), self.time(i)]
        if cond is not None:
            parts.append(cond)
        h = self.blocks(self.inp(torch.cat(parts, dim=-1)))
        return self.out(h).reshape(b, self.length, self.channels)


class KeyTransformer(nn.Module):
    """Transformer denoiser over key tokens (see the module docstring)."""

    def __init__(self, length: int, channels: int, cond_dim: int, width: int = 128,
                 n_layers: int = 3, n_heads: int = 4, time_dim: int = 32):
        super().__init__()
        _check(length, channels, cond_dim, width)
        self.time = SinusoidalEmbedding(time_dim)
        self.inp = nn.Linear(channels, width)
        self.pos = nn.Parameter(torch.randn(1, length + 1, width) * 0.02)
        self.ctx = nn.Sequential(nn.Linear(time_dim + cond_dim, width), nn.Mish(),
                                 nn.Linear(width, width))
        layer = nn.TransformerEncoderLayer(width, n_heads, 4 * width, dropout=0.0,
                                           activation="gelu", batch_first=True,
                                           norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, n_layers, enable_nested_tensor=False)
        self.out = nn.Sequential(nn.LayerNorm(width), _zero(nn.Linear(width, channels)))

    def forward(self, x: torch.Tensor, i: torch.Tensor, cond: torch.Tensor | None = None
                ) -> torch.Tensor:
        parts = [self.time(i)] if cond is None else [self.time(i), cond]
        ctx = self.ctx(torch.cat(parts, dim=-1))[:, None]
        tokens = torch.cat([ctx, self.inp(x) + ctx], dim=1) + self.pos
        return self.out(self.encoder(tokens)[:, 1:])
