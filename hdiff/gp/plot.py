"""Pictures of a 2-D trajectory prior: mean, 2σ bands, samples and key states.

Every key state is drawn in its own colour in both panels and named in the figure's
legend with its time and σ, as a *hard* key (σ below :data:`HARD_FRACTION` of the mean
path's extent: its 2σ spread is invisible at the figure's scale, square marker) or a
*soft* one (circle, with its 2σ ellipse in the xy plane and ±2σ bars over time).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from hdiff.gp.prior import GPPrior  # noqa: E402

#: a key whose position σ is below this fraction of the mean path's xy extent is "hard"
HARD_FRACTION = 0.01
KEY_COLORS = ("tab:red", "tab:purple", "tab:green", "tab:brown", "tab:pink", "tab:olive")


def key_sigmas(key_var) -> np.ndarray:
    """(n_keys,) position σ of each key: the root of its larger x/y variance."""
    return np.sqrt(np.max(np.asarray(key_var, dtype=np.float64)[:, :2], axis=-1))


def key_labels(names: Sequence[str], key_times, sigmas: np.ndarray, extent: float
               ) -> tuple[list[str], np.ndarray]:
    """Legend labels 'name (t=…): hard key, σ=…' / '…: soft key, σ=…' and the (n_keys,)
    bool hard mask, hard meaning σ < :data:`HARD_FRACTION` · ``extent``."""
    hard = sigmas < HARD_FRACTION * extent
    labels = [f"{name} (t={int(t)}): {'hard' if h else 'soft'} key, σ={s:.2g}"
              for name, t, s, h in zip(names, key_times, sigmas, hard, strict=True)]
    return labels, hard


def _draw_keys(ax_xy, ax_t, key_times, key_values, sigmas, hard, labels) -> list:
    """Each key in both panels (hard: square; soft: circle with 2σ ellipse / bars);
    returns the legend handles (one per key, in the xy panel)."""
    handles = []
    for k, (t, v, s, h) in enumerate(zip(key_times, key_values, sigmas, hard, strict=True)):
        color, marker = KEY_COLORS[k % len(KEY_COLORS)], "s" if h else "o"
        handles += ax_xy.plot(v[0], v[1], marker, color=color, mec="k", ms=8, zorder=4,
                              label=labels[k])
        if not h:
            ax_xy.add_patch(Ellipse((v[0], v[1]), 4 * s, 4 * s, fill=False, ls="--",
                                    color=color, lw=1.2, zorder=4))
        for dim in range(2):
            ax_t.errorbar(t, v[dim], yerr=None if h else 2 * s, fmt=marker, color=color,
                          mec="k", ms=7, capsize=3, zorder=4)
    return handles


def prior_figure(prior: GPPrior, samples: np.ndarray, key_times, key_values, key_var,
                 title: str = "GP prior conditioned on key states",
                 key_names: Sequence[str] | None = None):
    """Figure of the xy plane (left) and x(t), y(t) with ±2σ bands (right).

    ``samples`` (n, H, d), ``key_values`` (n_keys, ≥2) and ``key_var`` (n_keys, ≥2, the
    keys' observation variances K_y) hold positions in dims 0 and 1; ``key_names`` name
    the keys in the legend (default 'key k').
    """
    mean = prior.mean.numpy()
    h, d = mean.shape
    std = np.sqrt(np.diag(prior.dense_covariance().numpy())).reshape(h, d)
    key_times, key_values = np.asarray(key_times), np.asarray(key_values)
    sigmas = key_sigmas(key_var)
    extent = float(np.ptp(mean[:, :2], axis=0).max())
    names = key_names or [f"key {k}" for k in range(len(key_times))]
    labels, hard = key_labels(names, key_times, sigmas, extent)
    fig, (ax_xy, ax_t) = plt.subplots(1, 2, figsize=(11, 5.0))
    drawn = [ax_xy.plot(s[:, 0], s[:, 1], color="tab:blue", alpha=0.25, lw=0.8)[0]
             for s in samples]
    drawn[0].set_label("samples of N(ξ, K)")
    mean_line = ax_xy.plot(mean[:, 0], mean[:, 1], color="k", lw=2, label="mean ξ")[0]
    t = np.arange(h)
    for k, (name, color) in enumerate([("x", "tab:blue"), ("y", "tab:orange")]):
        ax_t.fill_between(t, mean[:, k] - 2 * std[:, k], mean[:, k] + 2 * std[:, k],
                          color=color, alpha=0.2, label=f"{name}: ξ ± 2σ")
        ax_t.plot(t, mean[:, k], color=color, lw=2)
    keys = _draw_keys(ax_xy, ax_t, key_times, key_values, sigmas, hard, labels)
    ax_xy.set(xlabel="x", ylabel="y", title="samples of N(ξ, K)", aspect="equal")
    ax_xy.legend(handles=[drawn[0], mean_line], loc="best", fontsize=8)
    ax_t.set(xlabel="step t", ylabel="position", title="marginals over time")
    ax_t.legend(loc="best", fontsize=8)
    fig.legend(handles=keys, loc="lower center", ncol=min(len(keys), 3), fontsize=8,
               frameon=False, title="key states Y (soft: dashed 2σ ellipse, ±2σ bars)",
               title_fontsize=8)
    fig.suptitle(title)
    return fig


def plot_prior(prior: GPPrior, samples: np.ndarray, key_times, key_values, key_var,
               path: Path, title: str = "GP prior conditioned on key states",
               key_names: Sequence[str] | None = None) -> Path:
    """PNG of :func:`prior_figure`."""
    fig = prior_figure(prior, samples, key_times, key_values, key_var, title, key_names)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
