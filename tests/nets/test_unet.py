from __future__ import annotations

import math

import pytest
import torch

from hdiff.nets import TemporalUnet, build_unet, count_parameters
from hdiff.nets.unet import SinusoidalEmbedding


@pytest.mark.parametrize(
    ("dim", "mults", "horizon"),
    [(8, (1, 2), 8), (8, (1, 2, 4), 16), (16, (1, 2, 4), 32), (8, (1,), 5), (8, (1, 2, 2, 2), 24)],
)
def test_output_shape_matches_input(dim: int, mults: tuple[int, ...], horizon: int) -> None:
    net = TemporalUnet(3, dim=dim, dim_mults=mults)
    x = torch.randn(2, horizon, 3)
    assert net(x, torch.tensor([0, 7])).shape == (2, horizon, 3)


@pytest.mark.parametrize("horizon", [6, 10, 2])
def test_bad_horizon_raises(horizon: int) -> None:
    net = TemporalUnet(2, dim=8, dim_mults=(1, 2, 4))
    with pytest.raises(ValueError, match="multiple of 4"):
        net(torch.randn(1, horizon, 2), torch.tensor([1]))


def test_bad_construction_raises() -> None:
    with pytest.raises(ValueError, match="n_groups"):
        TemporalUnet(2, dim=12, dim_mults=(1, 2))
    with pytest.raises(ValueError, match="odd"):
        TemporalUnet(2, dim=8, kernel_size=4)


def test_paper_config_parameter_count() -> None:
    # Diffuser's Maze2D net: dim 32, mults (1, 4, 8), transition_dim 6 -> about 3.68M
    n = count_parameters(build_unet("paper", transition_dim=6))
    assert n == pytest.approx(3.68e6, rel=0.01)


def test_sinusoidal_embedding_known_values() -> None:
    emb = SinusoidalEmbedding(8)(torch.tensor([0, 3]))
    freqs = [10000 ** (-k / 3) for k in range(4)]
    expected = [math.sin(3 * f) for f in freqs] + [math.cos(3 * f) for f in freqs]
    assert torch.allclose(emb[0], torch.tensor([0.0] * 4 + [1.0] * 4))
    assert torch.allclose(emb[1], torch.tensor(expected), atol=1e-6)


def test_time_embedding_changes_output() -> None:
    torch.manual_seed(0)
    net = TemporalUnet(2, dim=8, dim_mults=(1, 2))
    x = torch.randn(1, 8, 2).repeat(2, 1, 1)
    out = net(x, torch.tensor([1, 40]))
    assert (out[0] - out[1]).abs().max() > 1e-4


def test_conditioning_changes_output_and_is_required() -> None:
    torch.manual_seed(0)
    net = TemporalUnet(2, dim=8, dim_mults=(1, 2), cond_dim=5)
    x = torch.randn(1, 8, 2).repeat(2, 1, 1)
    out = net(x, torch.tensor([3, 3]), torch.randn(2, 5))
    assert (out[0] - out[1]).abs().max() > 1e-4
    with pytest.raises(ValueError, match="cond must have shape"):
        net(x, torch.tensor([3, 3]))
    with pytest.raises(ValueError, match="cond_dim=0"):
        TemporalUnet(2, dim=8, dim_mults=(1, 2))(x, torch.tensor([3, 3]), torch.randn(2, 5))


def test_samples_are_independent_in_a_batch() -> None:
    # GroupNorm normalises per sample: a sample's output must not depend on its batch mates
    torch.manual_seed(0)
    net = TemporalUnet(3, dim=8, dim_mults=(1, 2, 4), cond_dim=4)
    x, t, c = torch.randn(3, 16, 3), torch.tensor([0, 5, 9]), torch.randn(3, 4)
    full = net(x, t, c)
    single = net(x[1:2], t[1:2], c[1:2])
    assert torch.allclose(full[1:2], single, atol=1e-5)


def test_gradient_reaches_every_parameter() -> None:
    torch.manual_seed(0)
    net = TemporalUnet(3, dim=8, dim_mults=(1, 2, 4), cond_dim=4)
    loss = net(torch.randn(2, 16, 3), torch.tensor([2, 9]), torch.randn(2, 4)).square().mean()
    loss.backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


def test_fits_a_single_batch() -> None:
    torch.manual_seed(0)
    net = TemporalUnet(2, dim=8, dim_mults=(1, 2))
    x, t = torch.randn(2, 8, 2), torch.tensor([0, 3])
    target = torch.randn(2, 8, 2)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    first = None
    for _ in range(30):
        loss = (net(x, t) - target).square().mean()
        first = first if first is not None else loss.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.1 * first


def test_out_dim_sets_the_output_width():
    net = TemporalUnet(3, dim=8, dim_mults=(1, 2), out_dim=6)
    assert net(torch.randn(2, 8, 3), torch.tensor([1, 2])).shape == (2, 8, 6)
