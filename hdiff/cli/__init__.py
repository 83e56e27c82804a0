"""Console entry points (``hdiff-*``); each is a thin shell over library code."""

from pathlib import Path

#: the Hydra config tree; found relative to the package so the CLIs work from any directory
CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
