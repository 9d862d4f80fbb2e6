"""The brute-force neighbour search: every stored sample's distance, then the k smallest.

The search of every memory below the index's switch size (:func:`mbi_cli.llr.index.
auto_threshold`), and the reference the index is proven against. Its state is a distance
scratch ``buf`` ``(2, capacity)``: row 0 for one query, both rows when a control step's query
and learning step share one pass over memory (:func:`distances2`).

Memory layout, shared by every search and kernel:

- ``X`` ``(d_in, capacity)``: inputs, transposed so the distance scan reads each input
  dimension as one contiguous row (periodic dimensions stored wrapped to [-pi, pi));
- ``ids`` ``(capacity,)``: insertion number of each sample (unique, increasing), the tie-break
  of every ordering so that results do not depend on where a sample sits in memory;
- only the first ``n`` slots are in use.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mbi_cli.llr.metric import accumulate

_BLOCK = 2048  # samples per distance block: the block's distances stay in L1/L2 across dims


@njit(cache=True)
def distances(X, n, wp, q, out) -> None:
    """Weighted, wrapped L1 distance of every stored sample to ``q``.

    Parameters
    ----------
    X : (d_in, capacity) float64
    n : int, samples in use
    wp : (2, d_in) float64, metric weights (row 0) and periods (row 1, 0 = not periodic)
    q : (d_in,) float64, periodic entries wrapped
    out : (>= n,) float64, out
    """
    d = X.shape[0]
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        o = out[start:stop]
        o[:] = 0.0
        for j in range(d):
            accumulate(X[j, start:stop], q[j], wp[0, j], wp[1, j], o)


@njit(cache=True)
def distances2(X, n, wp, q1, q2, out1, out2) -> None:
    """:func:`distances` to two points in one pass over memory (query + learning step)."""
    d = X.shape[0]
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        o1 = out1[start:stop]
        o2 = out2[start:stop]
        o1[:] = 0.0
        o2[:] = 0.0
        for j in range(d):
            row = X[j, start:stop]
            accumulate(row, q1[j], wp[0, j], wp[1, j], o1)
            accumulate(row, q2[j], wp[0, j], wp[1, j], o2)


@njit(cache=True)
def select(dist, ids, n, k, nb_idx, nb_dist) -> int:
    """The k smallest of ``dist[:n]``, nearest first; equal distances: the older sample first.

    Parameters
    ----------
    dist : (>= n,) float64
    ids : (capacity,) int64
    nb_idx : (>= k,) int64, out: slots of the neighbours
    nb_dist : (>= k,) float64, out: their distances

    Returns
    -------
    int
        Number of neighbours found, ``min(k, n)``.
    """
    cnt = 0
    thr = np.inf
    for s in range(n):
        di = dist[s]
        if di > thr:
            continue
        if cnt == k:
            if di == thr and ids[s] > ids[nb_idx[k - 1]]:
                continue
            pos = k - 1
        else:
            pos = cnt
            cnt += 1
        # insertion into the sorted list, (distance, id) ascending
        while pos > 0 and (
            nb_dist[pos - 1] > di or (nb_dist[pos - 1] == di and ids[nb_idx[pos - 1]] > ids[s])
        ):
            nb_dist[pos] = nb_dist[pos - 1]
            nb_idx[pos] = nb_idx[pos - 1]
            pos -= 1
        nb_dist[pos] = di
        nb_idx[pos] = s
        if cnt == k:
            thr = nb_dist[k - 1]
    return cnt


@njit(cache=True)
def knn(X, ids, n, wp, q, k, nb_idx, nb_dist, buf) -> int:
    """Find the k nearest samples to ``q`` (``buf`` (>= n,) is scratch). See :func:`select`."""
    distances(X, n, wp, q, buf)
    return select(buf, ids, n, k, nb_idx, nb_dist)


@njit(cache=True)
def _min_value(a, n) -> float:
    """min(a[:n]) with four independent accumulators (exact; no fastmath, which would flush
    the tiny relevances of well-fitted samples to zero)."""
    m0 = m1 = m2 = m3 = np.inf
    i = 0
    while i + 4 <= n:
        v0, v1, v2, v3 = a[i], a[i + 1], a[i + 2], a[i + 3]
        m0 = v0 if v0 < m0 else m0
        m1 = v1 if v1 < m1 else m1
        m2 = v2 if v2 < m2 else m2
        m3 = v3 if v3 < m3 else m3
        i += 4
    while i < n:
        m0 = a[i] if a[i] < m0 else m0
        i += 1
    return min(min(m0, m1), min(m2, m3))


@njit(cache=True)
def least(eps, ids, n, evict_oldest) -> int:
    """Slot of the sample Algorithm 2 evicts: the least relevant (equal relevance: the
    oldest), or with ``evict_oldest`` the oldest; by one pass over ``eps``/``ids`` ``[:n]``."""
    jmin = 0
    if evict_oldest:
        for s in range(1, n):
            if ids[s] < ids[jmin]:
                jmin = s
    else:
        emin = _min_value(eps, n)
        jmin = -1
        for s in range(n):
            if eps[s] == emin and (jmin < 0 or ids[s] < ids[jmin]):
                jmin = s
    return jmin
