"""``hdiff-demo``: the main job at a small scale, end to end, in ``demo_out/``.

1. the GP core: a constant-velocity prior conditioned on a start, a soft waypoint and a
   goal (eqs. 8-9), its samples and 2σ bands → ``gp_prior.png``;
2. Maze2D umaze: generate a dataset, train the hierarchical GPMP planner (upper level,
   then the lower level under N(ξ, K)), evaluate it, with an MLflow run and a Rerun
   recording of plans and the denoising chain.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
import torch

from hdiff.cli.errors import reported
from hdiff.cli.noise import quiet_third_party
from hdiff.diffusion import StructuredDiffusion
from hdiff.gp import GPPrior
from hdiff.gp.plot import plot_prior
from hdiff.pipeline import fair_share


def forward_noise_check(diff: StructuredDiffusion, prior: GPPrior, x0: torch.Tensor,
                        steps: list[int], n_draws: int, generator: torch.Generator
                        ) -> tuple[float, list[tuple[int, float, float, float]]]:
    """Monte-Carlo check of eq. (10') on the positions (dims 0, 1) of one τ^0 (1, H, d):
    σ_K, the rms position σ of K, and per step i (i, √ᾱ_i, the rms of τ^i − E[τ^i|τ^0]
    over ``n_draws`` draws of q(τ^i | τ^0), its closed form √(1 − ᾱ_i)·σ_K)."""
    std = prior.dense_covariance().diagonal().sqrt().reshape(prior.mean.shape)[:, :2]
    sigma_k = float(std.pow(2).mean().sqrt())
    rows = []
    for i in steps:
        ab = float(diff.alphas_cumprod[i - 1])
        x = diff.q_sample(x0.expand(n_draws, -1, -1), torch.full((n_draws,), i), prior,
                          generator=generator)
        centre = ab ** 0.5 * x0 + (1 - ab ** 0.5) * prior.mean
        rms = float((x - centre)[..., :2].pow(2).mean().sqrt())
        rows.append((i, ab ** 0.5, rms, (1 - ab) ** 0.5 * sigma_k))
    return sigma_k, rows


def gp_demo(out_dir: Path, horizon: int = 128, n_samples: int = 16, seed: int = 0) -> Path:
    inf = np.inf
    times = [0, horizon // 2, horizon - 1]
    values = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 2.0, 0.0, 0.0], [3.0, 1.0, 0.0, 0.0]])
    var = np.array([[1e-6] * 4, [0.05, 0.05, inf, inf], [1e-4, 1e-4, inf, inf]])
    prior = GPPrior.constant_velocity(horizon=horizon, dof=2, dt=0.01, qc=200.0,
                                      start_cov=[1.0, 1.0, 10.0, 10.0])
    post = prior.condition(times, values, var)
    gen = torch.Generator().manual_seed(seed)
    samples = post.sample(n_samples, gen)
    diff = StructuredDiffusion(n_steps=64, schedule="cosine")
    print(f"GP prior: H={horizon}, state (x, y, vx, vy), dt=0.01, Qc=200")
    print(f"key states at t={times}: start (hard), waypoint (σ²=0.05), goal (σ²=1e-4)")
    err = (post.mean[times][:, :2] - torch.as_tensor(values[:, :2])).abs().max()
    print(f"posterior mean hits the key states within {float(err):.3g}")
    sq = post.mahalanobis(samples - post.mean) / (horizon * 4)
    print(f"sample Mahalanobis norm / (H·d): {float(sq.mean()):.3f} (≈ 1 expected)")
    n_draws = 1024
    sigma_k, rows = forward_noise_check(diff, post, samples[:1], [1, 16, 32, 64], n_draws, gen)
    print("forward process q(τ^i | τ^0) = N(√ᾱ_i τ^0 + (1 − √ᾱ_i) ξ, (1 − ᾱ_i) K) (eq. 10'), "
          f"τ^0 one prior sample, {n_draws} draws per step; σ_K = rms position σ of K = "
          f"{sigma_k:.4f}")
    for i, keep, rms, closed in rows:
        print(f"  i={i:<2d}: √ᾱ_i = {keep:.3f}, rms |τ^i − E[τ^i|τ^0]| = {rms:.4f} "
              f"(closed form √(1 − ᾱ_i)·σ_K = {closed:.4f})")
    print("  (|τ^i − ξ| alone does not grow with i: τ^0 is itself a draw of N(ξ, K), "
          "which q keeps)")
    path = plot_prior(post, samples.numpy(), times, values, var, out_dir / "gp_prior.png",
                      key_names=["start", "waypoint", "goal"])
    print(f"wrote {path}")
    return path


_START = time.perf_counter()


def stage(message: str) -> None:
    """A stage line with the elapsed time, flushed (also when piped)."""
    print(f"[demo {time.perf_counter() - _START:6.1f} s] {message}", flush=True)


def explain(run_dir: Path) -> None:
    """The evaluation's outcome and what its numbers mean."""
    plans = np.load(run_dir / "plans.npz")
    ok, n = int(plans["success"].sum()), len(plans["success"])
    stage(f"hgpmp planned {ok} of {n} held-out umaze tasks successfully, open loop")
    lines = ["open-loop success (the paper's criterion): the plan itself reaches the goal "
             "without entering a wall.",
             "eval/closed_loop_success_rate in the evaluation run: the plan tracked by a "
             "controller in MuJoCo ends near the goal (docs/maze2d.md).",
             "This demo trains briefly; results/cpu/README.md has the full cpu-scale runs "
             "of every method."]
    print("\n".join("  " + line for line in lines), flush=True)


def maze_demo(out_dir: Path, steps: int, n_data: int, n_tasks: int, upper_steps: int) -> dict:
    from hydra import compose, initialize_config_dir

    from hdiff.cli import CONF_DIR
    from hdiff.pipeline.train import run_training
    from hdiff.tasks import get_task

    out_dir = out_dir.resolve()
    overrides = [
        "task=maze2d_umaze", "method=hgpmp", "experiment=cpu", f"data_dir={out_dir / 'data'}",
        f"tracking_uri=sqlite:///{out_dir / 'mlflow.db'}", f"runs_dir={out_dir / 'runs'}",
        f"experiment.steps={steps}", f"experiment.upper.steps={upper_steps}",
        f"experiment.eval.every={max(1, steps // 3)}", f"experiment.eval.final_tasks={n_tasks}",
        f"experiment.checkpoint_every={steps}", f"task.datagen.n_steps={n_data}",
        "resume=true",
    ]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=overrides)
    task = get_task(cfg.task)
    try:
        task.dataset(Path(cfg.data_dir))
    except FileNotFoundError:
        stage(f"generating {n_data} Maze2D umaze steps into {cfg.data_dir}")
        task.generate_dataset(Path(cfg.data_dir), 0, {"n_steps": n_data})
    stage(f"training hgpmp (upper level {upper_steps} steps, lower level {steps} steps), then "
          f"evaluating it on {n_tasks} tasks ...")
    return run_training(cfg)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("demo_out"))
    parser.add_argument("--steps", type=int, default=600, help="lower-level training steps")
    parser.add_argument("--upper-steps", type=int, default=3000,
                        help="upper-level training steps (its MLP is cheap: ~15 ms a step)")
    parser.add_argument("--data-steps", type=int, default=100_000)
    parser.add_argument("--tasks", type=int, default=10, help="evaluation tasks")
    parser.add_argument("--gp-only", action="store_true", help="only the GP-core picture")
    args = parser.parse_args(argv)
    args.out = args.out.resolve()
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    quiet_third_party()
    fair_share.apply()   # beside another job: its share of the cores, not a spin-lock fight
    with reported(f"sqlite:///{args.out / 'mlflow.db'}"):
        stage("the GP core: a prior conditioned on key states")
        gp_demo(args.out)
        if args.gp_only:
            return
        out = maze_demo(args.out, args.steps, args.data_steps, args.tasks, args.upper_steps)
    run_dir = Path(out["out_dir"])
    explain(run_dir)
    print("\nwhere to look:")
    print(f"  plans picture   {run_dir / 'plans.png'}")
    print(f"  plans           {run_dir / 'plans.npz'}")
    print(f"  MLflow          mlflow ui --backend-store-uri sqlite:///{args.out / 'mlflow.db'}"
          " --port 5000   (then http://127.0.0.1:5000)")
    print(f"  Rerun replay    hdiff-replay {run_dir / 'rollouts.rrd'}   (or --web)")


if __name__ == "__main__":
    main()
