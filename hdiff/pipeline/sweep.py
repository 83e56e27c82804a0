"""Sweeps: one MLflow parent run per sweep, every job a child run tagged with the sweep.

``sweeps/*.yaml`` are Hydra multirun configs (``sweep: <name>``, ``resume: true``).  The
:class:`SweepParent` callback creates the parent run before the launcher starts any job;
each job finds it by its ``hdiff.sweep`` tag (and creates it if a launcher skipped the
callback).  Re-launching a sweep skips finished jobs and resumes interrupted ones, since
every job runs with ``resume=true``.
"""

from __future__ import annotations

import fcntl
from contextlib import contextmanager
from pathlib import Path

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from hdiff.tracking import (
    TAG,
    client,
    get_or_create_experiment,
    resolve_tracking_uri,
    retry_locked,
)


def sweep_parent(uri: str, experiment_id: str, name: str,
                 grid: dict[str, str] | None = None) -> str:
    """Run id of the sweep's parent run, created on first use (with the sweep ``grid`` as
    params ``sweep.params.<key>``, so the analysis can list jobs that never started; a
    later launch with another grid keeps the first one: pass ``hdiff-report --tasks ...``)."""
    mlc = client(uri)
    flt = f"tags.`{TAG}sweep` = '{name}' and tags.`{TAG}role` = 'sweep'"
    found = retry_locked(lambda: mlc.search_runs([experiment_id], filter_string=flt,
                                                 order_by=["attributes.start_time ASC"],
                                                 max_results=1))
    if found:
        return found[0].info.run_id
    run = retry_locked(lambda: mlc.create_run(
        experiment_id, run_name=f"sweep/{name}",
        tags={f"{TAG}sweep": name, f"{TAG}role": "sweep"}))
    for key, values in (grid or {}).items():
        retry_locked(lambda key=key, values=values: mlc.log_param(
            run.info.run_id, f"sweep.params.{key}", values))
    return run.info.run_id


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


class SweepParent(Callback):
    """Hydra callback: create the parent run once, in the launching process."""

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        if not config.get("sweep"):
            raise ValueError("a sweep config needs `sweep: <name>` to tag its runs.")
        uri = resolve_tracking_uri(config.tracking_uri)
        exp = get_or_create_experiment(config.mlflow_experiment, uri)
        grid = launch_grid(config.hydra.sweeper.get("params", {}),
                           config.hydra.overrides.task)
        run_id = sweep_parent(uri, exp, str(config.sweep), grid)
        print(f"[hdiff] sweep {config.sweep}: parent MLflow run {run_id}")


@contextmanager
def exclusive(lock_dir: Path, key: str):
    """An inter-process lock (e.g. so parallel jobs train a shared upper level once)."""
    lock_dir.mkdir(parents=True, exist_ok=True)
    with open(lock_dir / f"{key}.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
