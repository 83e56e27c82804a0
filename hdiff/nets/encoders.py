"""Small MLP encoders for the UNet's conditioning vector.

* :class:`MLP` maps a task vector ``(B, c)`` (start, goal, ...) to features; it is the
  upper level's task encoder.  With ``n_freqs = k > 0`` it first expands each normalised
  input x to ``[x, sin(pi f x), cos(pi f x)]``, ``f = 1, 2, ..., 2^(k-1)`` (Fourier
  features: a maze's walls make the keys a high-frequency function of start and goal).
* :class:`KeyEncoder` is the paper's "lightweight MLP over (Y, C)" (Sec. V-B) shared by
  Diffuser + KeyCond and hgpmp. Each key ``j`` with value ``y_j`` (normalised, m values)
  at time index ``c_j`` becomes the token

      ``[y_j, c_j / (H - 1), sin(pi f c_j / (H - 1)), cos(pi f c_j / (H - 1)), w_j]``,
      ``f = 1, 2, 4, ..., 2^(n_freqs - 1)``,

  where ``w_j`` (m values) is the optional observation mask or variance. The ``n`` tokens
  are concatenated in key order and passed through an MLP to ``(B, out_dim)``.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class MLP(nn.Module):
    """Optional Fourier features, then ``Linear -> Mish`` repeated ``n_layers`` times and a
    linear map to ``out_dim`` (module docstring)."""

    def __init__(self, in_dim: int, out_dim: int, hidden: int = 128, n_layers: int = 2,
                 n_freqs: int = 0) -> None:
        super().__init__()
        if min(in_dim, out_dim, hidden) < 1 or n_layers < 1 or n_freqs < 0:
            raise ValueError(
                f"MLP needs positive sizes, n_layers >= 1 and n_freqs >= 0, got in_dim={in_dim}, "
                f"out_dim={out_dim}, hidden={hidden}, n_layers={n_layers}, n_freqs={n_freqs}"
            )
        self.in_dim = in_dim
        self.out_dim = out_dim
        self.register_buffer("freqs", math.pi * 2.0 ** torch.arange(n_freqs), persistent=False)
        layers: list[nn.Module] = []
        width = in_dim * (1 + 2 * n_freqs)
        for _ in range(n_layers):
            layers += [nn.Linear(width, hidden), nn.Mish()]
            width = hidden
        layers.append(nn.Linear(width, out_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 2 or x.shape[1] != self.in_dim:
            raise ValueError(f"MLP input must have shape (B, {self.in_dim}), got {tuple(x.shape)}")
        if len(self.freqs):
            phase = (x[..., None] * self.freqs).flatten(1)
            x = torch.cat([x, torch.sin(phase), torch.cos(phase)], dim=-1)
        return self.net(x)


class KeyEncoder(nn.Module):
    """Features of key states ``Y`` (B, n, m) at time indices ``C`` (B, n) -> (B, out_dim).

    Args:
        n_keys: number of key states ``n``.
        key_dim: values per key ``m``.
        horizon: trajectory length ``H``; times must lie in ``[0, H - 1]``.
        hidden: MLP width.
        out_dim: feature size (the UNet's ``cond_dim``).
        n_freqs: sinusoidal frequencies per time index (0: the scalar ``c / (H - 1)`` only).
        with_mask: whether a per-value mask/variance ``(B, n, m)`` is part of the input.
    """

    def __init__(
        self,
        n_keys: int,
        key_dim: int,
        horizon: int,
        hidden: int = 128,
        out_dim: int = 64,
        n_freqs: int = 4,
        with_mask: bool = False,
    ) -> None:
        super().__init__()
        if n_keys < 1 or key_dim < 1:
            raise ValueError(f"n_keys and key_dim must be >= 1, got {n_keys}, {key_dim}")
        if horizon < 2:
            raise ValueError(f"horizon must be >= 2 to normalise key times, got {horizon}")
        if n_freqs < 0:
            raise ValueError(f"n_freqs must be >= 0, got {n_freqs}")
        self.n_keys, self.key_dim, self.horizon = n_keys, key_dim, horizon
        self.with_mask = with_mask
        self.register_buffer(
            "freqs", math.pi * 2.0 ** torch.arange(n_freqs, dtype=torch.float32), persistent=False
        )
        token = key_dim * (2 if with_mask else 1) + 1 + 2 * n_freqs
        self.mlp = MLP(n_keys * token, out_dim, hidden=hidden, n_layers=2)
        self.out_dim = out_dim

    def forward(
        self, values: torch.Tensor, times: torch.Tensor, mask: torch.Tensor | None = None
    ) -> torch.Tensor:
        b = values.shape[0]
        if values.shape[1:] != (self.n_keys, self.key_dim) or values.ndim != 3:
            raise ValueError(
                f"key values must have shape (B, {self.n_keys}, {self.key_dim}), "
                f"got {tuple(values.shape)}"
            )
        if times.shape != (b, self.n_keys):
            raise ValueError(
                f"key times must have shape ({b}, {self.n_keys}), got {tuple(times.shape)}"
            )
        if times.dtype.is_floating_point:
            raise ValueError("key times must be integer time indices (torch.long), not floats")
        if bool((times < 0).any()) or bool((times >= self.horizon).any()):
            raise ValueError(f"key times must lie in [0, {self.horizon - 1}] (the horizon)")
        if self.with_mask != (mask is not None):
            need = "requires" if self.with_mask else "was built without"
            raise ValueError(f"KeyEncoder {need} a mask; set with_mask to match the input")
        s = (times.to(values.dtype) / (self.horizon - 1))[..., None]
        parts = [values, s, torch.sin(s * self.freqs), torch.cos(s * self.freqs)]
        if mask is not None:
            if mask.shape != values.shape:
                raise ValueError(
                    f"mask must match values {tuple(values.shape)}, got {tuple(mask.shape)}"
                )
            parts.append(mask.to(values.dtype))
        return self.mlp(torch.cat(parts, dim=-1).reshape(b, -1))
