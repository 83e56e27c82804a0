"""Bad input to the real CLIs: one ``error:`` line, exit status 2, nothing saved lost."""

from __future__ import annotations

import hashlib
import shutil

import pytest

from hdiff.cli.config_keys import check_keys, known_keys
from tests.cli.conftest import cli, common


def _one_line(out) -> str:
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2, out.stdout[-2000:] + out.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    return lines[0]


def _runs(store: str) -> list[str]:
    from mlflow import MlflowClient

    mlc = MlflowClient(store)
    return sorted(r.info.run_id for r in mlc.search_runs(
        [e.experiment_id for e in mlc.search_experiments()]))


@pytest.mark.parametrize("name, args, valid", [
    ("hdiff-train", ["+experiment.stesp=5"], "steps"),
    ("hdiff-train", ["experiment.stesp=5"], "steps"),
    ("hdiff-train", ["+method.ky_scael=2"], "ky_scale"),
    ("hdiff-eval", ["run=x", "++experiment.upper.net.widht=3"], "width"),
    ("hdiff-datagen", ["+n_step=5"], "n_steps"),
])
def test_an_unknown_key_is_refused_also_with_plus(trained, name, args, valid):
    before = _runs(trained["store"])
    line = _one_line(cli(name, "experiment=smoke" if name != "hdiff-datagen" else "seed=0",
                         *common(trained["root"]), *args))
    key = args[-1].lstrip("+").split("=")[0]
    assert f"unknown key '{key}'" in line and valid in line.split("its keys are:")[1]
    assert _runs(trained["store"]) == before                      # no run started


def test_a_subtree_replaced_with_tilde_and_plus_is_accepted(trained):
    """The README's form: the key check lets it through, the run then fails for another
    reason (no such model)."""
    line = _one_line(cli("hdiff-eval", "run=/nonexistent/planner.pt", *common(trained["root"]),
                         "~experiment.upper.net",
                         "+experiment.upper.net={kind: key_transformer, width: 128}"))
    assert "no model file at /nonexistent/planner.pt" in line


def test_every_plus_override_of_the_sweeps_and_docs_passes_the_check():
    check_keys(["~experiment.upper.net", "+experiment.upper.net={kind: key_transformer,"
                      " width: 128, n_layers: 3, n_heads: 4}", "+experiment.diffusion_steps=8",
                      "experiment.upper.report.n_windows=100", "++experiment.steps=5",
                      "+hydra/launcher=joblib", "ablation=fixed_ky"], "train")
    with pytest.raises(ValueError, match="experiment.upper.net has no 'widht'"):
        check_keys(["+experiment.upper.net.widht=3"], "train")


def test_the_key_tree_follows_package_headers_and_optional_groups(tmp_path):
    files = {"train.yaml": "defaults:\n  - method: a\n  - optional method_task: ${method}_x\n"
                           "  - ablation: none\n  - _self_\nseed: 0\n",
             "method/a.yaml": "kind: a\n",
             "method_task/a_x.yaml": "# @package method\n# per-task settings\nresidual: p\n",
             "ablation/none.yaml": "# @package _global_\nablation_name: none\n"}
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text(text)
    assert known_keys("train", tmp_path) == {
        "seed": 0, "method": {"kind": "a", "residual": "p"}, "ablation_name": "none"}
    check_keys(["method.residual=q", "method_task=a_x", "ablation_name=x"], "train",
               added_only=False, conf_dir=tmp_path)
    with pytest.raises(ValueError, match="method has no 'residul'; its keys are: kind, resid"):
        check_keys(["method.residul=q"], "train", added_only=False, conf_dir=tmp_path)


def test_full_error_shows_the_traceback(trained):
    out = cli("hdiff-eval", "run=/nonexistent/planner.pt", *common(trained["root"]),
              env={"HYDRA_FULL_ERROR": "1"})
    assert out.returncode != 0 and "Traceback" in out.stderr
    assert "FileNotFoundError: no model file at /nonexistent/planner.pt" in out.stderr


def test_a_read_only_store_is_one_line_naming_it(trained, tmp_path):
    db = tmp_path / "mlflow.db"
    shutil.copy(trained["root"] / "mlflow.db", db)
    digest = hashlib.sha256(db.read_bytes()).hexdigest()
    store = f"sqlite:///file:{db}?mode=ro&uri=true"
    line = _one_line(cli("hdiff-train", "experiment=smoke", "method=diffuser", "seed=5",
                         f"data_dir={trained['root'] / 'data'}", f"tracking_uri='{store}'",
                         f"runs_dir={tmp_path / 'runs'}"))
    assert f"the MLflow store {store} is read-only" in line and "writable" in line
    assert hashlib.sha256(db.read_bytes()).hexdigest() == digest


def test_a_missing_dataset_is_one_line(tmp_path):
    line = _one_line(cli("hdiff-train", "experiment=cpu", "method=diffuser",
                         *common(tmp_path)))
    assert "dataset" in line and str(tmp_path / "data") in line


@pytest.mark.parametrize("name, bad, message", [
    ("hdiff-train", "experiment.steps=0", "experiment.steps must be an integer >= 1"),
    ("hdiff-eval", "run=/nonexistent/planner.pt", "no model file at"),
    ("hdiff-datagen", "n_steps=0", "n_steps=0 must be >= 1"),
])
def test_every_cli_takes_the_common_keys(tmp_path, name, bad, message):
    line = _one_line(cli(name, *common(tmp_path), "seed=3", bad))
    assert message in line                   # the common keys passed, the bad value did not
    assert not (tmp_path / "data").exists() and not (tmp_path / "runs").exists()


def test_training_prints_no_third_party_noise_and_each_lightning_line_once(trained):
    out = trained["output"].stdout + trained["output"].stderr
    for noise in ("Adroit", "eval_env", "env_spec is None", "litlogger", "LeafSpec",
                  "pybullet build time"):
        assert noise not in out, noise
    assert out.count("GPU available") == 1
    assert out.count("`Trainer.fit` stopped") == 1
