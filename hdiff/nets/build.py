"""Build networks from config nodes, so model scale is pure configuration.

A UNet node carries the :class:`~hdiff.nets.unet.TemporalUnet` keyword arguments other than
the task/method-determined ones, e.g. (``conf/experiment/<scale>.yaml``)::

    unet: {dim: 32, dim_mults: [1, 4, 8], kernel_size: 5, n_groups: 8}

and ``build_unet(cfg.unet, transition_dim=6, cond_dim=64)`` adds the rest. A string names
one of :data:`UNET_PRESETS` (``paper``: Diffuser's 3.68M-parameter net at transition_dim 6;
``cpu``: trains in minutes on 2 cores; ``smoke``: for tests).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig, OmegaConf
from torch import nn

from hdiff.nets.encoders import MLP, KeyEncoder
from hdiff.nets.keynets import KeyMLP, KeyTransformer
from hdiff.nets.unet import TemporalUnet

UNET_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {"dim": 32, "dim_mults": (1, 4, 8)},
    "cpu": {"dim": 16, "dim_mults": (1, 2, 4)},
    "smoke": {"dim": 8, "dim_mults": (1, 2)},
}

#: network kinds addressable by a config node's ``kind`` key
NETS: dict[str, type[nn.Module]] = {
    "temporal_unet": TemporalUnet,
    "key_encoder": KeyEncoder,
    "mlp": MLP,
    "key_mlp": KeyMLP,
    "key_transformer": KeyTransformer,
}


def _as_dict(cfg: Any) -> dict[str, Any]:
    if cfg is None:
        return {}
    if isinstance(cfg, Mapping):
        return dict(cfg)
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    raise ValueError(f"network config must be a mapping or DictConfig, got {type(cfg).__name__}")


def build_net(cfg: Any, **overrides: Any) -> nn.Module:
    """Instantiate ``NETS[cfg.kind]`` with the node's other keys, updated by ``overrides``.

    A key set to null is left out (the class default), so a config merged over another
    can switch ``kind`` and unset the options of the kind it replaces, e.g.
    ``{kind: key_transformer, width: 128, hidden: null}`` over a ``key_mlp`` node."""
    kwargs = {k: v for k, v in (_as_dict(cfg) | overrides).items() if v is not None}
    kind = kwargs.pop("kind", None)
    if kind not in NETS:
        raise ValueError(f"unknown network kind {kind!r}; set kind to one of {sorted(NETS)}")
    cls = NETS[kind]
    allowed = set(inspect.signature(cls.__init__).parameters) - {"self"}
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        raise ValueError(f"unknown {kind} option(s) {unknown}; allowed keys are {sorted(allowed)}")
    return cls(**kwargs)


def build_unet(cfg: Any, **overrides: Any) -> TemporalUnet:
    """TemporalUnet from a preset name or a config node (``kind`` may be omitted)."""
    if isinstance(cfg, str):
        if cfg not in UNET_PRESETS:
            raise ValueError(f"unknown UNet preset {cfg!r}; choose one of {sorted(UNET_PRESETS)}")
        cfg = UNET_PRESETS[cfg]
    node = _as_dict(cfg)
    kind = node.pop("kind", "temporal_unet")
    if kind != "temporal_unet":
        raise ValueError(f"build_unet needs kind temporal_unet, got {kind!r}; use build_net")
    return build_net({"kind": kind, **node}, **overrides)  # type: ignore[return-value]


def count_parameters(net: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in net.parameters() if p.requires_grad)
