"""Rates and shares with exact 95 % confidence intervals, for a safety engineer's table.

* A count of events over an exposure (WARNINGs per tram-hour): Poisson, the exact
  (Garwood) interval from the chi-square quantiles.
* A share of trials (missed warnings of the conflicts): binomial, the exact
  (Clopper-Pearson) interval from the beta quantiles. With none in n the upper bound is
  1 - (alpha/2)^(1/n) two-sided, about 3.7/n; the one-sided 95 % bound is 1 - 0.05^(1/n),
  about 3/n (the "rule of three").
"""

from __future__ import annotations

import math
from typing import NamedTuple

from scipy import stats


class Rate(NamedTuple):
    count: int
    exposure: float
    value: float
    low: float
    high: float

    def __str__(self) -> str:
        return f'{self.value:.3g} [{self.low:.3g}, {self.high:.3g}]'


class Share(NamedTuple):
    count: int
    trials: int
    value: float
    low: float
    high: float
    upper_one_sided: float    # the one-sided 95 % upper bound

    def __str__(self) -> str:
        return f'{self.count}/{self.trials} = {self.value:.3g} [{self.low:.3g}, {self.high:.3g}]'


def poisson_rate(count: int, exposure: float, confidence: float = 0.95) -> Rate:
    """Events per unit of exposure with the exact (Garwood) interval."""
    if exposure <= 0.0:
        return Rate(count, exposure, math.nan, math.nan, math.nan)
    alpha = 1.0 - confidence
    low = 0.0 if count == 0 else stats.chi2.ppf(alpha / 2.0, 2 * count) / 2.0
    high = stats.chi2.ppf(1.0 - alpha / 2.0, 2 * count + 2) / 2.0
    return Rate(count, exposure, count / exposure, float(low) / exposure, float(high) / exposure)


def binomial_share(count: int, trials: int, confidence: float = 0.95) -> Share:
    """A share with the exact (Clopper-Pearson) interval and the one-sided upper bound."""
    if trials <= 0:
        return Share(count, trials, math.nan, math.nan, math.nan, math.nan)
    alpha = 1.0 - confidence
    low = 0.0 if count == 0 else float(stats.beta.ppf(alpha / 2.0, count, trials - count + 1))
    high = 1.0 if count == trials else float(stats.beta.ppf(1.0 - alpha / 2.0, count + 1, trials - count))
    upper = 1.0 if count == trials else float(stats.beta.ppf(confidence, count + 1, trials - count))
    return Share(count, trials, count / trials, low, high, upper)
