"""The LLR memory's metric: weighted L1 with wrapped differences on periodic inputs.

Every neighbour search (:mod:`mbi_cli.llr.scan`, :mod:`mbi_cli.llr.index`) sums a point's
distance with :func:`accumulate`, axis by axis in the same order, so all of them compute the
same value for a point bit for bit, and so find the same neighbours with the same ties.

``wp`` ``(2, d_in)``, shared by every kernel, holds the metric weights (row 0) and the
periods (row 1: 2*pi for periodic dimensions, 0 for the others).
"""

from __future__ import annotations

import numpy as np
from numba import njit

TWO_PI = 2.0 * np.pi


@njit(cache=True)
def wrapdiff(a: float, b: float, period: float) -> float:
    """a - b, wrapped into [-period/2, period/2) when period > 0 (a, b already wrapped)."""
    d = a - b
    if period > 0.0:
        half = 0.5 * period
        if d >= half:
            d -= period
        elif d < -half:
            d += period
    return d


@njit(cache=True)
def wrap_value(v: float, period: float) -> float:
    """v wrapped into [-period/2, period/2) when period > 0."""
    if period > 0.0:
        v = v - period * np.floor(v / period + 0.5)
        if v >= 0.5 * period:
            v -= period
    return v


@njit(cache=True)
def wrap_inputs(x: np.ndarray, period: np.ndarray) -> None:
    """Wrap the periodic entries of ``x`` ``(d_in,)`` into [-pi, pi), in place."""
    for j in range(x.shape[0]):
        x[j] = wrap_value(x[j], period[j])


@njit(cache=True, inline="always")
def accumulate(row, qj, wj, pj, o) -> None:
    """``o += wj * |row - qj|`` (wrapped when ``pj > 0``): one axis of the distances of a
    block of points ``row`` ``(m,)`` to the query coordinate ``qj``."""
    # separate loops so that each one vectorises
    if pj > 0.0:
        for i in range(row.shape[0]):
            a = abs(row[i] - qj)
            o[i] += wj * min(a, pj - a)
    else:
        for i in range(row.shape[0]):
            o[i] += wj * abs(row[i] - qj)
