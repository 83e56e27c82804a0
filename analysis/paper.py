"""The paper's reported numbers (Tables I and II) and the display names of tasks/methods.

The paper reports one Maze2D number per method (not split by maze), so every Maze2D task
is compared with that same number.
"""

from __future__ import annotations

#: methods in the paper's row order, with the paper's names
METHOD_LABELS: dict[str, str] = {
    "diffuser": "Diffuser",
    "diffuser_keycond": "Diffuser + KeyCond",
    "edmp": "EDMP",
    "hgpmp": "Hierarchical GPMP",
    "gp_mean": "GP mean ξ (no network)",
    "data": "Data (held-out windows)",
}

TASK_LABELS: dict[str, str] = {
    "maze2d_umaze": "Maze2D U-Maze",
    "maze2d_medium": "Maze2D Medium",
    "maze2d_large": "Maze2D Large",
    "kuka_stack": "KUKA stacking",
    "kuka_tower": "KUKA towers",
}

#: Table I, successes out of 100, per task family
PAPER_SUCCESS: dict[str, dict[str, int]] = {
    "maze2d": {"diffuser": 48, "diffuser_keycond": 49, "edmp": 56, "hgpmp": 81},
    "kuka": {"diffuser": 31, "diffuser_keycond": 28, "edmp": 34, "hgpmp": 70},
}
PAPER_TRIALS = 100

#: Table II, Maze2D velocity MAE
PAPER_VELOCITY_MAE: dict[str, float] = {
    "diffuser": 0.2187, "diffuser_keycond": 0.2064, "edmp": 0.2012, "hgpmp": 0.0767,
}


def task_family(task: str) -> str:
    """``"maze2d"``, ``"kuka_tower"`` or ``"kuka"`` for a task name (``maze2d_*``,
    ``kuka_tower*``, other ``kuka_*``), else the name.  The tower task is a family of its
    own: its plans are staged (``analysis/table_towers.py``), not single moves."""
    for family in ("maze2d", "kuka_tower", "kuka"):
        if task.startswith(family):
            return family
    return task


def method_label(method: str) -> str:
    """The paper's name; the variants after ``+`` name how the row differs: ``<rule>``
    (key states from a rule, ``hgpmp+graph``) and ``select<N>`` (the best of N candidates,
    ``hgpmp+select8``)."""
    base, *variants = method.split("+")
    parts = [METHOD_LABELS.get(base, base)]
    for v in variants:
        n = v.removeprefix("select")
        parts.append(f"best of {n}" if v.startswith("select") and n.isdigit() else f"{v} keys")
    return ", ".join(parts)


def task_label(task: str) -> str:
    return TASK_LABELS.get(task, task)


def _order(names: list[str], known: dict[str, str]) -> list[str]:
    """Known names in ``known``'s order, each followed by its ``+<rule>`` variants; unknown
    names after, alphabetically."""
    rank = {name: i for i, name in enumerate(known)}
    return sorted(set(names), key=lambda n: (rank.get(n.partition("+")[0], len(rank)),
                                             n.partition("+")[0], n))


def order_methods(methods: list[str]) -> list[str]:
    """Methods in the paper's order, unknown ones after (alphabetically)."""
    return _order(methods, METHOD_LABELS)


def order_tasks(tasks: list[str]) -> list[str]:
    """Tasks Maze2D (small to large) then KUKA, unknown ones after (alphabetically)."""
    return _order(tasks, TASK_LABELS)
