"""Read the runs of a sweep or an experiment from MLflow into jobs (task × method × seed).

A *job* is one trained planner: its training run (``hdiff.role = lower``) and the final
evaluation run it names in ``hdiff.eval_run`` (``hdiff.role = eval``, child of the
training run). An evaluation run made without a training run (``hdiff-eval`` on a model
file) is a job of its own. A run belongs to sweep ``S`` when its tag ``hdiff.sweep`` is
``S`` or it carries ``hdiff.sweep.S = 1`` (a finished run reused by a later sweep).

The expected grid is the product of the tasks, methods and seeds seen in the runs, unless
given explicitly (or by the sweep parent's params ``sweep.params.task`` / ``.method`` /
``.seed``, comma-separated); every grid cell without a finished evaluation is *missing*.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from analysis.paper import order_methods, order_tasks
from hdiff.tracking import PARENT, TAG, client, resolve_tracking_uri, retry_locked

if TYPE_CHECKING:
    from mlflow import MlflowClient
    from mlflow.entities import Run

#: the tasks a final evaluation has when the run records no count (the paper's protocol)
DEFAULT_TRIALS = 100


def seed_key(seed: str) -> tuple[int, int | str]:
    """Sort key: numeric seeds by value, others after by name."""
    return (0, int(seed)) if seed.lstrip("-").isdigit() else (1, seed)


@dataclass
class Job:
    """One trained planner and its final evaluation (either may be absent)."""

    task: str
    method: str
    seed: str
    scale: str
    train_run: Run | None = None
    eval_run: Run | None = None

    @property
    def finished(self) -> bool:
        return self.eval_run is not None and self.eval_run.info.status == "FINISHED"

    @property
    def params(self) -> dict[str, str]:
        return dict(self.train_run.data.params) if self.train_run is not None else {}

    @property
    def metrics(self) -> dict[str, float]:
        """The final evaluation's metrics (``eval/*`` at step 0), empty when unfinished."""
        return dict(self.eval_run.data.metrics) if self.finished else {}

    @property
    def run_id(self) -> str | None:
        """The training run's id (the evaluation run's for a standalone evaluation)."""
        run = self.train_run or self.eval_run
        return run.info.run_id if run is not None else None

    @property
    def eval_run_id(self) -> str | None:
        return self.eval_run.info.run_id if self.eval_run is not None else None

    @property
    def start_time(self) -> int:
        run = self.train_run or self.eval_run
        return int(run.info.start_time or 0) if run is not None else 0

    @property
    def trials(self) -> int:
        """Tasks in the final evaluation: the ``experiment.eval.final_tasks`` param, else
        ``eval/n_success / eval/success_rate``, else :data:`DEFAULT_TRIALS`."""
        value = self.params.get("experiment.eval.final_tasks")
        if value is not None and value.isdigit() and int(value) > 0:
            return int(value)
        m = self.metrics
        if m.get("eval/success_rate", 0.0) > 0 and "eval/n_success" in m:
            return round(m["eval/n_success"] / m["eval/success_rate"])
        return DEFAULT_TRIALS

    @property
    def status(self) -> str:
        """What the job is doing: ``finished``, ``training (RUNNING)``, ``evaluation
        FAILED``, ``no evaluation run``, ...; ``not started`` for a grid cell with no run."""
        if self.finished:
            return "finished"
        if self.eval_run is not None:
            return f"evaluation {self.eval_run.info.status}"
        if self.train_run is None:
            return "not started"
        state = self.train_run.info.status
        if state == "FINISHED":
            return "no evaluation run"
        return "training (RUNNING)" if state == "RUNNING" else f"training {state}"


def newest_by(jobs: Iterable[Job], key: Callable[[Job], Hashable]) -> dict[Hashable, Job]:
    """Per ``key(job)``, the job every table uses: a finished one first, then the newest."""
    best: dict[Hashable, Job] = {}
    for job in jobs:
        old = best.get(k := key(job))
        if old is None or (job.finished, job.start_time) > (old.finished, old.start_time):
            best[k] = job
    return best


@dataclass
class RunSet:
    """The jobs of a sweep or an experiment, and the grid they should fill."""

    tracking_uri: str
    source: str
    jobs: list[Job]
    tasks: list[str]
    methods: list[str]
    seeds: list[str]
    parent_run_id: str | None = None
    notes: list[str] = field(default_factory=list)

    def in_grid(self, job: Job) -> bool:
        return job.task in self.tasks and job.method in self.methods and job.seed in self.seeds

    def cells(self) -> dict[tuple[str, str, str], Job]:
        """One job per (task, method, seed) of the grid: a finished one first, then the
        newest."""
        return newest_by(filter(self.in_grid, self.jobs), lambda j: (j.task, j.method, j.seed))

    def duplicate_notes(self) -> list[str]:
        """A note per grid cell that several runs claim, naming the one the tables use."""
        counts: dict[tuple[str, str, str], int] = {}
        for job in filter(self.in_grid, self.jobs):
            key = (job.task, job.method, job.seed)
            counts[key] = counts.get(key, 0) + 1
        cells = self.cells()
        return [f"{t}/{m}/seed {s}: {n} runs; Tables I/II, the curves and figures use "
                f"{cells[(t, m, s)].run_id} ({cells[(t, m, s)].status}); the ablations table "
                "separates them by config"
                for (t, m, s), n in sorted(counts.items(), key=lambda kv: (
                    self.tasks.index(kv[0][0]), self.methods.index(kv[0][1]),
                    seed_key(kv[0][2]))) if n > 1]

    def finished_cells(self) -> dict[tuple[str, str, str], Job]:
        return {k: j for k, j in self.cells().items() if j.finished}

    def missing(self) -> list[Job]:
        """Grid cells without a finished evaluation, as jobs (``status`` says why)."""
        cells = self.cells()
        out = []
        for task in self.tasks:
            for method in self.methods:
                for seed in self.seeds:
                    job = cells.get((task, method, seed))
                    if job is None:
                        out.append(Job(task, method, seed, scale=""))
                    elif not job.finished:
                        out.append(job)
        return out


def _search(mlc: MlflowClient, experiment_ids: list[str], flt: str) -> list[Run]:
    runs: list[Run] = []
    token = None
    while True:
        page = retry_locked(lambda token=token: mlc.search_runs(
            experiment_ids, filter_string=flt, max_results=1000, page_token=token))
        runs.extend(page)
        token = page.token
        if not token:
            return runs


def _experiment_ids(mlc: MlflowClient, experiment: str | None, uri: str) -> list[str]:
    if experiment is None:
        return [e.experiment_id for e in retry_locked(lambda: mlc.search_experiments())]
    exp = retry_locked(lambda: mlc.get_experiment_by_name(experiment))
    if exp is None:
        names = [e.name for e in retry_locked(lambda: mlc.search_experiments())]
        raise ValueError(f"no MLflow experiment {experiment!r} in {uri}; it has {names}. "
                         "Pass one of those with --experiment, or the store with "
                         "--tracking-uri")
    return [exp.experiment_id]


def _quote(value: str) -> str:
    if "'" in value:
        raise ValueError(f"{value!r} contains a quote, which MLflow filters cannot hold; "
                         "rename the sweep/scale")
    return value


def search_runs(tracking_uri: str | None = None, sweep: str | None = None,
                experiment: str | None = None, scale: str | None = None) -> list[Run]:
    """All active runs of ``sweep`` (in ``experiment`` if given, else in every experiment)
    or of ``experiment``, optionally only those tagged ``hdiff.scale = scale``."""
    if sweep is None and experiment is None:
        raise ValueError("name the runs to read: pass a sweep (--sweep NAME) or an experiment "
                         "(--experiment NAME)")
    uri = resolve_tracking_uri(tracking_uri)
    mlc = client(uri)
    ids = _experiment_ids(mlc, experiment, uri)
    extra = f" and tags.`{TAG}scale` = '{_quote(scale)}'" if scale else ""
    if sweep is None:
        filters = [extra[5:]]
    else:
        name = _quote(sweep)
        filters = [f"tags.`{TAG}sweep` = '{name}'{extra}",
                   f"tags.`{TAG}sweep.{name}` = '1'{extra}"]
    found: dict[str, Run] = {}
    for flt in filters:
        for run in _search(mlc, ids, flt):
            found[run.info.run_id] = run
    return list(found.values())


def sweep_parents(tracking_uri: str, sweep: str, experiment: str | None = None) -> list[Run]:
    """The parent runs (``hdiff.role = sweep``) of ``sweep``, whatever the scale."""
    mlc = client(tracking_uri)
    ids = _experiment_ids(mlc, experiment, tracking_uri)
    flt = f"tags.`{TAG}sweep` = '{_quote(sweep)}' and tags.`{TAG}role` = 'sweep'"
    return _search(mlc, ids, flt)


def _fetch(mlc: MlflowClient, run_id: str) -> Run | None:
    from mlflow.exceptions import MlflowException

    try:
        return retry_locked(lambda: mlc.get_run(run_id))
    except MlflowException:
        return None


def jobs_from_runs(runs: Iterable[Run], mlc: MlflowClient | None = None) -> list[Job]:
    """Pair training runs with their evaluation runs (fetching a named evaluation run that
    is not among ``runs`` when ``mlc`` is given); upper-level and sweep runs are left out."""
    runs = list(runs)
    by_id = {r.info.run_id: r for r in runs}
    evals_of: dict[str, list[Run]] = {}
    for run in runs:
        if run.data.tags.get(f"{TAG}role") == "eval" and PARENT in run.data.tags:
            evals_of.setdefault(run.data.tags[PARENT], []).append(run)
    jobs: list[Job] = []
    used: set[str] = set()
    for run in runs:
        tags = run.data.tags
        if tags.get(f"{TAG}role") != "lower":
            continue
        named = tags.get(f"{TAG}eval_run")
        ev = by_id.get(named) if named else None
        if ev is None and named and mlc is not None:
            ev = _fetch(mlc, named)
        if ev is None and evals_of.get(run.info.run_id):
            ev = max(evals_of[run.info.run_id],
                     key=lambda r: (r.info.status == "FINISHED", r.info.start_time or 0))
        if ev is not None:
            used.add(ev.info.run_id)
        jobs.append(_job(tags, run, ev))
    for run in runs:
        tags = run.data.tags
        if (tags.get(f"{TAG}role") == "eval" and run.info.run_id not in used
                and tags.get(PARENT) not in by_id):
            jobs.append(_job(tags, None, run))
    return jobs


def _job(tags: dict[str, str], train: Run | None, ev: Run | None) -> Job:
    missing = [k for k in ("task", "method", "seed") if f"{TAG}{k}" not in tags]
    if missing:
        run_id = (train or ev).info.run_id
        raise ValueError(f"run {run_id} lacks the tags {[TAG + k for k in missing]}; it was not "
                         "made by hdiff-train/hdiff-eval. Delete it or tag it by hand")
    return Job(tags[f"{TAG}task"], tags[f"{TAG}method"], tags[f"{TAG}seed"],
               tags.get(f"{TAG}scale", ""), train, ev)


def _grid(values: Sequence[str] | None, parent: Run | None, key: str, seen: list[str]
          ) -> list[str]:
    if values:
        return [str(v) for v in values]
    if parent is not None and f"sweep.params.{key}" in parent.data.params:
        return [v.strip() for v in parent.data.params[f"sweep.params.{key}"].split(",")]
    return seen


def load_runs(tracking_uri: str | None = None, sweep: str | None = None,
              experiment: str | None = None, scale: str | None = None,
              tasks: Sequence[str] | None = None, methods: Sequence[str] | None = None,
              seeds: Sequence[str | int] | None = None) -> RunSet:
    """The jobs of ``sweep`` or ``experiment`` (see :func:`search_runs`); ``tasks``,
    ``methods``, ``seeds`` fix the expected grid (default: see the module docstring)."""
    uri = resolve_tracking_uri(tracking_uri)
    mlc = client(uri)
    runs = search_runs(uri, sweep, experiment, scale)
    source = f"sweep {sweep}" if sweep else f"experiment {experiment}"
    if scale:
        source += f", scale {scale}"
    parents = sweep_parents(uri, sweep, experiment) if sweep else []
    parent = max(parents, key=lambda r: r.info.start_time or 0) if parents else None
    jobs = jobs_from_runs(runs, mlc)
    if not jobs:
        raise ValueError(f"no training or evaluation runs for {source} in {uri}; check the "
                         "name (mlflow ui), the scale (--scale) and the store (--tracking-uri)")
    notes = []
    if sweep and len(parents) > 1:
        notes.append(f"{len(parents)} parent runs carry sweep {sweep!r}; using the newest, "
                     f"{parent.info.run_id}")
    return RunSet(
        tracking_uri=uri, source=source, jobs=jobs,
        tasks=order_tasks(_grid(tasks, parent, "task", [j.task for j in jobs])),
        methods=order_methods(_grid(methods, parent, "method", [j.method for j in jobs])),
        seeds=sorted(set(_grid([str(s) for s in seeds] if seeds else None, parent, "seed",
                               [j.seed for j in jobs])), key=seed_key),
        parent_run_id=parent.info.run_id if parent is not None else None, notes=notes)


def metric_history(tracking_uri: str, run_id: str, key: str) -> list[tuple[int, float]]:
    """``(step, value)`` pairs of a metric, sorted by step (the last value of a step wins)."""
    mlc = client(tracking_uri)
    hist = retry_locked(lambda: mlc.get_metric_history(run_id, key))
    by_step: dict[int, tuple[int, float]] = {}
    for m in hist:
        old = by_step.get(m.step)
        if old is None or m.timestamp >= old[0]:
            by_step[m.step] = (m.timestamp, m.value)
    return [(s, v) for s, (_, v) in sorted(by_step.items())]


def describe_runs(runs: RunSet) -> dict[str, Any]:
    """Counts for a summary line: jobs, finished cells, expected cells, missing cells."""
    expected = len(runs.tasks) * len(runs.methods) * len(runs.seeds)
    return {"jobs": len(runs.jobs), "finished": len(runs.finished_cells()),
            "expected": expected, "missing": len(runs.missing())}
