"""Confidence intervals for the tables: Student-t across seeds, Wilson for one run.

* t-interval of values x_1..x_n (n >= 2 seeds): mean ± t_{1-α/2, n-1} · s / √n, with s the
  sample standard deviation (ddof = 1).
* Wilson score interval of k successes in n trials (one seed), z = Φ⁻¹(1 - α/2):
  (p̂ + z²/2n ± z √(p̂(1 - p̂)/n + z²/4n²)) / (1 + z²/n).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from scipy import stats as sps

LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    """A mean with its interval; ``kind`` says how the interval was made.

    ``kind``: ``"t"`` (Student-t across ``n`` seeds), ``"wilson"`` (binomial interval of
    one run with ``trials`` trials), ``"plans"`` (Student-t across the ``n`` plans of one
    run) or ``"none"`` (a single value, no interval).
    """

    mean: float
    low: float | None
    high: float | None
    n: int
    kind: str
    trials: int | None = None

    @property
    def half_width(self) -> float | None:
        if self.low is None or self.high is None:
            return None
        return (self.high - self.low) / 2.0

    def describe(self) -> str:
        """How the interval was made, for a table's "interval" column."""
        if self.kind == "t":
            return f"t, {self.n} seeds"
        if self.kind == "wilson":
            return f"Wilson, 1 run of {self.trials}"
        if self.kind == "plans":
            return f"t over {self.n} plans, 1 run"
        return "1 value, no interval"


def t_interval(values: Sequence[float], level: float = LEVEL) -> Estimate:
    """Mean and Student-t interval of ``values`` (needs at least 2 of them)."""
    xs = [float(v) for v in values]
    n = len(xs)
    if n < 2:
        raise ValueError(f"a t-interval needs at least 2 values, got {n}; use wilson_interval "
                         "for one run's success rate")
    mean = sum(xs) / n
    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
    half = float(sps.t.ppf(0.5 + level / 2.0, n - 1)) * sd / math.sqrt(n)
    return Estimate(mean, mean - half, mean + half, n, "t")


def wilson_interval(successes: int, trials: int, level: float = LEVEL) -> Estimate:
    """Success fraction k/n with its Wilson score interval (formula in the module docstring)."""
    if trials <= 0 or not 0 <= successes <= trials:
        raise ValueError(f"Wilson interval needs 0 <= successes <= trials and trials > 0, got "
                         f"{successes}/{trials}; pass the run's task count as trials")
    z = float(sps.norm.ppf(0.5 + level / 2.0))
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return Estimate(p, centre - half, centre + half, 1, "wilson", trials)


def success_estimate(rates: Sequence[float], trials: int, level: float = LEVEL) -> Estimate:
    """Success over seeds: t-interval for >= 2 seeds, Wilson of k = round(rate · trials) for 1."""
    if len(rates) == 0:
        raise ValueError("no success rates to summarise; the cell has no finished run")
    if len(rates) == 1:
        return wilson_interval(round(float(rates[0]) * trials), trials, level)
    return t_interval(rates, level)


def mean_estimate(values: Sequence[float], per_item: Sequence[float] | None = None,
                  level: float = LEVEL) -> Estimate:
    """A metric over seeds: t-interval for >= 2 seeds; with one seed the t-interval over
    ``per_item`` (the run's per-plan values, whose mean is the run's metric) when given,
    else no interval."""
    if len(values) == 0:
        raise ValueError("no values to summarise; the cell has no finished run")
    if len(values) >= 2:
        return t_interval(values, level)
    if per_item is not None and len(per_item) >= 2:
        est = t_interval(per_item, level)
        return Estimate(est.mean, est.low, est.high, est.n, "plans")
    return Estimate(float(values[0]), None, None, 1, "none")
