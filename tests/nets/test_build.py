from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf

from hdiff.nets import KeyEncoder, TemporalUnet, build_net, build_unet


def test_build_unet_from_omegaconf_node() -> None:
    node = OmegaConf.create({"dim": 8, "dim_mults": [1, 2, 4], "kernel_size": 3})
    net = build_unet(node, transition_dim=4, cond_dim=6)
    assert isinstance(net, TemporalUnet)
    assert net.n_down == 2 and net.cond_dim == 6
    out = net(torch.randn(1, 16, 4), torch.tensor([0]), torch.randn(1, 6))
    assert out.shape == (1, 16, 4)


def test_presets_scale_in_order() -> None:
    sizes = [
        sum(p.numel() for p in build_unet(name, transition_dim=6).parameters())
        for name in ("smoke", "cpu", "paper")
    ]
    assert sizes == sorted(sizes)


def test_build_net_registry_and_errors() -> None:
    enc = build_net({"kind": "key_encoder", "n_keys": 2, "key_dim": 2, "horizon": 8})
    assert isinstance(enc, KeyEncoder)
    with pytest.raises(ValueError, match="unknown network kind"):
        build_net({"kind": "transformer"})
    with pytest.raises(ValueError, match=r"unknown temporal_unet option\(s\) \['depth'\]"):
        build_unet({"dim": 8, "depth": 3}, transition_dim=2)
    with pytest.raises(ValueError, match="unknown UNet preset"):
        build_unet("huge", transition_dim=2)
