"""The LLR kernels (Algorithms 1, 2 and a control step of 3) over a preallocated slot memory.

One set of kernels for every memory: where they need neighbours, or must tell the memory's
search that a sample came, went or moved, they call :mod:`mbi_cli.llr.search` with the
memory's *search state* ``S`` -- the scan's distance scratch or the exact index -- and numba
compiles each kernel once per kind of search it is called with. Both searches find the same
neighbours, so the results are the same bit for bit either way.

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
periodic dimensions, 0 for the others); see :mod:`mbi_cli.llr.metric`. All kernels are
compiled with ``cache=True`` so a second process starts warm.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mbi_cli.llr import search
from mbi_cli.llr.metric import wrap_inputs, wrap_value, wrapdiff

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
            z = wj * wrapdiff(X[j, nb_idx[i]], qj, pj)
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
def fit_update(X, Y, eps, wp, x, y, nb_idx, kk, gamma, adjust, ridge, rcond) -> float:
    """Steps 1, 2 and 4-7 of Algorithm 2 given the ``kk`` neighbours of the (wrapped) new
    input x: the local fit, the new sample's relevance (returned), and the neighbours'
    relevance update and adjustment (in ``eps`` and ``Y``), whichever search found them.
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
def _predict_wrapped(X, Y, ids, n, wp, hp, q, out, S) -> bool:
    """Algorithm 1 at one wrapped query; returns whether the guard moved the query."""
    kk_max = min(int(hp[HP_K]), n)
    nb_idx = np.empty(kk_max, dtype=np.int64)
    nb_dist = np.empty(kk_max)
    kk = search.find(S, X, ids, n, wp, q, kk_max, nb_dist, nb_idx)
    ridge, rcond, guard = hp[HP_RIDGE], hp[HP_RCOND], hp[HP_GUARD] != 0.0
    return _fit_and_eval(X, Y, wp, q, nb_idx, kk, ridge, rcond, guard, out)


@njit(cache=True)
def predict_one(X, Y, ids, n, wp, hp, x, out, S) -> int:
    """Algorithm 1 for one query ``x`` ``(d_in,)`` into ``out`` ``(d_out,)``.

    ``hp``: see :func:`pack_hyperparameters`; ``S``: the search state (module docstring).
    With the guard on, the local model is evaluated at the query clamped, per dimension, to
    the bounding box of its neighbours (query-centred coordinates). Returns ``-NON_FINITE``
    when x holds NaN or inf, else 1 when the guard moved the query and 0 when not.
    """
    if not _all_finite(x):
        return -NON_FINITE
    q = x.copy()
    wrap_inputs(q, wp[1])
    return 1 if _predict_wrapped(X, Y, ids, n, wp, hp, q, out, S) else 0


@njit(cache=True)
def predict_batch(X, Y, ids, n, wp, hp, Q, out, guarded, S) -> int:
    """Algorithm 1 for each row of ``Q`` ``(n_q, d_in)``.

    Writes ``out`` ``(n_q, d_out)`` and ``guarded`` ``(n_q,)`` (see :func:`predict_one`).
    Returns ``OK``, or ``NON_FINITE`` when a query holds NaN or inf (nothing predicted).
    """
    if not _all_finite(Q):
        return NON_FINITE
    d = X.shape[0]
    q = np.empty(d)
    for r in range(Q.shape[0]):
        for j in range(d):  # not q[:] = Q[r]: its shape check's message costs 3 s to compile
            q[j] = Q[r, j]
        wrap_inputs(q, wp[1])
        guarded[r] = _predict_wrapped(X, Y, ids, n, wp, hp, q, out[r], S)
    return OK


@njit(cache=True)
def neighbours(X, ids, n, wp, k, x, nbs, S) -> int:
    """Slots of the k nearest samples to ``x`` ``(d_in,)`` (not wrapped yet) into ``nbs``
    ``(>= k,)``, nearest first; returns their number, ``min(k, n)``."""
    q = x.copy()
    wrap_inputs(q, wp[1])
    kk_max = min(k, n)
    nbd = np.empty(kk_max)
    return search.find(S, X, ids, n, wp, q, kk_max, nbd, nbs)


@njit(cache=True)
def _learn_with(
    X, Y, eps, ids, n, n_max, wp, x, y, nb_idx, kk, gamma, adjust, ridge, rcond,
    evict_oldest, new_id, info, S,
):  # fmt: skip
    """Steps 1-8 of Algorithm 2 given the neighbours of the (wrapped) new input x."""
    d = X.shape[0]
    m = Y.shape[1]
    eps_new = fit_update(X, Y, eps, wp, x, y, nb_idx, kk, gamma, adjust, ridge, rcond)
    if not evict_oldest:  # oldest first: the relevances do not order the eviction
        search.relevance_changed(S, nb_idx, kk, eps)
    # insert
    for j in range(d):
        X[j, n] = x[j]
    for o in range(m):
        Y[n, o] = y[o]
    eps[n] = eps_new
    ids[n] = new_id
    n += 1
    search.inserted(S, X, eps, ids, n, n - 1, wp, evict_oldest)
    info[0] = eps_new
    info[1] = -1.0
    info[2] = -1.0
    info[3] = kk
    if n_max > 0 and n > n_max:
        jmin = search.least(S, eps, ids, n, evict_oldest)
        info[1] = ids[jmin]
        info[2] = jmin
        search.removed(S, jmin, ids[jmin])
        last = n - 1
        if jmin != last:
            for j in range(d):
                X[j, jmin] = X[j, last]
            for o in range(m):
                Y[jmin, o] = Y[last, o]
            eps[jmin] = eps[last]
            ids[jmin] = ids[last]
            search.moved(S, last, jmin, ids[jmin])
        n -= 1
    search.stepped(S, X, ids, n, new_id + 1, wp)
    return n


@njit(cache=True)
def learn_one(X, Y, eps, ids, n, wp, hp, x, y, new_id, info, S):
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
    S : the search state (module docstring)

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
    kk = search.find(S, X, ids, n, wp, xw, kk_max, nb_dist, nb_idx) if n > 0 else 0
    return _learn_with(
        X, Y, eps, ids, n, n_max, wp, xw, y, nb_idx, kk, gamma, adjust, ridge, rcond,
        evict_oldest, new_id, info, S,
    )  # fmt: skip


@njit(cache=True)
def query_and_learn(X, Y, eps, ids, n, wp, hp, q, x, y, new_id, info, out, S):
    """Predict at ``q`` then learn ``(x, y)``, both neighbour searches on the memory as it
    was (on a scan, one pass over memory for both).

    Exactly :func:`predict_one` followed by :func:`learn_one` (the prediction sees the memory
    before the learning step changes it), as one control step of Algorithm 3 needs them.

    Parameters
    ----------
    q : (d_in,) query; x : (d_in,), y : (d_out,) the new sample
    info : (5,) out: as in :func:`learn_one`, plus ``info[4]`` = 1.0 when the guard moved q
    out : (d_out,) out: the prediction at q
    S : the search state (module docstring)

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
    nb_idx = np.empty((2, kk_max), dtype=np.int64)
    nb_dist = np.empty((2, kk_max))
    kq, kx = search.find2(S, X, ids, n, wp, qw, xw, kk_max, nb_dist, nb_idx)
    moved = _fit_and_eval(X, Y, wp, qw, nb_idx[0], kq, ridge, rcond, guard, out)
    n = _learn_with(
        X, Y, eps, ids, n, n_max, wp, xw, y, nb_idx[1], kx, gamma, adjust, ridge, rcond,
        evict_oldest, new_id, info, S,
    )  # fmt: skip
    info[4] = 1.0 if moved else 0.0
    return n


@njit(cache=True)
def _reference_desired(Xr, Yr, idsr, nr, wpr, hpr, s, ds_out, Sr) -> bool:
    """The reference model's state change at ``s`` into ``ds_out``; returns guard activity.

    With the guard on, besides the query clamp of :func:`predict_one`, the desired next
    state ``s + ds`` is kept inside the bounding box of the neighbours' demonstrated next
    states ``x_i + y_i`` (per dimension, wrapped for periodic ones): the reference never asks
    for a state beyond what the demonstrations reached from nearby, so the motion stays within
    their domain instead of drifting outward along extrapolated planes.
    """
    sw = s.copy()
    wrap_inputs(sw, wpr[1])
    kk_max = min(int(hpr[HP_K]), nr)
    nb_idx = np.empty(kk_max, dtype=np.int64)
    nb_dist = np.empty(kk_max)
    kk = search.find(Sr, Xr, idsr, nr, wpr, sw, kk_max, nb_dist, nb_idx)
    d = sw.shape[0]
    ridger, rcondr, guardr = hpr[HP_RIDGE], hpr[HP_RCOND], hpr[HP_GUARD] != 0
    moved = _fit_and_eval(Xr, Yr, wpr, sw, nb_idx, kk, ridger, rcondr, guardr, ds_out)
    if guardr:
        for j in range(d):
            lo = np.inf
            hi = -np.inf
            for i in range(kk):
                sn = nb_idx[i]
                rel = wrap_value(Xr[j, sn] + Yr[sn, j] - sw[j], wpr[1, j])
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
def reference_desired(Xr, Yr, idsr, nr, wpr, hpr, s, ds_out, des_out, Sr) -> int:
    """The reference model's state change ``ds_out`` and desired next state ``des_out``
    (``wrap(s + ds)``) at ``s`` (see :func:`_reference_desired`); returns -1 for a
    non-finite ``s``, 1 when the guard was active, else 0."""
    if not _all_finite(s):
        return -1
    moved = _reference_desired(Xr, Yr, idsr, nr, wpr, hpr, s, ds_out, Sr)
    for j in range(s.shape[0]):
        des_out[j] = wrap_value(s[j] + ds_out[j], wpr[1, j])
    return 1 if moved else 0


@njit(cache=True)
def control_step(
    Xr, Yr, idsr, nr, wpr, hpr, Sr, Xi, Yi, epsi, idsi, ni, wpi, hpi, Si, s, prev_s,
    prev_u, learn, new_id, info, ds_out, des_out, u_out,
):  # fmt: skip
    """One control step's model work (Algorithm 3, steps 3, 5 and 8) in one call.

    ``ds_out = R(s)`` (the reference model's state change), ``des_out = wrap(s + ds)`` (the
    desired next state), then ``u_out = P^-1([s, ds])``,
    and, if ``learn``, the inverse model learns ``([prev_s, wrap(s - prev_s)], prev_u)`` —
    exactly :func:`reference_desired` on the reference followed by :func:`query_and_learn`
    (or :func:`predict_one` when not learning) on the inverse model. ``Sr``, ``Si``: the two
    models' search states. The state change of periodic dimensions is wrapped with the
    inverse model's periods of its first ``d`` inputs.

    Returns the inverse model's new sample count, or -1 when an input holds NaN or inf.
    ``info`` (6,): as in :func:`query_and_learn`, plus ``info[5]`` = 1.0 when the reference
    model's guard was active (``info[4]``: the inverse model's).
    """
    d = s.shape[0]
    if not (_all_finite(s) and _all_finite(prev_s) and _all_finite(prev_u)):
        return -1
    g_ref = _reference_desired(Xr, Yr, idsr, nr, wpr, hpr, s, ds_out, Sr)
    info[5] = 1.0 if g_ref else 0.0
    di = Xi.shape[0]
    q = np.empty(di)
    x = np.empty(di)
    for j in range(d):
        p = wpi[1, j]
        q[j] = s[j]
        q[d + j] = ds_out[j]
        x[j] = prev_s[j]
        x[d + j] = wrap_value(s[j] - prev_s[j], p)
        des_out[j] = wrap_value(s[j] + ds_out[j], p)
    if learn:
        return query_and_learn(Xi, Yi, epsi, idsi, ni, wpi, hpi, q, x, prev_u, new_id, info,
                               u_out, Si)  # fmt: skip
    st = predict_one(Xi, Yi, idsi, ni, wpi, hpi, q, u_out, Si)
    info[4] = 1.0 if st == 1 else 0.0
    return ni
