from __future__ import annotations

import pytest
import torch
from torch import nn

from hdiff.nets import EMA


def _scalar_net(value: float) -> nn.Linear:
    net = nn.Linear(1, 1, bias=False)
    with torch.no_grad():
        net.weight.fill_(value)
    return net


def test_ema_schedule_known_values() -> None:
    net = _scalar_net(1.0)
    ema = EMA(net, decay=0.5, update_every=2, start_step=4)
    expected = {0: 1.0, 1: 1.0, 2: 3.0, 3: 3.0, 4: 3.5, 5: 3.5, 6: 5.25}
    # weights the model holds at steps 0..6: 1, 2, 3, 4, 4, 6, 7
    for step, w in enumerate([1.0, 2.0, 3.0, 4.0, 4.0, 6.0, 7.0]):
        with torch.no_grad():
            net.weight.fill_(w)
        ema.update(net, step)
        assert ema.module.weight.item() == pytest.approx(expected[step]), step
    # step 2 (< start): copy 3; step 4: 0.5*3 + 0.5*4; step 6: 0.5*3.5 + 0.5*7


def test_ema_is_frozen_and_round_trips_state_dict() -> None:
    net = nn.Sequential(nn.Linear(2, 3), nn.BatchNorm1d(3))
    ema = EMA(net, decay=0.9, update_every=1, start_step=0)
    assert not any(p.requires_grad for p in ema.parameters())
    with torch.no_grad():
        net[0].weight.add_(1.0)
    net[1].num_batches_tracked.fill_(7)
    ema.update(net, 1)
    assert ema.module[1].num_batches_tracked.item() == 7  # integer buffers are copied
    restored = EMA(nn.Sequential(nn.Linear(2, 3), nn.BatchNorm1d(3)))
    restored.load_state_dict(ema.state_dict())
    x = torch.randn(4, 2)
    assert torch.equal(restored(x), ema(x))


def test_ema_rejects_bad_decay() -> None:
    with pytest.raises(ValueError, match="decay"):
        EMA(nn.Linear(1, 1), decay=1.0)
