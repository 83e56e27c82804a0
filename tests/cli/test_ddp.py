"""Lightning DDP on CPU: 2 processes over gloo at smoke scale, as on a SLURM node.

Runs in the default suite (about a minute here); ``device=cpu devices=2 strategy=ddp``
are the keys a SLURM job passes (sweeps/README.md)."""

from __future__ import annotations

from collections import Counter

import pytest
import torch

from tests.cli.conftest import cli, common


def test_ddp_trains_one_run_per_model_logged_once_and_consistent(trained, tmp_path):
    args = [f"data_dir={trained['root'] / 'data'}",
            *[a for a in common(tmp_path) if not a.startswith("data_dir")]]
    out = cli("hdiff-train", "experiment=smoke", "method=hgpmp", "device=cpu", "devices=2",
              "strategy=ddp", "threads=1", "progress_bar=false", *args)
    text = out.stdout + out.stderr
    assert out.returncode == 0, text[-4000:]
    assert "Traceback" not in text
    assert "GLOBAL_RANK: 1, MEMBER: 2/2" in text and "distributed_backend=gloo" in text
    for line in ("upper level on held-out windows", "[hdiff] evaluation run",
                 "[hdiff] training run"):
        assert text.count(line) == 1, line                 # rank 1 prints nothing of its own

    from mlflow import MlflowClient

    mlc = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    runs = mlc.search_runs([mlc.get_experiment_by_name("hdiff").experiment_id])
    assert Counter(r.data.tags["hdiff.role"] for r in runs) == {"upper": 1, "lower": 1,
                                                                "eval": 1}
    by_role = {r.data.tags["hdiff.role"]: r for r in runs}
    for role, metric, steps in (("upper", "upper/loss", 4), ("lower", "train/loss", 6)):
        run = by_role[role]
        assert run.info.status == "FINISHED"
        logged = [m.step for m in mlc.get_metric_history(run.info.run_id, metric)]
        assert sorted(logged) == list(range(steps)), role    # once each: rank 0 alone logs
        folder = tmp_path / "runs" / run.info.run_id
        ckpt = torch.load(folder / "checkpoints" / "last.ckpt", map_location="cpu",
                          weights_only=False)
        assert ckpt["global_step"] == steps
        model = torch.load(folder / "planner.pt", map_location="cpu", weights_only=True)
        assert model["state_dict"].keys() == ckpt["state_dict"].keys()
        for key, value in model["state_dict"].items():       # EMA and weights alike
            assert torch.equal(value, ckpt["state_dict"][key]), key

    lower, final = by_role["lower"].info.run_id, by_role["eval"]
    again = cli("hdiff-eval", f"run={lower}", "experiment=smoke", "n_tasks=3",
                "closed_loop=false", "threads=1", *args)       # rank 0's thread count
    assert again.returncode == 0, again.stderr[-3000:]
    assert mlc.get_run(lower).data.tags["hdiff.eval_run"] == final.info.run_id
    (redo,) = mlc.search_runs([final.info.experiment_id],
                              filter_string=f"tags.`hdiff.reeval_of` = '{lower}'")
    for key, value in final.data.metrics.items():      # abs: float32 round-off of positions
        if key != "eval/plan_seconds":                  # ~1e-10 on eval/plan_prior_rms ~5e-5
            assert redo.data.metrics[key] == pytest.approx(value, rel=1e-6, abs=1e-9,
                                                           nan_ok=True), key
