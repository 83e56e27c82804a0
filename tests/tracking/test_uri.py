from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from hdiff.tracking import (
    DEFAULT_TRACKING_URI,
    default_artifact_location,
    flatten_config,
    resolve_tracking_uri,
    retry_locked,
)


def test_default_store_is_absolute_sqlite_in_cwd(monkeypatch, tmp_path: Path) -> None:
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.chdir(tmp_path)
    assert resolve_tracking_uri(None) == f"sqlite:///{tmp_path}/mlflow.db"
    assert resolve_tracking_uri(DEFAULT_TRACKING_URI) == f"sqlite:///{tmp_path}/mlflow.db"
    assert resolve_tracking_uri("sqlite:///runs/x.db?timeout=30") == (
        f"sqlite:///{tmp_path}/runs/x.db?timeout=30"
    )


def test_env_wins_only_over_the_default(monkeypatch) -> None:
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:5000")
    assert resolve_tracking_uri(None) == "http://127.0.0.1:5000"
    assert resolve_tracking_uri(DEFAULT_TRACKING_URI) == "http://127.0.0.1:5000"
    assert resolve_tracking_uri("sqlite:////abs/db.sqlite") == "sqlite:////abs/db.sqlite"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "")
    assert resolve_tracking_uri(None).endswith("/mlflow.db")


@pytest.mark.parametrize("uri", ["file:./mlruns", "file:///tmp/mlruns", "mlruns", "sqlite:///"])
def test_file_stores_are_rejected(monkeypatch, uri: str) -> None:
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    with pytest.raises(ValueError, match="sqlite:///"):
        resolve_tracking_uri(uri)


def test_artifact_location_sits_next_to_the_db() -> None:
    loc = default_artifact_location("sqlite:////data/runs/mlflow.db", "maze2d umaze/cpu")
    assert loc == "file:///data/runs/mlartifacts/maze2d_umaze_cpu"
    assert default_artifact_location("http://127.0.0.1:5000", "x") is None


def test_flatten_config_dotted_keys_lists_and_interpolation() -> None:
    cfg = OmegaConf.create(
        {"a": {"b": 1, "c": [2, {"d": None}]}, "e": "${a.b}", "empty": [], "none": {}}
    )
    assert flatten_config(cfg) == {
        "a.b": "1",
        "a.c.0": "2",
        "a.c.1.d": "None",
        "e": "1",
        "empty": "[]",
        "none": "{}",
    }


def test_flatten_config_truncates_long_values() -> None:
    flat = flatten_config({"long": "x" * 7000, "short": "y"}, max_len=100)
    assert len(flat["long"]) == 100 and flat["long"].endswith("...")
    assert flat["short"] == "y"
    with pytest.raises(ValueError, match="mapping"):
        flatten_config([1, 2])


def test_retry_locked_retries_only_lock_errors() -> None:
    calls = []

    def flaky() -> str:
        calls.append(1)
        if len(calls) < 3:
            raise RuntimeError("(sqlite3.OperationalError) database is locked")
        return "ok"

    assert retry_locked(flaky, attempts=4, delay=0.001) == "ok" and len(calls) == 3
    calls.clear()
    with pytest.raises(RuntimeError, match="locked"):
        retry_locked(flaky, attempts=2, delay=0.001)
    assert len(calls) == 2

    def broken() -> None:
        calls.append(1)
        raise KeyError("other")

    calls.clear()
    with pytest.raises(KeyError):
        retry_locked(broken, delay=0.001)
    assert len(calls) == 1
