"""Read the runs of a sweep or an experiment from MLflow into jobs (task × method × seed).

A *job* is one trained planner: its training run (``hdiff.role = lower``) and its final
evaluation run (``hdiff.role = eval``, ``hdiff.eval_kind = final``, a child of the training
run, which names it in ``hdiff.eval_run``). Only final evaluations are read: never a
re-evaluation (``hdiff.eval_kind = reeval``, ``hdiff-eval`` with other settings) nor an
evaluation with another upper level (``upper_pair``, or ``hdiff.lower_run`` in runs made
before the kinds were tagged), whatever sweep tags they carry. Among a training run's final
candidates (its final-kind children, untagged children and the run ``hdiff.eval_run``
names) a tagged one comes first, then a finished one, then the oldest: an untagged later
child is a re-evaluation made before re-evaluations were tagged, which also overwrote
``hdiff.eval_run``. A selection evaluation (``hdiff.eval_kind = selection``,
``planner.select_n = N``) of a training run is a job of its own, method
``<method>+select<N>``. A final evaluation made without a training run (``hdiff-eval`` on a
model file) is a job of its own. A run belongs to sweep ``S`` when its tag ``hdiff.sweep``
is ``S`` or it carries ``hdiff.sweep.S = 1`` (a finished run reused by a later sweep).

The expected grid is the product of the tasks, methods and seeds the sweep's launches asked
for (the union over its launches, :func:`expected_values`), or of those seen in the runs when
no launch recorded them, unless given explicitly; every grid cell without a finished
evaluation is *missing*.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from analysis.paper import order_methods, order_tasks, task_family
from hdiff.pipeline.sweep import LAUNCH_TAG
from hdiff.tracking import PARENT, TAG, client, resolve_tracking_uri, retry_locked

if TYPE_CHECKING:
    from mlflow import MlflowClient
    from mlflow.entities import Run

#: the tasks a final evaluation has when the run records no count (the paper's protocol)
DEFAULT_TRIALS = 100
#: an evaluation run's kind (hdiff/pipeline/evaluate_run.py): final, reeval or upper_pair
EVAL_KIND = f"{TAG}eval_kind"
FINAL = "final"
#: an evaluation with ``planner.select_n``: its own row, ``<method>+select<N>``
SELECTION = "selection"
#: what the tables say they read
READS = (f"the final evaluation of each training run ({EVAL_KIND}={FINAL}; re-evaluations "
         "and other upper levels are not read; a +select<N> row reads the selection "
         "evaluation)")


def is_final(run: Run) -> bool:
    """Whether evaluation ``run`` can be a final evaluation: tagged ``final``, or untagged
    (made before the kinds were tagged) and not with another upper level."""
    tags = run.data.tags
    if EVAL_KIND in tags:
        return tags[EVAL_KIND] == FINAL
    return f"{TAG}lower_run" not in tags


def eval_settings(run: Run) -> str:
    """The sampler settings of evaluation ``run``: its ``hdiff.eval_settings`` tag, else
    the non-full ``hdiff.sample_steps`` / ``hdiff.upper_steps`` of older runs, else ``full
    chain``."""
    tags = run.data.tags
    if f"{TAG}eval_settings" in tags:
        return tags[f"{TAG}eval_settings"]
    steps = [f"{key}={tags[TAG + key]}" for key in ("sample_steps", "upper_steps")
             if tags.get(TAG + key, "full") != "full"]
    return " ".join(steps) or "full chain"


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
    def eval_kind(self) -> str:
        """The evaluation run's ``hdiff.eval_kind``; ``untagged`` for runs made before it,
        empty without an evaluation run."""
        if self.eval_run is None:
            return ""
        return self.eval_run.data.tags.get(EVAL_KIND, "untagged")

    @property
    def start_time(self) -> int:
        run = self.train_run or self.eval_run
        return int(run.info.start_time or 0) if run is not None else 0

    @property
    def trials(self) -> int:
        """Tasks in the final evaluation: its ``hdiff.n_tasks`` tag, else the training
        run's ``experiment.eval.final_tasks`` param, else ``eval/n_success /
        eval/success_rate``, else :data:`DEFAULT_TRIALS`."""
        tagged = self.eval_run.data.tags.get(f"{TAG}n_tasks") if self.finished else None
        for value in (tagged, self.params.get("experiment.eval.final_tasks")):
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

    def cells_with_plans(self, family: str, plans: Mapping[str, object]
                         ) -> Iterator[tuple[str, str, list[Job]]]:
        """(task, method, finished jobs in seed order) for every task of ``family`` and
        method with at least one job whose evaluation run id is in ``plans``."""
        cells = self.finished_cells()
        for task in (t for t in self.tasks if task_family(t) == family):
            for method in self.methods:
                jobs = sorted((j for (t, m, _), j in cells.items() if t == task
                               and m == method and j.eval_run_id in plans),
                              key=lambda j: seed_key(j.seed))
                if jobs:
                    yield task, method, jobs

    def evaluation_note(self) -> str:
        """Which evaluations the tables read (:data:`READS`) and with which sampler
        settings, over the finished jobs of the grid; the jobs of any but the most common
        setting are named with their evaluation run ids."""
        by_setting: dict[str, list[str]] = {}
        for job in (j for j in self.jobs if j.finished and self.in_grid(j)):
            cell = f"{job.task}/{job.method}/s{job.seed} ({job.eval_run_id})"
            by_setting.setdefault(eval_settings(job.eval_run), []).append(cell)
        if not by_setting:
            return f"Evaluation: {READS}; none finished yet."
        common, *others = sorted(by_setting, key=lambda k: (-len(by_setting[k]), k))
        total = sum(len(cells) for cells in by_setting.values())
        parts = [f"{common} ({len(by_setting[common])} of {total})"]
        parts += [f"{k}: {', '.join(by_setting[k])}" for k in others]
        return f"Evaluation: {READS}; sampler: {'; '.join(parts)}."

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
    mlc = client(uri, create=False)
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
    mlc = client(tracking_uri, create=False)
    ids = _experiment_ids(mlc, experiment, tracking_uri)
    flt = f"tags.`{TAG}sweep` = '{_quote(sweep)}' and tags.`{TAG}role` = 'sweep'"
    return _search(mlc, ids, flt)


def _fetch(mlc: MlflowClient, run_id: str) -> Run | None:
    from mlflow.exceptions import MlflowException

    try:
        return retry_locked(lambda: mlc.get_run(run_id))
    except MlflowException:
        return None


def final_evaluation(candidates: Iterable[Run]) -> Run | None:
    """The final evaluation among a training run's ``candidates`` (module docstring): a
    tagged final one first, then a finished one, then the oldest; None without one."""
    finals = [r for r in candidates if is_final(r)]
    if not finals:
        return None
    return min(finals, key=lambda r: (r.data.tags.get(EVAL_KIND) != FINAL,
                                      r.info.status != "FINISHED", r.info.start_time or 0))


def _candidates(train: Run, evals_of: dict[str, list[Run]], by_id: dict[str, Run],
                mlc: MlflowClient | None) -> list[Run]:
    """The evaluation runs that may be ``train``'s final one: its children among the runs
    and the run its ``hdiff.eval_run`` names (fetched when it is not among them and ``mlc``
    is given)."""
    found = {r.info.run_id: r for r in evals_of.get(train.info.run_id, [])}
    named = train.data.tags.get(f"{TAG}eval_run")
    if named and named not in found:
        ev = by_id.get(named) or (_fetch(mlc, named) if mlc is not None else None)
        if ev is not None:
            found[named] = ev
    return list(found.values())


def jobs_from_runs(runs: Iterable[Run], mlc: MlflowClient | None = None) -> list[Job]:
    """Pair training runs with their final evaluation runs (:func:`final_evaluation`;
    fetching a named evaluation run that is not among ``runs`` when ``mlc`` is given);
    upper-level and sweep runs, and evaluations that are not final, are left out."""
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
        candidates = _candidates(run, evals_of, by_id, mlc)
        ev = final_evaluation(candidates)
        if ev is not None:
            used.add(ev.info.run_id)
        jobs.append(_job(tags, run, ev))
        for n, sel in selection_evaluations(candidates).items():
            jobs.append(_job(tags, run, sel, n))
    for run in runs:
        tags = run.data.tags
        if (tags.get(f"{TAG}role") == "eval" and run.info.run_id not in used
                and tags.get(PARENT) not in by_id and is_final(run)):
            jobs.append(_job(tags, None, run))
    return jobs


def selection_evaluations(candidates: Iterable[Run]) -> dict[str, Run]:
    """A training run's selection evaluations (``hdiff.eval_kind = selection``) by their
    ``hdiff.select_n``: per count the newest finished one, else the newest."""
    out: dict[str, Run] = {}
    for r in candidates:
        if r.data.tags.get(EVAL_KIND) != SELECTION:
            continue
        n = r.data.tags.get(f"{TAG}select_n", "")
        old = out.get(n)
        rank = (r.info.status == "FINISHED", r.info.start_time or 0)
        if old is None or rank > (old.info.status == "FINISHED", old.info.start_time or 0):
            out[n] = r
    return out


def _job(tags: dict[str, str], train: Run | None, ev: Run | None,
         select_n: str | None = None) -> Job:
    missing = [k for k in ("task", "method", "seed") if f"{TAG}{k}" not in tags]
    if missing:
        run_id = (train or ev).info.run_id
        raise ValueError(f"run {run_id} lacks the tags {[TAG + k for k in missing]}; it was not "
                         "made by hdiff-train/hdiff-eval. Delete it or tag it by hand")
    return Job(tags[f"{TAG}task"], method_of(tags, select_n), tags[f"{TAG}seed"],
               tags.get(f"{TAG}scale", ""), train, ev)


def method_of(tags: dict[str, str], select_n: str | None = None) -> str:
    """The row a run belongs to: its method, with ``+<rule>`` when its key states came
    from a rule (``hdiff.keys``, e.g. ``hgpmp+graph``) and ``+select<N>`` for a selection
    evaluation (``hgpmp+select8``), never mixed with the plain rows."""
    method = tags[f"{TAG}method"]
    keys = tags.get(f"{TAG}keys")
    method = f"{method}+{keys}" if keys else method
    return f"{method}+select{select_n}" if select_n else method


def expected_values(parents: Sequence[Run], key: str) -> list[str]:
    """The values of ``key`` (``task``, ``method``, ``seed``) that the launches of a sweep
    asked for: the union, in order of first appearance, of every parent's first grid
    (params ``sweep.params.<key>``) and every launch's (tags
    ``hdiff.sweep.launch.<id>.<key>``, :func:`hdiff.pipeline.sweep.sweep_parent`), so a
    sweep launched in parts (``method=a`` then ``method=b``) expects both."""
    lists = []
    for parent in sorted(parents, key=lambda r: r.info.start_time or 0):
        if f"sweep.params.{key}" in parent.data.params:
            lists.append(parent.data.params[f"sweep.params.{key}"])
        launches = sorted(t for t in parent.data.tags
                          if t.startswith(LAUNCH_TAG) and t.endswith(f".{key}"))
        lists += [parent.data.tags[t] for t in launches]
    values = (v.strip() for text in lists for v in text.split(","))
    return list(dict.fromkeys(values))


def _grid(values: Sequence[str] | None, parents: Sequence[Run], key: str, seen: list[str]
          ) -> list[str]:
    if values:
        return [str(v) for v in values]
    return expected_values(parents, key) or seen


def load_runs(tracking_uri: str | None = None, sweep: str | None = None,
              experiment: str | None = None, scale: str | None = None,
              tasks: Sequence[str] | None = None, methods: Sequence[str] | None = None,
              seeds: Sequence[str | int] | None = None) -> RunSet:
    """The jobs of ``sweep`` or ``experiment`` (see :func:`search_runs`); ``tasks``,
    ``methods``, ``seeds`` fix the expected grid (default: see the module docstring)."""
    uri = resolve_tracking_uri(tracking_uri)
    mlc = client(uri, create=False)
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
        notes.append(f"{len(parents)} parent runs carry sweep {sweep!r}; the grid is the "
                     f"union of their launches, the newest ({parent.info.run_id}) is named")
    return RunSet(
        tracking_uri=uri, source=source, jobs=jobs,
        tasks=order_tasks(_grid(tasks, parents, "task", [j.task for j in jobs])),
        methods=order_methods(_grid(methods, parents, "method", [j.method for j in jobs])),
        seeds=sorted(set(_grid([str(s) for s in seeds] if seeds else None, parents, "seed",
                               [j.seed for j in jobs])), key=seed_key),
        parent_run_id=parent.info.run_id if parent is not None else None, notes=notes)


def metric_history(tracking_uri: str, run_id: str, key: str) -> list[tuple[int, float]]:
    """``(step, value)`` pairs of a metric, sorted by step (the last value of a step wins)."""
    mlc = client(tracking_uri, create=False)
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
