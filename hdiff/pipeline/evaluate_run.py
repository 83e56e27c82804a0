"""``hdiff-eval``: evaluate a trained planner on its task's fixed task set, in MLflow.

The evaluation is its own MLflow run, a child of the training run (``mlflow.parentRunId``),
holding ``eval/*`` metrics and the artifacts ``plans.npz``, ``plans.png`` and
``rollouts.rrd``; the training run gets the tag ``hdiff.eval_run``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from hdiff.pipeline.evaluate import metrics_of, plan_tasks, write_artifacts
from hdiff.planners import checkpoints
from hdiff.planners.upper import UpperPlanner
from hdiff.tracking import (
    PARENT,
    TAG,
    client,
    download_artifact,
    get_or_create_experiment,
    get_run,
    log_file,
    log_metrics,
    resolve_tracking_uri,
    retry_locked,
)


def resolve_model(run: str, cfg: DictConfig) -> Path:
    """A model file path, or an MLflow run id → its ``planner.pt`` (local copy first)."""
    path = Path(run)
    if path.suffix in {".pt", ".ckpt"} or path.exists():
        if path.suffix == ".ckpt":
            raise ValueError(f"{path} is a Lightning training checkpoint; pass the run's "
                             "planner.pt (beside it in the run folder) or the run id.")
        return path
    local = Path(cfg.runs_dir) / run / "planner.pt"
    if local.is_file():
        return local
    uri = resolve_tracking_uri(cfg.tracking_uri)
    model = download_artifact(run, "model/planner.pt", Path(cfg.runs_dir) / run, uri)
    try:  # its checksum, verified on load (models exported before checksums have none)
        download_artifact(run, f"model/{checkpoints.checksum_path(model).name}",
                          Path(cfg.runs_dir) / run, uri)
    except FileNotFoundError:
        pass
    return model


def load_with_upper(run: str, cfg: DictConfig):
    """The planner of ``run``, with its own upper level or ``cfg.upper_run`` (if set)."""
    path = resolve_model(run, cfg)
    planner = checkpoints.load(path, expect_task=cfg.get("expect_task"))
    if isinstance(planner, UpperPlanner):
        raise ValueError(f"{run} is an upper-level model (key states only, no trajectories); "
                         "evaluate a lower level with it: hdiff-eval run=<KeyCond/hgpmp/gp_mean "
                         f"run> upper_run={run}.")
    other = cfg.get("upper_run")
    if not getattr(planner, "needs_upper", False):
        if other:
            raise ValueError(f"{planner.name} has no upper level; drop upper_run={other}.")
        return planner
    ref = {"run_id": str(other), "model": ""} if other else checkpoints.read(path).get("upper")
    if ref is None:
        raise ValueError(f"model {run} needs an upper level but names none; retrain it.")
    model = Path(ref["model"])
    if not model.is_file():
        model = resolve_model(ref["run_id"], cfg)
    upper = checkpoints.load(model, planner.config["task"]["name"])
    if not isinstance(upper, UpperPlanner):
        raise ValueError(f"upper_run={other} is a {upper.name} model, not an upper level.")
    checkpoints.attach_upper(planner, upper)
    return planner


def evaluate_and_log(planner, cfg: DictConfig, train_run_id: str | None, n_tasks: int,
                     tags: dict[str, str] | None = None) -> dict[str, Any]:
    """Plan and score ``n_tasks`` tasks in an evaluation run: a child of ``train_run_id``
    (its final evaluation), or a run of its own in ``cfg.mlflow_experiment``."""
    task, exp = planner.task, cfg.experiment
    conditions = task.eval_conditions(n_tasks, int(task.cfg.eval.seed))
    sampler = cfg.get("planner") or {}
    steps, upper_steps = sampler.get("sample_steps"), sampler.get("upper_steps")
    result = plan_tasks(planner, conditions, seed=int(cfg.seed), return_chain=True,
                        sample_steps=None if steps is None else int(steps),
                        eta=float(sampler.get("eta", 0.0)),
                        start_step=sampler.get("start_step"),
                        upper_steps=None if upper_steps is None else int(upper_steps),
                        upper_eta=float(sampler.get("upper_eta", 1.0)))
    metrics = metrics_of(planner, result, closed_loop=bool(exp.eval.get("closed_loop", False)))
    uri = resolve_tracking_uri(cfg.tracking_uri)
    mlc = client(uri)
    tags = {f"{TAG}task": task.cfg.name, f"{TAG}method": planner.name,
            f"{TAG}seed": str(cfg.seed), f"{TAG}scale": str(exp.name), f"{TAG}role": "eval",
            f"{TAG}sample_steps": "full" if steps is None else str(steps),
            f"{TAG}upper_steps": "full" if upper_steps is None else str(upper_steps),
            **(tags or {})}
    if train_run_id is not None:
        parent = get_run(train_run_id, uri)
        experiment_id = parent.info.experiment_id
        tags[PARENT] = train_run_id
        tags.update({k: v for k, v in parent.data.tags.items()
                     if k in {f"{TAG}seed", f"{TAG}scale", f"{TAG}upper_run", f"{TAG}sweep",
                              f"{TAG}ablation"}
                     or k.startswith(f"{TAG}sweep.")})
    else:
        experiment_id = get_or_create_experiment(cfg.mlflow_experiment, uri)
    run = retry_locked(lambda: mlc.create_run(
        experiment_id, tags=tags, run_name=f"{task.cfg.name}/{planner.name}/eval"))
    run_id = run.info.run_id
    log_metrics(mlc, run_id, metrics, step=0)
    out_dir = Path(cfg.runs_dir) / run_id
    for path in write_artifacts(planner, result, out_dir).values():
        log_file(mlc, run_id, path)
    retry_locked(lambda: mlc.set_terminated(run_id))
    if train_run_id is not None:
        retry_locked(lambda: mlc.set_tag(train_run_id, f"{TAG}eval_run", run_id))
    print(f"[hdiff] evaluation run {run_id}: "
          + ", ".join(f"{k.split('/')[-1]}={v:.4g}" for k, v in metrics.items()))
    print(f"[hdiff] artifacts in {out_dir.resolve()}")
    return {"eval_run_id": run_id, "metrics": metrics, "out_dir": str(out_dir)}


def run_evaluation(cfg: DictConfig) -> dict[str, Any]:
    """``hdiff-eval``: the final evaluation of ``cfg.run`` (a child of its training run),
    or, with ``cfg.upper_run``, the lower level evaluated with that upper level in a run of
    its own (tags ``hdiff.lower_run`` and ``hdiff.upper_run``), which leaves the training
    run's own evaluation, and so the sweep tables, as they were."""
    if int(cfg.n_tasks) < 1:
        raise ValueError(f"n_tasks must be >= 1 (the number of evaluation tasks), got "
                         f"{cfg.n_tasks}.")
    planner = load_with_upper(str(cfg.run), cfg)
    train_run = None if Path(str(cfg.run)).suffix == ".pt" else str(cfg.run)
    cfg.experiment.eval.closed_loop = cfg.closed_loop
    tags = None
    if cfg.upper_run:
        tags = {f"{TAG}lower_run": str(cfg.run), f"{TAG}upper_run": str(cfg.upper_run)}
        train_run = None
    return evaluate_and_log(planner, cfg, train_run, int(cfg.n_tasks), tags)
