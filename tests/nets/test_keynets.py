"""The upper level's key-set denoisers: shapes, zero output at init, and that every
output key depends on every input key and on the condition."""

from __future__ import annotations

import pytest
import torch

from hdiff.nets import KeyMLP, KeyTransformer, build_net

NETS = [("key_mlp", {"hidden": 32, "n_blocks": 2}),
        ("key_transformer", {"width": 32, "n_layers": 2, "n_heads": 4})]


def make(kind, kw):
    return build_net({"kind": kind, **kw}, length=5, channels=3, cond_dim=6)


@pytest.mark.parametrize(("kind", "kw"), NETS)
def test_untrained_output_is_zero_with_the_right_shape(kind, kw):
    net = make(kind, kw)
    assert isinstance(net, KeyMLP | KeyTransformer)
    out = net(torch.randn(4, 5, 3), torch.tensor([1, 2, 3, 4]), torch.randn(4, 6))
    assert out.shape == (4, 5, 3)
    assert torch.count_nonzero(out) == 0


@pytest.mark.parametrize(("kind", "kw"), NETS)
def test_every_key_sees_every_key_the_step_and_the_condition(kind, kw):
    torch.manual_seed(0)
    net = make(kind, kw)
    for p in net.parameters():               # leave the zero init so outputs vary
        torch.nn.init.normal_(p, std=0.3)
    x = torch.randn(1, 5, 3, requires_grad=True)
    cond = torch.randn(1, 6, requires_grad=True)
    out = net(x, torch.tensor([3]), cond)
    for k in range(5):
        gx, gc = torch.autograd.grad(out[0, k].sum(), (x, cond), retain_graph=True)
        assert (gx[0].abs().sum(-1) > 0).all(), f"key {k} ignores some input key"
        assert gc.abs().sum() > 0, f"key {k} ignores the condition"
    other_step = net(x, torch.tensor([7]), cond)
    assert not torch.allclose(out, other_step)


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError, match="positive"):
        KeyMLP(length=0, channels=2, cond_dim=4)
