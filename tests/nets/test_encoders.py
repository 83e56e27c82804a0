from __future__ import annotations

import pytest
import torch

from hdiff.nets import MLP, KeyEncoder


def test_mlp_shape_and_input_check() -> None:
    net = MLP(4, 3, hidden=16, n_layers=3)
    assert net(torch.randn(5, 4)).shape == (5, 3)
    assert sum(isinstance(m, torch.nn.Linear) for m in net.modules()) == 4
    with pytest.raises(ValueError, match=r"\(B, 4\)"):
        net(torch.randn(5, 3))


def _keys(b: int = 2) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.randn(b, 3, 2), torch.tensor([[0, 10, 31]] * b)


def test_key_encoder_shape_and_sensitivity() -> None:
    torch.manual_seed(0)
    enc = KeyEncoder(n_keys=3, key_dim=2, horizon=32, hidden=32, out_dim=7)
    y, c = _keys()
    out = enc(y, c)
    assert out.shape == (2, 7)
    moved = enc(y, torch.tensor([[0, 20, 31]] * 2))
    assert (moved - out).abs().max() > 1e-5  # timings matter
    assert (enc(y + 0.5, c) - out).abs().max() > 1e-5  # values matter


def test_key_encoder_mask_path() -> None:
    torch.manual_seed(0)
    enc = KeyEncoder(3, 2, 32, hidden=16, out_dim=4, with_mask=True)
    y, c = _keys()
    a = enc(y, c, torch.ones_like(y))
    b = enc(y, c, torch.zeros_like(y))
    assert (a - b).abs().max() > 1e-5
    with pytest.raises(ValueError, match="requires a mask"):
        enc(y, c)
    with pytest.raises(ValueError, match="without a mask"):
        KeyEncoder(3, 2, 32)(y, c, torch.ones_like(y))


def test_key_encoder_rejects_bad_times() -> None:
    enc = KeyEncoder(3, 2, 32)
    y, _ = _keys()
    with pytest.raises(ValueError, match=r"\[0, 31\]"):
        enc(y, torch.tensor([[0, 10, 32]] * 2))
    with pytest.raises(ValueError, match="integer"):
        enc(y, torch.zeros(2, 3))
    with pytest.raises(ValueError, match=r"\(B, 3, 2\)"):
        enc(torch.randn(2, 4, 2), torch.zeros(2, 4, dtype=torch.long))


def test_mlp_fourier_features_are_sin_and_cos_of_octaves() -> None:
    """n_freqs = k: the first layer sees [x, sin(pi f x), cos(pi f x)], f = 1, 2, .., 2^(k-1)."""
    net = MLP(2, 3, hidden=8, n_freqs=3)
    assert net.net[0].in_features == 2 * (1 + 2 * 3)
    seen = {}
    net.net[0].register_forward_hook(lambda _m, inp, _out: seen.update(x=inp[0]))
    x = torch.tensor([[0.25, -0.5], [1.0, 0.1]])
    net(x)
    phase = torch.stack([torch.pi * f * x for f in (1.0, 2.0, 4.0)], dim=-1).flatten(1)
    want = torch.cat([x, torch.sin(phase), torch.cos(phase)], dim=-1)
    assert torch.allclose(seen["x"], want, atol=1e-6)
    assert MLP(2, 3, hidden=8).net[0].in_features == 2          # default: no features
    with pytest.raises(ValueError, match="n_freqs"):
        MLP(2, 3, n_freqs=-1)
