"""The upper level (Alg. 1): an isotropic DDPM over the task's key-state target.

Maze2D: the waypoints Y at fixed times C, shape (n_wp, 4); KUKA: the contact-flag
trajectory (H,), from which C comes.  The denoiser (``model.net``: ``key_mlp`` or
``key_transformer`` from :mod:`hdiff.nets.keynets`, or Diffuser's ``temporal_unet``)
runs over the target's leading axis and sees the task vector ``upper_cond`` (start and
goal; initial joints and blocks) through an MLP encoder.  Always N(0, I) noise (paper
Sec. V-B).  After training, :mod:`hdiff.pipeline.upper_report` measures its errors on
held-out windows and stores them as ``config["calibration"]`` (the lower level's K_y).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from hdiff.diffusion import StructuredDiffusion
from hdiff.nets import MLP, build_net, build_unet
from hdiff.planners.module import DiffusionModule
from hdiff.planners.normalizer import MinMaxNormalizer


def as_sequence(target: torch.Tensor) -> torch.Tensor:
    """(B, L) → (B, L, 1); (B, L, c) unchanged."""
    return target.unsqueeze(-1) if target.ndim == 2 else target


def build_upper_net(node: dict[str, Any], length: int, channels: int, cond_dim: int
                    ) -> nn.Module:
    """The upper level's denoiser from its config node (``kind`` default temporal_unet)."""
    node = dict(node)
    if node.get("kind", "temporal_unet") == "temporal_unet":
        unet = build_unet(node, transition_dim=channels, cond_dim=cond_dim)
        unet.check_horizon(length)
        return unet
    return build_net(node, length=length, channels=channels, cond_dim=cond_dim)


class UpperDenoiser(nn.Module):
    def __init__(self, unet: nn.Module, cond: MLP):
        super().__init__()
        self.net, self.cond = unet, cond

    def forward(self, x, i, cond):
        return self.net(x, i, self.cond(cond))


class UpperPlanner(DiffusionModule):
    name = "upper"

    def __init__(self, config: dict[str, Any]):
        super().__init__(config)
        model, stats = config["model"], config["stats"]
        # per channel of the target sequence (waypoint dims; the flag)
        self.target_norm = MinMaxNormalizer(stats["upper_min"], stats["upper_max"])
        self.cond_norm = MinMaxNormalizer(stats["cond_min"], stats["cond_max"], eps=1e-2)
        self.target_shape = tuple(stats["upper_shape"])
        channels = self.target_shape[-1] if len(self.target_shape) == 2 else 1
        cond = MLP(len(stats["cond_min"]), model["cond_dim"], hidden=model["cond_hidden"],
                   n_freqs=int(model.get("cond_freqs", 0)))
        net = build_upper_net(model["net"], self.target_shape[0], channels, model["cond_dim"])
        self.denoiser = UpperDenoiser(net, cond)
        self.diffusion = StructuredDiffusion(model["n_steps"], model.get("schedule", "cosine"),
                                             prediction=model.get("prediction", "eps"))
        self._init_ema()

    @property
    def calibration(self) -> dict[str, Any] | None:
        """The measured key-state errors (set after training), or None."""
        return self.config.get("calibration")

    def training_step(self, batch: dict[str, torch.Tensor], _idx: int) -> torch.Tensor:
        return self._log_loss("upper/loss", self.loss(batch))

    def loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The DDPM loss of a batch (noise N(0, I), a uniform step i per item)."""
        x0 = self.target_norm(as_sequence(batch["upper_target"]))
        cond = self.cond_norm(batch["upper_cond"])
        n = x0.shape[0]
        i = torch.randint(1, self.diffusion.n_steps + 1, (n,), device=x0.device)
        noise = torch.randn_like(x0)
        x_i = self.diffusion.q_sample(x0, i, None, noise=noise)
        return self.diffusion.loss(self.denoiser(x_i, i, cond), x0, i, None, noise=noise).mean()

    @torch.no_grad()
    def sample(self, upper_cond: np.ndarray, generator: torch.Generator | None = None,
               sample_steps: int | None = None, eta: float = 1.0) -> np.ndarray:
        """Upper-level targets in world units, shape (B, *target_shape): the full ancestral
        chain, or with ``sample_steps=k`` DDIM (K = I, noise scale ``eta``) over k strided
        steps, i.e. k denoiser calls.  η = 1 is DDPM's ancestral step on the strided
        schedule; η = 0 is deterministic, and on Maze2D puts more waypoints in walls
        (held-out windows, ``hdiff-bench sampling``)."""
        cond = self.cond_norm(torch.as_tensor(upper_cond, dtype=torch.float32,
                                              device=self.device))
        n = cond.shape[0]
        length = self.target_shape[0]
        channels = self.target_shape[-1] if len(self.target_shape) == 2 else 1
        net = self.ema.module
        x = self.diffusion.p_sample_loop(lambda x, i: net(x, i, cond), None, n=n,
                                         shape=(length, channels), generator=generator,
                                         clip=1.0, device=self.device,
                                         sample_steps=sample_steps, eta=eta)
        world = self.target_norm.inverse(x)
        return world.reshape((n, *self.target_shape)).cpu().numpy()
