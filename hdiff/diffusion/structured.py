"""Diffusion with biased, non-isotropic Gaussian corruption N(ξ, K) (paper Sec. III).

Forward kernel (eq. 10):  τ^i ~ N(√α_i τ^{i−1} + (1 − √α_i) ξ, β_i K)
Marginal       (eq. 10'): τ^i | τ^0 ~ N(√ᾱ_i τ^0 + (1 − √ᾱ_i) ξ, (1 − ᾱ_i) K)
Posterior      (eq. 11):  q(τ^{i−1} | τ^i, τ^0) = N(μ̃_i, β̃_i K) with
    μ̃_i = ξ + c1_i (τ^0 − ξ) + c2_i (τ^i − ξ),
    c1_i = √ᾱ_{i−1} β_i / (1 − ᾱ_i),  c2_i = √α_i (1 − ᾱ_{i−1}) / (1 − ᾱ_i),
    β̃_i = β_i (1 − ᾱ_{i−1}) / (1 − ᾱ_i)   (the paper's η_i equals 1 − c1_i − c2_i).
On u = τ − ξ this is DDPM with covariance K, so with K = L Lᵀ and white ε:
    τ^i = √ᾱ_i τ^0 + (1 − √ᾱ_i) ξ + √(1 − ᾱ_i) L ε,
    ‖μ̃_i − μ_θ‖²_{K⁻¹} = β_i² / (α_i (1 − ᾱ_i)) ‖ε − ε_θ‖²            (eq. 16, ε form)
                       = c1_i² (τ^0 − τ̂^0)ᵀ K⁻¹ (τ^0 − τ̂^0)           (eq. 16, x0 form)
Few-step sampling (DDIM, Song et al. 2021, eq. 12, carried over to N(ξ, K)).  On u = τ − ξ
the marginal is u_i = √ᾱ_i u_0 + √(1 − ᾱ_i) L ε, so DDIM's update holds with L ε in place
of ε.  From step i to the next smaller step j of a strided subset (ᾱ_0 = 1), with the
predicted û_0 = τ̂^0 − ξ:
    L ε̂ = (u_i − √ᾱ_i û_0) / √(1 − ᾱ_i)        (no matrix: L ε̂ is a residual)
    u_j  = √ᾱ_j û_0 + √(1 − ᾱ_j − σ²) L ε̂ + σ L z,
    σ    = η √((1 − ᾱ_j)/(1 − ᾱ_i)) √(1 − ᾱ_i/ᾱ_j).
With K = I it is DDIM; with η = 1 and j = i − 1, σ² = β̃_i and the mean is μ̃_i, i.e. the
ancestral step N(μ̃_i, β̃_i K).
``prior=None`` everywhere means ξ = 0, K = I: standard DDPM.  Step indices i are (B,)
long tensors in [1, N]; entry i − 1 of each schedule array belongs to step i.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from hdiff.diffusion.priors import IsotropicPrior
from hdiff.diffusion.schedules import make_betas

PREDICTIONS = ("eps", "x0")
WEIGHTINGS = ("simple", "elbo")

Denoiser = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


class StructuredDiffusion:
    """Schedules, forward process, posterior, loss and the reverse sampler (Alg. 3)."""

    def __init__(self, n_steps: int | None = None, schedule: str = "cosine",
                 betas: torch.Tensor | None = None, prediction: str = "eps"):
        if prediction not in PREDICTIONS:
            raise ValueError(f"prediction must be one of {PREDICTIONS}, got {prediction!r}.")
        self.prediction = prediction
        self.betas = make_betas(n_steps, schedule, betas)
        self.n_steps = len(self.betas)
        self.alphas = 1 - self.betas
        self.alphas_cumprod = torch.cumprod(self.alphas, 0)
        prev = torch.cat([torch.ones(1, dtype=torch.float64), self.alphas_cumprod[:-1]])
        self.alphas_cumprod_prev = prev
        self.c1 = prev.sqrt() * self.betas / (1 - self.alphas_cumprod)
        self.c2 = self.alphas.sqrt() * (1 - prev) / (1 - self.alphas_cumprod)
        self.posterior_variance = self.betas * (1 - prev) / (1 - self.alphas_cumprod)

    # ---- helpers -----------------------------------------------------------------------
    def _at(self, arr: torch.Tensor, i: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        i = torch.as_tensor(i, device="cpu").long().reshape(-1)
        if i.numel() and (int(i.min()) < 1 or int(i.max()) > self.n_steps):
            raise ValueError(f"diffusion steps must lie in [1, {self.n_steps}], got "
                             f"[{int(i.min())}, {int(i.max())}].")
        return arr[i - 1].to(like.dtype).to(like.device).reshape(-1, *([1] * (like.ndim - 1)))

    @staticmethod
    def _prior(prior, x: torch.Tensor):
        return IsotropicPrior(x.shape[-2], x.shape[-1]) if prior is None else prior

    @staticmethod
    def _mean(prior, like: torch.Tensor) -> torch.Tensor:
        return prior.mean.to(dtype=like.dtype, device=like.device)

    # ---- forward -----------------------------------------------------------------------
    def q_sample(self, x0: torch.Tensor, i: torch.Tensor, prior=None,
                 noise: torch.Tensor | None = None,
                 generator: torch.Generator | None = None) -> torch.Tensor:
        """τ^i ~ q(τ^i | τ^0) (eq. 10'); ``noise`` is white ε of shape (B, H, noise_dim)."""
        prior = self._prior(prior, x0)
        ab = self._at(self.alphas_cumprod, i, x0)
        if noise is None:
            scaled = prior.sample_noise(x0.shape[0], generator)
        else:
            scaled = prior.scale_noise(noise)
        scaled = scaled.to(dtype=x0.dtype, device=x0.device)
        return ab.sqrt() * x0 + (1 - ab.sqrt()) * self._mean(prior, x0) + (1 - ab).sqrt() * scaled

    def q_posterior(self, x_i: torch.Tensor, x0: torch.Tensor, i: torch.Tensor, prior=None
                    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(μ̃_i (B, H, d), β̃_i (B,)) of eq. (11); the covariance is β̃_i K."""
        prior = self._prior(prior, x0)
        xi = self._mean(prior, x0)
        mean = xi + self._at(self.c1, i, x0) * (x0 - xi) + self._at(self.c2, i, x0) * (x_i - xi)
        return mean, self._at(self.posterior_variance, i, x0).reshape(-1)

    def predict_x0(self, x_i: torch.Tensor, i: torch.Tensor, eps: torch.Tensor, prior=None
                   ) -> torch.Tensor:
        """τ̂^0 = (τ^i − (1 − √ᾱ_i) ξ − √(1 − ᾱ_i) L ε̂) / √ᾱ_i."""
        prior = self._prior(prior, x_i)
        ab = self._at(self.alphas_cumprod, i, x_i)
        scaled = prior.scale_noise(eps).to(dtype=x_i.dtype, device=x_i.device)
        shifted = x_i - (1 - ab.sqrt()) * self._mean(prior, x_i)
        return (shifted - (1 - ab).sqrt() * scaled) / ab.sqrt()

    # ---- loss (eq. 16) -----------------------------------------------------------------
    def loss(self, model_out: torch.Tensor, x0: torch.Tensor, i: torch.Tensor, prior=None,
             noise: torch.Tensor | None = None, weighting: str = "simple") -> torch.Tensor:
        """Per-sample Mahalanobis loss ‖μ̃_i − μ_θ‖²_{K⁻¹}, shape (B,).

        ``weighting="elbo"`` returns eq. (16) exactly.  ``"simple"`` drops the schedule
        factor, as DDPM's L_simple does, and divides by the number of elements (and, for
        x0, by ``prior.mean_precision``), so that with K = I both forms are the plain MSE.
        """
        if weighting not in WEIGHTINGS:
            raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}.")
        prior = self._prior(prior, x0)
        if self.prediction == "eps":
            if noise is None:
                raise ValueError("eps-prediction needs the white noise used in q_sample.")
            sq = (noise.to(model_out.dtype) - model_out).pow(2).flatten(1)
            if weighting == "simple":
                return sq.mean(1)
            b = self._at(self.betas, i, sq).reshape(-1)
            a = self._at(self.alphas, i, sq).reshape(-1)
            ab = self._at(self.alphas_cumprod, i, sq).reshape(-1)
            return b**2 / (a * (1 - ab)) * sq.sum(1)
        m = prior.mahalanobis(x0 - model_out).to(model_out.dtype)
        if weighting == "simple":
            scale = torch.as_tensor(prior.mean_precision, dtype=m.dtype, device=m.device)
            return m / (x0[0].numel() * scale)
        return self._at(self.c1, i, m).reshape(-1) ** 2 * m

    # ---- reverse process (Alg. 3) ------------------------------------------------------
    def strided_steps(self, k: int, start: int | None = None) -> list[int]:
        """The k steps round(s (m + 1) / k), m = 0..k−1, ascending, s = ``start`` or N
        (k = N: all of 1..N; k = 1: [s]): the subset a k-call sampler visits."""
        top = self.n_steps if start is None else int(start)
        if not 1 <= top <= self.n_steps:
            raise ValueError(f"start_step must lie in [1, {self.n_steps}] (the number of "
                             f"diffusion steps), got {start}.")
        if not 1 <= int(k) <= top:
            raise ValueError(f"sample_steps must lie in [1, {top}] (the steps from "
                             f"start_step or the number of diffusion steps), got {k}.")
        k = int(k)
        return [round(top * (m + 1) / k) for m in range(k)]

    def ddim_step(self, x_i: torch.Tensor, x0: torch.Tensor, i: int, j: int, prior=None,
                  eta: float = 0.0) -> tuple[torch.Tensor, float]:
        """(deterministic part of τ^j, σ) of the structured DDIM update (module docstring);
        τ^j = mean + σ L z.  ``j = 0`` is the clean end (ᾱ_0 = 1)."""
        prior = self._prior(prior, x0)
        xi = self._mean(prior, x0)
        ab_i = float(self.alphas_cumprod[i - 1])
        ab_j = 1.0 if j == 0 else float(self.alphas_cumprod[j - 1])
        sigma = float(eta) * ((1 - ab_j) / (1 - ab_i) * (1 - ab_i / ab_j)) ** 0.5
        u0 = x0 - xi
        l_eps = (x_i - xi - ab_i ** 0.5 * u0) / (1 - ab_i) ** 0.5
        mean = xi + ab_j ** 0.5 * u0 + max(1 - ab_j - sigma ** 2, 0.0) ** 0.5 * l_eps
        return mean, sigma

    def p_sample_loop(self, denoiser: Denoiser, prior=None, n: int | None = None, *,
                      shape: tuple[int, int] | None = None,
                      generator: torch.Generator | None = None,
                      clip: float | None = None,
                      inpaint: Callable[[torch.Tensor], torch.Tensor] | None = None,
                      guide: Callable[[torch.Tensor, int], torch.Tensor] | None = None,
                      return_chain: bool = False, dtype: torch.dtype = torch.float32,
                      device: torch.device | str = "cpu", sample_steps: int | None = None,
                      eta: float = 0.0, start_step: int | None = None):
        """τ^N ~ N(ξ, K); τ^{i−1} ~ N(μ_θ(τ^i, i), β̃_i K) for i = N..1 (Alg. 3); with
        ``sample_steps=k`` instead the structured DDIM update (module docstring, noise scale
        ``eta``) over :meth:`strided_steps` (k), i.e. k denoiser calls.  ``start_step=i0``
        (with ``sample_steps``) truncates the chain: it starts from q(τ^{i0} | τ^0 = ξ) =
        N(ξ, (1 − ᾱ_{i0}) K), the marginal when the clean plan is the prior mean, which
        suits hgpmp, whose ξ already carries the key states.

        ``denoiser(τ^i, i)`` returns ε̂ or τ̂^0 per ``prediction``; ``clip`` bounds τ̂^0;
        ``guide(μ, i)`` may shift the posterior mean (EDMP); ``inpaint(τ)`` re-imposes
        known entries after every step (Diffuser).  With ``prior=None`` pass ``shape=(H, d)``.
        Returns τ^0, or (τ^0, chain) with chain of shape (calls + 1, B, H, d), chain[0] = τ^N.
        """
        if prior is None:
            if shape is None or n is None:
                raise ValueError("with prior=None pass n and shape=(H, d).")
            prior = IsotropicPrior(*shape)
        batch_shape = prior.mean.shape[:-2]
        if n is None:
            if not batch_shape:
                raise ValueError("the prior's mean is unbatched; pass n, the number of samples.")
            n = batch_shape[0]
        like = torch.empty(0, dtype=dtype, device=device)
        xi = prior.mean.to(dtype=dtype, device=device).expand(n, prior.horizon, prior.d)

        def noise() -> torch.Tensor:
            return prior.sample_noise(n, generator).to(dtype=dtype, device=device)

        if start_step is not None and sample_steps is None:
            raise ValueError("start_step needs sample_steps (the truncated chain is sampled "
                             "with the DDIM update); set planner.sample_steps as well.")
        scale = 1.0 if start_step is None else float(
            1 - self.alphas_cumprod[int(start_step) - 1]) ** 0.5
        x = xi + scale * noise()
        if inpaint is not None:
            x = inpaint(x)
        chain = [x] if return_chain else None
        steps = (list(range(self.n_steps, 0, -1)) if sample_steps is None
                 else self.strided_steps(sample_steps, start_step)[::-1]) + [0]
        for step, nxt in zip(steps[:-1], steps[1:], strict=True):
            i = torch.full((n,), step, dtype=torch.long)
            with torch.no_grad():
                out = denoiser(x, i.to(device))
            x0 = out if self.prediction == "x0" else self.predict_x0(x, i, out, prior)
            if clip is not None:
                x0 = x0.clamp(-clip, clip)
            if sample_steps is None:       # ancestral: N(μ̃_i, β̃_i K)
                mean, var = self.q_posterior(x, x0, i, prior)
                sigma = var.to(like).sqrt().reshape(-1, 1, 1)
            else:                          # structured DDIM (module docstring)
                mean, sigma = self.ddim_step(x, x0, step, nxt, prior, eta)
            if guide is not None:
                mean = guide(mean, step)
            noisy = nxt > 0 and (sample_steps is None or sigma > 0)
            x = mean + sigma * noise() if noisy else mean
            if inpaint is not None:
                x = inpaint(x)
            if chain is not None:
                chain.append(x)
        return (x, torch.stack(chain)) if return_chain else x
