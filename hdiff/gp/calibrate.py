"""Maximum-likelihood Qc from data, in closed form (no tuning loop).

Under x_{k+1} = Φ x_k + q_k with Q = Q̃ ⊗ diag(Qc), the increments of degree of freedom j,
e_k = x_{k+1}[j] − (Φ₁ x_k)[j] (one value per derivative order), are N(0, Qc_j Q̃), so

    Qc_j = (1 / (o·n)) Σ_k e_kᵀ Q̃⁻¹ e_k        (o = number of orders, n = increments).

Run it in the coordinates the prior lives in (world units here).
"""

from __future__ import annotations

import numpy as np

from hdiff.gp.dynamics import constant_acceleration_template, constant_velocity_template

TEMPLATES = {"constant_velocity": constant_velocity_template,
             "constant_acceleration": constant_acceleration_template}


def extend_orders(states: np.ndarray, dt: float, dof: int, orders: int) -> np.ndarray:
    """Append missing derivative orders to (N, H, k·dof) states by central differences of
    the highest order present (e.g. velocities from positions-only data)."""
    out = [states]
    last = states[..., -dof:]
    for _ in range(orders - states.shape[-1] // dof):
        last = np.gradient(last, dt, axis=1)
        out.append(last)
    return np.concatenate(out, axis=-1)


def fit_qc(states: np.ndarray, dt: float, dof: int, model: str = "constant_velocity"
           ) -> np.ndarray:
    """Per-dof ML spectral density Qc from state trajectories (N, H, orders·dof)."""
    if model not in TEMPLATES:
        raise ValueError(f"unknown motion model {model!r}; choose one of {sorted(TEMPLATES)}.")
    phi1, _, q_inv = TEMPLATES[model](dt)
    orders = phi1.shape[0]
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 3 or states.shape[-1] != orders * dof or states.shape[1] < 2:
        raise ValueError(f"states must have shape (N, H >= 2, {orders * dof}) for {model} "
                         f"with dof={dof}; got {states.shape}.")
    x = states.reshape(states.shape[0], states.shape[1], orders, dof)
    e = x[:, 1:] - np.einsum("ab,nhbj->nhaj", phi1, x[:, :-1])
    quad = np.einsum("nhaj,ab,nhbj->j", e, q_inv, e)
    qc = quad / (orders * e.shape[0] * e.shape[1])
    if not np.all(qc > 0):
        raise ValueError("the data have zero increments in some degree of freedom, so Qc is 0; "
                         "set method.gp.qc to a positive number instead of 'auto'.")
    return qc
