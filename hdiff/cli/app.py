"""The Hydra entry point shared by ``hdiff-train``, ``hdiff-eval`` and ``hdiff-datagen``.

Before Hydra composes the config, third-party noise is filtered (:mod:`hdiff.cli.noise`)
and the command line's keys are checked (:mod:`hdiff.cli.config_keys`); in the task the
keys ``+`` added are checked again (the only ones Hydra lets through, also for a
``--config-name`` of the user's, as in ``sweeps/``).  User errors come out as one line
(:mod:`hdiff.cli.errors`).
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable

import hydra
from omegaconf import DictConfig

from hdiff.cli import CONF_DIR
from hdiff.cli.config_keys import check_keys
from hdiff.cli.errors import reported
from hdiff.cli.noise import quiet_third_party


def _check_command_line(config_name: str) -> None:
    """Every key of ``sys.argv``'s overrides, on this CLI's own config (Hydra's messages
    for other configs and for command lines its parser refuses)."""
    from hydra._internal.utils import get_args_parser

    args, unknown = get_args_parser().parse_known_args(sys.argv[1:])
    if not unknown and args.config_name is None and args.config_dir is None and (
            args.config_path is None):
        check_keys(args.overrides, config_name, added_only=False)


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
                check_keys(hc.overrides.task, config_name)
                task(cfg)

        @functools.wraps(task)
        def main() -> None:
            quiet_third_party()
            with reported():
                _check_command_line(config_name)
            run()

        return main

    return wrap
