"""The confidence-interval math on known inputs."""

from __future__ import annotations

import numpy as np
import pytest

from stagegym.harness.stats import BOOTSTRAP, NO_CI, WILSON, bootstrap_ci, success_ci, wilson_ci


def test_bootstrap_contains_the_mean_and_is_deterministic() -> None:
    rates = [0.1, 0.4, 0.5, 0.9]
    low, high = bootstrap_ci(rates)
    assert low <= np.mean(rates) <= high
    assert 0.1 <= low < high <= 0.9
    assert bootstrap_ci(rates) == (low, high)


def test_bootstrap_shrinks_with_more_seeds() -> None:
    widths = []
    for repeats in (1, 4, 16):
        low, high = bootstrap_ci([0.2, 0.5, 0.8] * repeats)
        widths.append(high - low)
    assert widths[0] > widths[1] > widths[2] > 0


def test_bootstrap_of_equal_seeds_is_a_point() -> None:
    assert bootstrap_ci([0.3, 0.3, 0.3]) == pytest.approx((0.3, 0.3))
    with pytest.raises(ValueError, match=">= 2"):
        bootstrap_ci([0.3])


def test_wilson_known_values() -> None:
    # textbook Wilson score intervals (z = 1.96)
    assert wilson_ci(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_ci(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_ci(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    with pytest.raises(ValueError, match="3/2"):
        wilson_ci(3, 2)


def test_success_ci_says_which_interval() -> None:
    mean, low, high, how = success_ci([0.2, 0.6])
    assert (how, mean) == (BOOTSTRAP, pytest.approx(0.4)) and low <= mean <= high
    mean, low, high, how = success_ci([0.5], [[1, 0, 1, 0, 1, 0, 1, 0, 1, 0]])
    assert how == WILSON and (low, high) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert success_ci([0.5])[3] == NO_CI
