"""The training dataset of a task (at ``experiment=smoke`` a tiny one is generated) and
the lower level's share of it (``method.train_windows``)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from hdiff.pipeline.sweep import exclusive


def load_dataset(task, cfg: DictConfig):
    data_dir = Path(cfg.data_dir)
    try:
        return task.dataset(data_dir, "train")
    except FileNotFoundError:
        smoke = cfg.task.get("smoke_datagen")
        if not cfg.experiment.get("auto_datagen", False) or smoke is None:
            raise
    with exclusive(data_dir / ".locks", f"datagen-{cfg.task.name}"):  # parallel sweep jobs
        try:
            return task.dataset(data_dir, "train")
        except FileNotFoundError:
            pass
        print(f"[hdiff] no {cfg.task.name} dataset in {data_dir.resolve()}: generating a "
              f"tiny one for experiment={cfg.experiment.name}")
        data_seed = int(cfg.task.get("dataset", {}).get("seed", 0))  # the data, not the run
        task.generate_dataset(data_dir, data_seed, OmegaConf.to_container(smoke, resolve=True))
    return task.dataset(data_dir, "train")


#: ``method.train_windows``: which training windows the lower level learns from
TRAIN_WINDOWS = ("all", "contact_free")


def lower_windows(task, dataset, method: DictConfig):
    """``all``: every window; ``contact_free``: those the task's collision check passes
    (:meth:`hdiff.tasks.base.Task.contact_free`).  The upper level and the statistics
    (normalisation, q_c) always see every window."""
    choice = method.get("train_windows", "all")
    if choice == "all":
        return dataset
    kept = task.contact_free(dataset)
    print(f"[hdiff] method.train_windows=contact_free: the lower level trains on {len(kept)} "
          f"of {len(dataset)} windows ({100.0 * (1 - len(kept) / len(dataset)):.1f} % dropped)")
    return kept
