"""The Hydra entry point shared by ``hdiff-train``, ``hdiff-eval`` and ``hdiff-datagen``.

Before Hydra composes the config, third-party noise is filtered (:mod:`hdiff.cli.noise`)
and the command line's keys are checked (:mod:`hdiff.cli.config_keys`); in the task the
keys ``+`` added are checked again (the only ones Hydra lets through, also for a
``--config-name`` of the user's, as in ``sweeps/``).  User errors come out as one line
(:mod:`hdiff.cli.errors`).  Before any work, every size, path and store is checked
(:mod:`hdiff.cli.inputs`) and the job takes its fair share of the cores
(:mod:`hdiff.pipeline.fair_share`); a sweep's parent run ends with the launch
(:func:`hdiff.pipeline.sweep.close_parent`).
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable

import hydra
from omegaconf import DictConfig

from hdiff.cli import CONF_DIR
from hdiff.cli.config_keys import check_group_options, check_keys
from hdiff.cli.errors import reported
from hdiff.cli.noise import quiet_third_party


def _check_command_line(config_name: str) -> None:
    """Every group option of ``sys.argv``'s overrides, and every key on this CLI's own
    config (Hydra's messages for other configs and for command lines its parser
    refuses)."""
    from hydra._internal.utils import get_args_parser

    args, unknown = get_args_parser().parse_known_args(sys.argv[1:])
    if unknown:
        return
    check_group_options(args.overrides)
    if args.config_name is None and args.config_dir is None and args.config_path is None:
        check_keys(args.overrides, config_name, added_only=False)


def hydra_cli(config_name: str) -> Callable[[Callable[[DictConfig], None]], Callable[[], None]]:
    """Decorator: ``task(cfg)`` → the console script ``main()`` on ``conf/<config_name>``."""
    def wrap(task: Callable[[DictConfig], None]) -> Callable[[], None]:
        @hydra.main(config_path=str(CONF_DIR), config_name=config_name, version_base="1.3")
        @functools.wraps(task)
        def run(cfg: DictConfig) -> None:
            from hydra.core.hydra_config import HydraConfig
            from hydra.types import RunMode

            from hdiff.cli.inputs import check_inputs
            from hdiff.pipeline import fair_share

            hc = HydraConfig.get()
            uri = cfg.get("tracking_uri")
            with reported(None if uri is None else str(uri), hc.mode == RunMode.MULTIRUN):
                check_keys(hc.overrides.task, config_name)
                check_inputs(cfg, config_name)
                fair_share.apply(cfg.get("threads"))
                task(cfg)

        @functools.wraps(task)
        def main() -> None:
            from hdiff.pipeline.sweep import close_parent

            quiet_third_party()
            with reported():
                _check_command_line(config_name)
            try:
                run()
            except BaseException as err:
                close_parent(err)
                raise
            close_parent(None)

        return main

    return wrap
