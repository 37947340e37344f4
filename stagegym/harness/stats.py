"""95 % confidence intervals for success rates.

With several seeds the interval is a percentile bootstrap of the mean over seeds (the seeds
are the independent replicates; :func:`bootstrap_ci`); with one seed it is a Wilson score
interval over that seed's evaluation episodes (:func:`wilson_ci`), which only captures
episode-to-episode noise, not seed-to-seed noise. :func:`success_ci` picks between them and
says which it used.

Example:
    >>> low, high = bootstrap_ci([0.2, 0.4, 0.6, 0.8])
    >>> low < 0.5 < high
    True
    >>> [round(x, 4) for x in wilson_ci(5, 10)]
    [0.2366, 0.7634]
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from stagegym.extras import require

__all__ = ["BOOTSTRAP", "NO_CI", "WILSON", "bootstrap_ci", "success_ci", "wilson_ci"]

BOOTSTRAP = "bootstrap over seeds"
WILSON = "Wilson over episodes"
NO_CI = "none"


def bootstrap_ci(
    values: Sequence[float],
    *,
    confidence: float = 0.95,
    n_resamples: int = 10_000,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of the mean of ``values`` (>= 2 of them); deterministic
    for a given ``seed``."""
    bootstrap = require("scipy.stats", "harness", "bootstrap_ci").bootstrap

    data = np.asarray(values, dtype=float)
    if data.size < 2:
        raise ValueError(f"a bootstrap over seeds needs >= 2 values, got {data.size}")
    result = bootstrap(
        (data,),
        np.mean,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    interval = result.confidence_interval
    return float(interval.low), float(interval.high)


def wilson_ci(successes: int, trials: int, *, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a success proportion ``successes / trials``."""
    binomtest = require("scipy.stats", "harness", "wilson_ci").binomtest

    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials and trials >= 1, got {successes}/{trials}")
    interval = binomtest(int(successes), int(trials)).proportion_ci(confidence, method="wilson")
    return float(interval.low), float(interval.high)


def success_ci(
    rates: Sequence[float],
    episodes: Sequence[Sequence[int]] | None = None,
    *,
    confidence: float = 0.95,
    n_resamples: int = 10_000,
    seed: int = 0,
) -> tuple[float, float, float, str]:
    """``(mean, low, high, method)`` for per-seed success ``rates`` at one evaluation step.

    ``episodes`` holds each seed's 0/1 outcomes (results.json ``successes``); with a single
    seed they give the Wilson interval, without them there is no interval (NaN).

    Example:
        >>> success_ci([0.5, 0.7])[3], success_ci([0.5], [[0, 1]])[3]
        ('bootstrap over seeds', 'Wilson over episodes')
    """
    mean = float(np.mean(rates))
    if len(rates) >= 2:
        low, high = bootstrap_ci(rates, confidence=confidence, n_resamples=n_resamples, seed=seed)
        return mean, low, high, BOOTSTRAP
    outcomes = list(episodes[0]) if episodes else []
    if len(rates) == 1 and outcomes:
        low, high = wilson_ci(int(np.sum(outcomes)), len(outcomes), confidence=confidence)
        return mean, low, high, WILSON
    return mean, float("nan"), float("nan"), NO_CI
