"""The demo's forward-process numbers against eq. (10'): τ^i | τ^0 ~ N(√ᾱ_i τ^0 +
(1 − √ᾱ_i) ξ, (1 − ᾱ_i) K), so the rms of τ^i − E[τ^i | τ^0] is √(1 − ᾱ_i)·σ_K."""

from __future__ import annotations

import re

import numpy as np
import torch

from hdiff.cli.demo import forward_noise_check, gp_demo
from hdiff.diffusion import StructuredDiffusion
from hdiff.gp import GPPrior

ROW = re.compile(r"i=(\d+)\s*: √ᾱ_i = ([\d.]+), rms \|τ\^i − E\[τ\^i\|τ\^0\]\| = ([\d.]+) "
                 r"\(closed form √\(1 − ᾱ_i\)·σ_K = ([\d.]+)\)")


def test_printed_noise_matches_its_closed_form_and_grows_with_the_step(tmp_path, capsys):
    gp_demo(tmp_path)
    out = capsys.readouterr().out
    sigma_k = float(re.search(r"σ_K = rms position σ of K = ([\d.]+)", out).group(1))
    rows = [tuple(float(x) for x in m.groups()) for m in ROW.finditer(out)]
    assert [int(r[0]) for r in rows] == [1, 16, 32, 64]
    ab = StructuredDiffusion(n_steps=64, schedule="cosine").alphas_cumprod.numpy()
    for i, keep, rms, closed in rows:
        assert abs(keep - np.sqrt(ab[int(i) - 1])) <= 5e-4
        assert abs(closed - np.sqrt(1 - ab[int(i) - 1]) * sigma_k) <= 2e-4
        assert abs(rms / closed - 1) < 0.05                   # 1024 draws a step
    assert np.all(np.diff([r[2] for r in rows]) > 0)
    assert "max position deviation" not in out


def test_the_check_estimates_the_closed_form_on_an_independent_covariance():
    prior = GPPrior.constant_velocity(horizon=16, dof=2, dt=0.1, qc=1.0,
                                      start_cov=[1.0, 1.0, 1.0, 1.0])
    cov = np.linalg.inv(prior.dense_precision())              # K from Λ, not from chol
    sigma_k = np.sqrt(np.diag(cov).reshape(16, 4)[:, :2].mean())
    gen = torch.Generator().manual_seed(3)
    x0 = prior.sample(1, gen)
    diff = StructuredDiffusion(n_steps=10, schedule="linear")
    got_sigma, rows = forward_noise_check(diff, prior, x0, [1, 5, 10], 4000, gen)
    np.testing.assert_allclose(got_sigma, sigma_k, rtol=1e-9)
    assert [r[0] for r in rows] == [1, 5, 10]
    ab = diff.alphas_cumprod.numpy()
    for (_, keep, rms, closed), ref in zip(rows, ab[[0, 4, 9]], strict=True):
        np.testing.assert_allclose([keep, closed], [np.sqrt(ref), np.sqrt(1 - ref) * sigma_k])
        assert abs(rms / closed - 1) < 0.03
