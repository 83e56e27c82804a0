"""Diffuser's temporal UNet over trajectories, with an optional conditioning vector.

Architecture (Janner et al. 2022, "Planning with Diffusion"; facts in REFERENCE §3):

* Every convolution block is ``Conv1d(kernel 5) -> GroupNorm(8) -> Mish`` over time.
* The diffusion step ``t`` becomes a sinusoidal embedding of size ``dim`` passed through
  ``Linear(dim, 4 dim) -> Mish -> Linear(4 dim, dim)``.
* Each level holds two residual temporal blocks. A block computes
  ``h = conv_2(conv_1(x) + W e) + R x``, where ``e`` is the embedding (through Mish and a
  linear map ``W`` to the block's channels) and ``R`` is a 1x1 conv or the identity.
* Downsampling is a stride-2 conv (kernel 3); upsampling is a transposed conv (kernel 4,
  stride 2). Two mid blocks run at the coarsest level. Each decoder level concatenates the
  encoder's output at the same resolution (skip connection). A final conv block plus a 1x1
  conv maps back to ``transition_dim``.

Conditioning: a ``(B, cond_dim)`` feature vector goes through its own
``Linear(cond_dim, 4 dim) -> Mish -> Linear(4 dim, dim)`` and is **added to the time
embedding**, ``e = MLP_t(sin(t)) + MLP_c(cond)``, so every residual block sees it as a
per-channel shift. This is how KeyCond and hgpmp inject key-state features.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn


class SinusoidalEmbedding(nn.Module):
    """``emb(t) = [sin(t w_k), cos(t w_k)]`` with ``w_k = 10000^{-k/(d/2-1)}``, k < d/2."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        if dim < 4 or dim % 2:
            raise ValueError(f"sinusoidal embedding size must be even and >= 4, got {dim}")
        half = dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half) / (half - 1))
        self.register_buffer("freqs", freqs, persistent=False)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        arg = t.to(self.freqs.dtype)[:, None] * self.freqs[None, :]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


class ConvBlock(nn.Module):
    """``Conv1d -> GroupNorm -> Mish`` on ``(B, C, H)``; the conv keeps the length."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int, n_groups: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2),
            nn.GroupNorm(n_groups, c_out),
            nn.Mish(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ResidualTemporalBlock(nn.Module):
    """``h = conv_2(conv_1(x) + W Mish(e)) + R x`` (embedding added between the convs)."""

    def __init__(self, c_in: int, c_out: int, emb_dim: int, kernel_size: int, n_groups: int):
        super().__init__()
        self.conv1 = ConvBlock(c_in, c_out, kernel_size, n_groups)
        self.conv2 = ConvBlock(c_out, c_out, kernel_size, n_groups)
        self.emb = nn.Sequential(nn.Mish(), nn.Linear(emb_dim, c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        h = self.conv1(x) + self.emb(emb)[:, :, None]
        return self.conv2(h) + self.skip(x)


def _embedding_mlp(c_in: int, dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(c_in, 4 * dim), nn.Mish(), nn.Linear(4 * dim, dim))


class TemporalUnet(nn.Module):
    """Diffuser's temporal UNet: ``(B, H, transition_dim) -> (B, H, out_dim)``.

    Args:
        transition_dim: channels per time step (state dimension of the trajectory).
        out_dim: output channels (default ``transition_dim``); e.g. the white-noise width of
            a marginalised GP prior under ε-prediction.
        dim: base channel count; level ``l`` has ``dim * dim_mults[l]`` channels.
        dim_mults: channel multipliers; ``len(dim_mults) - 1`` halvings of the horizon, so
            ``H`` must be divisible by ``2 ** (len(dim_mults) - 1)``.
        cond_dim: size of the optional conditioning vector (0: no conditioning path).
        kernel_size: temporal kernel of the conv blocks (odd).
        n_groups: GroupNorm groups; must divide every level's channel count.
        zero_output: start the output layer at zero, so the untrained net outputs 0 (a
            residual head then starts at its base, e.g. hgpmp's GP mean ξ).
    """

    def __init__(
        self,
        transition_dim: int,
        dim: int = 32,
        dim_mults: Sequence[int] = (1, 4, 8),
        cond_dim: int = 0,
        kernel_size: int = 5,
        n_groups: int = 8,
        out_dim: int | None = None,
        zero_output: bool = False,
    ) -> None:
        super().__init__()
        dim_mults = tuple(int(m) for m in dim_mults)
        if transition_dim < 1:
            raise ValueError(f"transition_dim must be >= 1, got {transition_dim}")
        if not dim_mults or min(dim_mults) < 1:
            raise ValueError(f"dim_mults must be non-empty positive integers, got {dim_mults}")
        if kernel_size < 1 or kernel_size % 2 == 0:
            raise ValueError(f"kernel_size must be odd so the length is kept, got {kernel_size}")
        if cond_dim < 0:
            raise ValueError(f"cond_dim must be >= 0 (0 disables conditioning), got {cond_dim}")
        widths = [dim * m for m in dim_mults]
        bad = [w for w in widths if w % n_groups]
        if bad:
            raise ValueError(
                f"n_groups={n_groups} must divide every level width {widths}; "
                "pick dim as a multiple of n_groups"
            )
        self.transition_dim = transition_dim
        self.cond_dim = cond_dim
        self.n_down = len(dim_mults) - 1

        self.time_mlp = nn.Sequential(SinusoidalEmbedding(dim), _embedding_mlp(dim, dim))
        self.cond_mlp = _embedding_mlp(cond_dim, dim) if cond_dim > 0 else None

        def block(c_in: int, c_out: int) -> ResidualTemporalBlock:
            return ResidualTemporalBlock(c_in, c_out, dim, kernel_size, n_groups)

        chans = [transition_dim, *widths]
        self.down = nn.ModuleList()
        for level, (c_in, c_out) in enumerate(zip(chans[:-1], chans[1:], strict=True)):
            is_last = level == self.n_down
            resample = nn.Identity() if is_last else nn.Conv1d(c_out, c_out, 3, 2, 1)
            self.down.append(nn.ModuleList([block(c_in, c_out), block(c_out, c_out), resample]))

        self.mid = nn.ModuleList([block(widths[-1], widths[-1]), block(widths[-1], widths[-1])])

        # decoder level l (coarse to fine) takes width[l+1] ++ skip(width[l+1]) -> width[l]
        self.up = nn.ModuleList()
        for c_out, c_in in reversed(list(zip(widths[:-1], widths[1:], strict=True))):
            self.up.append(
                nn.ModuleList(
                    [
                        block(2 * c_in, c_out),
                        block(c_out, c_out),
                        nn.ConvTranspose1d(c_out, c_out, 4, 2, 1),
                    ]
                )
            )

        self.final = nn.Sequential(
            ConvBlock(widths[0], widths[0], kernel_size, n_groups),
            nn.Conv1d(widths[0], transition_dim if out_dim is None else out_dim, 1),
        )
        if zero_output:
            nn.init.zeros_(self.final[-1].weight)
            nn.init.zeros_(self.final[-1].bias)

    def check_horizon(self, horizon: int) -> None:
        """Raise ``ValueError`` unless ``horizon`` is divisible by ``2 ** n_down``."""
        factor = 2**self.n_down
        if horizon < factor or horizon % factor:
            raise ValueError(
                f"horizon {horizon} must be a positive multiple of {factor} "
                f"(2**(len(dim_mults)-1)); choose e.g. {max(factor, horizon // factor * factor)}"
            )

    def forward(
        self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Denoiser output for trajectories ``x`` (B, H, D) at diffusion steps ``t`` (B,)."""
        if x.ndim != 3 or x.shape[-1] != self.transition_dim:
            raise ValueError(
                f"x must have shape (B, H, {self.transition_dim}), got {tuple(x.shape)}"
            )
        self.check_horizon(x.shape[1])
        if t.shape != (x.shape[0],):
            raise ValueError(f"t must have shape ({x.shape[0]},), got {tuple(t.shape)}")
        emb = self.time_mlp(t)
        if self.cond_mlp is None:
            if cond is not None:
                raise ValueError("cond given but the UNet was built with cond_dim=0; set cond_dim")
        else:
            if cond is None or cond.shape != (x.shape[0], self.cond_dim):
                got = None if cond is None else tuple(cond.shape)
                raise ValueError(f"cond must have shape ({x.shape[0]}, {self.cond_dim}), got {got}")
            emb = emb + self.cond_mlp(cond)

        h = x.transpose(1, 2)
        skips = []
        for res1, res2, downsample in self.down:
            h = res2(res1(h, emb), emb)
            skips.append(h)
            h = downsample(h)
        for res in self.mid:
            h = res(h, emb)
        # the finest encoder output is not used as a skip (Diffuser's layout)
        for (res1, res2, upsample), skip in zip(self.up, reversed(skips[1:]), strict=True):
            h = res2(res1(torch.cat([h, skip], dim=1), emb), emb)
            h = upsample(h)
        return self.final(h).transpose(1, 2)
