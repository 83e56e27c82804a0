"""Structured diffusion against closed forms (eqs. 10-11, 16), Bayes' rule and Monte Carlo."""

import numpy as np
import pytest
import torch

from hdiff.diffusion import StructuredDiffusion
from hdiff.gp import GPPrior
from hdiff.gp.dense import rel_err

H, DOF = 6, 1


@pytest.fixture(scope="module")
def prior():
    base = GPPrior.constant_velocity(H, DOF, 0.2, qc=1.5)
    return base.condition([0, H - 1], [[0.0, 0.0], [1.0, 0.0]], [1e-2, 5e-2])


@pytest.fixture(scope="module")
def diff():
    return StructuredDiffusion(n_steps=20, schedule="cosine")


def _mc_moments(x):
    flat = x.reshape(x.shape[0], -1)
    return flat.mean(0), torch.cov(flat.T)


def _check_gaussian(x, mean, cov, tol=0.04):
    m, c = _mc_moments(x)
    std = cov.diagonal().sqrt()
    assert ((m - mean.reshape(-1)).abs() / std).max() < tol
    assert ((c - cov).abs() / (std[:, None] * std[None, :])).max() < tol


def test_schedules():
    cos = StructuredDiffusion(64, "cosine")
    lin = StructuredDiffusion(64, "linear")
    for d in (cos, lin):
        assert d.betas.shape == (64,) and bool(((d.betas > 0) & (d.betas < 1)).all())
        assert bool((d.alphas_cumprod[1:] < d.alphas_cumprod[:-1]).all())
    custom = StructuredDiffusion(betas=torch.tensor([0.1, 0.2]))
    assert custom.n_steps == 2 and torch.allclose(custom.alphas_cumprod[-1],
                                                  torch.tensor(0.9 * 0.8, dtype=torch.float64))
    with pytest.raises(ValueError, match="schedule"):
        StructuredDiffusion(10, "quadratic")
    with pytest.raises(ValueError, match="betas"):
        StructuredDiffusion(betas=torch.tensor([0.0, 1.2]))


@pytest.mark.parametrize("step", [1, 7, 20])
def test_q_sample_matches_marginal_eq10(prior, diff, step):
    n = 40000
    x0 = torch.linspace(-1, 1, H * 2, dtype=torch.float64).reshape(1, H, 2).expand(n, -1, -1)
    i = torch.full((n,), step)
    gen = torch.Generator().manual_seed(step)
    x = diff.q_sample(x0, i, prior, generator=gen)
    ab = diff.alphas_cumprod[step - 1]
    mean = ab.sqrt() * x0[0] + (1 - ab.sqrt()) * prior.mean
    _check_gaussian(x, mean, (1 - ab) * prior.dense_covariance())


def test_iterated_forward_kernel_matches_marginal(prior, diff):
    n, steps = 40000, 9
    gen = torch.Generator().manual_seed(1)
    x0 = torch.full((n, H, 2), 0.5, dtype=torch.float64)
    x = x0.clone()
    for j in range(steps):  # eq. (10): N(√α x + (1 − √α) ξ, β K)
        a = diff.alphas[j]
        x = a.sqrt() * x + (1 - a.sqrt()) * prior.mean + (1 - a).sqrt() * prior.sample_noise(n, gen)
    ab = diff.alphas_cumprod[steps - 1]
    mean = ab.sqrt() * x0[0] + (1 - ab.sqrt()) * prior.mean
    _check_gaussian(x, mean, (1 - ab) * prior.dense_covariance())


@pytest.mark.parametrize("step", [1, 2, 11, 20])
def test_q_posterior_is_bayes_rule(prior, diff, step):
    """Posterior of N(τ^{i−1}; m, (1−ᾱ_{i−1})K) × N(τ^i; √α τ^{i−1} + (1−√α)ξ, βK)."""
    gen = torch.Generator().manual_seed(2)
    x0 = torch.randn(3, H, 2, dtype=torch.float64, generator=gen)
    xi_t = torch.randn(3, H, 2, dtype=torch.float64, generator=gen)
    i = torch.full((3,), step)
    mean, var = diff.q_posterior(xi_t, x0, i, prior)
    a, b = diff.alphas[step - 1], diff.betas[step - 1]
    abp = diff.alphas_cumprod_prev[step - 1]
    xi = prior.mean.reshape(-1)
    m_prev = abp.sqrt() * x0.reshape(3, -1) + (1 - abp.sqrt()) * xi
    if step == 1:  # ᾱ_0 = 1: τ^0 is known exactly, the posterior is a point mass at τ^0
        assert rel_err(mean, x0) < 1e-12 and float(var.abs().max()) == 0.0
        return
    k_inv = torch.linalg.inv(prior.dense_covariance())
    prec = k_inv / (1 - abp) + a / b * k_inv
    cov = torch.linalg.inv(prec)
    rhs = (m_prev / (1 - abp) + a.sqrt() / b * (xi_t.reshape(3, -1) - (1 - a.sqrt()) * xi)) @ k_inv
    ref_mean = rhs @ cov
    assert rel_err(mean.reshape(3, -1), ref_mean) < 1e-6
    assert rel_err(var[0] * prior.dense_covariance(), cov) < 1e-6


def test_eta_of_the_paper_equals_one_minus_c1_c2(diff):
    b, a = diff.betas[1:], diff.alphas[1:]
    ab, abp = diff.alphas_cumprod[1:], diff.alphas_cumprod_prev[1:]
    eta = (b * (1 - abp.sqrt()) - a.sqrt() * (1 - abp) * (1 - a.sqrt())) / (1 - ab)
    assert torch.allclose(eta, 1 - diff.c1[1:] - diff.c2[1:], atol=1e-12)
    paper_var = 1 / (a / (1 - a) + 1 / (1 - abp))
    assert torch.allclose(paper_var, diff.posterior_variance[1:], rtol=1e-10)


def test_isotropic_case_is_ddpm(diff):
    gen = torch.Generator().manual_seed(3)
    x0, xt = torch.randn(2, 4, 8, 3, dtype=torch.float64, generator=gen)
    i = torch.tensor([1, 5, 12, 20])
    mean, var = diff.q_posterior(xt, x0, i)
    b, ab = diff.betas[i - 1], diff.alphas_cumprod[i - 1]
    abp, a = diff.alphas_cumprod_prev[i - 1], diff.alphas[i - 1]
    ddpm = (abp.sqrt() * b / (1 - ab))[:, None, None] * x0 + \
        (a.sqrt() * (1 - abp) / (1 - ab))[:, None, None] * xt
    assert torch.allclose(mean, ddpm) and torch.allclose(var, b * (1 - abp) / (1 - ab))
    eps = torch.randn(4, 8, 3, dtype=torch.float64, generator=gen)
    direct = ab.sqrt()[:, None, None] * x0 + (1 - ab).sqrt()[:, None, None] * eps
    assert torch.allclose(diff.q_sample(x0, i, None, noise=eps), direct)


def test_whitened_chain_is_isotropic_ddpm(prior, diff):
    gen = torch.Generator().manual_seed(4)
    x0 = torch.randn(5, H, 2, dtype=torch.float64, generator=gen)
    eps = torch.randn(5, H, 2, dtype=torch.float64, generator=gen)
    i = torch.tensor([1, 4, 9, 15, 20])
    x = diff.q_sample(x0, i, prior, noise=eps)
    z0 = prior.whiten(x0 - prior.mean)
    ab = diff.alphas_cumprod[i - 1][:, None, None]
    assert rel_err(prior.whiten(x - ab.sqrt() * prior.mean - (1 - ab.sqrt()) * prior.mean),
                   ab.sqrt() * z0 + (1 - ab).sqrt() * eps) < 1e-8


@pytest.mark.parametrize("prediction", ["eps", "x0"])
def test_loss_equals_mahalanobis_form_eq16(prior, prediction):
    diff = StructuredDiffusion(20, "cosine", prediction=prediction)
    gen = torch.Generator().manual_seed(5)
    x0 = torch.randn(4, H, 2, dtype=torch.float64, generator=gen)
    eps = torch.randn(4, H, 2, dtype=torch.float64, generator=gen)
    out = torch.randn(4, H, 2, dtype=torch.float64, generator=gen)
    i = torch.tensor([2, 6, 13, 20])
    x = diff.q_sample(x0, i, prior, noise=eps)
    x0_hat = out if prediction == "x0" else diff.predict_x0(x, i, out, prior)
    mu_true, _ = diff.q_posterior(x, x0, i, prior)
    mu_model, _ = diff.q_posterior(x, x0_hat, i, prior)
    k_inv = torch.linalg.inv(prior.dense_covariance())
    dv = (mu_true - mu_model).reshape(4, -1)
    dense = torch.einsum("bi,ij,bj->b", dv, k_inv, dv)
    loss = diff.loss(out, x0, i, prior, noise=eps, weighting="elbo")
    assert rel_err(loss, dense) < 1e-6


@pytest.mark.parametrize("prediction", ["eps", "x0"])
def test_simple_loss_is_mse_when_isotropic(prediction):
    diff = StructuredDiffusion(10, prediction=prediction)
    x0, out, eps = torch.randn(3, 2, 8, 4)
    i = torch.tensor([1, 5, 10])
    loss = diff.loss(out, x0, i, None, noise=eps)
    target = eps if prediction == "eps" else x0
    assert torch.allclose(loss, (target - out).pow(2).mean(dim=(1, 2)), atol=1e-6)


def test_sampler_isotropic_equals_handwritten_ddpm():
    diff = StructuredDiffusion(8, prediction="eps")
    net = torch.nn.Linear(3, 3, bias=False).double()

    def denoiser(x, i):
        return net(x) * 0.1

    def noise_source(seed):
        return torch.Generator().manual_seed(seed)

    out = diff.p_sample_loop(denoiser, None, n=4, shape=(5, 3), generator=noise_source(0),
                             dtype=torch.float64)
    gen = noise_source(0)
    x = torch.randn((4, 5, 3), generator=gen, dtype=torch.float64)
    for step in range(8, 0, -1):
        k = step - 1
        eps = denoiser(x, None)
        x0 = (x - (1 - diff.alphas_cumprod[k]).sqrt() * eps) / diff.alphas_cumprod[k].sqrt()
        mean = diff.c1[k] * x0 + diff.c2[k] * x
        z = torch.randn((4, 5, 3), generator=gen, dtype=torch.float64)
        x = mean if step == 1 else mean + diff.posterior_variance[k].sqrt() * z
    assert torch.allclose(out, x, atol=1e-12)


def test_sampler_structured_starts_at_prior_and_hooks_run(prior):
    diff = StructuredDiffusion(10, prediction="x0")
    target = torch.zeros(H, 2, dtype=torch.float64)
    calls = []

    def inpaint(x):
        x = x.clone()
        x[:, 0] = 0.25
        return x

    def guide(mean, step):
        calls.append(step)
        return mean

    x, chain = diff.p_sample_loop(lambda x, i: target.expand_as(x), prior, n=20000,
                                  generator=torch.Generator().manual_seed(6), inpaint=None,
                                  return_chain=True, dtype=torch.float64)
    assert chain.shape == (11, 20000, H, 2)
    _check_gaussian(chain[0], prior.mean, prior.dense_covariance())  # τ^N ~ N(ξ, K)
    assert torch.allclose(x, target.expand_as(x), atol=1e-12)  # oracle x0 → exact at i = 1
    x = diff.p_sample_loop(lambda x, i: target.expand_as(x), prior, n=3, inpaint=inpaint,
                           guide=guide, dtype=torch.float64)
    assert calls == list(range(10, 0, -1)) and torch.all(x[:, 0] == 0.25)


def test_sampler_linear_denoiser_matches_exact_chain_covariance(prior):
    """With x̂0 = ξ + g_i (τ − ξ) the chain is linear-Gaussian: u_{i−1} = a_i u_i + √β̃_i L z,
    a_i = c1_i g_i + c2_i, so τ^0 ~ N(ξ, v_0 K) with v_{i−1} = a_i² v_i + β̃_i, v_N = 1.
    g_i is the exact posterior-mean denoiser of data N(ξ, s K), so v_0 ≈ s as well."""
    s = 0.3
    diff = StructuredDiffusion(100, "linear", prediction="x0")
    xi = prior.mean
    ab = diff.alphas_cumprod
    g = ab.sqrt() * s / (ab * s + 1 - ab)

    def denoiser(x, i):
        return xi + g[i - 1].reshape(-1, 1, 1) * (x - xi)

    v = torch.tensor(1.0, dtype=torch.float64)
    for k in range(diff.n_steps - 1, -1, -1):
        v = (diff.c1[k] * g[k] + diff.c2[k]) ** 2 * v + diff.posterior_variance[k]
    assert abs(float(v) - s) / s < 0.15
    x = diff.p_sample_loop(denoiser, prior, n=20000, generator=torch.Generator().manual_seed(7),
                           dtype=torch.float64)
    _check_gaussian(x, xi, v * prior.dense_covariance())


def test_bad_steps_and_prediction():
    with pytest.raises(ValueError, match="prediction"):
        StructuredDiffusion(10, prediction="v")
    diff = StructuredDiffusion(10)
    with pytest.raises(ValueError, match=r"\[1, 10\]"):
        diff.q_sample(torch.zeros(1, 4, 2), torch.tensor([0]))
    with pytest.raises(ValueError, match="noise"):
        diff.loss(torch.zeros(1, 4, 2), torch.zeros(1, 4, 2), torch.tensor([1]))
    assert np.isfinite(float(diff.betas.sum()))
