"""Variance schedules β_1..β_N (entry i−1 of every array belongs to diffusion step i)."""

from __future__ import annotations

import math

import torch


def cosine_betas(n_steps: int, s: float = 0.008, max_beta: float = 0.999) -> torch.Tensor:
    """Nichol & Dhariwal: ᾱ(t) = cos²((t/N + s)/(1 + s)·π/2), β_i = 1 − ᾱ_i/ᾱ_{i−1}."""
    t = torch.arange(n_steps + 1, dtype=torch.float64) / n_steps
    f = torch.cos((t + s) / (1 + s) * math.pi / 2) ** 2
    return (1 - f[1:] / f[:-1]).clamp(max=max_beta)


def linear_betas(n_steps: int, start: float = 1e-4, end: float = 2e-2) -> torch.Tensor:
    """Ho et al.: β linear in i, rescaled so that N = 1000 gives (1e-4, 2e-2)."""
    scale = 1000.0 / n_steps
    return torch.linspace(start * scale, min(end * scale, 0.999), n_steps, dtype=torch.float64)


SCHEDULES = {"cosine": cosine_betas, "linear": linear_betas}


def make_betas(n_steps: int | None, schedule: str = "cosine",
               betas: torch.Tensor | None = None) -> torch.Tensor:
    if betas is not None:
        betas = torch.as_tensor(betas, dtype=torch.float64)
        if betas.ndim != 1 or len(betas) == 0 or not bool(((betas > 0) & (betas < 1)).all()):
            raise ValueError("betas must be a non-empty 1-D tensor with values in (0, 1).")
        return betas
    if n_steps is None or int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"n_steps must be a positive integer, got {n_steps}.")
    if schedule not in SCHEDULES:
        raise ValueError(f"unknown schedule {schedule!r}; choose one of {sorted(SCHEDULES)} "
                         "or pass betas=tensor.")
    return SCHEDULES[schedule](int(n_steps))
