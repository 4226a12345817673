"""Compensated summation, compiled: the error-free transformation the kernels' sums use.

Knuth's TwoSum (The Art of Computer Programming, vol. 2, 3rd ed., sec. 4.2.2, Theorem B):
``s = fl(a + b)`` and the exact rounding error ``err``, with ``s + err = a + b`` exactly, for
any two doubles (no condition on their order, unlike Dekker's FastTwoSum). A running sum that
accumulates the errors apart is the Kahan-Babuska-Neumaier sum of the gravity-gradient cells
(sim.models.gravity) and the SRP plates (sim.models.srp).
"""

from __future__ import annotations

import numba


@numba.njit(cache=True)
def two_sum(a, b):
    """``(s, err)`` with ``s = fl(a + b)`` and ``s + err = a + b`` exactly (Knuth's TwoSum)."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


__all__ = ["two_sum"]
