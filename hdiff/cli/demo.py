"""``hdiff-demo``: the GP core end to end on a 2-D trajectory.

Builds a constant-velocity prior, conditions it on a start state, a goal position and a
soft waypoint (eqs. 8-9), draws samples, runs the structured forward process of eq. (10)
on one of them and saves a PNG of mean, 2σ bands and samples.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from hdiff.diffusion import StructuredDiffusion
from hdiff.gp import GPPrior
from hdiff.gp.plot import plot_prior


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
    steps = torch.tensor([1, 16, 32, 64])
    noised = diff.q_sample(samples[:1].expand(4, -1, -1), steps, post, generator=gen)
    print(f"prior: H={horizon}, state (x, y, vx, vy), dt=0.01, Qc=200")
    print(f"key states at t={times}: start (hard), waypoint (σ²=0.05), goal (σ²=1e-4)")
    err = (post.mean[times][:, :2] - torch.as_tensor(values[:, :2])).abs().max()
    print(f"posterior mean hits the key states within {float(err):.3g}")
    sq = post.mahalanobis(samples - post.mean) / (horizon * 4)
    print(f"sample Mahalanobis norm / (H·d): {float(sq.mean()):.3f} (≈ 1 expected)")
    for s, x in zip(steps.tolist(), noised, strict=True):
        dev = float((x - post.mean)[..., :2].abs().max())
        print(f"  q(τ^{s:<2d}| τ^0): max position deviation |τ^i − ξ| = {dev:.3f}")
    path = plot_prior(post, samples.numpy(), times, values, out_dir / "gp_prior.png")
    print(f"wrote {path}")
    return path


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("demo_out"))
    parser.add_argument("--horizon", type=int, default=128)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    gp_demo(args.out, args.horizon, seed=args.seed)


if __name__ == "__main__":
    main()
