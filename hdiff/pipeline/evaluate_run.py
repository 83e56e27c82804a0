"""``hdiff-eval``: evaluate a trained planner on its task's fixed task set, in MLflow.

An evaluation is its own MLflow run holding ``eval/*`` metrics and the artifacts
``plans.npz``, ``plans.png`` and ``rollouts.rrd``, tagged ``hdiff.eval_kind``:

* ``final``: the training run's evaluation (hdiff-train's, or hdiff-eval's on a training
  run without a finished one), a child of the training run (``mlflow.parentRunId``) with
  its sweep tags; the training run's ``hdiff.eval_run`` names it. Run name
  ``<task>/<method>/eval``.
* ``reeval``: hdiff-eval on a training run that has a finished final evaluation; a child
  of the training run (``hdiff.reeval_of``) without its sweep tags, leaving
  ``hdiff.eval_run`` as it was. Run name ``<task>/<method>/reeval <settings>``.
* ``selection``: an evaluation with ``planner.select_n = N`` (the best of N candidates
  per task, :mod:`hdiff.pipeline.selection`) of a training run, by hdiff-train or
  hdiff-eval: a child of the training run with its sweep tags, its own table row
  (``<method>+select<N>``); the training run's ``hdiff.selection_run.<N>`` names it and
  ``hdiff.eval_run`` stays as it was. Run name ``<task>/<method>/selection select_n=N``.
* ``upper_pair``: hdiff-eval with ``upper_run=``, a run of its own (``hdiff.lower_run``,
  ``hdiff.upper_run``). Run name ``<task>/<method>/upper_pair upper_run=<id> <settings>``.

hdiff-eval's ``task_seed=S`` plans validation tasks instead of the fixed test tasks: the
same recipe on a held-out stream of seed ``S`` (:func:`validation_seed`), always a
re-evaluation (or an upper pair), so that settings are chosen on tasks the tables never
read. Run name ``<task>/<method>/reeval task_seed=S <settings>``.

Every evaluation records its sampler settings as tags (``hdiff.sample_steps``,
``hdiff.upper_steps``, ``hdiff.eta``, ``hdiff.start_step``, ``hdiff.upper_eta``,
``hdiff.select_n``, ``hdiff.task_seed``: ``test`` for the fixed tasks;
``hdiff.eval_settings`` sums them up, e.g. ``sample_steps=4 upper_steps=4`` or ``full
chain``) and its task count (``hdiff.n_tasks``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from hdiff.pipeline.evaluate import metrics_of, plan_tasks, write_artifacts
from hdiff.pipeline.upper_report import rule_upper
from hdiff.planners import checkpoints
from hdiff.planners.rule_upper import RuleUpper, is_rule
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

#: the tag that says which kind of evaluation a run is
EVAL_KIND = f"{TAG}eval_kind"
#: hdiff-train's evaluation, or hdiff-eval's on a training run without a finished one
FINAL = "final"
#: hdiff-eval on a training run that already has a finished final evaluation
REEVAL = "reeval"
#: hdiff-eval with ``upper_run=``: the lower level with another upper level
UPPER_PAIR = "upper_pair"
#: an evaluation with ``planner.select_n`` of a training run (its own table row)
SELECTION = "selection"

#: conf/planner/ancestral.yaml's sampler settings (``select_n``: off where a config has none),
#: and hdiff-eval's ``task_seed`` (unset: the task's ``eval.seed``, the fixed test tasks)
SAMPLER_DEFAULTS = {"sample_steps": None, "upper_steps": None, "eta": 0.0,
                    "start_step": None, "upper_eta": 1.0, "select_n": None, "task_seed": None}
#: how an unset (``None``) setting reads in its tag
UNSET_TAGS = {"sample_steps": "full", "upper_steps": "full", "start_step": "full",
              "select_n": "off", "task_seed": "test"}
#: the training run's tags every evaluation of it copies (a final one also the sweep's)
INHERITED = {f"{TAG}seed", f"{TAG}scale", f"{TAG}upper_run", f"{TAG}ablation"}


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
    if is_rule(ref["run_id"]):
        checkpoints.attach_upper(planner, _rule_upper(planner, ref, cfg))
        return planner
    model = Path(ref["model"])
    if not model.is_file():
        model = resolve_model(ref["run_id"], cfg)
    upper = checkpoints.load(model, planner.config["task"]["name"])
    if not isinstance(upper, UpperPlanner):
        raise ValueError(f"upper_run={other} is a {upper.name} model, not an upper level.")
    checkpoints.attach_upper(planner, upper)
    return planner


def _rule_upper(planner, ref: dict[str, Any], cfg: DictConfig) -> RuleUpper:
    """The key rule ``ref["run_id"]`` with the calibration its lower level was trained
    with, or (``upper_run=<rule>`` on another lower level) one measured now on
    ``data_dir``'s held-out windows."""
    if ref.get("calibration") is not None:
        return RuleUpper(planner.task, ref["run_id"], ref["calibration"])
    return rule_upper(ref["run_id"], planner.task, Path(cfg.data_dir), cfg)[0]


def selection_tag(select_n) -> str:
    """The training run's tag that names its selection evaluation with ``select_n``."""
    return f"{TAG}selection_run.{select_n}"


def sampler_settings(cfg: DictConfig) -> dict[str, Any]:
    """The evaluation's settings: ``cfg.planner`` over :data:`SAMPLER_DEFAULTS`, and
    ``cfg.task_seed`` (hdiff-eval's; hdiff-train has none)."""
    given = cfg.get("planner") or {}
    settings = {key: given.get(key, default) for key, default in SAMPLER_DEFAULTS.items()}
    settings["task_seed"] = cfg.get("task_seed")
    return settings


def validation_seed(planner, task_seed) -> int | None:
    """``task_seed`` as the seed of a validation task set, or ``None`` for the fixed test
    tasks (unset, or the task's own ``eval.seed``).  A validation set is a held-out stream
    like the test set's, drawn with another seed: settings are chosen on it, so that the
    test tasks stay unseen.  The training data's stream seed is refused (its windows would
    be the tasks)."""
    if task_seed is None:
        return None
    seed, cfg = int(task_seed), planner.task.cfg
    if seed == int(cfg.eval.seed):
        return None
    data_seed = cfg.get("dataset", {}).get("seed")
    if data_seed is not None and seed == int(data_seed):
        raise ValueError(f"task_seed={seed} is the seed of {cfg.name}'s training data "
                         "(task.dataset.seed): its tasks would be training windows. Pick "
                         f"another held-out seed, e.g. task_seed={int(cfg.eval.seed) + 2000}.")
    return seed


def settings_label(settings: dict[str, Any]) -> str:
    """The settings that differ from :data:`SAMPLER_DEFAULTS`, e.g. ``sample_steps=4
    upper_steps=4``; ``full chain`` when none does."""
    changed = [f"{k}={v}" for k, v in settings.items() if v != SAMPLER_DEFAULTS[k]]
    return " ".join(changed) or "full chain"


def evaluation_kind(train_run_id: str | None, uri: str) -> str:
    """:data:`REEVAL` when the training run's ``hdiff.eval_run`` names a finished
    evaluation that is still in the store, else :data:`FINAL`."""
    if train_run_id is None:
        return FINAL
    named = get_run(train_run_id, uri).data.tags.get(f"{TAG}eval_run")
    if named is None:
        return FINAL
    try:
        final = get_run(named, uri)
    except ValueError:   # deleted for good: this evaluation replaces it
        return FINAL
    done = final.info.status == "FINISHED" and final.info.lifecycle_stage == "active"
    return REEVAL if done else FINAL


def evaluation_tags(planner, cfg: DictConfig, kind: str, settings: dict[str, Any],
                    n_tasks: int) -> dict[str, str]:
    """What an evaluation run says of itself: task, method, seed, scale, its kind, task
    count and sampler settings (module docstring)."""
    tags = {f"{TAG}task": planner.task.cfg.name, f"{TAG}method": planner.name,
            f"{TAG}seed": str(cfg.seed), f"{TAG}scale": str(cfg.experiment.name),
            f"{TAG}role": "eval", EVAL_KIND: kind, f"{TAG}n_tasks": str(n_tasks),
            f"{TAG}eval_settings": settings_label(settings)}
    tags.update({f"{TAG}{key}": UNSET_TAGS[key] if value is None else str(value)
                 for key, value in settings.items()})
    return tags


def inherited_tags(train_run, kind: str) -> dict[str, str]:
    """The tags of ``train_run`` that its evaluation of ``kind`` copies: :data:`INHERITED`,
    and for a final or selection evaluation also the sweep's (``hdiff.sweep``,
    ``hdiff.sweep.<name>``), so that a re-evaluation never belongs to the sweep."""
    def copied(key: str) -> bool:
        sweep = key == f"{TAG}sweep" or key.startswith(f"{TAG}sweep.")
        return key in INHERITED or (sweep and kind in (FINAL, SELECTION))

    return {k: v for k, v in train_run.data.tags.items() if copied(k)}


def run_name(tags: dict[str, str]) -> str:
    """``<task>/<method>/eval`` for a final evaluation; the others are named by their kind
    and settings: ``<task>/<method>/reeval sample_steps=4 upper_steps=4``,
    ``<task>/<method>/upper_pair upper_run=<id> full chain``."""
    base, kind = f"{tags[f'{TAG}task']}/{tags[f'{TAG}method']}", tags[EVAL_KIND]
    if kind == FINAL:
        return f"{base}/eval"
    label = tags[f"{TAG}eval_settings"]
    if kind == UPPER_PAIR:
        label = f"upper_run={tags[f'{TAG}upper_run']} {label}"
    return f"{base}/{kind} {label}"


def _plan_and_score(planner, cfg: DictConfig, n_tasks: int, settings: dict[str, Any]
                    ) -> tuple[dict[str, Any], dict[str, float]]:
    """Plan the task's first ``n_tasks`` evaluation tasks with ``settings``; the plans and
    their metrics."""
    task = planner.task
    seed = settings["task_seed"]
    conditions = task.eval_conditions(n_tasks, int(task.cfg.eval.seed if seed is None else seed))
    steps, upper_steps = settings["sample_steps"], settings["upper_steps"]
    result = plan_tasks(planner, conditions, seed=int(cfg.seed), return_chain=True,
                        sample_steps=None if steps is None else int(steps),
                        eta=float(settings["eta"]), start_step=settings["start_step"],
                        upper_steps=None if upper_steps is None else int(upper_steps),
                        upper_eta=float(settings["upper_eta"]), select_n=settings["select_n"])
    closed_loop = bool(cfg.experiment.eval.get("closed_loop", False))
    return result, metrics_of(planner, result, closed_loop=closed_loop)


def evaluate_and_log(planner, cfg: DictConfig, train_run_id: str | None, n_tasks: int,
                     tags: dict[str, str] | None = None, kind: str = FINAL
                     ) -> dict[str, Any]:
    """Plan and score ``n_tasks`` tasks in an evaluation run of ``kind`` (module docstring):
    a child of ``train_run_id`` (its final evaluation, which ``hdiff.eval_run`` then names,
    or a re-evaluation), or a run of its own in ``cfg.mlflow_experiment``; ``tags`` are
    added to the run's."""
    settings = sampler_settings(cfg)
    settings["task_seed"] = validation_seed(planner, settings["task_seed"])
    if settings["task_seed"] is not None and kind in (FINAL, SELECTION):
        raise ValueError(f"task_seed={settings['task_seed']} plans validation tasks, which are "
                         "never a run's final or selection evaluation: evaluate the run on "
                         "its fixed test tasks first (hdiff-eval without task_seed), then "
                         "re-evaluate it with task_seed.")
    if (settings["select_n"] is not None and train_run_id is not None and kind != UPPER_PAIR
            and settings["task_seed"] is None):
        kind = SELECTION
    if planner.task.n_stages > 1:
        how = (f"{n_tasks} episodes per task, {planner.task.n_stages} stages each planned from "
               "the executed state")
    else:
        loop = " and closed loop" if cfg.experiment.eval.get("closed_loop", False) else ""
        how = f"{n_tasks} tasks open loop{loop}"
    print(f"[hdiff] {kind} evaluation of {planner.task.cfg.name}/{planner.name}: planning and "
          f"scoring {how} ...", flush=True)
    result, metrics = _plan_and_score(planner, cfg, n_tasks, settings)
    uri = resolve_tracking_uri(cfg.tracking_uri)
    mlc = client(uri)
    tags = {**evaluation_tags(planner, cfg, kind, settings, n_tasks), **(tags or {})}
    if train_run_id is not None:
        parent = get_run(train_run_id, uri)
        experiment_id = parent.info.experiment_id
        tags[PARENT] = train_run_id
        tags.update(inherited_tags(parent, kind))
        if kind == REEVAL:
            tags[f"{TAG}reeval_of"] = train_run_id
    else:
        experiment_id = get_or_create_experiment(cfg.mlflow_experiment, uri)
    name = run_name(tags)
    run = retry_locked(lambda: mlc.create_run(experiment_id, tags=tags, run_name=name))
    run_id = run.info.run_id
    log_metrics(mlc, run_id, metrics, step=0)
    out_dir = Path(cfg.runs_dir) / run_id
    for path in write_artifacts(planner, result, out_dir).values():
        log_file(mlc, run_id, path)
    retry_locked(lambda: mlc.set_terminated(run_id))
    if train_run_id is not None and kind in (FINAL, SELECTION):
        key = selection_tag(settings["select_n"]) if kind == SELECTION else f"{TAG}eval_run"
        retry_locked(lambda: mlc.set_tag(train_run_id, key, run_id))
    print(f"[hdiff] evaluation run {run_id} ({name}): "
          + ", ".join(f"{k.split('/')[-1]}={v:.4g}" for k, v in metrics.items()))
    if kind == REEVAL:
        print(f"[hdiff] a re-evaluation of training run {train_run_id}, whose final "
              f"evaluation (tag {TAG}eval_run) stays as it was")
    print(f"[hdiff] artifacts in {out_dir.resolve()}")
    return {"eval_run_id": run_id, "metrics": metrics, "out_dir": str(out_dir)}


def run_evaluation(cfg: DictConfig) -> dict[str, Any]:
    """``hdiff-eval``: an evaluation of ``cfg.run``, a child of its training run: the final
    one while the training run has no finished final evaluation, else a re-evaluation that
    leaves the final one, and so the sweep tables, as they were; with ``cfg.upper_run``,
    the lower level evaluated with that upper level in a run of its own (tags
    ``hdiff.lower_run`` and ``hdiff.upper_run``, kind ``upper_pair``)."""
    if int(cfg.n_tasks) < 1:
        raise ValueError(f"n_tasks must be >= 1 (the number of evaluation tasks), got "
                         f"{cfg.n_tasks}.")
    planner = load_with_upper(str(cfg.run), cfg)
    train_run = None if Path(str(cfg.run)).suffix == ".pt" else str(cfg.run)
    cfg.experiment.eval.closed_loop = cfg.closed_loop
    if cfg.upper_run:
        tags = {f"{TAG}lower_run": str(cfg.run), f"{TAG}upper_run": str(cfg.upper_run)}
        return evaluate_and_log(planner, cfg, None, int(cfg.n_tasks), tags, UPPER_PAIR)
    kind = evaluation_kind(train_run, resolve_tracking_uri(cfg.tracking_uri))
    return evaluate_and_log(planner, cfg, train_run, int(cfg.n_tasks), kind=kind)
