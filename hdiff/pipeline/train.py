"""``hdiff-train``: (upper level →) lower level → final evaluation, tracked in MLflow.

Every model trains in its own MLflow run, tagged ``hdiff.task/method/seed/scale/role`` and
``hdiff.config_hash`` (the identity of its resolved config).  Checkpoints live beside
the run in ``<runs_dir>/<run id>/``.  ``resume=true`` continues the newest unfinished run
with the same identity from its ``last.ckpt`` (and skips a finished one); a finished upper
level of the same task, seed and scale is always reused, so KeyCond and hgpmp share it.
``extend_upper=true`` lets a new upper level continue a shorter finished one
(:mod:`hdiff.pipeline.extend`).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import shlex
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import RichProgressBar
from lightning.pytorch.trainer.states import TrainerStatus
from omegaconf import DictConfig, OmegaConf

from hdiff.pipeline import fair_share
from hdiff.pipeline.callbacks import (
    CurveCallback,
    EvalCallback,
    FairShare,
    LastCheckpoint,
    LogProgress,
    StepAlignedLogging,
    StopBetweenSteps,
    UpperCurveCallback,
    curve_steps,
)
from hdiff.pipeline.config import lower_config, upper_config, validate
from hdiff.pipeline.data import load_dataset, lower_windows
from hdiff.pipeline.evaluate_run import evaluate_and_log, resolve_model, selection_tag
from hdiff.pipeline.extend import EXTENDS, copy_history, shorter_twin
from hdiff.pipeline.reuse import adopt, source_config
from hdiff.pipeline.sweep import exclusive, sweep_parent
from hdiff.pipeline.upper_report import (
    complete_calibration,
    report_size,
    report_upper,
    rule_upper,
)
from hdiff.planners import checkpoints
from hdiff.planners.registry import planner_class
from hdiff.planners.rule_upper import is_rule
from hdiff.planners.stats import dataset_stats
from hdiff.planners.upper import UpperPlanner
from hdiff.tasks import get_task
from hdiff.tracking import (
    PARENT,
    TAG,
    client,
    flatten_config,
    get_or_create_experiment,
    get_run,
    log_file,
    log_params,
    resolve_tracking_uri,
    retry_locked,
)
from hdiff.tracking.resume import ResumingMLFlowLogger


def identity(config: dict[str, Any], role: str, exp: dict[str, Any],
             upper_run: str | None = None) -> str:
    """Hash of what defines a run (not its derived stats): resumes and reuse key on it.

    The role's own step count counts, and a lower level's hash includes the run id of
    the upper level it is evaluated with, so changing ``experiment.upper`` never reuses
    an evaluation made with another upper level.
    """
    keep = {k: v for k, v in config.items() if k != "stats"}
    steps = exp["upper"]["steps"] if role == "upper" else exp["steps"]
    what = {"role": role, "config": keep, "steps": steps, "batch_size": batch_size(exp, role)}
    if upper_run is not None:
        what["upper_run"] = upper_run
    blob = json.dumps(what, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def find_run(uri: str, experiment_id: str, config_hash: str):
    """Newest run with this identity, or None."""
    runs = retry_locked(lambda: client(uri).search_runs(
        [experiment_id], filter_string=f"tags.`{TAG}config_hash` = '{config_hash}'",
        order_by=["attributes.start_time DESC"], max_results=1))
    return runs[0] if runs else None


def batch_size(exp: dict[str, Any], role: str) -> int:
    """``experiment.batch_size``; the upper level's own ``experiment.upper.batch_size``."""
    if role == "upper":
        return int(exp["upper"].get("batch_size", exp["batch_size"]))
    return int(exp["batch_size"])


def _loader(dataset, exp: dict[str, Any], role: str) -> torch.utils.data.DataLoader:
    batch = batch_size(exp, role)
    return torch.utils.data.DataLoader(
        dataset, batch_size=batch, shuffle=True, drop_last=len(dataset) > batch,
        num_workers=int(exp.get("num_workers", 0)), persistent_workers=False)


def fit(module, cfg: DictConfig, role: str, dataset, upper_ref: dict | None = None
        ) -> dict[str, str]:
    """Train ``module`` in its MLflow run (new, resumed or reused); export ``planner.pt``.

    An upper level is trained under an inter-process lock on its identity, so parallel
    sweep jobs that share it train it once and the others reuse it.
    """
    exp = OmegaConf.to_container(cfg.experiment, resolve=True)
    ident = identity(module.config, role, exp, upper_ref["run_id"] if upper_ref else None)
    runs_dir = Path(cfg.runs_dir).resolve()
    shared = role == "upper" and global_rank() == 0   # ranks > 0 of a DDP job train beside it
    lock = exclusive(runs_dir / ".locks", ident, f"the {cfg.task.name} seed {cfg.seed} upper "
                     "level, which another job trains") if shared else contextlib.nullcontext()
    with lock:
        return _fit(module, cfg, role, dataset, upper_ref, exp, ident, runs_dir)


def _fit(module, cfg, role, dataset, upper_ref, exp, ident, runs_dir) -> dict[str, str]:
    uri = resolve_tracking_uri(cfg.tracking_uri)
    exp_id = get_or_create_experiment(cfg.mlflow_experiment, uri)
    previous = find_run(uri, exp_id, ident)
    if previous is not None and previous.info.status == "FINISHED" and (
            cfg.resume or role == "upper"):
        run_id = previous.info.run_id
        model = runs_dir / run_id / "planner.pt"
        if model.is_file():
            print(f"[hdiff] reusing finished {role} run {run_id}")
            if cfg.get("sweep") and global_rank() == 0:
                join_sweep(uri, previous, str(cfg.sweep))
            return {"run_id": run_id, "model": str(model), "reused": True}
    run_id, ckpt = None, None
    if cfg.resume and previous is not None:
        last = runs_dir / previous.info.run_id / "checkpoints" / "last.ckpt"
        if last.is_file():
            run_id, ckpt = previous.info.run_id, str(last)
            print(f"[hdiff] resuming {role} run {run_id} from {last}")
    twin = None
    if ckpt is None and role == "upper" and cfg.get("extend_upper", False):
        twin = _shorter_twin(module, cfg, exp, uri, exp_id, runs_dir)
        if twin is not None:
            ckpt = str(twin[1])
    if global_rank() > 0:
        return _follow(module, cfg, role, dataset, exp, runs_dir, ckpt,
                       lambda: find_run(uri, exp_id, ident))
    method = module.name
    tags = {f"{TAG}task": cfg.task.name, f"{TAG}method": method, f"{TAG}seed": cfg.seed,
            f"{TAG}scale": exp["name"], f"{TAG}role": role, f"{TAG}config_hash": ident}
    if upper_ref is not None:
        tags[f"{TAG}upper_run"] = upper_ref["run_id"]
        if is_rule(upper_ref["run_id"]):
            tags[f"{TAG}keys"] = upper_ref["run_id"]
    if cfg.get("ablation_name", "none") != "none":
        tags[f"{TAG}ablation"] = str(cfg.ablation_name)
    if cfg.get("sweep") and run_id is None:
        name = str(cfg.sweep)
        tags.update({f"{TAG}sweep": name, f"{TAG}sweep.{name}": "1",
                     PARENT: sweep_parent(uri, exp_id, name)})
    logger = ResumingMLFlowLogger(
        experiment_name=cfg.mlflow_experiment, tracking_uri=uri, run_id=run_id,
        run_name=f"{cfg.task.name}/{method}/s{cfg.seed}/{exp['name']}",
        tags={k: str(v) for k, v in tags.items()})
    new = run_id is None
    run_id = logger.run_id
    if twin is not None:
        _adopt_history(logger.experiment, uri, twin[0], run_id)
    if new:
        params = flatten_config({"config": {k: v for k, v in module.config.items()
                                            if k != "stats"}, "experiment": exp})
        log_params(logger.experiment, run_id, params)
    run_dir = runs_dir / run_id
    source = reusable(module, cfg, role, exp, uri, exp_id, runs_dir)
    if source is not None:
        logger.experiment.set_tag(run_id, f"{TAG}weights_of", source.parent.name)
        steps = adopt(module, source, logger.experiment, run_id, exp, int(cfg.seed))
        retry_locked(lambda: logger.experiment.set_terminated(run_id))
        print(f"[hdiff] {module.name} reuses the identical network of run "
              f"{source.parent.name} (no training; {len(steps)} curve points scored)")
    elif module.trainable:
        train_module(module, cfg, role, dataset, exp, logger, run_dir, ckpt,
                     upper_ref=upper_ref)
    else:   # a learning-free method (gp_mean): its run holds params and model
        retry_locked(lambda: logger.experiment.set_terminated(run_id))
        print(f"[hdiff] {module.name} learns nothing: exporting its model")
    if role == "upper":
        report_upper(module, cfg, logger.experiment, run_id)
    model = checkpoints.export(module, run_dir / "planner.pt", upper_ref)
    for path in (model, checkpoints.checksum_path(model)):
        log_file(logger.experiment, run_id, path, "model")
    return {"run_id": run_id, "model": str(model), "reused": False}


def _shorter_twin(module, cfg, exp: dict[str, Any], uri: str, exp_id: str, runs_dir: Path):
    """``extend_upper=true``: the finished shorter run this upper level continues and its
    ``last.ckpt`` (:mod:`hdiff.pipeline.extend`), or None."""
    def identity_at(k: int) -> str:
        return identity(module.config, "upper", {**exp, "upper": {**exp["upper"], "steps": k}})

    tags = {f"{TAG}task": cfg.task.name, f"{TAG}seed": cfg.seed, f"{TAG}scale": exp["name"],
            f"{TAG}role": "upper"}
    steps = int(exp["upper"]["steps"])
    twin = shorter_twin(uri, exp_id, tags, steps, identity_at, runs_dir)
    if twin is not None:
        k = twin[0].data.params["experiment.upper.steps"]
        print(f"[hdiff] extending upper run {twin[0].info.run_id} ({k} steps) to {steps} "
              f"steps from {twin[1]}")
    return twin


def _adopt_history(mlc, uri: str, source, run_id: str) -> None:
    """Tag ``run_id`` as the extension of ``source`` and copy in its training history."""
    retry_locked(lambda: mlc.set_tag(run_id, EXTENDS, source.info.run_id))
    n = copy_history(uri, source.info.run_id, run_id,
                     int(source.data.params["experiment.upper.steps"]))
    print(f"[hdiff] copied {n} metric points of run {source.info.run_id}")


def reusable(module, cfg, role: str, exp: dict[str, Any], uri: str, exp_id: str,
             runs_dir: Path) -> Path | None:
    """The model file of a finished run whose network ``module`` reuses
    (:mod:`hdiff.pipeline.reuse`), or None (then it trains)."""
    config = source_config(module) if role == "lower" else None
    if config is None or not cfg.get("reuse_weights", True):
        return None
    run = find_run(uri, exp_id, identity(config, role, exp))
    if run is None or run.info.status != "FINISHED":
        return None
    model = runs_dir / run.info.run_id / "planner.pt"
    return model if model.is_file() else None


def global_rank() -> int:
    """This process's rank in a DDP job (0 alone), known before any Trainer exists."""
    from lightning.pytorch.utilities.rank_zero import rank_zero_only

    return int(getattr(rank_zero_only, "rank", 0))


def _follow(module, cfg, role, dataset, exp, runs_dir: Path, ckpt: str | None,
            newest: Callable[[], Any]) -> dict[str, Any]:
    """Rank > 0 of a DDP job: train beside rank 0, which alone tracks, writes and
    evaluates; the model stays in memory (with the upper level's calibration, so both
    ranks train the lower level under the same K_y).  Once the fit has joined rank 0's,
    the ``newest`` run of this identity is rank 0's (it exists before its fit starts):
    its id goes into the lower level's identity, so both ranks resume the same run."""
    from lightning.pytorch.loggers.logger import DummyExperiment

    with contextlib.redirect_stdout(io.StringIO()):
        if module.trainable:
            train_module(module, cfg, role, dataset, exp, False, runs_dir, ckpt)
        run = newest()   # None only for a learning-free lower level, which joins no fit
        run_id = None if run is None else run.info.run_id
        if role == "upper":
            report_upper(module, cfg, DummyExperiment(), run_id)
    return {"run_id": run_id, "model": None, "reused": False, "module": module.eval()}


def train_callbacks(module, cfg, role: str, exp: dict[str, Any], run_dir: Path,
                    upper_ref: dict | None = None) -> list[L.Callback]:
    """Checkpoints, Ctrl-C, step-aligned logging, evaluation (the 10-task monitor every
    ``experiment.eval.every`` steps; with ``experiment.eval.curve_points`` the saved
    training-efficiency points; an upper level with ``experiment.upper.report.every`` its
    held-out budget curve), fair share and progress."""
    callbacks: list[L.Callback] = [
        StopBetweenSteps(),
        LastCheckpoint(run_dir / "checkpoints", exp["checkpoint_every"], resume_command()),
        StepAlignedLogging()]
    if role == "lower" and int(exp["eval"]["every"]) > 0:
        callbacks.append(EvalCallback(exp["eval"]["every"], exp["eval"]["n_tasks"],
                                      cfg.task.eval.seed))
    points = int(exp["eval"].get("curve_points", 0))
    if role == "lower" and points > 0:
        callbacks.append(CurveCallback(
            curve_steps(int(exp["steps"]), points), int(exp["eval"]["final_tasks"]),
            int(cfg.seed), bool(exp["eval"].get("closed_loop", False)), run_dir / "curve",
            upper_ref))
    every = int(exp["upper"].get("report", {}).get("every", 0))
    if role == "upper" and every > 0:
        n_windows, per_window = report_size(cfg)
        callbacks.append(UpperCurveCallback(every, cfg.data_dir, n_windows, per_window,
                                            int(cfg.seed)))
    if fair_share.fixed_threads(cfg.get("threads")) is None:
        callbacks.append(FairShare())
    bar = _progress(cfg)
    callbacks.append(RichProgressBar() if bar else LogProgress(
        f"{role} {cfg.task.name}/{module.name} s{cfg.seed}", float(cfg.progress_every_s)))
    return callbacks


def train_module(module, cfg, role, dataset, exp, logger, run_dir: Path, ckpt: str | None,
                 extra_callbacks: tuple[L.Callback, ...] = (), upper_ref: dict | None = None
                 ) -> None:
    """Lightning's fit with :func:`train_callbacks` (and ``extra_callbacks``)."""
    callbacks = [*train_callbacks(module, cfg, role, exp, run_dir, upper_ref),
                 *extra_callbacks]
    bar = _progress(cfg)
    trainer = L.Trainer(
        max_steps=int(exp["steps"] if role == "lower" else exp["upper"]["steps"]),
        max_epochs=-1, logger=logger, callbacks=callbacks, enable_progress_bar=bar,
        log_every_n_steps=int(exp.get("log_every", 50)), num_sanity_val_steps=0,
        limit_val_batches=0, enable_model_summary=False, default_root_dir=str(run_dir),
        accelerator=cfg.device, devices=cfg.devices, strategy=cfg.strategy,
        enable_checkpointing=False)
    with warnings.catch_warnings():  # the frozen EMA copy is in eval mode by design
        warnings.filterwarnings("ignore", message=r".*module\(s\) in eval mode")
        try:
            trainer.fit(module, train_dataloaders=_loader(dataset, exp, role), ckpt_path=ckpt)
        except SystemExit:   # Lightning's answer to Ctrl-C, once it has saved and finalized
            if trainer.state.status == TrainerStatus.INTERRUPTED:
                raise KeyboardInterrupt from None
            raise


def resume_command() -> str:
    """The command that continues an interrupted ``hdiff-train``: its own overrides with
    ``resume=true`` (a sweep: its launch again, which resumes unfinished jobs)."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized():
        return "the same call with resume=true"
    hc = HydraConfig.get()
    if hc.mode == RunMode.MULTIRUN:
        return "the same sweep command (its jobs run with resume=true)"
    args = [o for o in hc.overrides.task if o.split("=")[0].lstrip("+") != "resume"]
    return shlex.join(["hdiff-train", *args, "resume=true"])


def join_sweep(uri: str, run, name: str) -> None:
    """Mark a reused run (and its evaluation) as a member of sweep ``name``."""
    mlc = client(uri)
    for run_id in (run.info.run_id, run.data.tags.get(f"{TAG}eval_run")):
        if run_id:
            retry_locked(lambda run_id=run_id: mlc.set_tag(run_id, f"{TAG}sweep.{name}", "1"))


def _progress(cfg: DictConfig) -> bool:
    if cfg.progress_bar == "auto":
        return sys.stdout.isatty()
    return bool(cfg.progress_bar)


def ensure_upper(cfg: DictConfig, task, dataset, stats: dict) -> tuple[dict, UpperPlanner]:
    """The upper level of ``upper_run`` (a key rule such as ``graph``, a run id or a model
    path), else train/reuse one."""
    if is_rule(cfg.upper_run):
        upper, _ = rule_upper(str(cfg.upper_run), task, Path(cfg.data_dir), cfg)
        return upper.reference(), upper
    if cfg.upper_run:
        path = resolve_model(str(cfg.upper_run), cfg)
        upper = checkpoints.load(path, expect_task=cfg.task.name)
        if not isinstance(upper, UpperPlanner):
            raise ValueError(f"upper_run={cfg.upper_run} is a {upper.name} model, not an "
                             "upper level; pass the run id of an upper-level run.")
        _complete_calibration(upper, path, cfg, str(cfg.upper_run))
        return {"run_id": str(cfg.upper_run), "model": str(path)}, upper
    L.seed_everything(int(cfg.seed), verbose=False)
    upper = UpperPlanner(upper_config(cfg, stats))
    ref = fit(upper, cfg, "upper", dataset)
    if ref.get("module") is not None:   # a DDP rank > 0
        return ref, ref["module"]
    upper = checkpoints.load(Path(ref["model"]), expect_task=cfg.task.name)
    _complete_calibration(upper, Path(ref["model"]), cfg, ref["run_id"])
    return ref, upper


def _complete_calibration(upper, model: Path, cfg: DictConfig, run_id: str) -> None:
    """A lower level with ``method.ky_reference=nearest``, ``method.ky_estimator=median``
    or ``method.perturb=errors`` needs that calibration."""
    method = cfg.method
    if method.get("calibrated_ky", True) and (
            method.get("ky_reference", "truth") == "nearest"
            or method.get("ky_estimator", "mean_square") == "median"
            or method.get("perturb", True) == "errors"):
        complete_calibration(upper, model, cfg, run_id)


def run_training(cfg: DictConfig) -> dict[str, Any]:
    fair_share.apply(cfg.get("threads"))   # oversubscribed OpenMP threads crawl
    task = get_task(cfg.task)
    validate(cfg)
    cls = planner_class(cfg.method.kind)
    dataset = load_dataset(task, cfg)
    stats = dataset_stats(task, dataset, OmegaConf.to_container(cfg.method, resolve=True),
                          seed=int(cfg.seed))
    stats["dataset_roughness"] = float(task.dataset_roughness(Path(cfg.data_dir)))
    upper_ref, upper = (None, None)
    if cls.needs_upper:
        upper_ref, upper = ensure_upper(cfg, task, dataset, stats)
    L.seed_everything(int(cfg.seed), verbose=False)
    module = cls(lower_config(cfg, stats))
    if upper is not None:
        checkpoints.attach_upper(module, upper)
    ref = fit(module, cfg, "lower", lower_windows(task, dataset, cfg.method), upper_ref)
    out: dict[str, Any] = {"train_run_id": ref["run_id"], "model": ref["model"],
                           "upper_run_id": upper_ref["run_id"] if upper_ref else None}
    if global_rank() > 0:   # rank 0 evaluates
        return {**out, "train_run_id": None}
    select_n = (cfg.get("planner") or {}).get("select_n")
    names = selection_tag(select_n) if select_n is not None else f"{TAG}eval_run"
    done = ref["reused"] and names in get_run(ref["run_id"], cfg.tracking_uri).data.tags
    if cfg.experiment.eval.final_tasks and not done:
        module = checkpoints.load(Path(ref["model"]), expect_task=cfg.task.name)
        if upper is not None:
            checkpoints.attach_upper(module, upper)
        out.update(evaluate_and_log(module, cfg, ref["run_id"],
                                    n_tasks=int(cfg.experiment.eval.final_tasks)))
    return out
