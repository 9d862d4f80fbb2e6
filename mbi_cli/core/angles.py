"""Angles on the circle: wrapping into [-pi, pi) and the shortest signed difference.

Periodic state dimensions (a pendulum's angle, a joint that turns freely) are compared with
these everywhere: distances in the LLR memories, the reference model's state change, metrics.
"""

from __future__ import annotations

import math

import numpy as np

from mbi_cli.errors import InputError

__all__ = ["wrap_angle", "wrap_periodic", "wrapped_diff"]

_TWO_PI = 2.0 * math.pi


def wrap_angle(x: np.ndarray | float) -> np.ndarray | float:
    """Map angles to [-pi, pi).

    Parameters
    ----------
    x : float or ndarray, any shape
        Angles in rad.

    Returns
    -------
    float or ndarray, same shape as ``x``
        ``x`` shifted by a multiple of 2 pi into [-pi, pi).
    """
    if isinstance(x, float | int):
        if -math.pi <= x < math.pi:  # in range: return it untouched, free of rounding
            return x
        y = (x + math.pi) % _TWO_PI - math.pi
        # Float rounding can land exactly on +pi for inputs just below it; fold it back.
        return -math.pi if y >= math.pi else y
    x = np.asarray(x, dtype=float)
    y = np.mod(x + np.pi, _TWO_PI) - np.pi
    y = np.where(y >= np.pi, -np.pi, y)
    return np.where((x >= -np.pi) & (x < np.pi), x, y)


def wrapped_diff(a: np.ndarray, b: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    """Difference ``a - b`` with the periodic dimensions wrapped into [-pi, pi).

    Parameters
    ----------
    a, b : ndarray, shape (..., d)
        States (broadcastable against each other).
    periodic : ndarray of bool, shape (d,)
        Which dimensions are angles.

    Returns
    -------
    ndarray, shape of the broadcast of ``a`` and ``b``
        The shortest signed difference on the circle in periodic dimensions, the plain
        difference elsewhere.
    """
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    periodic = np.asarray(periodic, dtype=bool)
    if periodic.shape != (d.shape[-1],):
        raise InputError(
            f"periodic has shape {periodic.shape}, expected ({d.shape[-1]},) to match the states"
        )
    if periodic.any():
        d[..., periodic] = wrap_angle(d[..., periodic])
    return d


def wrap_periodic(v: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    """``v`` with its periodic dimensions mapped to [-pi, pi) by one modulo (no special
    cases: the loop's state changes and filters, where a value already in range may round).

    Parameters
    ----------
    v : ndarray, shape (..., d)
    periodic : (d,) bool
    """
    return np.where(periodic, (v + np.pi) % _TWO_PI - np.pi, v)
