"""Discrete LTV motion models (paper Sec. II-B): x_{t+1} = Φ x_t + q_t, q_t ~ N(0, Q).

The state stacks derivative orders, ``[pos (D), vel (D)(, acc (D))]``, so index
``order * D + dof``.  With a per-dof template (Φ₁, Q̃) the full matrices are
Φ = Φ₁ ⊗ I_D and Q = Q̃ ⊗ diag(Qc).

Constant velocity (white-noise acceleration):
    Φ₁ = [[1, dt], [0, 1]],  Q̃ = [[dt³/3, dt²/2], [dt²/2, dt]],
    Q̃⁻¹ = [[12/dt³, −6/dt²], [−6/dt², 4/dt]].
Constant acceleration (white-noise jerk):
    Φ₁ = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]],
    Q̃ = [[dt⁵/20, dt⁴/8, dt³/6], [dt⁴/8, dt³/3, dt²/2], [dt³/6, dt²/2, dt]].
"""

from __future__ import annotations

import numpy as np


def constant_velocity_template(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ₁, Q̃, Q̃⁻¹) of the constant-velocity model for one degree of freedom."""
    phi = np.array([[1.0, dt], [0.0, 1.0]])
    q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    q_inv = np.array([[12 / dt**3, -6 / dt**2], [-6 / dt**2, 4 / dt]])
    return phi, q, q_inv


def constant_acceleration_template(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ₁, Q̃, Q̃⁻¹) of the constant-acceleration model for one degree of freedom."""
    phi = np.array([[1.0, dt, dt**2 / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    q = np.array([
        [dt**5 / 20, dt**4 / 8, dt**3 / 6],
        [dt**4 / 8, dt**3 / 3, dt**2 / 2],
        [dt**3 / 6, dt**2 / 2, dt],
    ])
    return phi, q, np.linalg.inv(q)


def check_positive(name: str, value: np.ndarray) -> None:
    if not np.all(np.isfinite(value)) or np.any(value <= 0):
        raise ValueError(f"{name} must be finite and > 0, got {value}; "
                         f"pass a positive scalar or one positive value per degree of freedom.")


def kron_dof(template: np.ndarray, qc: np.ndarray) -> np.ndarray:
    """Template ⊗ diag(qc): per-order blocks scaled per degree of freedom."""
    return np.kron(template, np.diag(qc))


def as_cov(value, d: int, name: str) -> np.ndarray:
    """A scalar, a (d,) diagonal or a (d, d) matrix as a validated SPD (d, d) matrix."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(d, float(arr))
    shape_msg = f"{name} has shape {arr.shape}; expected a scalar, ({d},) or ({d}, {d})."
    if arr.ndim == 1:
        if arr.shape != (d,):
            raise ValueError(shape_msg)
        check_positive(name, arr)
        return np.diag(arr)
    if arr.shape != (d, d):
        raise ValueError(shape_msg)
    if not np.allclose(arr, arr.T) or np.linalg.eigvalsh(arr).min() <= 0:
        raise ValueError(f"{name} must be symmetric positive definite; "
                         "check its eigenvalues or pass a positive diagonal instead.")
    return arr
