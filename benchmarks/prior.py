"""GP prior speed: banded information form against dense eqs. (8)-(9), measured side by side.

Run: ``hdiff-bench prior`` (or ``python benchmarks/prior.py``).  Prints one row per
(H, D) with the median time of each operation, ours and dense, and their ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.linalg as sl
import torch

from hdiff.gp import FactorCache, GPPrior
from hdiff.gp.dense import cv_matrices


def median_time(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def key_states(h: int, d: int):
    times = np.array([0, h // 2, h - 1])
    return times, np.random.default_rng(0).normal(size=(3, d))


def ours_cold(h, dof, dt):
    times, vals = key_states(h, 2 * dof)

    def run():
        prior = GPPrior.constant_velocity(h, dof, dt, cache=FactorCache())
        return prior.condition(times, vals, 1e-4)

    return run


def ours_condition(prior, h, d, cache_hit: bool):
    times, vals = key_states(h, d)

    def run():
        if not cache_hit:
            prior._cache.clear()
        return prior.condition(times, vals, 1e-4)

    return run


def dense_condition(h, dof, dt):
    """The dense reference, all in BLAS: K̃ = A⁻¹ blkdiag(K0, Q, …) A⁻ᵀ (A = I − sub-diag Φ),
    eqs. (8)-(9) with a dense Cholesky of C K̃ Cᵀ + K_y, then chol(K) for sampling."""
    d = 2 * dof
    times, vals = key_states(h, d)
    phi, q = cv_matrices(dof, dt, 1.0)
    rows = (times[:, None] * d + np.arange(d)).ravel()
    n = h * d

    def run():
        a = np.eye(n)
        for t in range(1, h):
            a[t * d:(t + 1) * d, (t - 1) * d:t * d] = -phi
        w = sl.block_diag(np.eye(d), *([q] * (h - 1)))
        a_inv = sl.solve_triangular(a, np.eye(n), lower=True)
        k = a_inv @ w @ a_inv.T
        kc = k[:, rows]
        fac = sl.cho_factor(kc[rows] + 1e-4 * np.eye(len(rows)))
        gain = sl.cho_solve(fac, kc.T).T
        mean = gain @ vals.reshape(-1)
        return mean, np.linalg.cholesky(k - gain @ kc.T + 1e-12 * np.eye(n))

    return run


def run(horizons, dofs, repeats):
    header = (f"{'H':>4} {'D':>2} | {'cold build+cond+factor':>24} | {'cond+factor':>11} "
              f"{'cached':>8} | {'sample x32':>21} | {'mahalanobis x32':>21}")
    print(header)
    print(f"{'':>4} {'':>2} | {'ours / dense (ratio)':>24} | {'ours':>11} {'ours':>8} | "
          f"{'ours / dense (ratio)':>21} | {'ours / dense (ratio)':>21}")
    rows = []
    for dof in dofs:
        for h in horizons:
            d, dt = 2 * dof, 0.01
            prior = GPPrior.constant_velocity(h, dof, dt, cache=FactorCache())
            t_cold = median_time(ours_cold(h, dof, dt), repeats)
            t_cond = median_time(ours_condition(prior, h, d, cache_hit=False), repeats)
            t_hit = median_time(ours_condition(prior, h, d, cache_hit=True), repeats)
            dense = dense_condition(h, dof, dt)
            t_dense = median_time(dense, max(3, repeats // 10))
            mean, chol = dense()
            post = prior.condition(*key_states(h, d), 1e-4)
            z = torch.randn(32, h, d, dtype=torch.float64)
            t_samp = median_time(lambda post=post, z=z: post.scale_noise(z), repeats)
            zf = z.reshape(32, -1).numpy().T
            t_samp_d = median_time(lambda chol=chol, zf=zf: chol @ zf, repeats)
            v = torch.randn(32, h, d, dtype=torch.float64)
            t_mah = median_time(lambda post=post, v=v: post.mahalanobis(v), repeats)
            vf = v.reshape(32, -1).numpy().T

            def dense_mah(chol=chol, vf=vf):
                w = sl.solve_triangular(chol, vf, lower=True)
                return (w * w).sum(0)

            t_mah_d = median_time(dense_mah, max(3, repeats // 10))
            ms = 1e3
            cold = f"{t_cold*ms:7.3f} / {t_dense*ms:7.1f} ({t_dense/t_cold:5.0f}x)"
            print(f"{h:>4} {dof:>2} | {cold} | "
                  f"{t_cond*ms:8.3f}ms {t_hit*ms:6.3f}ms | "
                  f"{t_samp*ms:6.3f} / {t_samp_d*ms:6.2f} ({t_samp_d/t_samp:4.1f}x) | "
                  f"{t_mah*ms:6.3f} / {t_mah_d*ms:6.2f} ({t_mah_d/t_mah:4.1f}x)")
            rows.append((h, dof, t_cold, t_dense, t_cond, t_hit, t_mah))
    return rows


def loss_overhead(unet_step_s: float, repeats: int) -> None:
    """Forward + backward of the batch-32 Mahalanobis norm at H = 128, D = 2 (Maze2D)."""
    post = GPPrior.constant_velocity(128, 2, 0.01).condition(*key_states(128, 4), 1e-4)
    v = torch.randn(32, 128, 4, requires_grad=True)

    def step():
        post.mahalanobis(v).sum().backward()

    t = median_time(step, repeats)
    print(f"\nMahalanobis loss fwd+bwd, batch 32, H=128, D=2: {t*1e3:.3f} ms = "
          f"{100 * t / unet_step_s:.1f}% of a {unet_step_s*1e3:.0f} ms small-UNet training step")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizons", type=int, nargs="+", default=[64, 128, 256, 384])
    parser.add_argument("--dofs", type=int, nargs="+", default=[2, 7])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--unet-step-ms", type=float, default=50.0,
                        help="small-UNet training step to compare the loss with "
                             "(REFERENCE §6: dim 16, mults 1-2-4, batch 32, H 128 ≈ 50 ms)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    run(args.horizons, args.dofs, args.repeats)
    loss_overhead(args.unet_step_ms / 1e3, args.repeats)


if __name__ == "__main__":
    main()
