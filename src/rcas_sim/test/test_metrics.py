"""Confidence intervals against textbook values."""

from __future__ import annotations

import math

import pytest

from rcas_sim.metrics import binomial_share, poisson_rate


def test_poisson_garwood_intervals():
    # Garwood (1936): 0 events -> [0, 3.689]; 10 events -> [4.795, 18.39]
    r = poisson_rate(0, 1.0)
    assert r.low == 0.0 and r.high == pytest.approx(3.689, abs=1e-3)
    r = poisson_rate(10, 2.0)
    assert r.value == 5.0
    assert (r.low * 2.0, r.high * 2.0) == (pytest.approx(4.795, abs=1e-3), pytest.approx(18.390, abs=1e-3))


def test_clopper_pearson_and_the_rule_of_three():
    s = binomial_share(0, 1000)
    assert s.value == 0.0 and s.low == 0.0
    assert s.upper_one_sided == pytest.approx(1.0 - 0.05 ** (1 / 1000), rel=1e-9)
    assert s.upper_one_sided == pytest.approx(3.0 / 1000, rel=0.01)
    assert s.high == pytest.approx(1.0 - 0.025 ** (1 / 1000), rel=1e-9)
    s = binomial_share(5, 10)
    assert (s.low, s.high) == (pytest.approx(0.1871, abs=1e-4), pytest.approx(0.8129, abs=1e-4))
    assert math.isnan(binomial_share(0, 0).value)
