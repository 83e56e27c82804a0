"""The real console scripts at ``experiment=smoke``, and one trained model to probe."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hdiff.pipeline import fair_share

BIN = Path(sys.executable).parent


def cli(name: str, *args: str, env: dict[str, str] | None = None, cwd: Path | None = None,
        timeout: int = 600) -> subprocess.CompletedProcess:
    """Run the installed console script ``name`` with ``args``; text output captured."""
    full = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    full.update({"MLFLOW_DISABLE_TELEMETRY": "true", **(env or {})})
    with fair_share.idle():   # the session waits: the CLI may take every core
        return subprocess.run([str(BIN / name), *args], capture_output=True, text=True,
                              timeout=timeout, env=full, cwd=cwd)


def common(root: Path) -> list[str]:
    """The keys every CLI accepts, pointing into ``root``."""
    return [f"data_dir={root / 'data'}", f"tracking_uri=sqlite:///{root / 'mlflow.db'}",
            f"runs_dir={root / 'runs'}"]


@pytest.fixture(scope="session")
def trained(tmp_path_factory) -> dict:
    """One diffuser trained by ``hdiff-train`` at smoke scale (the data generated on the
    way): its folders, run ids and the command's output."""
    root = tmp_path_factory.mktemp("cli")
    out = cli("hdiff-train", "experiment=smoke", "method=diffuser", "progress_bar=false",
              "threads=1", *common(root))   # fixed threads: the same floats beside other jobs
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    from mlflow import MlflowClient

    mlc = MlflowClient(f"sqlite:///{root / 'mlflow.db'}")
    exp = mlc.get_experiment_by_name("hdiff").experiment_id
    (train,) = mlc.search_runs([exp], filter_string="tags.`hdiff.role` = 'lower'")
    return {"root": root, "store": f"sqlite:///{root / 'mlflow.db'}", "output": out,
            "train_run": train.info.run_id, "eval_run": train.data.tags["hdiff.eval_run"],
            "model": root / "runs" / train.info.run_id / "planner.pt"}
