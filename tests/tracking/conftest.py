from __future__ import annotations

import os

import pytest

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")


@pytest.fixture(scope="session")
def store(tmp_path_factory) -> str:
    """One real SQLite MLflow store for the folder (a fresh DB costs ~3 s of migrations)."""
    root = tmp_path_factory.mktemp("mlflow")
    return f"sqlite:///{root}/mlflow.db"
