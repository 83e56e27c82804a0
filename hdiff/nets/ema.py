"""Exponential moving average of a model's weights on Diffuser's schedule.

Every ``update_every`` optimiser steps: before ``start_step`` the average is reset to the
model (a copy); from ``start_step`` on, each floating-point tensor is averaged

    ``theta_ema <- decay * theta_ema + (1 - decay) * theta``

(Diffuser: decay 0.995, every 10 steps, from step 2000). Non-float buffers are copied.

``EMA`` is an ``nn.Module`` holding a frozen copy in ``.module``: made an attribute of a
``LightningModule`` it moves with ``.to(device)`` and is saved in checkpoints through
``state_dict``. Build the optimiser from the online network's parameters, not from
``self.parameters()`` of the owner, so the frozen copy never reaches it.
"""

from __future__ import annotations

import copy

import torch
from torch import nn


class EMA(nn.Module):
    """Frozen weight average of ``model``; call :meth:`update` after every optimiser step."""

    def __init__(
        self,
        model: nn.Module,
        decay: float = 0.995,
        update_every: int = 10,
        start_step: int = 2000,
    ) -> None:
        super().__init__()
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"EMA decay must lie in [0, 1), got {decay}")
        if update_every < 1 or start_step < 0:
            raise ValueError(
                f"EMA needs update_every >= 1 and start_step >= 0, got {update_every}, {start_step}"
            )
        self.decay, self.update_every, self.start_step = decay, update_every, start_step
        self.module = copy.deepcopy(model).eval()
        self.module.requires_grad_(False)

    @torch.no_grad()
    def update(self, model: nn.Module, step: int) -> None:
        """Apply the schedule at optimiser step ``step`` (0-based count of finished steps)."""
        if step % self.update_every:
            return
        decay = 0.0 if step < self.start_step else self.decay
        online = model.state_dict()
        for name, avg in self.module.state_dict().items():
            new = online[name].detach()
            if avg.dtype.is_floating_point:
                avg.lerp_(new.to(avg.dtype), 1.0 - decay)
            else:
                avg.copy_(new)

    def forward(self, *args, **kwargs):
        """Run the averaged model."""
        return self.module(*args, **kwargs)
