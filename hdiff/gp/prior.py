"""LTV Gaussian-process trajectory priors in information (precision) form.

For x_0 ~ N(m0, K0) and x_{t+1} = Φ_t x_t + q_t, q_t ~ N(0, Q_t), the stacked trajectory
τ = [x_0; …; x_{H−1}] has precision Λ = Aᵀ W A, with A = I − (sub-diagonal Φ_t) and
W = blkdiag(K0⁻¹, Q⁻¹, …, Q⁻¹): block tridiagonal.

Soft observations Y = C τ + v, v ~ N(0, K_y) (paper eqs. 8–9) keep that structure:
    Λ_post = Λ + Cᵀ K_y⁻¹ C,    Λ_post ξ = Λ ξ̃ + Cᵀ K_y⁻¹ Y,
which is eqs. (8)–(9) written with precisions: ξ and K = Λ_post⁻¹ without any dense
inverse.  Everything is float64; the Cholesky factor is banded and cached per timing
configuration (it never depends on Y).
"""

from __future__ import annotations

import hashlib
from collections.abc import Hashable

import numpy as np
import torch

from hdiff.gp import banded
from hdiff.gp.cache import DEFAULT_CACHE, FactorCache
from hdiff.gp.dynamics import (
    as_cov,
    check_positive,
    constant_acceleration_template,
    constant_velocity_template,
    kron_dof,
)


def _as_numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


class GPPrior:
    """A Gaussian over trajectories (H, d) with block-tridiagonal precision.

    Build with :meth:`constant_velocity`, :meth:`constant_acceleration` or
    :meth:`from_dynamics`; :meth:`condition` returns another ``GPPrior`` (a posterior is a
    prior).  ``mean`` may carry leading batch dims when conditioned on batched values:
    all samples of a batch then share one covariance K.
    """

    def __init__(self, phi: np.ndarray, w: np.ndarray, obs: np.ndarray, mean: np.ndarray, *,
                 dof: int, key: Hashable | None = None, cache: FactorCache | None = None):
        self._phi, self._w, self._obs, self._mean = phi, w, obs, mean
        self.horizon, self.d = w.shape[0], w.shape[1]
        self.dof = dof
        self.noise_dim = self.d
        self._key = key
        self._chol: np.ndarray | None = None
        self._cache = DEFAULT_CACHE if cache is None else cache
        self._torch: dict[torch.device, tuple[torch.Tensor, ...]] = {}

    # ---- construction ----------------------------------------------------------------
    @classmethod
    def from_dynamics(cls, phi, q, horizon: int, *, start_mean=None, start_cov=1.0,
                      dof: int | None = None, cache: FactorCache | None = None) -> GPPrior:
        """Prior of x_{t+1} = Φ x_t + q_t with Φ, Q of shape (d, d) or (H−1, d, d)."""
        if int(horizon) != horizon or horizon < 2:
            raise ValueError(f"horizon must be an integer >= 2, got {horizon}.")
        horizon = int(horizon)
        phi = np.asarray(phi, dtype=np.float64)
        q = np.asarray(q, dtype=np.float64)
        d = phi.shape[-1]
        phi = np.broadcast_to(phi, (horizon - 1, d, d)).copy()
        q = np.broadcast_to(q, (horizon - 1, d, d))
        try:
            q_inv = np.linalg.inv(np.linalg.cholesky(q))
        except np.linalg.LinAlgError as err:
            raise ValueError("process noise Q must be positive definite; check qc > 0 "
                             "and dt > 0.") from err
        w = np.empty((horizon, d, d))
        w[0] = np.linalg.inv(as_cov(start_cov, d, "start_cov"))
        w[1:] = np.swapaxes(q_inv, 1, 2) @ q_inv
        mean = np.zeros((horizon, d))
        if start_mean is not None:
            m0 = np.asarray(start_mean, dtype=np.float64)
            if m0.shape != (d,) or not np.all(np.isfinite(m0)):
                raise ValueError(f"start_mean must be a finite ({d},) vector, got {m0.shape}.")
            mean[0] = m0
            for t in range(horizon - 1):
                mean[t + 1] = phi[t] @ mean[t]
        return cls(phi, w, np.zeros_like(w), mean, dof=d if dof is None else dof, cache=cache)

    @classmethod
    def _from_template(cls, template, horizon, dof, dt, qc, start_mean, start_cov, cache):
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}.")
        if int(dof) != dof or dof < 1:
            raise ValueError(f"dof must be a positive integer, got {dof}.")
        qc = np.asarray(qc, dtype=np.float64)
        if qc.shape not in {(), (int(dof),)}:
            raise ValueError(f"qc has shape {qc.shape}; pass a scalar or one value per degree "
                             f"of freedom ({int(dof)},).")
        qc = np.broadcast_to(qc, (int(dof),)).copy()
        check_positive("qc", qc)
        phi1, q1, _ = template(float(dt))
        phi = np.kron(phi1, np.eye(int(dof)))
        return cls.from_dynamics(phi, kron_dof(q1, qc), horizon, start_mean=start_mean,
                                 start_cov=start_cov, dof=int(dof), cache=cache)

    @classmethod
    def constant_velocity(cls, horizon: int, dof: int, dt: float, qc=1.0, start_mean=None,
                          start_cov=1.0, cache: FactorCache | None = None) -> GPPrior:
        """White-noise-acceleration prior; state [pos (dof), vel (dof)], d = 2·dof."""
        return cls._from_template(constant_velocity_template, horizon, dof, dt, qc,
                                  start_mean, start_cov, cache)

    @classmethod
    def constant_acceleration(cls, horizon: int, dof: int, dt: float, qc=1.0,
                              start_mean=None, start_cov=1.0,
                              cache: FactorCache | None = None) -> GPPrior:
        """White-noise-jerk prior; state [pos, vel, acc], d = 3·dof."""
        return cls._from_template(constant_acceleration_template, horizon, dof, dt, qc,
                                  start_mean, start_cov, cache)

    # ---- basic views -------------------------------------------------------------------
    @property
    def mean(self) -> torch.Tensor:
        """ξ, shape (..., H, d), float64."""
        return torch.from_numpy(self._mean)

    @property
    def key(self) -> Hashable:
        """Identity of the covariance K (independent of the mean)."""
        if self._key is None:
            h = hashlib.blake2b(digest_size=16)
            for a in (self._phi, self._w, self._obs):
                h.update(np.ascontiguousarray(a).tobytes())
            self._key = h.hexdigest()
        return self._key

    def _blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal (H, d, d) and sub-diagonal (H−1, d, d) blocks of Λ."""
        phi, w = self._phi, self._w
        diag = w + self._obs
        diag[:-1] += np.swapaxes(phi, 1, 2) @ w[1:] @ phi
        return diag, -(w[1:] @ phi)

    @property
    def chol(self) -> np.ndarray:
        """Lower banded Cholesky factor of Λ (LAPACK band storage, (2d, H·d))."""
        if self._chol is None:
            hit = self._cache.get(self.key)
            if hit is None:
                self._chol = banded.factor(banded.lower_band(*self._blocks()))
                self._cache.put(self.key, (self._chol,))
            else:
                self._chol = hit[0]
        return self._chol

    @property
    def mean_precision(self) -> float:
        """tr(Λ)/(H·d): the scale that turns a Mahalanobis norm into an MSE-sized number."""
        diag, _ = self._blocks()
        return float(np.trace(diag, axis1=1, axis2=2).sum() / (self.horizon * self.d))

    def precision_matvec(self, v: np.ndarray) -> np.ndarray:
        """Λ v for v of shape (..., H, d) (numpy)."""
        phi, w = self._phi, self._w
        e = v.copy()
        e[..., 1:, :] -= np.einsum("tij,...tj->...ti", phi, v[..., :-1, :])
        we = np.einsum("tij,...tj->...ti", w, e)
        out = we.copy()
        out[..., :-1, :] -= np.einsum("tji,...tj->...ti", phi, we[..., 1:, :])
        return out + np.einsum("tij,...tj->...ti", self._obs, v)

    def dense_precision(self) -> np.ndarray:
        """Λ as a dense (H·d, H·d) array, index t·d + k (tests and small problems)."""
        n = self.horizon * self.d
        eye = np.eye(n).reshape(n, self.horizon, self.d)
        return self.precision_matvec(eye).reshape(n, n)

    def dense_covariance(self) -> torch.Tensor:
        """K = Λ⁻¹ as a dense (H·d, H·d) float64 tensor (tests and small problems)."""
        n = self.horizon * self.d
        return torch.from_numpy(banded.solve(self.chol, np.eye(n)))

    # ---- conditioning (eqs. 8-9) -------------------------------------------------------
    def condition(self, times, values, obs_cov, dims=None) -> GPPrior:
        """Posterior given soft observations y_j = x_{t_j}[dims] + v_j, v ~ N(0, K_y).

        times: (n,) step indices in [0, H); values: (n, m) or (..., n, m) with
        m = len(dims) (default all d dims); obs_cov: a scalar variance, a (n,) variance per
        observation, a (n, m) variance per element (``inf`` = not observed), or a full
        (n·m, n·m) K_y whose entries between different times are zero.
        """
        times, dims, vals = self._check_obs(times, values, dims)
        prec, cov_key = _obs_precision(obs_cov, times, len(dims))
        d, m = self.d, len(dims)
        sel = np.zeros((m, d))
        sel[np.arange(m), list(dims)] = 1.0
        obs = self._obs.copy()
        eta = np.zeros(vals.shape[:-2] + (self.horizon, d))
        for t in np.unique(times):
            idx = np.flatnonzero(times == t)
            rows = (idx[:, None] * m + np.arange(m)).ravel()
            p = prec[np.ix_(rows, rows)]
            c = np.tile(sel, (len(idx), 1))
            obs[t] += c.T @ p @ c
            y = vals[..., idx, :].reshape(vals.shape[:-2] + (len(idx) * m,))
            eta[..., t, :] = y @ (p @ c)
        key = (self.key, times.tobytes(), dims, cov_key)
        post = GPPrior(self._phi, self._w, obs, self._mean, dof=self.dof, key=key,
                       cache=self._cache)
        rhs = self.precision_matvec(self._mean) + eta
        post._mean = post._solve(rhs)
        return post

    def _check_obs(self, times, values, dims):
        times = _as_numpy(times)
        if times.ndim != 1 or times.size == 0:
            raise ValueError(f"times must be a non-empty 1-D array of step indices, "
                             f"got shape {times.shape}.")
        if not np.all(np.equal(np.mod(times, 1), 0)):
            raise ValueError(f"times must be integer step indices, got {times}.")
        times = times.astype(np.int64)
        if times.min() < 0 or times.max() >= self.horizon:
            raise ValueError(f"times must lie in [0, {self.horizon}) (the horizon); got "
                             f"min {times.min()}, max {times.max()}. Clip or rescale them.")
        dims = tuple(range(self.d)) if dims is None else tuple(int(k) for k in dims)
        if len(set(dims)) != len(dims) or not all(0 <= k < self.d for k in dims):
            raise ValueError(f"dims must be distinct indices in [0, {self.d}), got {dims}.")
        vals = _as_numpy(values).astype(np.float64)
        if vals.ndim < 2 or vals.shape[-2:] != (len(times), len(dims)):
            raise ValueError(f"values must have shape (..., n, m) = (..., {len(times)}, "
                             f"{len(dims)}) for {len(times)} times and dims {dims}; got "
                             f"{vals.shape}.")
        if not np.all(np.isfinite(vals)):
            raise ValueError("values contain NaN or inf; mark an unobserved element with an "
                             "infinite obs_cov entry instead of a non-finite value.")
        return times, dims, vals

    def _solve(self, rhs: np.ndarray) -> np.ndarray:
        """Λ⁻¹ rhs for rhs of shape (..., H, d)."""
        batch = rhs.shape[:-2]
        flat = rhs.reshape(-1, self.horizon * self.d).T
        return banded.solve(self.chol, flat).T.reshape(batch + (self.horizon, self.d))

    # ---- sampling and norms ------------------------------------------------------------
    def scale_noise(self, z: torch.Tensor) -> torch.Tensor:
        """K^{1/2} z = L⁻ᵀ z for white z of shape (B, H, d): a sample of N(0, K)."""
        flat = _as_numpy(z).astype(np.float64).reshape(-1, self.horizon * self.d).T
        out = banded.solve_lt(self.chol, flat).T.reshape(z.shape)
        return torch.from_numpy(out).to(device=z.device)

    def whiten(self, u: torch.Tensor) -> torch.Tensor:
        """K^{-1/2} u = Lᵀ u: the inverse of :meth:`scale_noise`."""
        flat = _as_numpy(u).astype(np.float64).reshape(-1, self.horizon * self.d).T
        out = banded.mul_lt(self.chol, flat).T.reshape(u.shape)
        return torch.from_numpy(np.ascontiguousarray(out)).to(device=u.device)

    def sample_noise(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """n draws of N(0, K), shape (n, H, d), float64."""
        z = torch.randn((n, self.horizon, self.d), generator=generator, dtype=torch.float64)
        return self.scale_noise(z)

    def sample(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """n draws of N(ξ, K), shape (n, ..., H, d), float64."""
        batch = self._mean.shape[:-2]
        count = n * int(np.prod(batch, dtype=np.int64))
        noise = self.sample_noise(count, generator).reshape((n,) + self._mean.shape)
        return noise + self.mean

    def _torch_blocks(self, device: torch.device) -> tuple[torch.Tensor, ...]:
        if device not in self._torch:
            seen = np.flatnonzero(np.abs(self._obs).sum(axis=(1, 2)) > 0)
            self._torch[device] = tuple(torch.as_tensor(a, device=device) for a in (
                self._phi, self._w, self._obs[seen], seen))
        return self._torch[device]

    def mahalanobis(self, v: torch.Tensor) -> torch.Tensor:
        """vᵀ K⁻¹ v for v of shape (..., H, d); differentiable, computed in float64.

        Uses vᵀΛv = v_0ᵀK0⁻¹v_0 + Σ_t e_tᵀQ⁻¹e_t + Σ_t v_tᵀ(CᵀK_y⁻¹C)_t v_t with
        e_t = v_t − Φ v_{t−1}: sums of positive terms, no cancellation of large numbers.
        """
        phi, w, obs, seen = self._torch_blocks(v.device)
        x = v.to(torch.float64)

        def quad(m: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
            return ((m @ y.unsqueeze(-1)).squeeze(-1) * y).sum((-2, -1))

        e = x[..., 1:, :] - (phi @ x[..., :-1, :].unsqueeze(-1)).squeeze(-1)
        return quad(w[1:], e) + quad(w[:1], x[..., :1, :]) + quad(obs, x[..., seen, :])

    # ---- transforms --------------------------------------------------------------------
    def affine(self, scale, shift) -> GPPrior:
        """The prior of x' = a ∘ x + b per state dim (e.g. data normalisation): K → D K D."""
        a = np.broadcast_to(np.asarray(scale, dtype=np.float64), (self.d,))
        b = np.broadcast_to(np.asarray(shift, dtype=np.float64), (self.d,))
        if not np.all(np.isfinite(a)) or np.any(a == 0) or not np.all(np.isfinite(b)):
            raise ValueError("affine scale must be finite and non-zero and shift finite; "
                             "check the normaliser (a constant data dimension has zero range).")
        inv = 1.0 / a
        phi = a[:, None] * self._phi * inv[None, :]
        w = inv[:, None] * self._w * inv[None, :]
        obs = inv[:, None] * self._obs * inv[None, :]
        key = (self.key, "affine", a.tobytes())
        return GPPrior(phi, w, obs, self._mean * a + b, dof=self.dof, key=key,
                       cache=self._cache)

    def positions(self, keep: int | None = None):
        """The view N(ξ_pos, K_pos) on the leading ``keep`` state dims (default: positions),
        the other derivative orders marginalised."""
        from hdiff.gp.positions import PositionsView

        return PositionsView(self, keep)


def _obs_precision(obs_cov, times: np.ndarray, m: int) -> tuple[np.ndarray, bytes]:
    """K_y⁻¹ as a dense (n·m, n·m) array, validated, plus a cache key of K_y."""
    n = len(times)
    cov = _as_numpy(obs_cov).astype(np.float64)
    if cov.ndim == 0 or cov.shape in {(n,), (n, m)}:
        if cov.ndim == 1:
            cov = cov[:, None]
        var = np.broadcast_to(cov, (n, m))
        if np.any(np.isnan(var)) or np.any(var <= 0):
            raise ValueError("obs_cov variances must be > 0 (use a small value such as 1e-6 "
                             "for a near-hard constraint, inf for an unobserved element); "
                             f"got min {np.min(var)}.")
        prec = np.diag((1.0 / var).ravel())
        return prec, np.ascontiguousarray(var).tobytes()
    if cov.shape != (n * m, n * m):
        raise ValueError(f"obs_cov has shape {cov.shape}; expected a scalar, ({n},), ({n}, {m}) "
                         f"or ({n * m}, {n * m}) for {n} observations of {m} dims.")
    if not np.all(np.isfinite(cov)) or not np.allclose(cov, cov.T):
        raise ValueError("obs_cov must be a finite symmetric matrix.")
    same_time = np.repeat(times, m)[:, None] == np.repeat(times, m)[None, :]
    if np.any(cov[~same_time] != 0):
        raise ValueError("obs_cov couples observations at different times, which would make "
                         "the precision dense; only correlations between observations at the "
                         "same time step are supported. Zero the cross-time entries.")
    eig = np.linalg.eigvalsh(cov).min()
    if eig <= 1e-12 * max(1.0, np.abs(cov).max()):
        dup = len(np.unique(times)) < n
        hint = (" Duplicated times with fully correlated noise make K_y singular; merge them"
                " or give them independent noise." if dup else "")
        raise ValueError(f"obs_cov is not positive definite (smallest eigenvalue {eig:.3g})."
                         + hint)
    return np.linalg.inv(cov), cov.tobytes()
