"""The upper level's learning-rate schedule (``experiment.upper.lr_schedule``;
hdiff/planners/module.py): the cosine factor (1 + cos(pi t / T)) / 2 step by step, the
default leaves every earlier run's config (its identity) unchanged, a bad name is refused,
and a real smoke training ends its upper level at learning rate 0."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from hdiff.cli import CONF_DIR
from hdiff.pipeline.config import upper_config, validate
from hdiff.planners.module import DiffusionModule

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
TRAIN = str(Path(sys.executable).parent / "hdiff-train")


def compose_train(*over: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=["task=maze2d_umaze", "experiment=smoke",
                                           "method=hgpmp", *over])


class Tiny(DiffusionModule):
    def __init__(self, config):
        super().__init__(config)
        self.denoiser = torch.nn.Linear(2, 2)
        self._init_ema()


def learning_rates(module: DiffusionModule, n: int) -> list[float]:
    """The learning rate of each of n optimiser steps, stepped as Lightning does
    (``interval: step``)."""
    out = module.configure_optimizers()
    if isinstance(out, torch.optim.Optimizer):
        adam, scheduler = out, None
    else:
        assert out["lr_scheduler"]["interval"] == "step"
        adam, scheduler = out["optimizer"], out["lr_scheduler"]["scheduler"]
    rates = []
    for _ in range(n):
        rates.append(adam.param_groups[0]["lr"])
        adam.step()
        if scheduler is not None:
            scheduler.step()
    return rates


def test_cosine_follows_its_formula_and_ends_at_zero():
    cfg = compose_train("ablation=upper_cosine_lr", "experiment.upper.steps=10",
                        "experiment.upper.lr=1e-3")
    validate(cfg)
    config = upper_config(cfg, {})
    assert config["optim"]["lr_schedule"] == {"kind": "cosine", "steps": 10}
    rates = learning_rates(Tiny(config), 13)
    expected = [1e-3 * (1 + math.cos(math.pi * min(t, 10) / 10)) / 2 for t in range(13)]
    assert rates == pytest.approx(expected, abs=1e-12)
    assert rates[5] == pytest.approx(5e-4) and rates[10:] == [0.0, 0.0, 0.0]


def test_constant_is_the_default_and_keeps_the_earlier_config():
    cfg = compose_train()
    assert cfg.experiment.upper.lr_schedule == "constant"
    config = upper_config(cfg, {})
    assert set(config["optim"]) == {"lr", "ema"}      # the identity of runs before the option
    assert learning_rates(Tiny(config), 5) == [cfg.experiment.lr] * 5


def test_an_unknown_schedule_is_refused_by_name():
    cfg = compose_train("experiment.upper.lr_schedule=linear")
    with pytest.raises(ValueError, match=r"experiment.upper.lr_schedule must be one of "
                                         r"\('constant', 'cosine'\), got 'linear'"):
        validate(cfg)


def test_a_smoke_training_ends_its_upper_level_at_rate_zero(tmp_path):
    steps = 6
    cmd = [TRAIN, "task=maze2d_umaze", "experiment=smoke", "method=gp_mean",
           "ablation=upper_cosine_lr", f"experiment.upper.steps={steps}",
           f"data_dir={tmp_path / 'data'}", f"runs_dir={tmp_path / 'runs'}",
           f"tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}", "threads=1",
           "experiment.auto_datagen=true"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    (ckpt,) = (tmp_path / "runs").glob("*/checkpoints/last.ckpt")   # the upper run's
    state = torch.load(ckpt, map_location="cpu", weights_only=True)
    assert state["global_step"] == steps
    (scheduler,) = state["lr_schedulers"]
    assert scheduler["last_epoch"] == steps and scheduler["_last_lr"] == [0.0]
