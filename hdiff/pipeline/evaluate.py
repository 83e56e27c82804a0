"""Plan a task set, score it, and write the artifacts every evaluation produces.

Used by the training callback (10 fixed tasks, metrics only) and by ``hdiff-eval`` /
the end of ``hdiff-train`` (the task's 100 tasks, plus ``plans.npz``, a PNG and
``rollouts.rrd`` with the denoising chain on the ``diffusion_step`` timeline).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hdiff.pipeline.selection import best, check_select_n, repeat, take
from hdiff.tracking import log_denoising_chain, open_recording


def plan_tasks(planner, conditions: dict[str, np.ndarray], seed: int = 0,
               return_chain: bool = False, **sampler) -> dict[str, Any]:
    """Plan the task set ``conditions`` (:func:`plan_once`'s settings); a task with
    ``n_stages > 1`` (KUKA towers) is planned stage by stage, each stage from the state the
    simulator left after executing the previous one (:func:`plan_staged`)."""
    if planner.task.n_stages > 1:
        return plan_staged(planner, conditions, seed, return_chain, **sampler)
    return plan_once(planner, conditions, seed, return_chain, **sampler)


def plan_staged(planner, episodes: dict[str, np.ndarray], seed: int = 0,
                return_chain: bool = False, **sampler) -> dict[str, Any]:
    """For s = 0..S−1: stage s's conditions from the current state
    (``task.stage_conditions``), one :func:`plan_once` (seed ``seed + s``), every plan
    executed from that state (``task.execute_stage``, which reads the new state back);
    then ``task.merge_stages``.  The chain returned is stage 1's."""
    task = planner.task
    state, stages, chain, seconds = task.start_state(episodes), [], None, 0.0
    for s in range(task.n_stages):
        cond = task.stage_conditions(episodes, state, s)
        result = plan_once(planner, cond, seed + s, return_chain and s == 0, **sampler)
        state = task.execute_stage(result["plans"], state)
        stages.append(result["plans"])
        chain = result["chain"] if s == 0 else chain
        seconds += result["seconds_per_plan"]
    return {"plans": task.merge_stages(episodes, stages), "chain": chain,
            "seconds_per_plan": seconds, "upper_samples": result["upper_samples"],
            "lower_samples": result["lower_samples"]}


def plan_once(planner, conditions: dict[str, np.ndarray], seed: int = 0,
              return_chain: bool = False, sample_steps: int | None = None,
              eta: float = 0.0, start_step: int | None = None,
              upper_steps: int | None = None, upper_eta: float = 1.0,
              select_n: int | None = None) -> dict[str, Any]:
    """Run the upper level (if any) and the lower level on ``conditions``; the lower level
    with ``sample_steps`` denoiser calls (structured DDIM, noise scale ``eta``) or, when
    None, its full ancestral chain; ``start_step`` truncates the DDIM chain;
    ``upper_steps`` likewise samples the upper level with that many DDIM calls of noise
    scale ``upper_eta``; ``select_n = N`` keeps the best of N candidates per task
    (:mod:`hdiff.pipeline.selection`).  Besides the plans it returns ``upper_samples`` and
    ``lower_samples``, the key sets and trajectories drawn per task (the compute)."""
    n = check_select_n(select_n)
    gen = torch.Generator().manual_seed(seed)
    t0 = time.perf_counter()
    b = len(conditions["upper_cond"])
    cond = repeat(conditions, n) if n > 1 else conditions
    extras: dict[str, np.ndarray] = {}
    keys, per_task = None, n
    if planner.needs_upper:
        if planner.upper is None:
            raise ValueError(f"{planner.name} needs its upper level; train it with hdiff-train "
                             "or pass upper_run=<run id>.")
        if upper_steps is not None:
            _check_upper_steps(planner.upper, upper_steps)
        extras["upper"] = planner.upper.to(planner.device).sample(
            cond["upper_cond"], gen, sample_steps=upper_steps, eta=upper_eta)
        keys = planner.task.keys_from_upper(extras["upper"], cond)
        xi = planner.prior_mean(keys) if n > 1 else None
        if xi is not None:   # select key sets by their ξ; the lower level plans once per task
            pick, costs = best(planner.task.selection_cost(xi, cond), n)
            extras["selection_cost"] = costs
            keys, extras["upper"] = take(keys, pick, b * n), extras["upper"][pick]
            cond, per_task = conditions, 1
        extras.update({k: np.asarray(v) for k, v in keys.items()})
    out = planner.plan(cond, keys, gen, return_chain=return_chain,
                       sample_steps=sample_steps, eta=eta, start_step=start_step)
    if out["extra"] is not None:  # single-level planners' own upper-target channels
        extras["upper"] = out["extra"].cpu().numpy().squeeze(-1)
    if out["prior_mean"] is not None:
        extras["prior_mean"] = out["prior_mean"].cpu().numpy()
    traj = out["traj"].cpu().numpy()
    chain = None if out["chain"] is None else out["chain"].cpu().numpy()
    if per_task > 1:     # select among the B·N full plans
        pick, costs = best(planner.task.selection_cost(traj, cond), n)
        extras = {**take(extras, pick, b * n), "selection_cost": costs}
        traj = traj[pick]
        chain = None if chain is None else chain[:, pick]
    seconds = time.perf_counter() - t0
    plans = planner.task.make_plans(traj, conditions, extras)
    if "selection_cost" in extras:   # (B, N): every candidate's cost, for re-scoring
        plans["selection_cost"] = extras["selection_cost"].astype(np.float32)
    return {"plans": plans, "chain": chain, "seconds_per_plan": seconds / b,
            "upper_samples": n if planner.needs_upper else 0, "lower_samples": per_task}


def _check_upper_steps(upper, upper_steps: int) -> None:
    if upper.diffusion is None:
        raise ValueError(f"planner.upper_steps={upper_steps}, but the key states come from the "
                         f"rule {upper.rule!r}, which takes no steps: drop planner.upper_steps.")
    top = upper.diffusion.n_steps
    if not 1 <= upper_steps <= top:
        raise ValueError(f"planner.upper_steps={upper_steps}, but the upper level has "
                         f"{top} diffusion steps: choose 1..{top}, or null (full chain).")


def metrics_of(planner, result: dict[str, Any], closed_loop: bool = False) -> dict[str, float]:
    task = planner.task
    scores = task.score(result["plans"], closed_loop=closed_loop)
    out = {f"eval/{k}": float(v) for k, v in scores.items() if np.isscalar(v)}
    out["eval/dataset_roughness"] = float(planner.config["stats"]["dataset_roughness"])
    out["eval/plan_seconds"] = float(result["seconds_per_plan"])
    return out


def write_artifacts(planner, result: dict[str, Any], out_dir: Path, n_chain: int = 4
                    ) -> dict[str, Path]:
    """``plans.npz``, ``plans.png`` and ``rollouts.rrd`` under ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    task, plans = planner.task, result["plans"]
    paths = {"plans": out_dir / "plans.npz"}
    np.savez_compressed(paths["plans"], **plans)
    paths["figure"] = task.plot_plans(plans, out_dir / "plans.png")
    paths["recording"] = out_dir / "rollouts.rrd"
    with open_recording(f"hdiff-{task.cfg.name}-{planner.name}", paths["recording"]) as rec:
        task.log_rerun(plans, rec)
        if result["chain"] is not None:
            chain = result["chain"][:, :n_chain]
            log_denoising_chain(rec, "denoising", task.trajectory_points(chain))
    return paths
