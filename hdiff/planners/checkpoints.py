"""Model files: what a trained planner needs to plan, loadable with ``weights_only=True``.

``planner.pt`` = {"format", "kind" ("upper" | method), "config" (plain containers),
"state_dict", "upper" (the upper level's reference, for KeyCond and hgpmp)}.  Lightning's
``last.ckpt`` beside it is only for resuming training.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from hdiff.planners.registry import planner_class
from hdiff.planners.upper import UpperPlanner

FORMAT = "hdiff-planner-v1"


def export(module, path: Path, upper_ref: dict[str, str] | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT, "kind": module.name, "config": module.config,
               "state_dict": module.state_dict(), "upper": upper_ref}
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)  # never leave a half-written model file behind
    return path


def read(path: Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}; train one with hdiff-train or pass "
                                "an MLflow run id.")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated or foreign file
        raise ValueError(f"{path} is not a readable hdiff model file ({err}); it may be "
                         "truncated or corrupt: re-export it or retrain.") from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{path} is not an hdiff model file (expected format {FORMAT}).")
    return payload


def load(path: Path, expect_task: str | None = None):
    """Rebuild the planner stored at ``path`` (EMA weights included), in eval mode."""
    payload = read(path)
    task_name = payload["config"]["task"]["name"]
    if expect_task is not None and task_name != expect_task:
        raise ValueError(f"{path} was trained on task {task_name!r}, not {expect_task!r}; "
                         "pick a checkpoint of this task or change task=.")
    cls = UpperPlanner if payload["kind"] == "upper" else planner_class(payload["kind"])
    module = cls(payload["config"])
    module.load_state_dict(payload["state_dict"])
    return module.eval()


def attach_upper(planner, upper: UpperPlanner) -> None:
    """Give a KeyCond/hgpmp planner its upper level, checking that the tasks agree."""
    mine, theirs = planner.config["task"]["name"], upper.config["task"]["name"]
    if mine != theirs:
        raise ValueError(f"the upper level was trained on task {theirs!r} but the planner on "
                         f"{mine!r}; pass an upper_run of the same task.")
    upper.requires_grad_(False)
    object.__setattr__(planner, "upper", upper.eval())  # not a submodule: saved separately
