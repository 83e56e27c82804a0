"""Reuse where the networks are identical: a method that differs from another only at
inference (EDMP: Diffuser plus cost guidance; ``LowerPlanner.weights_of``) evaluates the
other method's trained network instead of training a bit-identical copy of its own.

Diffuser and EDMP build the same network from the same seed and minimise the same loss
on the same batches, so their weights agree exactly (``tests/planners/test_reuse.py``).
When ``hdiff-train method=edmp`` finds a finished run of the method it reuses, with the
same config but its inference-only keys (``LowerPlanner.inference_keys``: EDMP's
``guidance``), its run copies that network (tag ``hdiff.weights_of = <run id>``) and
scores the other run's saved training-efficiency points (``curve/step_<k>.pt``) with its
own sampler; without one it trains as before.  ``reuse_weights=false`` always trains.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hdiff.pipeline.callbacks import evaluate_point
from hdiff.planners import checkpoints
from hdiff.tracking import log_metrics


def source_config(module) -> dict[str, Any] | None:
    """The config of the run whose network ``module`` may reuse, or None."""
    kind = getattr(module, "weights_of", None)
    if kind is None:
        return None
    method = {k: v for k, v in module.config["method"].items()
              if k not in module.inference_keys}
    return {**module.config, "method": {**method, "kind": kind}}


def adopt(module, model: Path, mlc, run_id: str, exp: dict[str, Any], seed: int) -> list[int]:
    """Load the network of ``model`` into ``module`` and log ``module``'s own scores of the
    source run's saved curve points (returns their steps)."""
    module.load_state_dict(checkpoints.read(model)["state_dict"])
    steps = []
    points = sorted(Path(model).parent.joinpath("curve").glob("step_*.pt"),
                    key=lambda p: int(p.stem.split("_")[1]))
    final = {k: v.clone() for k, v in module.state_dict().items()}
    for path in points:
        step = int(path.stem.split("_")[1])
        module.load_state_dict(checkpoints.read(path)["state_dict"])
        metrics = evaluate_point(module.eval(), int(exp["eval"]["final_tasks"]), seed,
                                 bool(exp["eval"].get("closed_loop", False)))
        log_metrics(mlc, run_id, metrics, step=step)
        steps.append(step)
    module.load_state_dict(final)
    return steps
