"""Pictures of a 2-D trajectory prior: mean, 2σ bands, samples and key states."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hdiff.gp.prior import GPPrior  # noqa: E402


def plot_prior(prior: GPPrior, samples: np.ndarray, key_times, key_values, path: Path,
               title: str = "GP prior conditioned on key states") -> Path:
    """Save a PNG: the xy plane (left) and x(t), y(t) with ±2σ bands (right).

    ``samples`` (n, H, d) and ``key_values`` (n_keys, ≥2) hold positions in dims 0 and 1.
    """
    mean = prior.mean.numpy()
    h, d = mean.shape
    std = np.sqrt(np.diag(prior.dense_covariance().numpy())).reshape(h, d)
    key_times, key_values = np.asarray(key_times), np.asarray(key_values)
    fig, (ax_xy, ax_t) = plt.subplots(1, 2, figsize=(11, 4.5))
    for s in samples:
        ax_xy.plot(s[:, 0], s[:, 1], color="tab:blue", alpha=0.25, lw=0.8)
    ax_xy.plot(mean[:, 0], mean[:, 1], color="k", lw=2, label="mean ξ")
    ax_xy.scatter(key_values[:, 0], key_values[:, 1], color="tab:red", zorder=3,
                  label="key states Y")
    ax_xy.set(xlabel="x", ylabel="y", title="samples of N(ξ, K)", aspect="equal")
    ax_xy.legend(loc="best")
    t = np.arange(h)
    for k, (name, color) in enumerate([("x", "tab:blue"), ("y", "tab:orange")]):
        ax_t.fill_between(t, mean[:, k] - 2 * std[:, k], mean[:, k] + 2 * std[:, k],
                          color=color, alpha=0.2, label=f"{name} ± 2σ")
        ax_t.plot(t, mean[:, k], color=color, lw=2)
        ax_t.scatter(key_times, key_values[:, k], color=color, edgecolor="k", zorder=3)
    ax_t.set(xlabel="step t", ylabel="position", title="marginals over time")
    ax_t.legend(loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
