"""Exact nearest-neighbour index for large LLR memories: one of the searches of
:mod:`mbi_cli.llr.search`, used by the one kernel set of :mod:`mbi_cli.llr.kernels`.

The scan of :mod:`mbi_cli.llr.scan` reads every stored sample twice per control step;
past a few ten thousand samples that is the whole cost of the step. This index finds exactly
the neighbours the scan finds -- the same samples in the same order, ties included -- in time
that grows slowly with the memory, and it follows Algorithm 2's stream of one insertion and
one eviction per step without ever rebuilding in one go.

Structure
---------
* **A static k-d tree** over most samples (a *generation*): exact-median splits on the axis
  of largest weighted spread, leaves of ``leaf`` samples, tight bounding boxes. The tree keeps
  its own copy of its points, each leaf one contiguous block transposed inside, so that a
  leaf's distances are one vectorised pass per axis over memory that is close together. A
  sample evicted from the tree becomes a tombstone (its entry's id is set to -1).
* **A buffer** of the samples inserted since the tree was built, searched brute force (the
  scan's own distance kernel over a small transposed block).
* **Incremental rebuilds.** When the buffer reaches ``btrig`` samples (about ``10 sqrt(T)``),
  a new generation is built over every live sample, a bounded amount of work per learning step
  (node by node, so that it finishes within ``btrig / 2`` steps), while queries keep using the
  current generation and the buffer. Samples evicted meanwhile are logged and become
  tombstones of the new generation when it replaces the old one.
* **Eviction by a heap.** The least relevant sample (equal relevance: the oldest) is the top
  of a binary min-heap keyed by ``(relevance, id)``; the k neighbours' relevance changes of a
  learning step are O(log n) key updates, the insertion a push, the eviction a pop.

Exactness
---------
The metric is the scan's weighted L1 with wrapped differences on periodic axes. A point's
distance is summed over the axes in the same order with the same floating-point operations as
the scan, so it is bit for bit the scan's value. A box's lower bound is the same sum over the
per-axis gaps (on a periodic axis, the smaller of the direct and the wrapped gap); rounding is
monotone, so the bound never exceeds the computed distance of any point in the box, and a box
is skipped only when its bound is *strictly* greater than the current k-th distance (a point
at an equal distance may still win its tie). Candidates are kept sorted by ``(distance, id)``
as in :func:`mbi_cli.llr.scan.select`: a total order, so the result does not depend on the
order in which the tree and the buffer are visited.

Samples never move between slots except the one just inserted (when the memory is full, it
takes the evicted sample's slot), so the slot layout -- and thereby every stored array -- is
identical to the scan's after any sequence of learning steps.

The index is derived state: :class:`mbi_cli.llr.LLR` builds it from the memory when it is
first needed (and again after loading or adopting a memory) and never stores it in files.

Layout of the index tuple ``ix`` (all preallocated; ``cap`` = memory capacity, ``nn`` = node
capacity ``4 cap / leaf + 3``, ``bcap`` = buffer capacity; ``[g]`` = generation 0 or 1)::

    0 st    (ST_LEN,) int64     scalar state (ST_* below)
    1 tp    (2, d * cap) f8     tree points of each generation, leaf by leaf: the leaf of
                                entries [s, e) is the block [d s, d e), transposed (d, e - s)
    2 ti    (2, 3, cap) int64   [g][TSLOT] slot, [g][TID] id (-1: evicted), [g][TPOS] slot -> entry
    3 nodes (2, 3, nn) int64    [g][NLEFT] first child (-1: leaf), [g][NSTART], [g][NEND] entries
    4 box   (2, 2, nn, d) f8    [g][0] lower and [g][1] upper corner of each node's box
    5 bx    (d, bcap) f8        buffer points, transposed like the memory
    6 bi    (3, bcap) int64     [BSLOT] slot, [BID] id of each buffer entry; [BLOG] eviction log
    7 si    (4, cap) int64      [BPOS] slot -> buffer entry; heap: [HID] id, [HSLOT] slot, [HPOS]
    8 sf    (2, cap) f8         [HKEY] heap keys; [KEY] split keys of the build
    9 stk   (256,) int64        search stack (nodes)
    10 sfs  (256 + max(bcap, leaf),) f8  search stack (bounds), then buffer or leaf distances
    11 sfl  (2,) f8             the pivot of a split in progress
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from mbi_cli.llr import scan
from mbi_cli.llr.metric import accumulate

# scalar state
(
    ST_G, ST_T, ST_NN, ST_NB, ST_DEAD, ST_ASNAP, ST_PHASE, ST_BT, ST_BNN, ST_BCUR, ST_SNAP,
    ST_LOG, ST_BTRIG, ST_QUOTA, ST_LEAF, ST_BCAP, ST_HN, ST_BUILDS, ST_BTC, ST_BTMIN,
    ST_BTMAX, ST_QMIN, ST_FORCED, ST_CHUNK, ST_SUB, ST_AXIS, ST_PI, ST_PJ, ST_HS,
) = range(29)  # fmt: skip
ST_LEN = 32
TSLOT, TID, TPOS = 0, 1, 2
NLEFT, NSTART, NEND = 0, 1, 2
BSLOT, BID, BLOG = 0, 1, 2
BPOS, HID, HSLOT, HPOS = 0, 1, 2, 3
HKEY, KEY = 0, 1
STACK = 256  # search stack depth; a balanced tree over 1e7 samples is ~20 levels deep
PHASE_IDLE, PHASE_NODES, PHASE_BOXES = 0, 1, 2


@dataclass(frozen=True)
class IndexParams:
    """Tuning of the index (the defaults were chosen by ``benchmarks/llr_scale.py``).

    Attributes
    ----------
    leaf : int
        Most samples in a leaf.
    btrig_c, btrig_min, btrig_max : int
        A rebuild starts when the buffer holds ``clip(btrig_c * sqrt(T), btrig_min,
        btrig_max)`` samples (T: samples in the tree): the balance between scanning the
        buffer at every query and rebuilding.
    bcap : int or None
        Buffer capacity (default ``4 btrig_max``); when full, the tree is rebuilt at once.
    quota_min : int
        Least build work (samples handled) per learning step while a rebuild runs.
    chunk : int
        Nodes larger than this are split across steps (a sampled median, one partition pass
        that pauses when the step's quota is used up); smaller ones by an exact median at once.
    """

    leaf: int = 64
    btrig_c: int = 10
    btrig_min: int = 256
    btrig_max: int = 16384
    bcap: int | None = None
    quota_min: int = 4096
    chunk: int = 32768


def allocate(d: int, cap: int, params: IndexParams) -> tuple:
    """An empty index tuple for a memory of ``cap`` slots of ``d`` inputs (layout above)."""
    leaf = max(2, int(params.leaf))
    nn = 4 * cap // leaf + 3
    bcap = int(params.bcap) if params.bcap is not None else 4 * int(params.btrig_max)
    bcap = max(1, min(bcap, cap))
    st = np.zeros(ST_LEN, dtype=np.int64)
    st[ST_LEAF] = leaf
    st[ST_BCAP] = bcap
    st[ST_BTC] = params.btrig_c
    st[ST_BTMIN] = params.btrig_min
    st[ST_BTMAX] = params.btrig_max
    st[ST_BTRIG] = params.btrig_min
    st[ST_QMIN] = params.quota_min
    st[ST_CHUNK] = max(4 * leaf, int(params.chunk))
    st[ST_G] = 0
    # np.full writes every page now: a later build's first touch of the other generation
    # would otherwise pay the page faults inside control steps
    return (
        st,
        np.full((2, d * cap), 0.0),
        np.full((2, 3, cap), -1, dtype=np.int64),
        np.full((2, 3, nn), 0, dtype=np.int64),
        np.full((2, 2, nn, d), 0.0),
        np.full((d, bcap), 0.0),
        np.full((3, bcap), 0, dtype=np.int64),
        np.full((4, cap), 0, dtype=np.int64),
        np.full((2, cap), 0.0),
        np.zeros(STACK, dtype=np.int64),
        np.zeros(STACK + max(bcap, leaf)),
        np.zeros(2),
    )


def nbytes(ix: tuple) -> int:
    """Bytes held by the index arrays."""
    return int(sum(a.nbytes for a in ix))


# ---------------------------------------------------------------------------- heap
@njit(cache=True)
def _hless(hkey, hid, a, b) -> bool:
    return hkey[a] < hkey[b] or (hkey[a] == hkey[b] and hid[a] < hid[b])


@njit(cache=True)
def _hswap(hkey, hid, hslot, hpos, a, b) -> None:
    hkey[a], hkey[b] = hkey[b], hkey[a]
    hid[a], hid[b] = hid[b], hid[a]
    hslot[a], hslot[b] = hslot[b], hslot[a]
    hpos[hslot[a]] = a
    hpos[hslot[b]] = b


@njit(cache=True)
def _sift_up(hkey, hid, hslot, hpos, i) -> None:
    while i > 0:
        p = (i - 1) >> 1
        if not _hless(hkey, hid, i, p):
            break
        _hswap(hkey, hid, hslot, hpos, i, p)
        i = p


@njit(cache=True)
def _sift_down(hkey, hid, hslot, hpos, i, hn) -> None:
    while True:
        c = 2 * i + 1
        if c >= hn:
            break
        if c + 1 < hn and _hless(hkey, hid, c + 1, c):
            c += 1
        if not _hless(hkey, hid, c, i):
            break
        _hswap(hkey, hid, hslot, hpos, i, c)
        i = c


@njit(cache=True)
def _heap_push(ix, slot, key, sid) -> None:
    st, si, sf = ix[0], ix[7], ix[8]
    i = st[ST_HN]
    st[ST_HN] = i + 1
    sf[HKEY, i] = key
    si[HID, i] = sid
    si[HSLOT, i] = slot
    si[HPOS, slot] = i
    _sift_up(sf[HKEY], si[HID], si[HSLOT], si[HPOS], i)


@njit(cache=True)
def heap_pop(ix) -> int:
    """Remove the top (least key, then least id) and return its slot."""
    st, si, sf = ix[0], ix[7], ix[8]
    hkey, hid, hslot, hpos = sf[HKEY], si[HID], si[HSLOT], si[HPOS]
    top = hslot[0]
    hn = st[ST_HN] - 1
    st[ST_HN] = hn
    if hn > 0:
        hkey[0] = hkey[hn]
        hid[0] = hid[hn]
        hslot[0] = hslot[hn]
        hpos[hslot[0]] = 0
        _sift_down(hkey, hid, hslot, hpos, 0, hn)
    return top


@njit(cache=True)
def heap_update(ix, slot, key) -> None:
    st, si, sf = ix[0], ix[7], ix[8]
    hkey, hid, hslot, hpos = sf[HKEY], si[HID], si[HSLOT], si[HPOS]
    i = hpos[slot]
    old = hkey[i]
    hkey[i] = key
    if key < old:
        _sift_up(hkey, hid, hslot, hpos, i)
    elif key > old:
        _sift_down(hkey, hid, hslot, hpos, i, st[ST_HN])


@njit(cache=True)
def _heap_build(ix, eps, ids, n, evict_oldest) -> None:
    st, si, sf = ix[0], ix[7], ix[8]
    hkey, hid, hslot, hpos = sf[HKEY], si[HID], si[HSLOT], si[HPOS]
    for i in range(n):
        hkey[i] = 0.0 if evict_oldest else eps[i]  # oldest first: the id decides alone
        hid[i] = ids[i]
        hslot[i] = i
        hpos[i] = i
    st[ST_HN] = n
    for i in range(n // 2 - 1, -1, -1):
        _sift_down(hkey, hid, hslot, hpos, i, n)


# ---------------------------------------------------------------------------- build
@njit(cache=True)
def _select(key, perm, lo, hi, m) -> None:
    """Reorder ``key[lo:hi+1]`` (and ``perm`` with it) so that ``key[m]`` has rank m, with
    no greater key before and no smaller one after it (Hoare's FIND; equal keys stop both
    pointers, so many duplicates still split evenly)."""
    while lo < hi:
        a, b, c = key[lo], key[m], key[hi]  # median of three as the pivot
        x = max(min(a, b), min(max(a, b), c))
        i = lo
        j = hi
        while i <= j:
            while key[i] < x:
                i += 1
            while x < key[j]:
                j -= 1
            if i <= j:
                key[i], key[j] = key[j], key[i]
                perm[i], perm[j] = perm[j], perm[i]
                i += 1
                j -= 1
        if j < m:
            lo = i
        if m < i:
            hi = j


@njit(cache=True)
def _split_axis(X, perm, s, e, wp) -> int:
    """The axis of largest weighted spread among (up to) 64 evenly spaced samples of a node."""
    d = X.shape[0]
    step = max(1, (e - s) // 64)
    best = 0
    best_w = -1.0
    for j in range(d):
        lo = np.inf
        hi = -np.inf
        for i in range(s, e, step):
            v = X[j, perm[i]]
            lo = min(lo, v)
            hi = max(hi, v)
        w = wp[0, j] * (hi - lo)
        if w > best_w:
            best_w = w
            best = j
    return best


@njit(cache=True)
def _dims(ix) -> int:
    return ix[5].shape[0]  # the buffer holds points like the memory: (d, bcap)


@njit(cache=True)
def _start_build(ix, n, snap_id) -> None:
    """Begin a new generation over the samples in slots [0, n); ids >= snap_id are newer."""
    st, ti, nodes = ix[0], ix[2], ix[3]
    h = 1 - st[ST_G]
    perm = ti[h, TSLOT]
    for i in range(n):
        perm[i] = i
    st[ST_BT] = n
    st[ST_BNN] = 0
    if n > 0:
        nodes[h, NLEFT, 0] = -1
        nodes[h, NSTART, 0] = 0
        nodes[h, NEND, 0] = n
        st[ST_BNN] = 1
    st[ST_BCUR] = 0
    st[ST_SNAP] = snap_id
    st[ST_LOG] = 0
    st[ST_SUB] = 0
    st[ST_PHASE] = PHASE_NODES
    # spread the work so that the build ends within btrig / 2 steps
    leaf = st[ST_LEAF]
    levels = 1
    size = n
    while size > leaf:
        size = (size + 1) // 2
        levels += 1
    work = n * (2 * levels + 2 * _dims(ix)) + 4 * (4 * n // leaf + 3)
    steps = max(1, st[ST_BTRIG] // 2)
    st[ST_QUOTA] = max(st[ST_QMIN], work // steps + 1)


@njit(cache=True)
def _children(ix, h, v, m) -> None:
    """Node v of generation h splits at entry m into two new nodes."""
    st, nodes = ix[0], ix[3]
    c = st[ST_BNN]
    st[ST_BNN] = c + 2
    nodes[h, NLEFT, v] = c
    nodes[h, NLEFT, c] = -1
    nodes[h, NSTART, c] = nodes[h, NSTART, v]
    nodes[h, NEND, c] = m
    nodes[h, NLEFT, c + 1] = -1
    nodes[h, NSTART, c + 1] = m
    nodes[h, NEND, c + 1] = nodes[h, NEND, v]


@njit(cache=True)
def _split_exact(X, wp, ix, h, v) -> int:
    """Split node v at its exact median (at once); returns the work done."""
    ti, nodes, sf = ix[2], ix[3], ix[8]
    perm = ti[h, TSLOT]
    s = nodes[h, NSTART, v]
    e = nodes[h, NEND, v]
    axis = _split_axis(X, perm, s, e, wp)
    key = sf[KEY]
    row = X[axis]
    for i in range(s, e):
        key[i] = row[perm[i]]
    m = (s + e) // 2
    _select(key, perm, s, e - 1, m)
    _children(ix, h, v, m)
    return 2 * (e - s)


@njit(cache=True)
def _split_resumable(X, wp, ix, h, v, budget) -> int:
    """Advance the split of a big node v by about ``budget`` samples of work: gather the
    keys, then one Hoare partition pass around the median of 255 sampled keys. Returns the
    work done; the node is finished when ``st[ST_SUB]`` is back to 0."""
    st, ti, nodes, sf, sfl = ix[0], ix[2], ix[3], ix[8], ix[11]
    perm = ti[h, TSLOT]
    key = sf[KEY]
    s = nodes[h, NSTART, v]
    e = nodes[h, NEND, v]
    done = 0
    if st[ST_SUB] == 0:
        st[ST_AXIS] = _split_axis(X, perm, s, e, wp)
        st[ST_PI] = s
        st[ST_SUB] = 1
    if st[ST_SUB] == 1:  # gather the split axis' keys
        row = X[st[ST_AXIS]]
        i = st[ST_PI]
        stop = min(e, i + max(1, budget))
        for r in range(i, stop):
            key[r] = row[perm[r]]
        done += stop - i
        st[ST_PI] = stop
        if stop < e:
            return done
        smp = np.empty(255)
        for r in range(255):
            smp[r] = key[s + (r * (e - s - 1)) // 254]
        smp.sort()
        sfl[0] = smp[127]
        st[ST_PI] = s
        st[ST_PJ] = e - 1
        st[ST_HS] = 0
        st[ST_SUB] = 2
        budget -= done
    # Hoare's partition pass, resumable at each pointer step (x is one of the keys, so
    # both pointers stop inside the range)
    x = sfl[0]
    i = st[ST_PI]
    j = st[ST_PJ]
    hs = st[ST_HS]
    budget = max(1, budget)
    finished = False
    while budget > 0:
        if hs == 0:
            while i < e and key[i] < x and budget > 0:
                i += 1
                budget -= 1
            if i < e and key[i] < x:
                break
            hs = 1
        while j >= s and x < key[j] and budget > 0:
            j -= 1
            budget -= 1
        if j >= s and x < key[j]:
            break
        hs = 0
        budget -= 1
        if i <= j:
            key[i], key[j] = key[j], key[i]
            perm[i], perm[j] = perm[j], perm[i]
            i += 1
            j -= 1
        if i > j:
            finished = True
            break
    done += (i - st[ST_PI]) + (st[ST_PJ] - j) + 1
    st[ST_PI] = i
    st[ST_PJ] = j
    st[ST_HS] = hs
    if not finished:
        return done
    st[ST_SUB] = 0
    m = i  # keys[s:m] <= x <= keys[m:e]
    if 4 * min(m - s, e - m) < e - s:  # lopsided (many equal keys): the exact median
        return done + _split_exact(X, wp, ix, h, v)
    _children(ix, h, v, m)
    return done


@njit(cache=True)
def _build_node(X, ids, wp, ix, h, v, budget) -> int:
    """Advance node v of generation h: split it (a big one by a step's ``budget`` of work,
    see ``st[ST_SUB]``), or fill it as a leaf. Returns the work done."""
    st, tp, ti, nodes, box = ix[0], ix[1], ix[2], ix[3], ix[4]
    perm = ti[h, TSLOT]
    s = nodes[h, NSTART, v]
    e = nodes[h, NEND, v]
    d = X.shape[0]
    if e - s > st[ST_CHUNK]:
        return _split_resumable(X, wp, ix, h, v, budget)
    if e - s > st[ST_LEAF]:
        return _split_exact(X, wp, ix, h, v)
    # a leaf: copy its points (a slot evicted since the build began holds another sample
    # now; its entry is a tombstone at the swap, and a box that covers it is still valid)
    P = tp[h]
    tid = ti[h, TID]
    tpos = ti[h, TPOS]
    lo = box[h, 0, v]
    hi = box[h, 1, v]
    for j in range(d):
        lo[j] = np.inf
        hi[j] = -np.inf
    m = e - s
    for i in range(s, e):
        sl = perm[i]
        for j in range(d):
            val = X[j, sl]
            P[s * d + j * m + (i - s)] = val
            lo[j] = min(lo[j], val)
            hi[j] = max(hi[j], val)
        tid[i] = ids[sl]
        tpos[sl] = i
    return 2 * d * (e - s)  # d scattered reads per sample: about d times a split's work


@njit(cache=True)
def _swap(ix) -> None:
    """Make the finished generation the current one: tombstones for the samples evicted
    since it began, and the buffer keeps only the samples inserted since then."""
    st, ti, bx, bi, si = ix[0], ix[2], ix[5], ix[6], ix[7]
    h = 1 - st[ST_G]
    tid = ti[h, TID]
    tpos = ti[h, TPOS]
    nlog = st[ST_LOG]
    for r in range(nlog):
        tid[tpos[bi[BLOG, r]]] = -1
    snap = st[ST_SNAP]
    nb = st[ST_NB]
    w = 0
    d = bx.shape[0]
    for r in range(nb):
        if bi[BID, r] >= snap:
            if w != r:
                for j in range(d):
                    bx[j, w] = bx[j, r]
                bi[BSLOT, w] = bi[BSLOT, r]
                bi[BID, w] = bi[BID, r]
            si[BPOS, bi[BSLOT, w]] = w
            w += 1
    st[ST_NB] = w
    st[ST_G] = h
    st[ST_T] = st[ST_BT]
    st[ST_NN] = st[ST_BNN]
    st[ST_ASNAP] = snap
    st[ST_DEAD] = nlog
    st[ST_PHASE] = PHASE_IDLE
    st[ST_BUILDS] += 1
    bt = st[ST_BTC] * int(math.sqrt(st[ST_T]))
    st[ST_BTRIG] = max(st[ST_BTMIN], min(st[ST_BTMAX], bt))


@njit(cache=True)
def _build_work(X, ids, wp, ix, force) -> None:
    """Advance the build by one step's quota of work (all of it when ``force``)."""
    st, nodes, box = ix[0], ix[3], ix[4]
    h = 1 - st[ST_G]
    quota = st[ST_QUOTA]
    done = 0
    d = X.shape[0]
    while force or done < quota:
        if st[ST_PHASE] == PHASE_NODES:
            v = st[ST_BCUR]
            if v == st[ST_BNN]:  # every node split or filled: boxes bottom up
                st[ST_PHASE] = PHASE_BOXES
                st[ST_BCUR] = v - 1
                continue
            done += _build_node(X, ids, wp, ix, h, v, quota - done if not force else 1 << 62)
            if st[ST_SUB] == 0:
                st[ST_BCUR] = v + 1
        elif st[ST_PHASE] == PHASE_BOXES:
            v = st[ST_BCUR]
            if v < 0:
                _swap(ix)
                return
            c = nodes[h, NLEFT, v]
            if c >= 0:  # children come after their parent: they are done
                for j in range(d):
                    box[h, 0, v, j] = min(box[h, 0, c, j], box[h, 0, c + 1, j])
                    box[h, 1, v, j] = max(box[h, 1, c, j], box[h, 1, c + 1, j])
            st[ST_BCUR] = v - 1
            done += 4
        else:
            return


@njit(cache=True)
def maintain(X, ids, n, next_id, wp, ix) -> None:
    """Once per learning step: start a rebuild when the buffer or the tombstones have grown,
    and advance a running one."""
    st = ix[0]
    if st[ST_PHASE] == PHASE_IDLE:
        if st[ST_NB] < st[ST_BTRIG] and 4 * st[ST_DEAD] <= st[ST_T] + 4 * st[ST_BTRIG]:
            return
        _start_build(ix, n, next_id)
    _build_work(X, ids, wp, ix, False)


@njit(cache=True)
def build(X, eps, ids, n, next_id, wp, evict_oldest, ix) -> None:
    """Build the whole index over the memory's first ``n`` slots at once (heap included)."""
    st = ix[0]
    st[ST_T] = 0
    st[ST_NN] = 0
    st[ST_NB] = 0
    st[ST_DEAD] = 0
    st[ST_ASNAP] = 0
    st[ST_PHASE] = PHASE_IDLE
    _heap_build(ix, eps, ids, n, evict_oldest)
    _start_build(ix, n, next_id)
    _build_work(X, ids, wp, ix, True)


# ---------------------------------------------------------------------------- updates
@njit(cache=True)
def insert(X, eps, ids, n, slot, wp, evict_oldest, ix) -> None:
    """Index the sample just written to ``slot`` (the memory now holds ``n`` samples)."""
    st, bx, bi, si = ix[0], ix[5], ix[6], ix[7]
    sid = ids[slot]
    _heap_push(ix, slot, 0.0 if evict_oldest else eps[slot], sid)
    nb = st[ST_NB]
    if nb == st[ST_BCAP]:  # builds fell behind (or a tiny buffer): rebuild now, all of it
        st[ST_FORCED] += 1
        _start_build(ix, n, sid + 1)
        _build_work(X, ids, wp, ix, True)
        return
    for j in range(X.shape[0]):
        bx[j, nb] = X[j, slot]
    bi[BSLOT, nb] = slot
    bi[BID, nb] = sid
    si[BPOS, slot] = nb
    st[ST_NB] = nb + 1


@njit(cache=True)
def remove(ix, slot, sid) -> None:
    """Drop the sample in ``slot`` (id ``sid``) from the tree or the buffer (not the heap)."""
    st, ti, bx, bi, si = ix[0], ix[2], ix[5], ix[6], ix[7]
    if sid >= st[ST_ASNAP]:  # in the buffer: the last entry takes its place
        p = si[BPOS, slot]
        last = st[ST_NB] - 1
        if p != last:
            for j in range(bx.shape[0]):
                bx[j, p] = bx[j, last]
            bi[BSLOT, p] = bi[BSLOT, last]
            bi[BID, p] = bi[BID, last]
            si[BPOS, bi[BSLOT, p]] = p
        st[ST_NB] = last
    else:
        g = st[ST_G]
        ti[g, TID, ti[g, TPOS, slot]] = -1
        st[ST_DEAD] += 1
    if st[ST_PHASE] != PHASE_IDLE and sid < st[ST_SNAP]:  # in the generation being built
        bi[BLOG, st[ST_LOG]] = slot
        st[ST_LOG] += 1


@njit(cache=True)
def move(ix, src, dst, sid) -> None:
    """The sample ``sid`` moved from slot ``src`` to slot ``dst``.

    Only a sample inserted in the same step moves, and a build always starts after the step
    that moved it, so the generation being built never holds ``src``."""
    st, ti, bi, si = ix[0], ix[2], ix[6], ix[7]
    if sid >= st[ST_ASNAP]:
        p = si[BPOS, src]
        bi[BSLOT, p] = dst
        si[BPOS, dst] = p
    else:
        g = st[ST_G]
        p = ti[g, TPOS, src]
        ti[g, TSLOT, p] = dst
        ti[g, TPOS, dst] = p
    hp_ = si[HPOS, src]
    si[HSLOT, hp_] = dst
    si[HPOS, dst] = hp_


@njit(cache=True)
def add_samples(X, eps, ids, n0, n1, wp, evict_oldest, ix) -> None:
    """Index the samples written to slots [n0, n1) (``LLR.add``)."""
    for s in range(n0, n1):
        insert(X, eps, ids, s + 1, s, wp, evict_oldest, ix)


# ---------------------------------------------------------------------------- search
@njit(cache=True)
def _offer(di, sid, slot, k, cnt, nbd, nbi, nbs) -> int:
    """Insert a candidate that beats the current k-th into the list sorted by (dist, id)."""
    if cnt < k:
        pos = cnt
        cnt += 1
    else:
        pos = k - 1
    while pos > 0 and (nbd[pos - 1] > di or (nbd[pos - 1] == di and nbi[pos - 1] > sid)):
        nbd[pos] = nbd[pos - 1]
        nbi[pos] = nbi[pos - 1]
        nbs[pos] = nbs[pos - 1]
        pos -= 1
    nbd[pos] = di
    nbi[pos] = sid
    nbs[pos] = slot
    return cnt


@njit(cache=True)
def _box_bound(lo, hi, w, per, q, thr) -> float:
    """Lower bound of the distance from q to any point of the box [lo, hi] (partial sums
    only grow, so the sum stops as soon as it exceeds ``thr``)."""
    s = 0.0
    for j in range(q.shape[0]):
        qj = q[j]
        if qj < lo[j]:
            g = lo[j] - qj
            if per[j] > 0.0:  # around the other way: to the far side, wrapped
                g = min(g, per[j] - (hi[j] - qj))
        elif qj > hi[j]:
            g = qj - hi[j]
            if per[j] > 0.0:
                g = min(g, per[j] - (qj - lo[j]))
        else:
            continue
        s += w[j] * g
        if s > thr:
            return s
    return s


@njit(cache=True)
def _leaf_distances(P, s, e, w, per, q, out) -> None:
    # as scan.distances on the leaf's block: the same sums in the same order
    m = e - s
    o = out[:m]
    o[:] = 0.0
    b = s * q.shape[0]
    for j in range(q.shape[0]):
        accumulate(P[b + j * m : b + (j + 1) * m], q[j], w[j], per[j], o)


@njit(cache=True)
def knn(ix, wp, q, k, nbd, nbi, nbs) -> int:
    """The k nearest samples to the wrapped query ``q`` ``(d,)``, exactly as the scan finds
    them: ``nbs`` (>= k,) their slots, ``nbi`` their ids, ``nbd`` their distances, sorted by
    (distance, id). Returns their number, ``min(k, n)``."""
    st, tp, ti, nodes, box, bx, bi = ix[0], ix[1], ix[2], ix[3], ix[4], ix[5], ix[6]
    stk, sfs = ix[9], ix[10]
    cnt = 0
    if k <= 0:  # (callers never ask for none; the list below would be indexed at -1)
        return 0
    nb = st[ST_NB]
    # the buffer first: recent samples lie near the current motion, so they make the
    # threshold tight before the tree is entered
    if nb > 0:
        dist = sfs[STACK:]
        scan.distances(bx, nb, wp, q, dist)
        bslot, bid = bi[BSLOT], bi[BID]
        for r in range(nb):
            di = dist[r]
            if cnt < k or di < nbd[k - 1] or (di == nbd[k - 1] and bid[r] < nbi[k - 1]):
                cnt = _offer(di, bid[r], bslot[r], k, cnt, nbd, nbi, nbs)
    if st[ST_T] == 0:
        return cnt
    g = st[ST_G]
    P = tp[g]
    tid = ti[g, TID]
    tslot = ti[g, TSLOT]
    left = nodes[g, NLEFT]
    start = nodes[g, NSTART]
    end = nodes[g, NEND]
    blo = box[g, 0]
    bhi = box[g, 1]
    w = wp[0]
    per = wp[1]
    thr = nbd[k - 1] if cnt == k else np.inf
    ld = sfs[STACK:]
    stk[0] = 0
    sfs[0] = _box_bound(blo[0], bhi[0], w, per, q, thr)
    sp = 1
    while sp > 0:
        sp -= 1
        v = stk[sp]
        if sfs[sp] > thr:
            continue
        c = left[v]
        if c < 0:
            s = start[v]
            e = end[v]
            _leaf_distances(P, s, e, w, per, q, ld)  # the scan's operations, bit for bit
            for i in range(s, e):
                di = ld[i - s]
                if di > thr:
                    continue
                sid = tid[i]
                if sid < 0:  # tombstone
                    continue
                if di < thr or sid < nbi[k - 1]:
                    cnt = _offer(di, sid, tslot[i], k, cnt, nbd, nbi, nbs)
                    if cnt == k:
                        thr = nbd[k - 1]
        else:
            b0 = _box_bound(blo[c], bhi[c], w, per, q, thr)
            b1 = _box_bound(blo[c + 1], bhi[c + 1], w, per, q, thr)
            near, far, bn, bf = c, c + 1, b0, b1
            if b1 < b0:
                near, far, bn, bf = c + 1, c, b1, b0
            if bf <= thr:
                stk[sp] = far
                sfs[sp] = bf
                sp += 1
            if bn <= thr:
                stk[sp] = near
                sfs[sp] = bn
                sp += 1
    return cnt


def auto_threshold(d: int) -> int:
    """Memory size from which ``LLR(index="auto")`` uses the index instead of the scan.

    5000 samples for ``d <= 4`` inputs, rising linearly to 10000 at ``d >= 12``. Measured
    with ``benchmarks/llr_scale.py`` (full control steps on the configs' settings, plant data
    and a recorded run, both ways in the same run): at 2000 samples index and scan take the
    same time for d = 4 and 12; at 5000 the index is 2.1x faster for d = 4 and 1.3x for
    d = 12 (equal p99); at 1e4, 2.7x and 1.8x. The paper's memories (1000) keep the scan.
    """
    return int(min(10_000, max(5_000, 5_000 + 625 * (d - 4))))
