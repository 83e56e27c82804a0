"""Refuse an unknown key on the command line, also one that ``+`` / ``++`` would add.

Hydra refuses an unknown ``key=value`` (without listing the valid keys) but adds whatever
``+`` names, so a typo such as ``+experiment.stesp=5`` (the form Hydra's own error
suggests) was silently ignored.  Every key must be one of the defaults': the CLI's
primary config and the union of all options of its config groups (so
``+experiment.diffusion_steps=8`` under ``experiment=cpu`` is fine: ``smoke`` has it).
Beneath a node the command line deletes with ``~`` anything goes, which keeps replacing a
whole sub-tree possible::

    '~experiment.upper.net' '+experiment.upper.net={kind: key_transformer, width: 128}'
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from hdiff.cli import CONF_DIR

#: keys the code reads with a default that no config file sets
READ_WITH_DEFAULTS = {"experiment": {"upper": {"report": {"n_windows": None,
                                                          "samples_per_window": None}}}}
PACKAGE = "# @package "


def _union(a: dict, b: dict) -> dict:
    out = dict(a)
    for key, value in b.items():
        if isinstance(out.get(key), dict) and isinstance(value, dict):
            out[key] = _union(out[key], value)
        elif not isinstance(out.get(key), dict):
            out[key] = value
    return out


def _load(path: Path) -> tuple[dict, list]:
    """A config file's keys and its defaults list."""
    node = OmegaConf.to_container(OmegaConf.load(path), resolve=False) or {}
    return node, node.pop("defaults", [])


def _package(path: Path, group: str) -> list[str]:
    """Where a group option's keys go: its ``# @package`` header, else the group."""
    package = group
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        if line.startswith(PACKAGE):
            package = line[len(PACKAGE):].strip()
    if package == "_global_":
        return []
    return (group if package == "_group_" else package).replace("/", ".").split(".")


def _nest(parts: list[str], node: dict) -> dict:
    for part in reversed(parts):
        node = {part: node}
    return node


def known_keys(config_name: str, conf_dir: Path = CONF_DIR) -> dict[str, Any]:
    """The key tree of ``config_name``'s defaults, each group the union of its options
    (``optional`` groups too, e.g. a method's per-task settings)."""
    tree, defaults = _load(conf_dir / f"{config_name}.yaml")
    for entry in defaults:
        group = next(iter(entry)) if isinstance(entry, dict) else ""
        group = group.removeprefix("optional ").strip()
        if not group or group.startswith(("hydra", "override")):
            continue
        for option in sorted((conf_dir / group).glob("*.yaml")):
            tree = _union(tree, _nest(_package(option, group), _load(option)[0]))
    return _union(tree, {k: v for k, v in READ_WITH_DEFAULTS.items() if k in tree})


def _is_group(key: str, conf_dir: Path) -> bool:
    return "/" in key or (conf_dir / key.replace(".", "/")).is_dir()


def _missing(tree: dict[str, Any], parts: list[str]) -> tuple[str, str, list[str]] | None:
    """``(deepest known node, the part it lacks, its keys)`` when ``parts`` is not in
    ``tree``; None when it is."""
    node = tree
    for i, part in enumerate(parts):
        if not isinstance(node, dict) or part not in node:
            keys = sorted(node) if isinstance(node, dict) else []
            return ".".join(parts[:i]) or "the config", part, keys
        node = node[part]
    return None


def check_keys(overrides: list[str], config_name: str, added_only: bool = True,
               conf_dir: Path = CONF_DIR) -> None:
    """``ValueError`` naming the first key (only those ``+``/``++`` add, by default) that
    the defaults lack, and the valid keys beside it."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(list(overrides))
    deleted = [ov.key_or_group for ov in parsed if ov.is_delete()]
    tree = None
    for ov in parsed:
        key = ov.key_or_group
        adds = ov.is_add() or ov.is_force_add()
        if ov.is_delete() or (added_only and not adds) or key.startswith("hydra"):
            continue
        if _is_group(key, conf_dir) or any(key == d or key.startswith(f"{d}.")
                                           for d in deleted):
            continue
        tree = tree or known_keys(config_name, conf_dir)
        missing = _missing(tree, key.split("."))
        if missing is not None:
            where, part, keys = missing
            raise ValueError(f"unknown key {key!r} in {ov.input_line!r}: {where} has no "
                             f"{part!r}; its keys are: {', '.join(keys) or 'none'}")


def check_group_options(overrides: list[str], conf_dir: Path = CONF_DIR) -> None:
    """``ValueError`` naming a config-group option that does not exist (``method=hgmpm``)
    and the group's options; every value of a sweep (``method=a,b``) is checked."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    for ov in OverridesParser.create().parse_overrides(list(overrides)):
        group = ov.key_or_group.lstrip("+~")
        folder = conf_dir / group
        if ov.is_delete() or group.startswith("hydra") or not folder.is_dir():
            continue
        values = (list(ov.sweep_string_iterator()) if ov.is_sweep_override()
                  else [ov.get_value_element_as_str()])
        options = sorted(p.stem for p in folder.glob("*.yaml"))
        for value in values:
            if value not in options and value != "null":
                raise ValueError(f"{group}={value} is not an option of {group}; choose one of: "
                                 f"{', '.join(options)} (conf/{group}/)")
