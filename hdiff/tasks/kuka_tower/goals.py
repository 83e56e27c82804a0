"""The three tower tasks of Diffuser's KUKA benchmark: 4 blocks, 3 stages, one move each.

A goal is a list of S = 3 pairs ``(top, bottom)`` — "block top on block bottom" — in the
order the stages build them; stage s moves block ``top`` onto block ``bottom``.

* ``conditional``: a tower in a given order, a random permutation (o₀, …, o₃) of the
  blocks bottom to top; the pairs are (o₁, o₀), (o₂, o₁), (o₃, o₂).  All blocks start on
  the table.
* ``unconditional``: the tallest tower, with the order left to a fixed rule the user can
  read here (:func:`unconditional_order`): the bottom is the block nearest the robot's
  base (the tower's top then stays in reach), and each next block is the remaining one
  nearest the tower.  All blocks start on the table.
* ``rearrangement``: a given list of pairs from a start in which block a sits on block b
  (the other two on the table).  The first pair moves a off b onto a table block z, so a
  stack has to be taken apart before the new one grows: the pairs are (a, z), (w₁, a),
  (w₂, w₁) with {w₁, w₂} = the remaining blocks (b included) in random order.  With
  block-on-block moves only, 3 pairs over 4 blocks always form one tower; what this task
  adds over conditional stacking is the pre-stacked start: the first grasp is off a
  stack and a block that started covered is grasped later.

Each kind's start layout is :func:`hdiff.tasks.kuka.demos.sample_layout` with the
pre-stacked pair forced off (stacking) or on (rearrangement).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from hdiff.tasks.kuka.demos import DemoConfig, sample_layout
from hdiff.tasks.kuka.scene import is_on_top

Pairs = list[tuple[int, int]]


def tower_pairs(order: list[int]) -> Pairs:
    """Pairs (top, bottom) that build ``order`` (bottom to top), in build order."""
    return [(int(order[k + 1]), int(order[k])) for k in range(len(order) - 1)]


def conditional_goal(rng: np.random.Generator, blocks: np.ndarray) -> Pairs:
    return tower_pairs(list(rng.permutation(len(blocks))))


def unconditional_order(blocks: np.ndarray) -> list[int]:
    """The unconditional task's rule: bottom = the block nearest the base (smallest
    horizontal distance from the origin, ties by index); then, repeatedly, the remaining
    block nearest (horizontally) to the bottom block."""
    xy = np.asarray(blocks)[:, :2]
    bottom = int(np.argmin(np.linalg.norm(xy, axis=-1)))
    rest = sorted((i for i in range(len(xy)) if i != bottom),
                  key=lambda i: (float(np.linalg.norm(xy[i] - xy[bottom])), i))
    return [bottom, *rest]


def unconditional_goal(rng: np.random.Generator, blocks: np.ndarray) -> Pairs:
    return tower_pairs(unconditional_order(blocks))


def stacked_pair(blocks: np.ndarray) -> tuple[int, int] | None:
    """(top, bottom) of the first block found sitting on another, or None."""
    nb = len(blocks)
    for a in range(nb):
        for b in range(nb):
            if a != b and is_on_top(blocks[a], blocks[b]):
                return a, b
    return None


def rearrangement_goal(rng: np.random.Generator, blocks: np.ndarray) -> Pairs:
    pair = stacked_pair(blocks)
    if pair is None:
        raise ValueError("a rearrangement goal needs a start with one block on another; "
                         "sample its layout with goals.sample_start(..., 'rearrangement')")
    a, b = pair
    table = [i for i in range(len(blocks)) if i not in (a, b)]
    z = int(rng.choice(table))
    rest = [int(i) for i in rng.permutation([i for i in range(len(blocks)) if i not in (a, z)])]
    return [(a, z), (rest[0], a), (rest[1], rest[0])]


#: goal rule of each tower task
GOALS: dict[str, Callable[[np.random.Generator, np.ndarray], Pairs]] = {
    "conditional": conditional_goal,
    "unconditional": unconditional_goal,
    "rearrangement": rearrangement_goal,
}
#: the tower tasks, in the order of their index (``kind`` in plans and demos)
KINDS = tuple(GOALS)
#: whether a task's start layout has one block on another
PRESTACKED = {"conditional": False, "unconditional": False, "rearrangement": True}


def check_kinds(kinds) -> tuple[str, ...]:
    kinds = tuple(str(k) for k in kinds)
    bad = [k for k in kinds if k not in GOALS]
    if bad or not kinds:
        raise ValueError(f"unknown tower task(s) {bad or kinds}; choose from {sorted(GOALS)} "
                         "(task.towers.kinds)")
    return kinds


def sample_start(rng: np.random.Generator, cfg: DemoConfig, kind: str
                 ) -> tuple[np.ndarray, Pairs]:
    """A start layout (nb, 7) for ``kind`` and its goal pairs."""
    check_kinds([kind])
    layout = sample_layout(rng, replace(cfg, prestack_prob=float(PRESTACKED[kind])))
    return layout, GOALS[kind](rng, layout)
