"""Planner registry: ``method.kind`` in ``conf/method/<name>.yaml`` → LightningModule class.

A fifth planner is one module that subclasses :class:`~hdiff.planners.base.LowerPlanner`
under ``@register_planner("<kind>")`` (imported in ``hdiff/planners/__init__.py``) plus one
config file in ``conf/method/``.
"""

from __future__ import annotations

from collections.abc import Callable

PLANNERS: dict[str, type] = {}


def register_planner(kind: str) -> Callable[[type], type]:
    def deco(cls: type) -> type:
        cls.name = kind
        PLANNERS[kind] = cls
        return cls

    return deco


def planner_class(kind: str) -> type:
    if kind not in PLANNERS:
        raise ValueError(f"unknown method {kind!r}; known methods: {sorted(PLANNERS)} "
                         "(configs in conf/method/).")
    return PLANNERS[kind]
