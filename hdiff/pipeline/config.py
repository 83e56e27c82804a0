"""Checks and model configs derived from the composed Hydra config (fail before training)."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf

from hdiff.pipeline.data import TRAIN_WINDOWS
from hdiff.planners.module import LR_SCHEDULES
from hdiff.planners.registry import planner_class

PREDICTIONS = ("eps", "x0")


def validate(cfg: DictConfig) -> None:
    """Raise ValueError for a config that cannot train, naming the key and the fix."""
    cls = planner_class(cfg.method.kind)
    h = int(cfg.task.horizon)
    mults = list(cfg.experiment.unet.dim_mults)
    factor = 2 ** (len(mults) - 1)
    if h % factor:
        raise ValueError(f"task.horizon={h} is not divisible by {factor} "
                         f"(2**(len(experiment.unet.dim_mults)-1) for {mults}); use a horizon "
                         f"such as {max(factor, h // factor * factor)}.")
    method = cfg.method
    if method.get("prediction", "x0") not in PREDICTIONS:
        raise ValueError(f"method.prediction must be one of {PREDICTIONS}, got "
                         f"{method.prediction!r}.")
    if float(method.get("ky_scale", 1.0)) <= 0:
        raise ValueError(f"method.ky_scale must be > 0 (it scales K_y), got {method.ky_scale}.")
    if float(method.get("mse_weight", 0.0)) < 0:
        raise ValueError(f"method.mse_weight must be >= 0, got {method.mse_weight}.")
    if float(method.get("mse_weight", 0.0)) > 0 and method.get("prediction", "x0") != "x0":
        raise ValueError("method.mse_weight > 0 needs method.prediction=x0 (the MSE term is "
                         "on the predicted x0); set method.mse_weight=0 for eps.")
    if method.get("ky_reference", "truth") not in ("truth", "nearest"):
        raise ValueError(f"method.ky_reference must be 'truth' or 'nearest', got "
                         f"{method.ky_reference!r}.")
    if method.get("ky_estimator", "mean_square") not in ("mean_square", "median"):
        raise ValueError(f"method.ky_estimator must be 'mean_square' or 'median', got "
                         f"{method.ky_estimator!r}.")
    perturb = method.get("perturb", True)
    if not (isinstance(perturb, bool) or perturb in ("upper", "errors")):
        raise ValueError(f"method.perturb must be true (Alg. 2's dC, dY), false, 'upper' "
                         f"(the upper level's own samples) or 'errors' (dY resampled from its "
                         f"measured error sets), got {perturb!r}.")
    if method.get("train_windows", "all") not in TRAIN_WINDOWS:
        raise ValueError(f"method.train_windows must be one of {TRAIN_WINDOWS}, got "
                         f"{method.train_windows!r}.")
    gp = method.get("gp")
    if gp is not None:
        if gp.qc != "auto" and not all(float(q) > 0 for q in _as_list(gp.qc)):
            raise ValueError(f"method.gp.qc must be 'auto' or positive, got {gp.qc}.")
    up_pred = cfg.experiment.upper.get("prediction", "eps")
    if up_pred not in PREDICTIONS:
        raise ValueError(f"experiment.upper.prediction must be one of {PREDICTIONS}, got "
                         f"{up_pred!r}.")
    schedule = cfg.experiment.upper.get("lr_schedule", "constant")
    if schedule not in LR_SCHEDULES:
        raise ValueError(f"experiment.upper.lr_schedule must be one of {tuple(LR_SCHEDULES)}, "
                         f"got {schedule!r}.")
    _check_sizes(cfg)
    for key, lr in (("experiment.lr", cfg.experiment.lr),
                    ("experiment.upper.lr", cfg.experiment.upper.get("lr"))):
        if lr is not None and not float(lr) > 0:
            raise ValueError(f"{key} must be > 0, got {lr}.")
    ev = cfg.experiment.eval
    if int(ev.final_tasks) < 0:
        raise ValueError(f"experiment.eval.final_tasks must be >= 0 (0: no final evaluation), "
                         f"got {ev.final_tasks}.")
    if int(ev.every) > 0 and int(ev.n_tasks) < 1:
        raise ValueError(f"experiment.eval.n_tasks must be >= 1 while experiment.eval.every > 0 "
                         f"(set experiment.eval.every=0 for no evaluation during training), got "
                         f"{ev.n_tasks}.")
    if cls.needs_upper and cfg.upper_run is None and int(cfg.experiment.upper.steps) < 1:
        raise ValueError("experiment.upper.steps must be >= 1 (or pass upper_run=<run id>).")


#: integer keys and their least value; a missing optional key is skipped
SIZES = {"experiment.steps": 1, "experiment.batch_size": 1, "experiment.upper.batch_size": 1,
         "experiment.checkpoint_every": 0, "experiment.log_every": 1,
         "experiment.num_workers": 0, "experiment.upper.cond_freqs": 0,
         "experiment.eval.every": 0, "experiment.eval.curve_points": 0,
         "experiment.upper.report.n_windows": 1, "experiment.upper.report.samples_per_window": 1,
         "experiment.upper.report.every": 0, "threads": 1}


def _check_sizes(cfg: DictConfig) -> None:
    """Every size in :data:`SIZES` is an integer of at least its least value."""
    for key, least in SIZES.items():
        value = OmegaConf.select(cfg, key, default=None)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ValueError(f"{key} must be an integer >= {least}, got {value!r}.")
    every = cfg.get("progress_every_s")
    if every is not None and not float(every) > 0:
        raise ValueError(f"progress_every_s must be > 0 (seconds between progress lines), got "
                         f"{every}.")


def _as_list(x) -> list:
    return list(x) if OmegaConf.is_list(x) or isinstance(x, list | tuple) else [x]


def _container(node) -> Any:
    return OmegaConf.to_container(node, resolve=True)


def diffusion_steps(cfg: DictConfig) -> int:
    n = cfg.experiment.get("diffusion_steps")
    return int(cfg.task.diffusion_steps if n is None else n)


def lower_config(cfg: DictConfig, stats: dict[str, Any]) -> dict[str, Any]:
    exp = cfg.experiment
    return {
        "task": _container(cfg.task), "method": _container(cfg.method),
        "model": {"unet": _container(exp.unet), "n_steps": diffusion_steps(cfg),
                  "schedule": "cosine", "clip_denoised": 1.0,
                  "key_encoder": _container(exp.key_encoder)},
        "optim": {"lr": float(exp.lr), "ema": _container(exp.ema)},
        "stats": stats, "seed": int(cfg.seed),
    }


def upper_config(cfg: DictConfig, stats: dict[str, Any]) -> dict[str, Any]:
    """The upper level's model config.  ``experiment.upper.lr_schedule`` enters it only when
    it is not ``constant``, so the runs trained before the option keep their identity."""
    up = cfg.experiment.upper
    lr = cfg.experiment.lr if up.get("lr") is None else up.lr
    optim = {"lr": float(lr), "ema": _container(cfg.experiment.ema)}
    if up.get("lr_schedule", "constant") != "constant":
        optim["lr_schedule"] = {"kind": str(up.lr_schedule), "steps": int(up.steps)}
    return {
        "task": _container(cfg.task),
        "model": {"net": _container(up.net), "n_steps": int(up.n_steps),
                  "cond_dim": int(up.cond_dim), "cond_hidden": int(up.cond_hidden),
                  "cond_freqs": int(up.get("cond_freqs", 0)),
                  "prediction": str(up.get("prediction", "eps"))},
        "optim": optim, "stats": stats, "seed": int(cfg.seed),
    }
