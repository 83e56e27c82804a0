"""What every diffusion LightningModule here shares: config as hyperparameters, the
denoiser with its EMA copy (Diffuser's schedule), Adam, and a guarded loss log."""

from __future__ import annotations

from typing import Any, ClassVar

import lightning as L
import torch
from omegaconf import OmegaConf

from hdiff.nets import EMA
from hdiff.tasks import Task, get_task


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
        return torch.optim.Adam(self.denoiser.parameters(), lr=self.config["optim"]["lr"])
