"""``hdiff-train task=maze2d_umaze method=hgpmp experiment=cpu seed=0``."""

from __future__ import annotations

from omegaconf import DictConfig

from hdiff.cli.app import hydra_cli


@hydra_cli("train")
def main(cfg: DictConfig) -> None:
    from hdiff.pipeline.train import run_training

    out = run_training(cfg)
    if out["train_run_id"] is not None:   # None on the ranks > 0 of a DDP job
        print(f"[hdiff] training run {out['train_run_id']}, model {out['model']}")
