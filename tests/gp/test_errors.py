"""Bad input to the GP core raises ValueError naming the problem and the fix."""

import numpy as np
import pytest

from hdiff.gp import FactorCache, GPPrior


@pytest.fixture(scope="module")
def prior():
    return GPPrior.constant_velocity(16, 2, 0.1)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(times=[0, 16], values=np.zeros((2, 4)), obs_cov=1.0), r"\[0, 16\)"),
        (dict(times=[-1], values=np.zeros((1, 4)), obs_cov=1.0), r"\[0, 16\)"),
        (dict(times=[0.5], values=np.zeros((1, 4)), obs_cov=1.0), "integer"),
        (dict(times=[0, 3], values=np.zeros((3, 4)), obs_cov=1.0), "shape"),
        (dict(times=[0], values=np.zeros((1, 4)), obs_cov=1.0, dims=(0, 1)), "shape"),
        (dict(times=[0], values=np.zeros((1, 2)), obs_cov=1.0, dims=(0, 7)), "dims"),
        (dict(times=[0], values=[[np.nan, 0, 0, 0]], obs_cov=1.0), "NaN"),
        (dict(times=[0], values=np.zeros((1, 4)), obs_cov=-1.0), "> 0"),
        (dict(times=[0], values=np.zeros((1, 4)), obs_cov=0.0), "> 0"),
        (dict(times=[0], values=np.zeros((1, 4)), obs_cov=np.ones((3, 3))), "shape"),
        (dict(times=[0], values=np.zeros((1, 4)), obs_cov=-np.eye(4)), "positive definite"),
        (dict(times=[0, 5], values=np.zeros((2, 4)), obs_cov=np.ones((8, 8)) + np.eye(8)),
         "different times"),
    ],
)
def test_condition_rejects(prior, kwargs, match):
    with pytest.raises(ValueError, match=match):
        prior.condition(**kwargs)


def test_duplicated_times_with_singular_ky(prior):
    ky = np.kron(np.ones((2, 2)), np.eye(4))  # two identical, fully correlated observations
    with pytest.raises(ValueError, match="Duplicated times"):
        prior.condition([3, 3], np.zeros((2, 4)), ky)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(horizon=1, dof=2, dt=0.1), "horizon"),
        (dict(horizon=8, dof=2, dt=0.0), "dt"),
        (dict(horizon=8, dof=2, dt=0.1, qc=-1.0), "qc"),
        (dict(horizon=8, dof=2, dt=0.1, qc=[1.0, 2.0, 3.0]), "one value per degree"),
        (dict(horizon=8, dof=2, dt=0.1, start_cov=np.zeros((4, 4))), "start_cov"),
        (dict(horizon=8, dof=2, dt=0.1, start_mean=[0.0, 1.0]), "start_mean"),
    ],
)
def test_construction_rejects(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GPPrior.constant_velocity(**kwargs)


def test_cache_budget_must_be_positive():
    with pytest.raises(ValueError, match="max_bytes"):
        FactorCache(0)


def test_affine_rejects_zero_scale(prior):
    with pytest.raises(ValueError, match="non-zero"):
        prior.affine([1.0, 0.0, 1.0, 1.0], 0.0)


def test_positions_view_needs_derivative_orders():
    plain = GPPrior.from_dynamics(np.eye(2), np.eye(2), 8)
    with pytest.raises(ValueError, match="derivative orders"):
        plain.positions()
