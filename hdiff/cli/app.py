"""The Hydra entry point shared by ``hdiff-train``, ``hdiff-eval`` and ``hdiff-datagen``.

Before the task runs: third-party noise is filtered (:mod:`hdiff.cli.noise`) and keys
that ``+`` would add are checked (:mod:`hdiff.cli.config_keys`); user errors come out as
one line (:mod:`hdiff.cli.errors`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import hydra
from omegaconf import DictConfig

from hdiff.cli import CONF_DIR
from hdiff.cli.config_keys import check_added_keys
from hdiff.cli.errors import reported
from hdiff.cli.noise import quiet_third_party


def hydra_cli(config_name: str) -> Callable[[Callable[[DictConfig], None]], Callable[[], None]]:
    """Decorator: ``task(cfg)`` → the console script ``main()`` on ``conf/<config_name>``."""
    def wrap(task: Callable[[DictConfig], None]) -> Callable[[], None]:
        @hydra.main(config_path=str(CONF_DIR), config_name=config_name, version_base="1.3")
        @functools.wraps(task)
        def run(cfg: DictConfig) -> None:
            from hydra.core.hydra_config import HydraConfig
            from hydra.types import RunMode

            hc = HydraConfig.get()
            uri = cfg.get("tracking_uri")
            with reported(None if uri is None else str(uri), hc.mode == RunMode.MULTIRUN):
                check_added_keys(hc.overrides.task, config_name)
                task(cfg)

        @functools.wraps(task)
        def main() -> None:
            quiet_third_party()
            run()

        return main

    return wrap
