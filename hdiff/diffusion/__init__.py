"""Schedules, the biased non-isotropic forward process, its posterior, the Mahalanobis loss
and the reverse sampler (paper eqs. 10–11, 16; Alg. 3)."""

from hdiff.diffusion.priors import IsotropicPrior
from hdiff.diffusion.schedules import make_betas
from hdiff.diffusion.structured import StructuredDiffusion

__all__ = ["IsotropicPrior", "StructuredDiffusion", "make_betas"]
