"""Numba kernels of LLR (Algorithms 1 and 2) over a preallocated slot memory.

Memory layout, shared by every kernel:

- ``X`` ``(d_in, capacity)``: inputs, transposed so the distance scan reads each input
  dimension as one contiguous row (periodic dimensions stored wrapped to [-pi, pi));
- ``Y`` ``(capacity, d_out)``: outputs;
- ``eps`` ``(capacity,)``: relevance of each sample;
- ``ids`` ``(capacity,)``: insertion number of each sample (unique, increasing), the tie-break
  of every ordering so that results do not depend on where a sample sits in memory;
- only the first ``n`` slots are in use. On eviction the last sample moves into the freed
  slot, so the in-use part stays contiguous.

``period`` ``(d_in,)`` is 2*pi for periodic dimensions and 0 for the others; ``w`` the metric
weights. All kernels are compiled with ``cache=True`` so a second process starts warm.
"""

from __future__ import annotations

import numpy as np
from numba import njit

TWO_PI = 2.0 * np.pi
_BLOCK = 256  # samples per distance block: the block stays in L1 while it is selected from

# Status codes returned by kernels that validate their input.
OK = 0
NON_FINITE = 1


@njit(cache=True)
def _wrapdiff(a: float, b: float, period: float) -> float:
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
def wrap_inputs(x: np.ndarray, period: np.ndarray) -> None:
    """Wrap the periodic entries of ``x`` ``(d_in,)`` into [-pi, pi), in place."""
    for j in range(x.shape[0]):
        p = period[j]
        if p > 0.0:
            v = x[j] - p * np.floor(x[j] / p + 0.5)
            if v >= 0.5 * p:  # rounding at the boundary
                v -= p
            x[j] = v


@njit(cache=True)
def knn(X, ids, n, w, period, q, k, nb_idx, nb_dist) -> int:
    """Find the k nearest samples to ``q`` in the weighted, wrapped L1 metric.

    Parameters
    ----------
    X : (d_in, capacity) float64
    ids : (capacity,) int64
    n : int, samples in use
    w, period : (d_in,) float64
    q : (d_in,) float64, periodic entries wrapped
    k : int
    nb_idx : (k,) int64, out: slots of the neighbours, nearest first
    nb_dist : (k,) float64, out: their distances

    Returns
    -------
    int
        Number of neighbours found, ``min(k, n)``. Equal distances: the older sample first.
    """
    d = X.shape[0]
    buf = np.empty(_BLOCK)
    cnt = 0
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        m = stop - start
        for i in range(m):
            buf[i] = 0.0
        for j in range(d):
            qj = q[j]
            wj = w[j]
            pj = period[j]
            row = X[j]
            if pj > 0.0:
                for i in range(m):
                    a = abs(row[start + i] - qj)
                    buf[i] += wj * min(a, pj - a)
            else:
                for i in range(m):
                    buf[i] += wj * abs(row[start + i] - qj)
        for i in range(m):
            di = buf[i]
            s = start + i
            if cnt == k:
                last = nb_dist[k - 1]
                if di > last or (di == last and ids[s] > ids[nb_idx[k - 1]]):
                    continue
                pos = k - 1
            else:
                pos = cnt
                cnt += 1
            # insertion into the sorted neighbour list, (distance, id) ascending
            while pos > 0 and (
                nb_dist[pos - 1] > di or (nb_dist[pos - 1] == di and ids[nb_idx[pos - 1]] > ids[s])
            ):
                nb_dist[pos] = nb_dist[pos - 1]
                nb_idx[pos] = nb_idx[pos - 1]
                pos -= 1
            nb_dist[pos] = di
            nb_idx[pos] = s
    return cnt


@njit(cache=True)
def local_fit(X, Y, w, period, q, nb_idx, kk, ridge, Zc, ybar, zbar, B) -> None:
    """Fit the local affine model through the ``kk`` neighbours, centred on the query.

    Coordinates: ``z_i = w * wrapped(x_i - q)``, so the query sits at z = 0 and the
    prediction there is the intercept. The fit is done about the neighbours' mean
    (``zbar``, ``ybar``), which decouples the intercept and keeps the normal equations
    well conditioned; the slopes ``B`` solve ``(Zc^T Zc + lam I) B = Zc^T Yc`` by Cholesky
    with ``lam = ridge * trace(Zc^T Zc) / d_in``. If the neighbours do not spread at all
    (trace 0) or the factorisation still fails, the slopes are zero: the neighbours' mean.

    Parameters
    ----------
    X : (d_in, capacity), Y : (capacity, d_out)
    q : (d_in,)
    nb_idx : (>= kk,) int64
    Zc : (>= kk, d_in) out, centred neighbour coordinates
    ybar : (d_out,) out, zbar : (d_in,) out, B : (d_in, d_out) out
    """
    d = X.shape[0]
    m = Y.shape[1]
    inv = 1.0 / kk
    for j in range(d):
        zbar[j] = 0.0
    for o in range(m):
        ybar[o] = 0.0
    for i in range(kk):
        s = nb_idx[i]
        for j in range(d):
            z = w[j] * _wrapdiff(X[j, s], q[j], period[j])
            Zc[i, j] = z
            zbar[j] += z
        for o in range(m):
            ybar[o] += Y[s, o]
    for j in range(d):
        zbar[j] *= inv
    for o in range(m):
        ybar[o] *= inv
    for i in range(kk):
        for j in range(d):
            Zc[i, j] -= zbar[j]

    G = np.zeros((d, d))
    R = np.zeros((d, m))
    trace = 0.0
    for i in range(kk):
        s = nb_idx[i]
        for a in range(d):
            za = Zc[i, a]
            for b in range(a + 1):
                G[a, b] += za * Zc[i, b]
            for o in range(m):
                R[a, o] += za * (Y[s, o] - ybar[o])
    for a in range(d):
        trace += G[a, a]
    for a in range(d):
        for o in range(m):
            B[a, o] = 0.0
    if not trace > 0.0:
        return
    lam = ridge * trace / d
    for _attempt in range(2):
        ok = True
        L = np.zeros((d, d))
        for a in range(d):
            for b in range(a + 1):
                s_ = G[a, b] + (lam if a == b else 0.0)
                for c in range(b):
                    s_ -= L[a, c] * L[b, c]
                if a == b:
                    if not s_ > 0.0:
                        ok = False
                        break
                    L[a, a] = np.sqrt(s_)
                else:
                    L[a, b] = s_ / L[b, b]
            if not ok:
                break
        if ok:
            # forward then backward substitution, column by column of R
            for o in range(m):
                for a in range(d):
                    s_ = R[a, o]
                    for c in range(a):
                        s_ -= L[a, c] * B[c, o]
                    B[a, o] = s_ / L[a, a]
                for a in range(d - 1, -1, -1):
                    s_ = B[a, o]
                    for c in range(a + 1, d):
                        s_ -= L[c, a] * B[c, o]
                    B[a, o] = s_ / L[a, a]
            return
        lam = lam * 1e6 + 1e-300  # a much stronger ridge before giving up on the slopes
    for a in range(d):
        for o in range(m):
            B[a, o] = 0.0


@njit(cache=True)
def _eval_at(zpoint, zbar, ybar, B, out) -> None:
    """out = ybar + (zpoint - zbar) @ B."""
    d = B.shape[0]
    m = B.shape[1]
    for o in range(m):
        v = ybar[o]
        for j in range(d):
            v += (zpoint[j] - zbar[j]) * B[j, o]
        out[o] = v


@njit(cache=True)
def predict_batch(X, Y, ids, n, w, period, Q, k, ridge, guard, out, guarded) -> int:
    """Algorithm 1 for each row of ``Q``.

    Parameters
    ----------
    Q : (n_q, d_in) float64, queries (wrapped here, on a copy)
    out : (n_q, d_out) float64, out: predictions
    guarded : (n_q,) bool, out: True where the extrapolation guard moved the query
    guard : bool
        When True the local model is evaluated at the query clamped, per dimension, to the
        bounding box of its neighbours (in the query-centred coordinates).

    Returns
    -------
    int
        ``OK``, or ``NON_FINITE`` when a query holds NaN or inf (nothing is predicted then).
    """
    nq = Q.shape[0]
    d = X.shape[0]
    m = Y.shape[1]
    for r in range(nq):
        for j in range(d):
            if not np.isfinite(Q[r, j]):
                return NON_FINITE
    kk_max = min(k, n)
    nb_idx = np.empty(kk_max, dtype=np.int64)
    nb_dist = np.empty(kk_max)
    Zc = np.empty((kk_max, d))
    ybar = np.empty(m)
    zbar = np.empty(d)
    B = np.empty((d, m))
    q = np.empty(d)
    zp = np.zeros(d)
    for r in range(nq):
        for j in range(d):
            q[j] = Q[r, j]
        wrap_inputs(q, period)
        kk = knn(X, ids, n, w, period, q, kk_max, nb_idx, nb_dist)
        local_fit(X, Y, w, period, q, nb_idx, kk, ridge, Zc, ybar, zbar, B)
        moved = False
        for j in range(d):
            zp[j] = 0.0
        if guard:
            for j in range(d):
                lo = np.inf
                hi = -np.inf
                for i in range(kk):
                    z = Zc[i, j] + zbar[j]
                    lo = min(lo, z)
                    hi = max(hi, z)
                if lo > 0.0:
                    zp[j] = lo
                    moved = True
                elif hi < 0.0:
                    zp[j] = hi
                    moved = True
        _eval_at(zp, zbar, ybar, B, out[r])
        guarded[r] = moved
    return OK


@njit(cache=True)
def learn_one(
    X, Y, eps, ids, n, n_max, w, period, x, y, k, gamma, adjust, ridge, evict_oldest, new_id, info
):
    """Algorithm 2 (LLR_Learn) for one new sample ``(x, y)``.

    1. find the k nearest neighbours of x and fit the local model;
    2. the new sample's relevance is its squared residual ``||y - f(x)||^2`` (0 when the
       memory is empty: there is no model to compare with);
    3. insert the sample into slot ``n``;
    4-7. for each neighbour i: ``eps_i <- gamma eps_i + (1 - gamma) ||y_i - f(x_i)||^2`` and,
       if ``adjust``, ``y_i <- f(x_i)``;
    8. if the memory then holds more than ``n_max`` samples (``n_max > 0``), remove the
       least relevant one (equal relevance: the oldest), or with ``evict_oldest`` the oldest
       one (the first-in-first-out baseline of Fig. 1); the last slot moves into its place.

    The local model is the plain fit at x (the extrapolation guard is for predictions only).
    ``X``/``Y``/``eps``/``ids`` need ``n + 1`` slots.

    Parameters
    ----------
    x : (d_in,) float64, wrapped here in place
    y : (d_out,) float64
    info : (4,) float64, out: [eps_new, evicted id (-1 if none), evicted slot, n neighbours]

    Returns
    -------
    int
        The new number of samples in use, or -1 when x or y holds NaN or inf (memory unchanged).
    """
    d = X.shape[0]
    m = Y.shape[1]
    for j in range(d):
        if not np.isfinite(x[j]):
            return -1
    for o in range(m):
        if not np.isfinite(y[o]):
            return -1
    wrap_inputs(x, period)
    kk = 0
    eps_new = 0.0
    if n > 0:
        kk_max = min(k, n)
        nb_idx = np.empty(kk_max, dtype=np.int64)
        nb_dist = np.empty(kk_max)
        Zc = np.empty((kk_max, d))
        ybar = np.empty(m)
        zbar = np.empty(d)
        B = np.empty((d, m))
        kk = knn(X, ids, n, w, period, x, kk_max, nb_idx, nb_dist)
        local_fit(X, Y, w, period, x, nb_idx, kk, ridge, Zc, ybar, zbar, B)
        for o in range(m):
            f = ybar[o]
            for j in range(d):
                f -= zbar[j] * B[j, o]
            eps_new += (y[o] - f) ** 2
        fi = np.empty(m)
        for i in range(kk):
            s = nb_idx[i]
            r2 = 0.0
            for o in range(m):
                f = ybar[o]
                for j in range(d):
                    f += Zc[i, j] * B[j, o]
                fi[o] = f
                r2 += (Y[s, o] - f) ** 2
            eps[s] = gamma * eps[s] + (1.0 - gamma) * r2
            if adjust:
                for o in range(m):
                    Y[s, o] = fi[o]
    # insert
    for j in range(d):
        X[j, n] = x[j]
    for o in range(m):
        Y[n, o] = y[o]
    eps[n] = eps_new
    ids[n] = new_id
    n += 1
    info[0] = eps_new
    info[1] = -1.0
    info[2] = -1.0
    info[3] = kk
    if n_max > 0 and n > n_max:
        jmin = 0
        if evict_oldest:
            for s in range(1, n):
                if ids[s] < ids[jmin]:
                    jmin = s
        else:
            for s in range(1, n):
                if eps[s] < eps[jmin] or (eps[s] == eps[jmin] and ids[s] < ids[jmin]):
                    jmin = s
        info[1] = ids[jmin]
        info[2] = jmin
        last = n - 1
        if jmin != last:
            for j in range(d):
                X[j, jmin] = X[j, last]
            for o in range(m):
                Y[jmin, o] = Y[last, o]
            eps[jmin] = eps[last]
            ids[jmin] = ids[last]
        n -= 1
    return n
