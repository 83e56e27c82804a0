"""LTV Gaussian-process trajectory priors and soft key-state conditioning (paper eqs. 8–9).

>>> from hdiff.gp import GPPrior
>>> prior = GPPrior.constant_velocity(horizon=64, dof=2, dt=0.01, qc=1.0)
>>> post = prior.condition([0, 63], [[0, 0, 0, 0], [1, 1, 0, 0]], obs_cov=1e-4)
>>> post.sample(8).shape
torch.Size([8, 64, 4])
"""

from hdiff.gp.batch import PriorBatch, condition_batch
from hdiff.gp.cache import DEFAULT_CACHE, FactorCache
from hdiff.gp.positions import PositionsView
from hdiff.gp.prior import GPPrior

__all__ = ["DEFAULT_CACHE", "FactorCache", "GPPrior", "PositionsView", "PriorBatch",
           "condition_batch"]
