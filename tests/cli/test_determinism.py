"""The same command with the same seed trains the same model (in another store).

Both runs fix ``threads=1``: with ``threads=null`` the count follows the hdiff jobs live
on the machine (:mod:`hdiff.pipeline.fair_share`), and another thread count sums the
same floats in another order (a first loss 6e-8 apart, seen beside training jobs)."""

from __future__ import annotations

from tests.cli.conftest import cli, common


def test_same_seed_same_losses_and_weights(trained, tmp_path):
    from mlflow import MlflowClient

    from hdiff.planners import checkpoints

    args = [f"data_dir={trained['root'] / 'data'}",
            *[a for a in common(tmp_path) if not a.startswith("data_dir")]]
    out = cli("hdiff-train", "experiment=smoke", "method=diffuser", "progress_bar=false",
              "threads=1", *args)
    assert out.returncode == 0, out.stderr[-3000:]
    mlc = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    (run,) = mlc.search_runs([mlc.get_experiment_by_name("hdiff").experiment_id],
                             filter_string="tags.`hdiff.role` = 'lower'")
    first = MlflowClient(trained["store"]).get_metric_history(trained["train_run"], "train/loss")
    again = mlc.get_metric_history(run.info.run_id, "train/loss")
    assert [(m.step, m.value) for m in again] == [(m.step, m.value) for m in first]
    mine = checkpoints.load(tmp_path / "runs" / run.info.run_id / "planner.pt").state_dict()
    theirs = checkpoints.load(trained["model"]).state_dict()
    assert mine.keys() == theirs.keys()
    assert all(value.equal(theirs[key]) for key, value in mine.items())
