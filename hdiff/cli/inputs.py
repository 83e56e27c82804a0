"""Paths and stores checked before a CLI does any work, each error naming its key.

Sizes are checked with the rest of the config (:func:`hdiff.pipeline.config.validate`);
here: ``data_dir`` and ``runs_dir`` must be folders or creatable as folders (probed
without leaving one behind), and the MLflow store must be a readable database, or
creatable where the CLI writes runs; ``hdiff-eval`` of a run id needs an existing store
(a look-up never creates one).
"""

from __future__ import annotations

import os
from pathlib import Path

from omegaconf import DictConfig

from hdiff.tracking.store import check_sqlite, resolve_tracking_uri, sqlite_path

#: the folder keys each CLI reads, and whether it writes runs to the store
FOLDERS = {"train": ("data_dir", "runs_dir"), "eval": ("runs_dir",), "datagen": ("data_dir",)}
STORES = {"train": "write", "eval": "lookup"}


def check_inputs(cfg: DictConfig, config_name: str) -> None:
    """``ValueError`` for the first unusable folder or store of ``config_name``'s CLI."""
    for key in FOLDERS.get(config_name, ()):
        check_folder(Path(str(cfg[key])).expanduser(), key)
    mode = STORES.get(config_name)
    if mode == "lookup" and Path(str(cfg.run)).suffix == ".pt":
        mode = "write"   # a model file: the evaluation run is created in the store
    if mode is not None:
        check_store(cfg.get("tracking_uri"), mode)


def check_folder(path: Path, key: str) -> None:
    """``path`` is a writable folder, or one that can be created (probed, then removed)."""
    if path.exists():
        if not path.is_dir():
            raise ValueError(f"{key}={path} is a file, not a folder; pass {key}=<a folder> "
                             "(it is created when missing)")
        if not os.access(path, os.W_OK | os.X_OK):
            raise ValueError(f"{key}={path} is not writable; pass {key}=<a writable folder>")
        return
    created = []
    probe = path
    while not probe.exists():
        created.append(probe)
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(f"{key}={path} cannot be created: {probe} is a file; pass "
                         f"{key}=<a folder>")
    try:
        path.mkdir(parents=True)
    except OSError as err:
        raise ValueError(f"{key}={path} cannot be created ({err.strerror}); pass "
                         f"{key}=<a writable folder>") from err
    finally:
        for folder in created:
            if folder.is_dir():
                folder.rmdir()


def check_store(tracking_uri: str | None, mode: str) -> None:
    """A SQLite store is a sound database; missing, it is refused for a look-up
    (``mode="lookup"``) and its folder must be creatable for writes."""
    uri = resolve_tracking_uri(None if tracking_uri is None else str(tracking_uri))
    db = sqlite_path(uri)
    if db is None:
        return
    if db.exists():
        check_sqlite(db)
    elif mode == "lookup":
        raise ValueError(f"no MLflow store at {db} (tracking URI {uri}); the run is looked up "
                         "there: name its store with tracking_uri=sqlite:///<path to mlflow.db>"
                         " or MLFLOW_TRACKING_URI")
    else:
        check_folder(db.parent, "tracking_uri's folder")
