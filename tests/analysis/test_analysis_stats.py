"""Intervals against hand-computed values (t quantiles from tables, Wilson by formula)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.stats import mean_estimate, success_estimate, t_interval, wilson_interval

T975 = {1: 12.706204736174698, 2: 4.302652729911275}  # Student-t 0.975 quantiles
Z975 = 1.959963984540054


def test_t_interval_matches_formula():
    est = t_interval([0.40, 0.46, 0.52])
    assert est.mean == pytest.approx(0.46)
    assert est.half_width == pytest.approx(T975[2] * 0.06 / math.sqrt(3))
    assert (est.kind, est.n) == ("t", 3)


def test_wilson_70_of_100():
    est = wilson_interval(70, 100)
    z2n = Z975**2 / 100
    centre = (0.7 + z2n / 2) / (1 + z2n)
    half = Z975 * math.sqrt(0.7 * 0.3 / 100 + z2n / 400) / (1 + z2n)
    assert (est.low, est.high) == pytest.approx((centre - half, centre + half), abs=1e-12)
    assert (round(est.low, 4), round(est.high, 4)) == (0.6042, 0.7811)
    assert est.mean == 0.7 and est.kind == "wilson" and est.trials == 100


def test_wilson_extremes_stay_in_unit_interval():
    lo, hi = wilson_interval(0, 3).low, wilson_interval(0, 3).high
    assert lo == pytest.approx(0.0, abs=1e-12)
    assert hi == pytest.approx(Z975**2 / 3 / (1 + Z975**2 / 3))
    assert wilson_interval(3, 3).high == pytest.approx(1.0)


def test_wilson_coverage_is_near_nominal():
    """Exact coverage sum_k Binom(k; 100, p) [p in CI(k)]: Wilson's oscillates around 95%
    (no lower than ~93% for n = 100) and averages close to it over p."""
    from scipy.stats import binom

    def coverage(p: float) -> float:
        return sum(binom.pmf(k, 100, p) for k in range(101)
                   if wilson_interval(k, 100).low <= p <= wilson_interval(k, 100).high)

    covs = [coverage(p) for p in np.linspace(0.05, 0.95, 19)]
    assert min(covs) > 0.92
    assert 0.94 < np.mean(covs) < 0.96


def test_success_estimate_switches_on_seed_count():
    assert success_estimate([0.7], 100).kind == "wilson"
    assert success_estimate([0.7, 0.8], 100).kind == "t"
    with pytest.raises(ValueError, match="no finished run"):
        success_estimate([], 100)


def test_mean_estimate_one_seed_uses_per_item_values():
    est = mean_estimate([0.2], per_item=[0.1, 0.2, 0.3])
    assert est.kind == "plans" and est.n == 3
    assert est.half_width == pytest.approx(T975[2] * 0.1 / math.sqrt(3))
    assert mean_estimate([0.2]).low is None


def test_bad_input_names_the_fix():
    with pytest.raises(ValueError, match="at least 2"):
        t_interval([1.0])
    with pytest.raises(ValueError, match="trials"):
        wilson_interval(5, 3)
