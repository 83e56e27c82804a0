"""Model files: what a trained planner needs to plan, loadable with ``weights_only=True``.

``planner.pt`` = {"format", "kind" ("upper" | method), "config" (plain containers),
"state_dict", "upper" (the upper level's reference, for KeyCond and hgpmp)}.  Lightning's
``last.ckpt`` beside it is only for resuming training.

Beside each model file, ``planner.pt.sha256`` holds the sha256 of its bytes (the format of
``sha256sum``; it travels with the file as an MLflow artifact); :func:`read` refuses a file
that does not match it, since damage inside a weight tensor loads without complaint (the
zip CRC is not checked).  Files exported before checksums existed have none and load.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from hdiff.checksums import sha256_file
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
    side = checksum_path(path)
    side_tmp = side.with_suffix(".tmp")
    side_tmp.write_text(f"{sha256_file(tmp)}  {path.name}\n")
    side_tmp.replace(side)
    tmp.replace(path)  # never leave a half-written model file behind
    return path


def checksum_path(path: Path) -> Path:
    """The checksum file beside the model file ``path``."""
    path = Path(path)
    return path.with_name(path.name + ".sha256")


def verify(path: Path) -> None:
    """``ValueError`` when ``path`` differs from the checksum recorded beside it."""
    side = checksum_path(path)
    if not side.is_file():
        return
    expected = side.read_text().split()[0]
    actual = sha256_file(path)
    if actual != expected:
        raise ValueError(f"{path} does not match its checksum {side} (sha256 {actual[:12]}..., "
                         f"recorded {expected[:12]}...): the file was damaged or changed after "
                         "export; download the run's model artifact again or retrain.")


def read(path: Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}; train one with hdiff-train or pass "
                                "an MLflow run id.")
    verify(path)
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
