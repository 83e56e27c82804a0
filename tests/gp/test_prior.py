"""GPPrior against dense references built from the paper's equations."""

import numpy as np
import pytest
import torch

from hdiff.gp import FactorCache, GPPrior, condition_batch
from hdiff.gp.dense import condition, cv_matrices, prior_moments, rel_err, selection
from hdiff.gp.dynamics import constant_acceleration_template

TOL = 1e-6


def test_constant_velocity_matches_recursion():
    h, dof, dt, qc = 20, 2, 0.1, np.array([0.5, 2.0])
    m0 = np.array([1.0, -1.0, 0.3, 0.2])
    s0 = np.diag([0.1, 0.2, 0.3, 0.4]) + 0.01
    prior = GPPrior.constant_velocity(h, dof, dt, qc=qc, start_mean=m0, start_cov=s0)
    phi, q = cv_matrices(dof, dt, qc)
    mean, k = prior_moments(phi, q, s0, m0, h)
    assert prior.mean.dtype == torch.float64 and prior.mean.shape == (h, 2 * dof)
    assert rel_err(prior.mean.reshape(-1), mean) < TOL
    assert rel_err(prior.dense_covariance(), k) < TOL


def test_constant_acceleration_matches_recursion():
    h, dof, dt = 12, 1, 0.2
    prior = GPPrior.constant_acceleration(h, dof, dt, qc=3.0, start_mean=[0.0, 1.0, 0.5])
    phi1, q1, _ = constant_acceleration_template(dt)
    assert np.allclose(phi1, [[1, dt, dt**2 / 2], [0, 1, dt], [0, 0, 1]])
    assert np.allclose(q1[0], [dt**5 / 20, dt**4 / 8, dt**3 / 6])
    mean, k = prior_moments(phi1, 3.0 * q1, np.eye(3), [0.0, 1.0, 0.5], h)
    assert prior.d == 3 and rel_err(prior.mean.reshape(-1), mean) < TOL
    assert rel_err(prior.dense_covariance(), k) < TOL


def _reference(prior_kw, times, dims, values, ky):
    h, dof, dt = prior_kw["horizon"], prior_kw["dof"], prior_kw["dt"]
    phi, q = cv_matrices(dof, dt, prior_kw.get("qc", 1.0))
    d = 2 * dof
    mean, k = prior_moments(phi, q, np.eye(d) * prior_kw.get("start_cov", 1.0), np.zeros(d), h)
    c = selection(times, dims, h, d)
    return condition(mean, k, c, np.asarray(values).reshape(-1), ky)


@pytest.mark.parametrize("horizon", [24, 256])
def test_condition_full_state_scalar_ky(horizon):
    kw = dict(horizon=horizon, dof=2, dt=0.01, qc=1.0)
    rng = np.random.default_rng(0)
    times = [0, horizon // 3, horizon - 1]
    values = rng.normal(size=(3, 4))
    post = GPPrior.constant_velocity(**kw).condition(times, values, obs_cov=1e-3)
    mean, k = _reference(kw, times, range(4), values, 1e-3 * np.eye(12))
    assert rel_err(post.mean.reshape(-1), mean) < TOL
    assert rel_err(post.dense_covariance(), k) < TOL


@pytest.mark.parametrize("horizon", [24, 256])
def test_condition_positions_only_matrix_ky(horizon):
    kw = dict(horizon=horizon, dof=2, dt=0.01, qc=[1.0, 3.0])
    rng = np.random.default_rng(1)
    times = [0, 5, 5, horizon - 1]  # a duplicated time with correlated noise
    values = rng.normal(size=(4, 2))
    ky = np.diag([1e-4, 1e-4, 0.02, 0.03, 0.01, 0.02, 1e-4, 1e-4])
    ky[2:6, 2:6] += 0.005  # correlations among the two observations at t = 5
    post = GPPrior.constant_velocity(**kw).condition(times, values, ky, dims=(0, 1))
    mean, k = _reference(kw, times, (0, 1), values, ky)
    assert rel_err(post.mean.reshape(-1), mean) < TOL
    assert rel_err(post.dense_covariance(), k) < TOL


def test_condition_per_observation_and_unobserved_elements():
    kw = dict(horizon=30, dof=1, dt=0.05, qc=2.0)
    values = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.0]])
    var = np.array([[1e-4, 1e-4], [0.1, 0.2], [1e-3, np.inf]])  # goal velocity unobserved
    post = GPPrior.constant_velocity(**kw).condition([0, 15, 29], values, var)
    # reference: drop the unobserved element entirely
    times, dims = [0, 0, 15, 15, 29], [0, 1, 0, 1, 0]
    h, d = 30, 2
    c = np.zeros((5, h * d))
    for r, (t, k) in enumerate(zip(times, dims, strict=True)):
        c[r, t * d + k] = 1
    phi, q = cv_matrices(1, 0.05, 2.0)
    mean, k = prior_moments(phi, q, np.eye(2), np.zeros(2), h)
    y = np.array([0.0, 0.0, 1.0, 0.5, 2.0])
    ref_mean, ref_k = condition(mean, k, c, y, np.diag([1e-4, 1e-4, 0.1, 0.2, 1e-3]))
    assert rel_err(post.mean.reshape(-1), ref_mean) < TOL
    assert rel_err(post.dense_covariance(), ref_k) < TOL
    per_obs = GPPrior.constant_velocity(**kw).condition([0, 29], values[[0, 2]], [1e-4, 1e-3])
    ref2 = _reference(kw, [0, 29], (0, 1), values[[0, 2]], np.diag([1e-4] * 2 + [1e-3] * 2))
    assert rel_err(per_obs.mean.reshape(-1), ref2[0]) < TOL


def test_posterior_is_a_prior_sequential_equals_joint():
    prior = GPPrior.constant_velocity(40, 2, 0.02, qc=0.7)
    rng = np.random.default_rng(2)
    y1, y2 = rng.normal(size=(2, 4)), rng.normal(size=(1, 2))
    seq = prior.condition([0, 39], y1, 1e-3).condition([20], y2, 0.05, dims=(0, 1))
    ky = np.diag([1e-3] * 8)
    joint = np.concatenate([y1.reshape(-1), y2.reshape(-1)])
    phi, q = cv_matrices(2, 0.02, 0.7)
    mean, k = prior_moments(phi, q, np.eye(4), np.zeros(4), 40)
    c = np.vstack([selection([0, 39], range(4), 40, 4), selection([20], (0, 1), 40, 4)])
    ref_m, ref_k = condition(mean, k, c, joint, np.diag(np.r_[np.diag(ky), [0.05, 0.05]]))
    assert rel_err(seq.mean.reshape(-1), ref_m) < TOL
    assert rel_err(seq.dense_covariance(), ref_k) < TOL


def test_batched_values_share_covariance():
    prior = GPPrior.constant_velocity(16, 2, 0.05)
    vals = np.random.default_rng(3).normal(size=(5, 2, 4))
    post = prior.condition([0, 15], vals, 1e-2)
    assert post.mean.shape == (5, 16, 4)
    for b in range(5):
        single = prior.condition([0, 15], vals[b], 1e-2)
        assert rel_err(post.mean[b], single.mean) < 1e-12


def test_scale_noise_is_a_square_root_and_whiten_inverts_it():
    post = GPPrior.constant_velocity(24, 2, 0.01).condition([0, 23], np.zeros((2, 4)), 1e-4)
    n = 24 * 4
    eye = torch.eye(n, dtype=torch.float64).reshape(n, 24, 4)
    s = post.scale_noise(eye).reshape(n, n).T  # columns are K^{1/2} e_j
    k = post.dense_covariance()
    assert rel_err(s @ s.T, k) < TOL
    u = torch.randn(3, 24, 4, dtype=torch.float64)
    assert rel_err(post.scale_noise(post.whiten(u)), u) < 1e-9


def test_sample_monte_carlo_matches_dense_moments():
    post = GPPrior.constant_velocity(6, 1, 0.1, qc=1.0).condition([0, 5], [[0, 0], [1, 0]], 0.01)
    gen = torch.Generator().manual_seed(0)
    x = post.sample(40000, gen).reshape(40000, -1)
    k = post.dense_covariance()
    std = k.diagonal().sqrt()
    assert ((x.mean(0) - post.mean.reshape(-1)).abs() / std).max() < 0.03
    emp = torch.cov(x.T)
    assert ((emp - k).abs() / (std[:, None] * std[None, :])).max() < 0.03


def test_mahalanobis_matches_dense_and_is_differentiable():
    post = GPPrior.constant_velocity(64, 2, 0.01, qc=2.0).condition(
        [0, 30, 63], np.ones((3, 4)), [1e-4, 0.1, 1e-4])
    v = torch.randn(4, 64, 4, dtype=torch.float64, requires_grad=True)
    prec = np.linalg.inv(post.dense_covariance().numpy())
    flat = v.detach().reshape(4, -1).numpy()
    ref = np.einsum("bi,ij,bj->b", flat, prec, flat)
    m = post.mahalanobis(v)
    assert rel_err(m.detach(), ref) < TOL
    m.sum().backward()
    assert rel_err(v.grad.reshape(4, -1), 2 * flat @ prec) < TOL


def test_positions_view_moments_norm_and_gradient():
    post = GPPrior.constant_velocity(40, 3, 0.05, qc=[1.0, 2.0, 0.5]).condition(
        [0, 20, 39], np.random.default_rng(4).normal(size=(3, 3)), 1e-3, dims=(0, 1, 2))
    view = post.positions()
    idx = (np.arange(40)[:, None] * 6 + np.arange(3)).ravel()
    k_full = post.dense_covariance().numpy()
    k_pos = k_full[np.ix_(idx, idx)]
    assert view.mean.shape == (40, 3)
    assert rel_err(view.mean.reshape(-1), post.mean.numpy().reshape(-1)[idx]) < 1e-12
    assert rel_err(view.dense_covariance(), k_pos) < 1e-12
    v = torch.randn(2, 40, 3, dtype=torch.float64, requires_grad=True)
    prec = np.linalg.inv(k_pos)
    flat = v.detach().reshape(2, -1).numpy()
    m = view.mahalanobis(v)
    assert rel_err(m.detach(), np.einsum("bi,ij,bj->b", flat, prec, flat)) < TOL
    m.sum().backward()
    assert rel_err(v.grad.reshape(2, -1), 2 * flat @ prec) < TOL
    assert view.sample(3).shape == (3, 40, 3)


def test_affine_transform_is_dkd():
    post = GPPrior.constant_velocity(12, 2, 0.1).condition([0, 11], np.ones((2, 4)), 1e-2)
    a, b = np.array([0.5, 2.0, 0.1, 0.2]), np.array([1.0, -1.0, 0.0, 0.3])
    out = post.affine(a, b)
    big_a = np.tile(a, 12)
    k = post.dense_covariance().numpy()
    assert rel_err(out.dense_covariance(), big_a[:, None] * k * big_a[None, :]) < TOL
    assert rel_err(out.mean, post.mean.numpy() * a + b) < 1e-12
    pv = post.positions().affine(a[:2], b[:2])
    assert rel_err(pv.mean, post.mean.numpy()[:, :2] * a[:2] + b[:2]) < 1e-12


def test_cache_reuses_factors_and_stays_bounded():
    cache = FactorCache(max_bytes=10 * 2**20)
    prior = GPPrior.constant_velocity(64, 2, 0.01, cache=cache)
    p1 = prior.condition([0, 63], np.zeros((2, 4)), 1e-3)
    p2 = prior.condition([0, 63], np.ones((2, 4)), 1e-3)
    assert p1.chol is p2.chol and cache.hits >= 1
    small = FactorCache(max_bytes=3 * p1.chol.nbytes)
    prior_small = GPPrior.constant_velocity(64, 2, 0.01, cache=small)
    for t in range(1, 30):
        prior_small.condition([0, t], np.zeros((2, 4)), 1e-3)
    assert len(small) <= 3 and small.nbytes <= small.max_bytes


def test_condition_batch_groups_by_timing():
    prior = GPPrior.constant_velocity(32, 2, 0.01)
    rng = np.random.default_rng(5)
    times = np.array([[0, 10, 31], [0, 20, 31], [0, 10, 31]])
    values = rng.normal(size=(3, 3, 4))
    var = np.full((3, 3, 4), 1e-3)
    batch = condition_batch(prior, times, values, var)
    assert len(batch.groups) == 2 and batch.mean.shape == (3, 32, 4)
    v = torch.randn(3, 32, 4, dtype=torch.float64)
    for b in range(3):
        single = prior.condition(times[b], values[b], var[b])
        assert rel_err(batch.mean[b], single.mean) < 1e-12
        assert rel_err(batch.mahalanobis(v)[b], single.mahalanobis(v[b])) < 1e-12
    assert batch.sample_noise(3).shape == (3, 32, 4)


def test_fit_qc_recovers_the_generating_density():
    from hdiff.gp.calibrate import fit_qc

    qc = np.array([0.5, 4.0])
    prior = GPPrior.constant_velocity(64, 2, 0.05, qc=qc, start_cov=1.0)
    x = prior.sample(400, torch.Generator().manual_seed(9)).numpy()
    est = fit_qc(x, 0.05, 2)
    assert np.allclose(est, qc, rtol=0.03)


def test_marginal_view_keeps_pos_and_vel_of_constant_acceleration():
    post = GPPrior.constant_acceleration(20, 2, 0.1).condition([0, 19], np.ones((2, 2)), 1e-3,
                                                               dims=(0, 1))
    view = post.positions(keep=4)
    idx = (np.arange(20)[:, None] * 6 + np.arange(4)).ravel()
    k = post.dense_covariance().numpy()[np.ix_(idx, idx)]
    v = torch.randn(3, 20, 4, dtype=torch.float64)
    flat = v.reshape(3, -1).numpy()
    ref = np.einsum("bi,ij,bj->b", flat, np.linalg.inv(k), flat)
    assert view.mean.shape == (20, 4) and rel_err(view.mahalanobis(v), ref) < TOL
    assert rel_err(view.dense_covariance(), k) < 1e-12
