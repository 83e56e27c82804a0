"""The few-step structured DDIM sampler against textbook DDIM (K = I), a dense-matrix
computation (structured K), the ancestral step it reduces to (η = 1, all steps), and
Monte Carlo against the ancestral sampler."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hdiff.diffusion import StructuredDiffusion
from hdiff.gp import GPPrior

H, D = 8, 2


def denoiser(x, i):
    """A fixed x0-predictor that depends on the input and the step."""
    return 0.6 * x + 0.05 * i.to(x.dtype)[:, None, None] - 0.1


def small_posterior():
    prior = GPPrior.constant_velocity(horizon=H, dof=1, dt=0.1, qc=2.0, start_cov=1.0)
    return prior.condition(times=[0, 4, 7], values=[[0.2, 0.0], [0.5, 1.0], [-0.3, 0.0]],
                           obs_cov=[[1e-2, 1e-2], [5e-2, 1.0], [1e-2, np.inf]])


def test_strided_steps_visit_the_schedule():
    diff = StructuredDiffusion(64, "cosine", prediction="x0")
    assert diff.strided_steps(64) == list(range(1, 65))
    assert diff.strided_steps(1) == [64]
    assert diff.strided_steps(8) == [8, 16, 24, 32, 40, 48, 56, 64]
    steps = diff.strided_steps(5)
    assert steps == sorted(set(steps)) and steps[-1] == 64
    with pytest.raises(ValueError, match="sample_steps"):
        diff.strided_steps(65)


@pytest.mark.parametrize("eta", [0.0, 0.7])
def test_identity_covariance_is_textbook_ddim(eta):
    """x_j = √ᾱ_j x̂0 + √(1 − ᾱ_j − σ²) ε̂ + σ z, ε̂ = (x_i − √ᾱ_i x̂0)/√(1 − ᾱ_i),
    σ = η √((1 − ᾱ_j)/(1 − ᾱ_i)) √(1 − ᾱ_i/ᾱ_j), written here from Song et al. eq. 12."""
    diff = StructuredDiffusion(20, "cosine", prediction="x0")
    k, n = 5, 3
    got = diff.p_sample_loop(denoiser, None, n=n, shape=(H, D), sample_steps=k, eta=eta,
                             generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    gen = torch.Generator().manual_seed(4)
    ab = diff.alphas_cumprod
    x = torch.randn((n, H, D), generator=gen, dtype=torch.float64)
    steps = [4, 8, 12, 16, 20][::-1] + [0]
    for i, j in zip(steps[:-1], steps[1:], strict=True):
        a_i = ab[i - 1]
        a_j = ab[j - 1] if j else torch.tensor(1.0, dtype=torch.float64)
        x0 = denoiser(x, torch.full((n,), i))
        eps = (x - a_i.sqrt() * x0) / (1 - a_i).sqrt()
        sigma = eta * ((1 - a_j) / (1 - a_i) * (1 - a_i / a_j)).sqrt()
        x = a_j.sqrt() * x0 + (1 - a_j - sigma ** 2).sqrt() * eps
        if j:
            x = x + sigma * torch.randn((n, H, D), generator=gen, dtype=torch.float64)
    torch.testing.assert_close(got, x, rtol=1e-10, atol=1e-10)


def test_structured_covariance_matches_the_dense_computation():
    """η = 0 on a GP posterior: ε̂ = L⁻¹(u_i − √ᾱ_i û0)/√(1 − ᾱ_i) with the dense Cholesky
    factor L of K, u_j = √ᾱ_j û0 + √(1 − ᾱ_j) L ε̂."""
    post = small_posterior()
    diff = StructuredDiffusion(16, "cosine", prediction="x0")
    n = 4
    got = diff.p_sample_loop(denoiser, post, n=n, sample_steps=4, eta=0.0,
                             generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    chol = torch.linalg.cholesky(post.dense_covariance())
    xi = post.mean.reshape(-1)
    x = xi + post.sample_noise(n, torch.Generator().manual_seed(1)).reshape(n, -1)
    ab = diff.alphas_cumprod
    steps = diff.strided_steps(4)[::-1] + [0]
    for i, j in zip(steps[:-1], steps[1:], strict=True):
        a_i, a_j = ab[i - 1], (ab[j - 1] if j else torch.tensor(1.0, dtype=torch.float64))
        u0 = denoiser(x.reshape(n, H, D), torch.full((n,), i)).reshape(n, -1) - xi
        u = x - xi
        eps = torch.linalg.solve_triangular(chol, (u - a_i.sqrt() * u0).T, upper=False).T
        eps = eps / (1 - a_i).sqrt()
        x = xi + a_j.sqrt() * u0 + (1 - a_j).sqrt() * eps @ chol.T
    torch.testing.assert_close(got.reshape(n, -1), x, rtol=1e-8, atol=1e-8)


def test_all_steps_with_eta_one_is_the_ancestral_step():
    post = small_posterior()
    diff = StructuredDiffusion(16, "cosine", prediction="x0")
    gen = torch.Generator().manual_seed(0)
    x = post.sample(3, gen)
    x0 = denoiser(x, torch.full((3,), 9))
    for i in (1, 2, 9, 16):
        mean, sigma = diff.ddim_step(x, x0, i, i - 1, post, eta=1.0)
        ref, var = diff.q_posterior(x, x0, torch.full((3,), i), post)
        torch.testing.assert_close(mean, ref, rtol=1e-9, atol=1e-9)
        assert sigma ** 2 == pytest.approx(float(var[0]), rel=1e-9, abs=1e-12)


def test_all_steps_with_eta_one_matches_the_ancestral_sampler_in_distribution():
    """Monte Carlo: 20,000 plans each; means within 5 standard errors, stds within 4%."""
    post = small_posterior()
    diff = StructuredDiffusion(16, "cosine", prediction="x0")
    n = 20_000
    kw = {"n": n, "dtype": torch.float64}
    a = diff.p_sample_loop(denoiser, post, generator=torch.Generator().manual_seed(1), **kw)
    b = diff.p_sample_loop(denoiser, post, sample_steps=16, eta=1.0,
                           generator=torch.Generator().manual_seed(2), **kw)
    se = (a.std(0) ** 2 / n + b.std(0) ** 2 / n).sqrt()
    assert ((a.mean(0) - b.mean(0)).abs() <= 5 * se + 1e-12).all()
    ratio = b.std(0) / a.std(0).clamp(min=1e-12)
    assert ((ratio - 1).abs()[a.std(0) > 1e-6] < 0.04).all()


def test_truncated_chain_starts_from_the_scaled_prior():
    """start_step = i0: the first denoiser input is N(ξ, (1 − ᾱ_{i0}) K) (Monte Carlo), and
    the calls visit the strided steps below i0."""
    post = small_posterior()
    diff = StructuredDiffusion(16, "cosine", prediction="x0")
    seen = []

    def record(x, i):
        seen.append((x.clone(), int(i[0])))
        return denoiser(x, i)

    diff.p_sample_loop(record, post, n=20_000, sample_steps=3, start_step=6,
                       generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    assert [step for _, step in seen] == [6, 4, 2]
    first = seen[0][0]
    std = (post.dense_covariance().diagonal() * (1 - diff.alphas_cumprod[5])).sqrt()
    torch.testing.assert_close(first.std(0).reshape(-1), std, rtol=0.03, atol=1e-6)
    torch.testing.assert_close(first.mean(0), post.mean, rtol=0, atol=0.02)
    with pytest.raises(ValueError, match="needs sample_steps"):
        diff.p_sample_loop(denoiser, post, n=2, start_step=6)
