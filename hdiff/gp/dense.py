"""Dense O((H d)³) reference implementations of the paper's equations: what the banded
code is tested and benchmarked against, never used on a hot path."""

from __future__ import annotations

import numpy as np


def cv_matrices(dof: int, dt: float, qc) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity Φ and Q written out from Sec. II-B (state [pos, vel])."""
    qc = np.diag(np.broadcast_to(np.asarray(qc, float), (dof,)))
    eye = np.eye(dof)
    phi = np.block([[eye, dt * eye], [0 * eye, eye]])
    q = np.block([[dt**3 / 3 * qc, dt**2 / 2 * qc], [dt**2 / 2 * qc, dt * qc]])
    return phi, q


def prior_moments(phi, q, s0, m0, horizon):
    """Mean (H·d,) and covariance of x_0 ~ N(m0, S0), x_{t+1} = Φ x_t + q_t, by recursion."""
    d = len(m0)
    means, covs = [np.asarray(m0, float)], [np.asarray(s0, float)]
    for _ in range(1, horizon):
        means.append(phi @ means[-1])
        covs.append(phi @ covs[-1] @ phi.T + q)
    k = np.zeros((horizon * d, horizon * d))
    for t in range(horizon):
        blk = covs[t]
        for s in range(t, horizon):
            k[s * d:(s + 1) * d, t * d:(t + 1) * d] = blk
            k[t * d:(t + 1) * d, s * d:(s + 1) * d] = blk.T
            blk = phi @ blk
    return np.concatenate(means), k


def selection(times, dims, horizon, d):
    """C of eqs. (8)-(9): row (j, k) picks state dim dims[k] at step times[j]."""
    c = np.zeros((len(times) * len(dims), horizon * d))
    for j, t in enumerate(times):
        for k, dim in enumerate(dims):
            c[j * len(dims) + k, t * d + dim] = 1.0
    return c


def condition(mean, k, c, y, ky):
    """Eqs. (8)-(9) verbatim."""
    s = c @ k @ c.T + ky
    gain = np.linalg.solve(s, c @ k).T
    return mean + gain @ (y - c @ mean), k - gain @ c @ k


def rel_err(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.abs(a - b).max() / np.abs(b).max())
