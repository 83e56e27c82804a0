"""The GP prior picture names every marker and says which keys are hard and which soft."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest
import torch
from matplotlib.patches import Ellipse

from hdiff.gp import GPPrior
from hdiff.gp.plot import key_labels, plot_prior, prior_figure

TIMES = [0, 16, 31]
VALUES = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 2.0, 0.0, 0.0], [3.0, 1.0, 0.0, 0.0]])
VAR = np.array([[1e-6] * 4, [0.05, 0.05, np.inf, np.inf], [1e-4, 1e-4, np.inf, np.inf]])


@pytest.fixture(scope="module")
def posterior() -> GPPrior:
    """The demo's prior at H = 32: a hard start, a soft waypoint (σ² = 0.05), a goal."""
    prior = GPPrior.constant_velocity(horizon=32, dof=2, dt=0.01, qc=200.0,
                                      start_cov=[1.0, 1.0, 10.0, 10.0])
    return prior.condition(TIMES, VALUES, VAR)


@pytest.fixture
def figure(posterior):
    samples = posterior.sample(3, torch.Generator().manual_seed(0)).numpy()
    fig = prior_figure(posterior, samples, TIMES, VALUES, VAR,
                       key_names=["start", "waypoint", "goal"])
    yield fig
    plt.close(fig)


def test_every_key_is_in_the_legend_as_hard_or_soft_with_its_sigma(figure):
    (keys,) = figure.legends
    assert [t.get_text() for t in keys.get_texts()] == [
        "start (t=0): hard key, σ=0.001", "waypoint (t=16): soft key, σ=0.22",
        "goal (t=31): hard key, σ=0.01"]
    ax_xy, ax_t = figure.axes
    assert [t.get_text() for t in ax_xy.get_legend().get_texts()] == ["samples of N(ξ, K)",
                                                                     "mean ξ"]
    assert [t.get_text() for t in ax_t.get_legend().get_texts()] == ["x: ξ ± 2σ", "y: ξ ± 2σ"]


def test_hard_keys_are_squares_and_soft_keys_circles_with_their_2_sigma(figure):
    ax_xy, ax_t = figure.axes
    shapes = {m: [np.ravel(line.get_xydata()) for line in ax_xy.get_lines()
                  if line.get_marker() == m] for m in "so"}
    np.testing.assert_allclose(shapes["s"], VALUES[[0, 2], :2])
    np.testing.assert_allclose(shapes["o"], VALUES[[1], :2])
    (ellipse,) = [p for p in ax_xy.patches if isinstance(p, Ellipse)]
    np.testing.assert_allclose(ellipse.center, VALUES[1, :2])
    np.testing.assert_allclose([ellipse.width, ellipse.height], 4 * np.sqrt(0.05))
    bars = [c for c in ax_t.containers if c.has_yerr]
    assert len(bars) == 2                                     # x and y of the waypoint
    for bar in bars:
        (segments,) = [s.get_segments() for s in bar.lines[2]]
        np.testing.assert_allclose(np.ptp(segments[0][:, 1]), 4 * np.sqrt(0.05))


def test_keys_are_hard_below_one_percent_of_the_extent():
    labels, hard = key_labels(["a", "b"], [0, 5], np.array([0.029, 0.031]), extent=3.0)
    assert hard.tolist() == [True, False]
    assert labels == ["a (t=0): hard key, σ=0.029", "b (t=5): soft key, σ=0.031"]


def test_plot_prior_writes_the_png(posterior, tmp_path):
    samples = posterior.sample(2, torch.Generator().manual_seed(1)).numpy()
    path = plot_prior(posterior, samples, TIMES, VALUES, VAR, tmp_path / "p.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
