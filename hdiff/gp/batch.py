"""A batch of priors in which each sample may have its own timing configuration.

Samples are grouped by covariance (same timings, dims and K_y); each group is one
:class:`~hdiff.gp.GPPrior` (or positions view) with a batched mean, so a batch whose
key states all share timings costs a single banded factor.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property

import numpy as np
import torch

from hdiff.gp.prior import GPPrior


class PriorBatch:
    """Sample b of the batch follows ``groups[g]`` where ``b in index[g]``."""

    def __init__(self, groups: list, index: list[np.ndarray]):
        self.groups, self.index = groups, [torch.as_tensor(i, dtype=torch.long) for i in index]
        self.size = sum(len(i) for i in index)
        first = groups[0]
        self.horizon, self.d, self.noise_dim = first.horizon, first.d, first.noise_dim

    def _gather(self, fn: Callable, tail: tuple[int, ...]) -> torch.Tensor:
        out = None
        for g, idx in zip(self.groups, self.index, strict=True):
            val = fn(g, idx)
            if out is None:
                out = torch.empty((self.size,) + tail, dtype=val.dtype, device=val.device)
            out[idx.to(val.device)] = val
        return out

    @cached_property
    def mean(self) -> torch.Tensor:
        """ξ per sample, gathered once: the loss, the residual base and every reverse step
        read it."""
        return self._gather(lambda g, i: g.mean.reshape(-1, self.horizon, self.d).expand(
            len(i), -1, -1), (self.horizon, self.d))

    @cached_property
    def mean_precision(self) -> torch.Tensor:
        return self._gather(lambda g, i: torch.full((len(i),), g.mean_precision,
                                                    dtype=torch.float64), ())

    def sample_noise(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        if n != self.size:
            raise ValueError(f"a PriorBatch of {self.size} samples draws exactly one noise per "
                             f"sample; asked for {n}.")
        return self._gather(lambda g, i: g.sample_noise(len(i), generator),
                            (self.horizon, self.d))

    def scale_noise(self, z: torch.Tensor) -> torch.Tensor:
        return self._gather(lambda g, i: g.scale_noise(z[i.to(z.device)]),
                            (self.horizon, self.d))

    def mahalanobis(self, v: torch.Tensor) -> torch.Tensor:
        return self._gather(lambda g, i: g.mahalanobis(v[i.to(v.device)]), ())

    def map(self, fn: Callable) -> PriorBatch:
        """Apply ``fn`` (e.g. ``lambda p: p.affine(a, b)``) to every group."""
        return PriorBatch([fn(g) for g in self.groups], [i.numpy() for i in self.index])


def condition_batch(prior: GPPrior, times, values, obs_var, dims=None) -> PriorBatch:
    """Condition ``prior`` per sample: times (B, n), values (B, n, m), obs_var (B, n, m).

    Rows with identical times and variances share one posterior covariance (one factor,
    served from the cache on later batches).
    """
    times = np.asarray(times.cpu() if isinstance(times, torch.Tensor) else times)
    values = np.asarray(values.cpu() if isinstance(values, torch.Tensor) else values)
    obs_var = np.asarray(obs_var.cpu() if isinstance(obs_var, torch.Tensor) else obs_var)
    if times.ndim != 2 or values.ndim != 3 or obs_var.shape != values.shape:
        raise ValueError(f"condition_batch expects times (B, n), values (B, n, m) and obs_var "
                         f"(B, n, m); got {times.shape}, {values.shape}, {obs_var.shape}.")
    keys: dict[bytes, list[int]] = {}
    for b in range(times.shape[0]):
        k = times[b].astype(np.int64).tobytes() + obs_var[b].astype(np.float64).tobytes()
        keys.setdefault(k, []).append(b)
    groups, index = [], []
    for rows in keys.values():
        r = np.asarray(rows)
        groups.append(prior.condition(times[r[0]], values[r], obs_var[r[0]], dims=dims))
        index.append(r)
    return PriorBatch(groups, index)
