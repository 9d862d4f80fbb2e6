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

``wp`` ``(2, d_in)`` holds the metric weights (row 0) and the periods (row 1: 2*pi for
periodic dimensions, 0 for the others). All kernels are compiled with ``cache=True`` so a
second process starts warm.

These kernels scan the whole memory; :mod:`mbi_cli.llr.index` finds the same neighbours in
large memories through an exact index, and shares the local fit and learning step with them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

TWO_PI = 2.0 * np.pi
_BLOCK = 2048  # samples per distance block: the block's distances stay in L1/L2 across dims

# Layout of the hyperparameter vector ``hp`` the public kernels take (fewer arguments make
# each call from Python cheaper: the dispatcher types every argument).
HP_K, HP_GAMMA, HP_ADJUST, HP_RIDGE, HP_GUARD, HP_EVICT_OLDEST, HP_NMAX, HP_RCOND = range(8)


def pack_hyperparameters(
    k: int,
    gamma: float,
    adjust: bool,
    ridge: float,
    guard: bool,
    evict_oldest: bool,
    n_max: int,
    rcond: float,
) -> np.ndarray:
    """The ``hp`` vector (8,) float64 of the public kernels; ``n_max`` 0 means unbounded."""
    return np.array(
        [k, gamma, float(adjust), ridge, float(guard), float(evict_oldest), n_max, rcond],
        dtype=float,
    )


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
def _wrap_value(v: float, period: float) -> float:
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
        x[j] = _wrap_value(x[j], period[j])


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
            _accumulate(X[j, start:stop], q[j], wp[0, j], wp[1, j], o)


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
            _accumulate(row, q1[j], wp[0, j], wp[1, j], o1)
            _accumulate(row, q2[j], wp[0, j], wp[1, j], o2)


@njit(cache=True, inline="always")
def _accumulate(row, qj, wj, pj, o) -> None:
    # separate loops so that each one vectorises
    if pj > 0.0:
        for i in range(row.shape[0]):
            a = abs(row[i] - qj)
            o[i] += wj * min(a, pj - a)
    else:
        for i in range(row.shape[0]):
            o[i] += wj * abs(row[i] - qj)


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
def local_fit(X, Y, wp, q, nb_idx, kk, ridge, rcond, Zt, ybar, zbar, B) -> None:
    """Fit the local affine model through the ``kk`` neighbours, centred on the query.

    Coordinates: ``z_i = w * wrapped(x_i - q)``, so the query sits at z = 0 and the
    prediction there is the intercept. The fit is done about the neighbours' mean
    (``zbar``, ``ybar``), which decouples the intercept and keeps the normal equations
    well conditioned; the slopes ``B`` solve ``(Zc^T Zc + lam I) B = Zc^T Yc`` by Cholesky
    with ``lam = ridge * trace(Zc^T Zc) / d_in``. An input direction whose Cholesky pivot is
    below ``rcond`` times its diagonal (it is, within that tolerance, a linear combination of
    the earlier inputs) is dropped from the fit: its slope is 0. If the neighbours do not
    spread at all (trace 0), all slopes are zero: the prediction is the neighbours' mean.

    Parameters
    ----------
    X : (d_in, capacity), Y : (capacity, d_out)
    wp : (2, d_in), weights and periods
    q : (d_in,)
    nb_idx : (>= kk,) int64
    Zt : (d_in, >= kk) out, centred neighbour coordinates, transposed (``Zc.T``)
    ybar : (d_out,) out, zbar : (d_in,) out, B : (d_in, d_out) out
    """
    d = X.shape[0]
    m = Y.shape[1]
    inv = 1.0 / kk
    Yt = np.empty((m, kk))
    for j in range(d):
        wj = wp[0, j]
        pj = wp[1, j]
        qj = q[j]
        acc = 0.0
        for i in range(kk):
            z = wj * _wrapdiff(X[j, nb_idx[i]], qj, pj)
            Zt[j, i] = z
            acc += z
        zbar[j] = acc * inv
        for i in range(kk):
            Zt[j, i] -= zbar[j]
    for o in range(m):
        acc = 0.0
        for i in range(kk):
            v = Y[nb_idx[i], o]
            Yt[o, i] = v
            acc += v
        ybar[o] = acc * inv
        for i in range(kk):
            Yt[o, i] -= ybar[o]

    # normal equations: G = Zc^T Zc (lower triangle), R = Zc^T Yc; rows are contiguous
    G = np.empty((d, d))
    R = np.empty((d, m))
    trace = 0.0
    for a in range(d):
        za = Zt[a]
        for b in range(a + 1):
            zb = Zt[b]
            acc = 0.0
            for i in range(kk):
                acc += za[i] * zb[i]
            G[a, b] = acc
        trace += G[a, a]
        for o in range(m):
            yo = Yt[o]
            acc = 0.0
            for i in range(kk):
                acc += za[i] * yo[i]
            R[a, o] = acc
    for a in range(d):
        for o in range(m):
            B[a, o] = 0.0
    if not trace > 0.0:
        return
    lam = ridge * trace / d
    # Cholesky of G + lam I; an input direction whose pivot falls below rcond times its
    # diagonal is (nearly) a combination of the earlier ones: it gets slope 0 instead of a
    # huge, noise-driven one (near-duplicate and collinear neighbours are normal here)
    L = np.zeros((d, d))
    keep = np.ones(d, dtype=np.bool_)
    for a in range(d):
        for b in range(a):
            if keep[b]:
                s_ = G[a, b]
                for c in range(b):
                    s_ -= L[a, c] * L[b, c]
                L[a, b] = s_ / L[b, b]
        diag = G[a, a] + lam
        s_ = diag
        for c in range(a):
            s_ -= L[a, c] * L[a, c]
        if s_ > 0.0 and s_ > rcond * diag:
            L[a, a] = np.sqrt(s_)
        else:
            keep[a] = False
            for c in range(a):
                L[a, c] = 0.0
    for o in range(m):  # forward then backward substitution
        for a in range(d):
            if keep[a]:
                s_ = R[a, o]
                for c in range(a):
                    s_ -= L[a, c] * B[c, o]
                B[a, o] = s_ / L[a, a]
            else:
                B[a, o] = 0.0
        for a in range(d - 1, -1, -1):
            if keep[a]:
                s_ = B[a, o]
                for c in range(a + 1, d):
                    s_ -= L[c, a] * B[c, o]
                B[a, o] = s_ / L[a, a]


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
def _predict_wrapped(X, Y, ids, n, wp, q, k, ridge, rcond, guard, buf, out) -> bool:
    """Algorithm 1 at one wrapped query; returns whether the guard moved the query."""
    kk_max = min(k, n)
    nb_idx = np.empty(kk_max, dtype=np.int64)
    nb_dist = np.empty(kk_max)
    kk = knn(X, ids, n, wp, q, kk_max, nb_idx, nb_dist, buf)
    return _fit_and_eval(X, Y, wp, q, nb_idx, kk, ridge, rcond, guard, out)


@njit(cache=True)
def _fit_and_eval(X, Y, wp, q, nb_idx, kk, ridge, rcond, guard, out) -> bool:
    """Local fit through the given neighbours, evaluated at q (clamped if ``guard``)."""
    d = X.shape[0]
    m = Y.shape[1]
    Zt = np.empty((d, kk))
    ybar = np.empty(m)
    zbar = np.empty(d)
    B = np.empty((d, m))
    local_fit(X, Y, wp, q, nb_idx, kk, ridge, rcond, Zt, ybar, zbar, B)
    zp = np.zeros(d)
    moved = False
    if guard:
        for j in range(d):
            lo = np.inf
            hi = -np.inf
            for i in range(kk):
                z = Zt[j, i] + zbar[j]
                lo = min(lo, z)
                hi = max(hi, z)
            if lo > 0.0:
                zp[j] = lo
                moved = True
            elif hi < 0.0:
                zp[j] = hi
                moved = True
    _eval_at(zp, zbar, ybar, B, out)
    return moved


@njit(cache=True)
def _all_finite(a) -> bool:
    for v in a.ravel():
        if not np.isfinite(v):
            return False
    return True


@njit(cache=True)
def predict_one(X, Y, ids, n, wp, hp, x, buf, out) -> int:
    """Algorithm 1 for one query ``x`` ``(d_in,)`` into ``out`` ``(d_out,)``.

    ``hp``: see :func:`pack_hyperparameters`. With the guard on, the local model is evaluated
    at the query clamped, per dimension, to the bounding
    box of its neighbours (query-centred coordinates). Returns ``NON_FINITE`` (-1) when x holds
    NaN or inf, else 1 when the guard moved the query and 0 when not.
    """
    if not _all_finite(x):
        return -NON_FINITE
    q = x.copy()
    wrap_inputs(q, wp[1])
    k, ridge, rcond, guard = int(hp[HP_K]), hp[HP_RIDGE], hp[HP_RCOND], hp[HP_GUARD] != 0.0
    return 1 if _predict_wrapped(X, Y, ids, n, wp, q, k, ridge, rcond, guard, buf, out) else 0


@njit(cache=True)
def predict_batch(X, Y, ids, n, wp, hp, Q, buf, out, guarded) -> int:
    """Algorithm 1 for each row of ``Q`` ``(n_q, d_in)``.

    Writes ``out`` ``(n_q, d_out)`` and ``guarded`` ``(n_q,)`` (see :func:`predict_one`).
    Returns ``OK``, or ``NON_FINITE`` when a query holds NaN or inf (nothing predicted).
    """
    if not _all_finite(Q):
        return NON_FINITE
    k, ridge, rcond, guard = int(hp[HP_K]), hp[HP_RIDGE], hp[HP_RCOND], hp[HP_GUARD] != 0.0
    q = np.empty(X.shape[0])
    for r in range(Q.shape[0]):
        q[:] = Q[r]
        wrap_inputs(q, wp[1])
        guarded[r] = _predict_wrapped(X, Y, ids, n, wp, q, k, ridge, rcond, guard, buf, out[r])
    return OK


@njit(cache=True)
def fit_update(X, Y, eps, wp, x, y, nb_idx, kk, gamma, adjust, ridge, rcond) -> float:
    """Steps 1, 2 and 4-7 of Algorithm 2 given the ``kk`` neighbours of the (wrapped) new
    input x: the local fit, the new sample's relevance (returned), and the neighbours'
    relevance update and adjustment (in ``eps`` and ``Y``). Shared by the scan and the index.
    """
    d = X.shape[0]
    m = Y.shape[1]
    eps_new = 0.0
    if kk > 0:
        Zt = np.empty((d, kk))
        ybar = np.empty(m)
        zbar = np.empty(d)
        B = np.empty((d, m))
        local_fit(X, Y, wp, x, nb_idx, kk, ridge, rcond, Zt, ybar, zbar, B)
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
                    f += Zt[j, i] * B[j, o]
                fi[o] = f
                r2 += (Y[s, o] - f) ** 2
            eps[s] = gamma * eps[s] + (1.0 - gamma) * r2
            if adjust:
                for o in range(m):
                    Y[s, o] = fi[o]
    return eps_new


@njit(cache=True)
def _learn_with(
    X, Y, eps, ids, n, n_max, wp, x, y, nb_idx, kk, gamma, adjust, ridge, rcond,
    evict_oldest, new_id, info,
):  # fmt: skip
    """Steps 1-8 of Algorithm 2 given the neighbours of the (wrapped) new input x."""
    d = X.shape[0]
    m = Y.shape[1]
    eps_new = fit_update(X, Y, eps, wp, x, y, nb_idx, kk, gamma, adjust, ridge, rcond)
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
            emin = _min_value(eps, n)
            jmin = -1
            for s in range(n):  # the least relevant; equal relevance: the oldest
                if eps[s] == emin and (jmin < 0 or ids[s] < ids[jmin]):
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


@njit(cache=True)
def learn_one(X, Y, eps, ids, n, wp, hp, x, y, new_id, info, buf):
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
    x : (d_in,) float64 (not modified), y : (d_out,) float64
    info : (4,) float64, out: [eps_new, evicted id (-1 if none), evicted slot, n neighbours]
    buf : (>= n,) float64, scratch

    Returns
    -------
    int
        The new number of samples in use, or -1 when x or y holds NaN or inf (memory unchanged).
    """
    if not (_all_finite(x) and _all_finite(y)):
        return -1
    k, gamma, adjust, ridge = int(hp[HP_K]), hp[HP_GAMMA], hp[HP_ADJUST] != 0.0, hp[HP_RIDGE]
    rcond = hp[HP_RCOND]
    evict_oldest, n_max = hp[HP_EVICT_OLDEST] != 0.0, int(hp[HP_NMAX])
    xw = x.copy()
    wrap_inputs(xw, wp[1])
    kk_max = min(k, n)
    nb_idx = np.empty(max(kk_max, 1), dtype=np.int64)
    nb_dist = np.empty(max(kk_max, 1))
    kk = knn(X, ids, n, wp, xw, kk_max, nb_idx, nb_dist, buf) if n > 0 else 0
    return _learn_with(
        X, Y, eps, ids, n, n_max, wp, xw, y, nb_idx, kk, gamma, adjust, ridge, rcond,
        evict_oldest, new_id, info,
    )  # fmt: skip


@njit(cache=True)
def query_and_learn(X, Y, eps, ids, n, wp, hp, q, x, y, new_id, info, buf2, out):
    """Predict at ``q`` then learn ``(x, y)``, with one pass over memory for both searches.

    Exactly :func:`predict_one` followed by :func:`learn_one` (the prediction sees the memory
    before the learning step changes it), as one control step of Algorithm 3 needs them.

    Parameters
    ----------
    q : (d_in,) query; x : (d_in,), y : (d_out,) the new sample
    info : (5,) out: as in :func:`learn_one`, plus ``info[4]`` = 1.0 when the guard moved q
    buf2 : (2, >= n) scratch
    out : (d_out,) out: the prediction at q

    Returns
    -------
    int
        The new number of samples in use, or -1 when q, x or y holds NaN or inf (nothing done).
    """
    if not (_all_finite(q) and _all_finite(x) and _all_finite(y)):
        return -1
    k, gamma, adjust, ridge = int(hp[HP_K]), hp[HP_GAMMA], hp[HP_ADJUST] != 0.0, hp[HP_RIDGE]
    rcond = hp[HP_RCOND]
    guard, evict_oldest, n_max = hp[HP_GUARD] != 0.0, hp[HP_EVICT_OLDEST] != 0.0, int(hp[HP_NMAX])
    qw = q.copy()
    wrap_inputs(qw, wp[1])
    xw = x.copy()
    wrap_inputs(xw, wp[1])
    kk_max = min(k, n)
    nb_idx = np.empty(kk_max, dtype=np.int64)
    nb_dist = np.empty(kk_max)
    distances2(X, n, wp, qw, xw, buf2[0], buf2[1])
    kk = select(buf2[0], ids, n, kk_max, nb_idx, nb_dist)
    moved = _fit_and_eval(X, Y, wp, qw, nb_idx, kk, ridge, rcond, guard, out)
    kk = select(buf2[1], ids, n, kk_max, nb_idx, nb_dist)
    n = _learn_with(
        X, Y, eps, ids, n, n_max, wp, xw, y, nb_idx, kk, gamma, adjust, ridge, rcond,
        evict_oldest, new_id, info,
    )  # fmt: skip
    info[4] = 1.0 if moved else 0.0
    return n


@njit(cache=True)
def _reference_desired(Xr, Yr, idsr, nr, wpr, hpr, bufr, s, ds_out) -> bool:
    """The reference model's state change at ``s`` into ``ds_out``; returns guard activity.

    With the guard on, besides the query clamp of :func:`predict_one`, the desired next
    state ``s + ds`` is kept inside the bounding box of the neighbours' demonstrated next
    states ``x_i + y_i`` (per dimension, wrapped for periodic ones): the reference never asks
    for a state beyond what the demonstrations reached from nearby, so the motion stays within
    their domain instead of drifting outward along extrapolated planes.
    """
    sw = s.copy()
    wrap_inputs(sw, wpr[1])
    kr = int(hpr[HP_K])
    kk_max = min(kr, nr)
    nb_idx = np.empty(kk_max, dtype=np.int64)
    nb_dist = np.empty(kk_max)
    kk = knn(Xr, idsr, nr, wpr, sw, kk_max, nb_idx, nb_dist, bufr)
    return reference_from_neighbours(Xr, Yr, wpr, hpr, sw, nb_idx, kk, ds_out)


@njit(cache=True)
def reference_from_neighbours(Xr, Yr, wpr, hpr, sw, nb_idx, kk, ds_out) -> bool:
    """:func:`_reference_desired` given the ``kk`` neighbours of the wrapped state ``sw``."""
    d = sw.shape[0]
    ridger, rcondr, guardr = hpr[HP_RIDGE], hpr[HP_RCOND], hpr[HP_GUARD] != 0
    moved = _fit_and_eval(Xr, Yr, wpr, sw, nb_idx, kk, ridger, rcondr, guardr, ds_out)
    if guardr:
        for j in range(d):
            lo = np.inf
            hi = -np.inf
            for i in range(kk):
                sn = nb_idx[i]
                rel = _wrap_value(Xr[j, sn] + Yr[sn, j] - sw[j], wpr[1, j])
                lo = min(lo, rel)
                hi = max(hi, rel)
            if ds_out[j] < lo:
                ds_out[j] = lo
                moved = True
            elif ds_out[j] > hi:
                ds_out[j] = hi
                moved = True
    return moved


@njit(cache=True)
def reference_desired(Xr, Yr, idsr, nr, wpr, hpr, bufr, s, ds_out, des_out) -> int:
    """The reference model's state change ``ds_out`` and desired next state ``des_out``
    (``wrap(s + ds)``) at ``s`` (see :func:`_reference_desired`); returns -1 for a
    non-finite ``s``, 1 when the guard was active, else 0."""
    if not _all_finite(s):
        return -1
    moved = _reference_desired(Xr, Yr, idsr, nr, wpr, hpr, bufr, s, ds_out)
    for j in range(s.shape[0]):
        des_out[j] = _wrap_value(s[j] + ds_out[j], wpr[1, j])
    return 1 if moved else 0


@njit(cache=True)
def control_step(
    Xr, Yr, idsr, nr, wpr, hpr, bufr, Xi, Yi, epsi, idsi, ni, wpi, hpi, buf2, s, prev_s,
    prev_u, learn, new_id, info, ds_out, des_out, u_out,
):  # fmt: skip
    """One control step's model work (Algorithm 3, steps 3, 5 and 8) in one call.

    ``ds_out = R(s)`` (the reference model's state change), ``des_out = wrap(s + ds)`` (the
    desired next state), then ``u_out = P^-1([s, ds])``,
    and, if ``learn``, the inverse model learns ``([prev_s, wrap(s - prev_s)], prev_u)`` —
    exactly :func:`predict_one` on the reference followed by :func:`query_and_learn` (or
    :func:`predict_one` when not learning) on the inverse model. The state change of periodic
    dimensions is wrapped with the inverse model's periods of its first ``d`` inputs.

    Returns the inverse model's new sample count, or -1 when an input holds NaN or inf.
    ``info`` (6,): as in :func:`query_and_learn`, plus ``info[5]`` = 1.0 when the reference
    model's guard was active (``info[4]``: the inverse model's).
    """
    d = s.shape[0]
    if not (_all_finite(s) and _all_finite(prev_s) and _all_finite(prev_u)):
        return -1
    g_ref = _reference_desired(Xr, Yr, idsr, nr, wpr, hpr, bufr, s, ds_out)
    info[5] = 1.0 if g_ref else 0.0
    di = Xi.shape[0]
    q = np.empty(di)
    x = np.empty(di)
    for j in range(d):
        p = wpi[1, j]
        q[j] = s[j]
        q[d + j] = ds_out[j]
        x[j] = prev_s[j]
        x[d + j] = _wrap_value(s[j] - prev_s[j], p)
        des_out[j] = _wrap_value(s[j] + ds_out[j], p)
    if learn:
        return query_and_learn(Xi, Yi, epsi, idsi, ni, wpi, hpi, q, x, prev_u, new_id, info,
                               buf2, u_out)  # fmt: skip
    st = predict_one(Xi, Yi, idsi, ni, wpi, hpi, q, buf2[0], u_out)
    info[4] = 1.0 if st == 1 else 0.0
    return ni
