"""Per-dimension min–max normaliser to [−1, 1]: x' = a x + b, a = 2/(max − min).

Its parameters are buffers, so they are saved with the model; the GP prior moves to the
same coordinates with :meth:`hdiff.gp.GPPrior.affine` (K → D K D).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn


class MinMaxNormalizer(nn.Module):
    def __init__(self, low, high, eps: float = 1e-6):
        super().__init__()
        low = torch.as_tensor(np.asarray(low), dtype=torch.float32)
        high = torch.as_tensor(np.asarray(high), dtype=torch.float32)
        if low.shape != high.shape or low.ndim != 1:
            raise ValueError(f"normaliser bounds must be two 1-D arrays of one shape, got "
                             f"{tuple(low.shape)} and {tuple(high.shape)}.")
        if not bool(torch.isfinite(low).all() and torch.isfinite(high).all()):
            raise ValueError("normaliser bounds are not finite: the dataset contains NaN/inf; "
                             "regenerate it with hdiff-datagen.")
        span = (high - low).clamp(min=eps)
        self.register_buffer("scale", 2.0 / span)
        self.register_buffer("shift", -1.0 - 2.0 * low / span)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.scale.to(x) + self.shift.to(x)

    def inverse(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.shift.to(x)) / self.scale.to(x)

    def select(self, dims) -> tuple[torch.Tensor, torch.Tensor]:
        """(a, b) restricted to ``dims``."""
        idx = torch.as_tensor(list(dims), dtype=torch.long)
        return self.scale[idx], self.shift[idx]
