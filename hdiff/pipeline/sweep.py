"""Sweeps: one MLflow parent run per sweep, every job a child run tagged with the sweep.

``sweeps/*.yaml`` are Hydra multirun configs (``sweep: <name>``, ``resume: true``).  The
:class:`SweepParent` callback creates the parent run before the launcher starts any job;
each job finds it by its ``hdiff.sweep`` tag (and creates it if a launcher skipped the
callback).  Re-launching a sweep skips finished jobs and resumes interrupted ones, since
every job runs with ``resume=true``.
"""

from __future__ import annotations

import fcntl
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from hdiff.cli.errors import INTERRUPTED_STATUS
from hdiff.pipeline import fair_share
from hdiff.tracking import (
    PARENT,
    TAG,
    client,
    get_or_create_experiment,
    resolve_tracking_uri,
    retry_locked,
)

#: tag prefix of one launch's grid: ``hdiff.sweep.launch.<launch id>.<key>`` = values
LAUNCH_TAG = f"{TAG}sweep.launch."


def sweep_parent(uri: str, experiment_id: str, name: str,
                 grid: dict[str, str] | None = None) -> str:
    """Run id of the sweep's parent run, created on first use.  Every launch's ``grid``
    goes on it as tags ``hdiff.sweep.launch.<launch id>.<key>`` (a fresh id per launch, so
    two launches at once never overwrite each other), and the first one also as params
    ``sweep.params.<key>``: the analysis expects the union of all launches' grids and can
    list jobs that never started (:func:`analysis.runs.expected_values`)."""
    mlc = client(uri)
    flt = f"tags.`{TAG}sweep` = '{name}' and tags.`{TAG}role` = 'sweep'"
    found = retry_locked(lambda: mlc.search_runs([experiment_id], filter_string=flt,
                                                 order_by=["attributes.start_time ASC"],
                                                 max_results=1))
    if found:
        run_id = found[0].info.run_id
    else:
        run_id = retry_locked(lambda: mlc.create_run(
            experiment_id, run_name=f"sweep/{name}",
            tags={f"{TAG}sweep": name, f"{TAG}role": "sweep"})).info.run_id
        for key, values in (grid or {}).items():
            retry_locked(lambda key=key, values=values: mlc.log_param(
                run_id, f"sweep.params.{key}", values))
    launch = f"{time.time_ns()}-{os.getpid()}"
    for key, values in (grid or {}).items():
        retry_locked(lambda key=key, values=values: mlc.set_tag(
            run_id, f"{LAUNCH_TAG}{launch}.{key}", values))
    return run_id


def launch_grid(params, overrides) -> dict[str, str]:
    """The grid a launch runs: the file's ``hydra.sweeper.params`` with the command line's
    values for the same keys, and the command line's own sweeps (``task=a,b``)."""
    grid = {str(k).lstrip("+"): str(v) for k, v in params.items()}
    for ov in OverridesParser.create().parse_overrides([str(o) for o in overrides]):
        key = ov.key_or_group.lstrip("+")
        if ov.is_sweep_override():
            grid[key] = ",".join(ov.sweep_string_iterator())
        elif key in grid:
            grid[key] = ov.get_value_element_as_str()
    return grid


#: the parent run this process launched a sweep under: ``{"uri", "run_id", "since"}``
_launched: dict | None = None


class SweepParent(Callback):
    """Hydra callback: create the parent run once, in the launching process, and mark it
    ``RUNNING`` for this launch (:func:`close_parent` ends it)."""

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        global _launched
        if not config.get("sweep"):
            raise ValueError("a sweep config needs `sweep: <name>` to tag its runs.")
        uri = resolve_tracking_uri(config.tracking_uri)
        exp = get_or_create_experiment(config.mlflow_experiment, uri)
        grid = launch_grid(config.hydra.sweeper.get("params", {}),
                           config.hydra.overrides.task)
        run_id = sweep_parent(uri, exp, str(config.sweep), grid)
        retry_locked(lambda: client(uri).update_run(run_id, status="RUNNING"))
        _launched = {"uri": uri, "run_id": run_id, "since": int(time.time() * 1000)}
        print(f"[hdiff] sweep {config.sweep}: parent MLflow run {run_id}")


def close_parent(error: BaseException | None) -> str | None:
    """End the parent run of the sweep this process launched, if any: ``KILLED`` after
    Ctrl-C, ``FAILED`` when the launch failed or a job of this launch ended failed or
    killed, else ``FINISHED``.  Returns the status set."""
    global _launched
    if _launched is None:
        return None
    uri, run_id, since = _launched["uri"], _launched["run_id"], _launched["since"]
    _launched = None
    code = error.code if isinstance(error, SystemExit) else None
    clean_exit = error is None or (isinstance(error, SystemExit) and code in (None, 0))
    if isinstance(error, KeyboardInterrupt) or code == INTERRUPTED_STATUS:
        status = "KILLED"
    elif not clean_exit:
        status = "FAILED"
    else:
        status = "FAILED" if _failed_jobs(uri, run_id, since) else "FINISHED"
    retry_locked(lambda: client(uri).set_terminated(run_id, status))
    print(f"[hdiff] sweep parent run {run_id}: {status}", flush=True)
    return status


def _failed_jobs(uri: str, parent_id: str, since: int) -> list[str]:
    """Runs of the sweep that ended FAILED or KILLED since ``since`` (ms)."""
    mlc = client(uri)
    parent = retry_locked(lambda: mlc.get_run(parent_id))
    flt = (f"tags.`{PARENT}` = '{parent_id}' and attributes.end_time >= {since} "
           "and attributes.status != 'FINISHED' and attributes.status != 'RUNNING'")
    runs = retry_locked(lambda: mlc.search_runs([parent.info.experiment_id], flt))
    return [r.info.run_id for r in runs]


@contextmanager
def exclusive(lock_dir: Path, key: str, what: str = "a shared job", every_s: float = 20.0):
    """An inter-process lock (e.g. so parallel jobs train a shared upper level once).

    The holder writes its pid and command into the lock file; a job that finds the lock
    taken says what it waits for and who holds it, again every ``every_s`` seconds, and
    leaves the fair-share job count while it waits."""
    lock_dir.mkdir(parents=True, exist_ok=True)
    path = lock_dir / f"{key}.lock"
    with open(path, "a+") as fh:
        if not _try_lock(fh):
            with fair_share.idle():
                _wait(fh, path, what, every_s)
        try:
            fh.seek(0)
            fh.truncate()
            fh.write(f"pid {os.getpid()}: {' '.join(sys.argv)}"[:500])
            fh.flush()
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _try_lock(fh) -> bool:
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False


def _wait(fh, path: Path, what: str, every_s: float) -> None:
    t0 = time.monotonic()
    said = -every_s
    while not _try_lock(fh):
        waited = time.monotonic() - t0
        if waited - said >= every_s:
            said = waited
            holder = path.read_text().strip() or "another process"
            print(f"[hdiff] waiting {waited:.0f} s for {what}: {path} is held by {holder}",
                  flush=True)
        time.sleep(0.5)
    print(f"[hdiff] got {what} after {time.monotonic() - t0:.0f} s", flush=True)
