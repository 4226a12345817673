"""Knuth's TwoSum (sim.models.summation.two_sum): the sum rounded as IEEE addition rounds it,
and the error that makes it exact (TAOCP vol. 2, 4.2.2, Theorem B)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from sim.models.summation import two_sum


def test_two_sum_is_the_rounded_sum_and_its_exact_error():
    rng = np.random.default_rng(20241)
    a = rng.standard_normal(500) * 10.0 ** rng.integers(-20, 20, 500)
    b = rng.standard_normal(500) * 10.0 ** rng.integers(-20, 20, 500)
    pairs = [*zip(a.tolist(), b.tolist(), strict=True), (1.0, 1e-17), (1e16, 1.0), (0.0, -0.0)]
    for x, y in pairs:
        s, err = two_sum(x, y)
        assert s == x + y
        assert Fraction(s) + Fraction(err) == Fraction(x) + Fraction(y), (x, y)
    assert two_sum(1.0, 1e-17) == (1.0, 1e-17)  # the whole addend lost to rounding, kept
