"""What every diffusion LightningModule here shares: config as hyperparameters, the
denoiser with its EMA copy (Diffuser's schedule), Adam with an optional learning-rate
schedule, and a guarded loss log.

Learning-rate schedules (``config["optim"]["lr_schedule"]``, absent: constant), as the
factor on the base rate at optimiser step t of T::

    constant:  1
    cosine:    (1 + cos(pi * min(t, T) / T)) / 2       (1 at t = 0, 0 at t = T)
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import lightning as L
import torch
from omegaconf import OmegaConf

from hdiff.nets import EMA
from hdiff.tasks import Task, get_task


def _constant(_step: int, _total: int) -> float:
    return 1.0


def _cosine(step: int, total: int) -> float:
    return 0.5 * (1.0 + math.cos(math.pi * min(step, total) / total))


#: factor on the base learning rate at optimiser step t of T (module docstring)
LR_SCHEDULES = {"constant": _constant, "cosine": _cosine}


class DiffusionModule(L.LightningModule):
    """Subclasses build ``self.denoiser`` and then call :meth:`_init_ema`."""

    #: whether there is a network to fit (a learning-free method sets False)
    trainable: ClassVar[bool] = True

    def __init__(self, config: dict[str, Any]):
        super().__init__()
        self.save_hyperparameters({"config": config})
        self.config = config
        self.task: Task = get_task(OmegaConf.create(config["task"]))

    def _init_ema(self) -> None:
        ema = self.config["optim"]["ema"]
        self.ema = EMA(self.denoiser, decay=ema["decay"], update_every=ema["every"],
                       start_step=ema["start"])

    def _log_loss(self, name: str, loss: torch.Tensor) -> torch.Tensor:
        if not torch.isfinite(loss):
            raise FloatingPointError(
                f"non-finite {name} at step {self.global_step}; the last checkpoint is kept. "
                "Lower the learning rate or check the dataset for NaNs.")
        self.log(name, loss, prog_bar=True)
        return loss

    def on_train_batch_end(self, *_args) -> None:
        self.ema.update(self.denoiser, self.global_step)

    def configure_optimizers(self):
        optim = self.config["optim"]
        adam = torch.optim.Adam(self.denoiser.parameters(), lr=optim["lr"])
        schedule = optim.get("lr_schedule")
        if schedule is None:
            return adam
        factor, total = LR_SCHEDULES[schedule["kind"]], int(schedule["steps"])
        scheduler = torch.optim.lr_scheduler.LambdaLR(adam, lambda t: factor(t, total))
        return {"optimizer": adam,
                "lr_scheduler": {"scheduler": scheduler, "interval": "step", "frequency": 1}}
