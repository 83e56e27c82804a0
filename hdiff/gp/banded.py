"""Block-tridiagonal precision matrices in LAPACK band storage.

A symmetric block-tridiagonal Λ with (d, d) blocks has lower bandwidth u = 2d − 1.  In
lower band form ``ab[k, j] = Λ[j + k, j]``; its Cholesky factor Λ = L Lᵀ has the same
band, so factoring and solving cost O(H d³) instead of O((H d)³).
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded
from scipy.linalg.lapack import dtbtrs


def lower_band(diag: np.ndarray, sub: np.ndarray) -> np.ndarray:
    """Lower band form of the matrix with diagonal blocks ``diag`` (H, d, d) and
    sub-diagonal blocks ``sub`` (H−1, d, d), ``sub[t] = Λ[t+1, t]``."""
    h, d, _ = diag.shape
    ab = np.zeros((2 * d, h, d))
    for k in range(2 * d):
        for c in range(d):
            r = c + k
            if r < d:
                ab[k, :, c] = diag[:, r, c]
            elif r - d < d:
                ab[k, :-1, c] = sub[:, r - d, c]
    return ab.reshape(2 * d, h * d)


def factor(ab: np.ndarray, what: str = "precision") -> np.ndarray:
    """Banded Cholesky of a lower band; escalates a relative jitter if LAPACK refuses.

    Inputs validated positive definite never need jitter; a warning says when it was used,
    and a ValueError names the problem when even 1e-8·mean(diag) does not help.
    """
    try:
        return cholesky_banded(ab, lower=True)
    except np.linalg.LinAlgError:
        pass
    scale = float(np.mean(np.abs(ab[0])))
    for rel in (1e-14, 1e-12, 1e-10, 1e-8):
        jittered = ab.copy()
        jittered[0] += rel * scale
        try:
            out = cholesky_banded(jittered, lower=True)
        except np.linalg.LinAlgError:
            continue
        warnings.warn(f"{what} was numerically singular; added jitter {rel:g}·mean(diag).",
                      stacklevel=3)
        return out
    raise ValueError(f"the {what} matrix is not positive definite; check that start_cov, qc "
                     "and obs_cov are positive definite and that dt > 0.")


def solve(chol: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Λ⁻¹ b for b of shape (N,) or (N, k), given the lower banded factor of Λ."""
    return cho_solve_banded((chol, True), b)


def solve_lt(chol: np.ndarray, b: np.ndarray) -> np.ndarray:
    """L⁻ᵀ b: maps white noise z to a sample of N(0, Λ⁻¹)."""
    x, info = dtbtrs(chol, b, uplo="L", trans="T")
    if info != 0:
        raise ValueError(f"banded triangular solve failed (LAPACK info={info}).")
    return x


def mul_lt(chol: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Lᵀ x for x of shape (N, k): whitens a sample of N(0, Λ⁻¹)."""
    u = chol.shape[0] - 1
    n = chol.shape[1]
    out = chol[0][:, None] * x
    for k in range(1, u + 1):
        out[: n - k] += chol[k, : n - k][:, None] * x[k:]
    return out
