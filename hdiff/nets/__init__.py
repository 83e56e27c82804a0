"""Neural backbones: Diffuser's temporal UNet, key-set denoisers, condition encoders, EMA
and builders."""

from hdiff.nets.build import NETS, UNET_PRESETS, build_net, build_unet, count_parameters
from hdiff.nets.ema import EMA
from hdiff.nets.encoders import MLP, KeyEncoder
from hdiff.nets.keynets import KeyMLP, KeyTransformer
from hdiff.nets.unet import TemporalUnet

__all__ = [
    "EMA",
    "MLP",
    "NETS",
    "UNET_PRESETS",
    "KeyEncoder",
    "KeyMLP",
    "KeyTransformer",
    "TemporalUnet",
    "build_net",
    "build_unet",
    "count_parameters",
]
