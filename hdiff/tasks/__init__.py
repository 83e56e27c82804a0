"""Benchmark tasks, looked up by the ``kind`` field of a ``conf/task/*.yaml`` config.

A new task is one folder ``hdiff/tasks/<kind>/`` whose ``__init__`` decorates its
:class:`~hdiff.tasks.base.Task` subclass with ``@register_task("<kind>")``, plus one config
file in ``conf/task/``; add the module name to ``_TASK_MODULES`` so it is imported lazily.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from omegaconf import DictConfig

from hdiff.tasks.base import Task

_REGISTRY: dict[str, type[Task]] = {}
_TASK_MODULES = {"maze2d": "hdiff.tasks.maze2d", "kuka": "hdiff.tasks.kuka",
                 "kuka_tower": "hdiff.tasks.kuka_tower"}


def register_task(kind: str) -> Callable[[type[Task]], type[Task]]:
    def deco(cls: type[Task]) -> type[Task]:
        _REGISTRY[kind] = cls
        return cls

    return deco


def get_task(cfg: DictConfig) -> Task:
    """Instantiate the task described by a task config node (needs ``cfg.kind``)."""
    kind = cfg.get("kind")
    if kind not in _REGISTRY and kind in _TASK_MODULES:
        importlib.import_module(_TASK_MODULES[kind])
    if kind not in _REGISTRY:
        known = sorted(set(_REGISTRY) | set(_TASK_MODULES))
        raise ValueError(f"unknown task kind {kind!r}; known kinds: {known}. "
                         "Pick a config from conf/task/ (e.g. task=maze2d_umaze).")
    return _REGISTRY[kind](cfg)


__all__ = ["Task", "get_task", "register_task"]
