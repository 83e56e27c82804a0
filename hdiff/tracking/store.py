"""MLflow tracking: store URI, experiments, Lightning logger, and run I/O helpers.

Store precedence (``resolve_tracking_uri``):

1. an explicit URI in the config (anything but ``None`` or the default string) wins;
2. otherwise ``$MLFLOW_TRACKING_URI`` when it is set and non-empty;
3. otherwise the embedded default ``sqlite:///mlflow.db`` in the current directory.

Relative SQLite paths are made absolute against the current directory, so a run started
anywhere records where it logged; a SQLite URI filename (``sqlite:///file:/abs/path.db?
mode=ro&uri=true``, e.g. a read-only store) is kept as it is. ``file:`` stores and bare
paths are rejected: MLflow 3 refuses the filesystem backend. For a SQLite store, artifacts go to
``<db dir>/mlartifacts/<experiment>`` (a ``file://`` URI fixed when the experiment is
created); for a server (``http(s)://``) the server decides.

SQLite allows one writer at a time; concurrent jobs can hit ``database is locked``. Every
write here goes through :func:`retry_locked` (bounded retries, exponential backoff), and a
fresh database is created under a file lock (:func:`client`), so parallel jobs may share one
store without creating the experiment first.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import os
import re
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from omegaconf import DictConfig, ListConfig, OmegaConf

if TYPE_CHECKING:
    from lightning.pytorch.loggers import MLFlowLogger
    from matplotlib.figure import Figure
    from mlflow import MlflowClient
    from mlflow.entities import Run

DEFAULT_TRACKING_URI = "sqlite:///mlflow.db"
#: prefix of every hdiff tag (``hdiff.task``, ``hdiff.sweep``, ...)
TAG = "hdiff."
#: MLflow's tag linking a child run to its parent
PARENT = "mlflow.parentRunId"
ARTIFACT_DIR = "mlartifacts"
#: MLflow's limit on a param value (mlflow.utils.validation.MAX_PARAM_VAL_LENGTH)
MAX_PARAM_VALUE_LENGTH = 6000

T = TypeVar("T")

_SQLITE = "sqlite:///"


def resolve_tracking_uri(uri: str | None = None) -> str:
    """The store URI to use, by the precedence in the module docstring."""
    if uri is None or uri == DEFAULT_TRACKING_URI:
        uri = os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_TRACKING_URI
    uri = uri.strip()
    if uri.startswith("file:") or ("://" not in uri and not uri.startswith("databricks")):
        raise ValueError(
            f"tracking URI {uri!r} is a file store, which MLflow 3 rejects; use "
            "sqlite:///path/to/mlflow.db (embedded) or http://127.0.0.1:5000 (mlflow server)"
        )
    if uri.startswith(_SQLITE):
        path, sep, query = uri[len(_SQLITE) :].partition("?")
        if path in ("", ":memory:"):
            raise ValueError(
                f"tracking URI {uri!r} names no database file; use sqlite:///mlflow.db"
            )
        db = Path(path).expanduser()
        if not path.startswith("file:"):
            uri = _SQLITE + str(db if db.is_absolute() else Path.cwd() / db) + sep + query
    return uri


def sqlite_path(tracking_uri: str) -> Path | None:
    """The database file of a ``sqlite:///`` URI, ``None`` for other stores."""
    if not tracking_uri.startswith(_SQLITE):
        return None
    return Path(tracking_uri[len(_SQLITE) :].partition("?")[0].removeprefix("file:"))


def default_artifact_location(tracking_uri: str, experiment: str) -> str | None:
    """``file://<db dir>/mlartifacts/<experiment>`` for SQLite stores, else ``None``."""
    db = sqlite_path(tracking_uri)
    if db is None:
        return None
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", experiment).strip("_") or "default"
    return (db.parent / ARTIFACT_DIR / safe).resolve().as_uri()


def _is_locked(err: Exception) -> bool:
    return "database is locked" in str(err).lower()


def retry_locked(fn: Callable[[], T], attempts: int = 8, delay: float = 0.1) -> T:
    """Call ``fn``; on a SQLite "database is locked" error retry, doubling the wait.

    Waits ``delay * 2**k`` before retry ``k + 1`` (0.1 s up to 6.4 s, 12.7 s in all, at the
    defaults); other errors, and the last locked error, propagate.
    """
    for k in range(attempts - 1):
        try:
            return fn()
        except Exception as err:
            if not _is_locked(err):
                raise
            time.sleep(delay * 2**k)
    return fn()


def client(tracking_uri: str | None = None, create: bool = True) -> MlflowClient:
    """An ``MlflowClient`` on the resolved store, one per store and process.

    A SQLite store is opened (and on first use created and migrated) under an exclusive
    lock on ``<db>.lock``: concurrent migrations of a fresh database corrupt it.  With
    ``create=False`` (a look-up) a missing database is a ``ValueError``, not a new store;
    a corrupt one always is (:func:`check_sqlite`).
    """
    uri = resolve_tracking_uri(tracking_uri)
    db = sqlite_path(uri)
    if not create and db is not None and not db.exists():
        raise ValueError(f"no MLflow store at {db} (tracking URI {uri}); name the store that "
                         "holds the run: tracking_uri=<uri> for hdiff-train/hdiff-eval, "
                         "--tracking-uri <uri> for hdiff-replay/hdiff-report, or "
                         "MLFLOW_TRACKING_URI")
    return _client_for(uri)


def check_sqlite(db: Path) -> None:
    """``ValueError`` naming ``db`` and what to do when it is not a sound SQLite database
    (truncated, overwritten, not a database at all)."""
    import sqlite3

    try:
        with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True)) as con:
            verdict = con.execute("PRAGMA quick_check").fetchone()[0]
    except sqlite3.Error as err:
        verdict = str(err)
    if verdict != "ok":
        raise ValueError(f"the MLflow store {db} is corrupt ({verdict}); move it aside "
                         f"(mv {db} {db}.corrupt) and start a new store, or pass "
                         "tracking_uri=<another store>")


@functools.lru_cache(maxsize=16)
def _client_for(uri: str) -> MlflowClient:
    from mlflow import MlflowClient

    db = sqlite_path(uri)
    if db is None:
        return MlflowClient(uri)
    if db.exists():
        check_sqlite(db)
    db.parent.mkdir(parents=True, exist_ok=True)
    with open(db.with_name(db.name + ".lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            mlc = retry_locked(lambda: MlflowClient(uri))
            retry_locked(lambda: mlc.search_experiments(max_results=1))
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return mlc


def get_or_create_experiment(
    name: str, tracking_uri: str | None = None, artifact_location: str | None = None
) -> str:
    """Id of experiment ``name``, creating it with its artifact location if it is new.

    ``artifact_location`` (a path or URI) defaults to :func:`default_artifact_location`.
    A concurrent creation by another process is tolerated.
    """
    from mlflow.exceptions import MlflowException

    uri = resolve_tracking_uri(tracking_uri)
    mlc = client(uri)
    existing = retry_locked(lambda: mlc.get_experiment_by_name(name))
    if existing is None:
        location = _artifact_uri(artifact_location) or default_artifact_location(uri, name)
        try:
            return retry_locked(lambda: mlc.create_experiment(name, artifact_location=location))
        except MlflowException as err:
            if "already exists" not in str(err):
                raise
            existing = retry_locked(lambda: mlc.get_experiment_by_name(name))
            if existing is None:
                raise
    if existing.lifecycle_stage == "deleted":
        raise ValueError(
            f"MLflow experiment {name!r} is deleted in {uri}; restore it with "
            f"`mlflow experiments restore --experiment-id {existing.experiment_id}` "
            "or choose another experiment name"
        )
    return existing.experiment_id


def _artifact_uri(location: str | None) -> str | None:
    if location is None or "://" in location or location.startswith("mlflow-artifacts:"):
        return location
    return Path(location).expanduser().resolve().as_uri()


def flatten_config(cfg: Any, max_len: int = MAX_PARAM_VALUE_LENGTH) -> dict[str, str]:
    """Nested config -> ``{"a.b.0": "value"}`` of strings, each at most ``max_len`` long.

    Accepts OmegaConf nodes (resolved) and plain dicts/lists; list items get their index as
    key. Longer values are cut and end in ``...``; ``None`` becomes ``"None"``.
    """
    if isinstance(cfg, DictConfig | ListConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    out: dict[str, str] = {}

    def walk(prefix: str, node: Any) -> None:
        if isinstance(node, Mapping):
            items = node.items()
        elif isinstance(node, list | tuple):
            items = enumerate(node)
        else:
            text = str(node)
            out[prefix] = text if len(text) <= max_len else text[: max_len - 3] + "..."
            return
        if not node:
            out[prefix] = "[]" if isinstance(node, list | tuple) else "{}"
        for key, value in items:
            walk(f"{prefix}.{key}" if prefix else str(key), value)

    if not isinstance(cfg, Mapping):
        raise ValueError(f"flatten_config needs a mapping at the top, got {type(cfg).__name__}")
    walk("", cfg)
    return out


def make_logger(
    experiment: str,
    run_name: str | None = None,
    tags: Mapping[str, Any] | None = None,
    tracking_uri: str | None = None,
    artifact_location: str | None = None,
    run_id: str | None = None,
) -> MLFlowLogger:
    """Lightning ``MLFlowLogger`` for ``experiment`` (created with its artifact location).

    ``tags`` (e.g. task, method, seed, scale) are stored as strings. With ``run_id`` the
    logger resumes that run (it must exist). ``logger.experiment`` is an ``MlflowClient``;
    log files with ``log_file(logger.experiment, logger.run_id, path)``.
    """
    from lightning.pytorch.loggers import MLFlowLogger

    uri = resolve_tracking_uri(tracking_uri)
    if run_id is not None:
        get_run(run_id, uri)
    else:
        get_or_create_experiment(experiment, uri, artifact_location)
    return MLFlowLogger(
        experiment_name=experiment,
        run_name=run_name,
        tracking_uri=uri,
        tags={k: str(v) for k, v in (tags or {}).items()},
        artifact_location=_artifact_uri(artifact_location),
        run_id=run_id,
    )


def get_run(run_id: str, tracking_uri: str | None = None) -> Run:
    """The MLflow ``Run`` with id ``run_id``.

    ``ValueError`` naming the store when the run is unknown or the store unreachable.
    """
    from mlflow.exceptions import MlflowException

    uri = resolve_tracking_uri(tracking_uri)
    mlc = client(uri, create=False)
    try:
        return retry_locked(lambda: mlc.get_run(run_id))
    except MlflowException as err:
        if _is_locked(err):
            raise
        if err.error_code in ("RESOURCE_DOES_NOT_EXIST", "INVALID_PARAMETER_VALUE"):
            raise ValueError(
                f"no MLflow run {run_id!r} in {uri}; check the id (`mlflow runs list "
                "--experiment-id <id>`) and name the store: tracking_uri=<uri> for "
                "hdiff-train/hdiff-eval, --tracking-uri <uri> for hdiff-replay/hdiff-report, "
                "or MLFLOW_TRACKING_URI"
            ) from err
        raise ValueError(
            f"cannot read run {run_id!r} from the MLflow store {uri} ({err.message}); "
            "start the server or name the right store (tracking_uri=<uri>, --tracking-uri "
            "<uri> or MLFLOW_TRACKING_URI)"
        ) from err


def log_params(mlc: MlflowClient, run_id: str, params: Mapping[str, Any]) -> None:
    """Log ``params`` (e.g. :func:`flatten_config` output) in batches of 100.

    Unlike ``MLFlowLogger.log_hyperparams`` (which cuts values at 250 characters) values
    keep up to ``MAX_PARAM_VALUE_LENGTH`` characters. MLflow params are write-once:
    re-logging a key with a different value fails, so a resumed run must not change them.
    """
    from mlflow.entities import Param

    batch = [Param(k, str(v)) for k, v in params.items()]
    for start in range(0, len(batch), 100):
        chunk = batch[start : start + 100]
        retry_locked(lambda chunk=chunk: mlc.log_batch(run_id, params=chunk))


def log_metrics(
    mlc: MlflowClient, run_id: str, metrics: Mapping[str, float], step: int | None = None
) -> None:
    """Log ``metrics`` at ``step`` in one batch (one transaction)."""
    from mlflow.entities import Metric

    stamp = int(time.time() * 1000)
    batch = [Metric(k, float(v), stamp, int(step or 0)) for k, v in metrics.items()]
    retry_locked(lambda: mlc.log_batch(run_id, metrics=batch))


def log_file(
    mlc: MlflowClient, run_id: str, path: str | Path, artifact_path: str | None = None
) -> None:
    """Copy ``path`` into the run's artifacts (under ``artifact_path`` if given)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"cannot log {path} as an artifact: no such file; write it first")
    retry_locked(lambda: mlc.log_artifact(run_id, str(path), artifact_path))


def log_figure(mlc: MlflowClient, run_id: str, fig: Figure, artifact_file: str) -> None:
    """Save a matplotlib figure as the run artifact ``artifact_file`` (e.g. ``plans.png``)."""
    retry_locked(lambda: mlc.log_figure(run_id, fig, artifact_file))


def download_artifact(
    run_id: str, artifact_path: str, dst_dir: str | Path, tracking_uri: str | None = None
) -> Path:
    """Download ``artifact_path`` of run ``run_id`` into ``dst_dir``; return the local path.

    Raises ``ValueError`` for an unknown run and ``FileNotFoundError`` (listing what the
    run has) for a missing artifact.
    """
    uri = resolve_tracking_uri(tracking_uri)
    get_run(run_id, uri)
    mlc = client(uri, create=False)
    parent = str(Path(artifact_path).parent)
    listed = mlc.list_artifacts(run_id, None if parent == "." else parent)
    names = [f.path for f in listed]
    if artifact_path not in names:
        raise FileNotFoundError(
            f"run {run_id} has no artifact {artifact_path!r}; it has {names or 'none'} "
            "(name the right one with --artifact)"
        )
    dst = Path(dst_dir)
    dst.mkdir(parents=True, exist_ok=True)
    return Path(mlc.download_artifacts(run_id, artifact_path, str(dst)))
