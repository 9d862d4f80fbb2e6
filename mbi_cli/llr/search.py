"""The neighbour search of the LLR kernels, plugged in by the type of its state.

The kernels of :mod:`mbi_cli.llr.kernels` are written once. Where Algorithms 1 and 2 need
neighbours, or tell the memory's search that a sample came, went or moved, they call the
functions below with a *search state* ``S``; numba picks the search from the state's type
when it compiles a kernel, so each kernel is compiled once per kind of search it meets and
pays no dispatch at run time:

=========================  =============================  ==================================
state ``S``                search                         maintenance
=========================  =============================  ==================================
``(2, capacity)`` float64  :mod:`mbi_cli.llr.scan`        none (the scratch rows only)
the index tuple            :mod:`mbi_cli.llr.index`       tree, buffer, rebuilds, heap
=========================  =============================  ==================================

Both find exactly the same neighbours (same samples, same order, ties to the older sample),
so a model's results do not depend on which one it uses. Another search plugs in by a new
state type and a branch in each overload below.

The contract, for a memory of ``n`` samples in the layout of :mod:`mbi_cli.llr.scan`:

- :func:`find` ``(S, X, ids, n, wp, q, k, nbd, nbs) -> int``: the ``k`` (``<= n``) nearest
  samples to the wrapped query ``q``, slots into ``nbs``, distances into ``nbd``, sorted by
  (distance, id); returns their number.
- :func:`find2` ``(S, X, ids, n, wp, q1, q2, k, nbd, nbs) -> (int, int)``: :func:`find` for
  two queries on the same memory, into rows 0 and 1 of ``nbd``/``nbs`` ``(2, >= k)``.
- :func:`relevance_changed` ``(S, nbs, kk, eps)``: the relevances of ``nbs[:kk]`` changed.
- :func:`inserted` ``(S, X, eps, ids, n, slot, wp, evict_oldest)``: a sample was written to
  ``slot``; the memory now holds ``n``.
- :func:`least` ``(S, eps, ids, n, evict_oldest) -> int``: the slot to evict (the least
  relevant, ties to the oldest; or the oldest) -- and it is taken out of eviction order.
- :func:`removed` ``(S, slot, sid)``: the sample ``sid`` in ``slot`` is being evicted.
- :func:`moved` ``(S, src, dst, sid)``: the sample ``sid`` moved from ``src`` to ``dst``.
- :func:`stepped` ``(S, X, ids, n, next_id, wp)``: one learning step is over.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.core.errors import TypingError
from numba.extending import overload

from mbi_cli.llr import index as tree
from mbi_cli.llr import scan

_OPTIONS = {"cache": True}


def _is_scan(S) -> bool:
    return isinstance(S, types.Array)


def _is_tree(S) -> bool:
    return isinstance(S, types.BaseTuple)


def _unknown(S):
    raise TypingError(f"mbi_cli.llr.search: no neighbour search for a state of type {S}")


# The pure-Python bodies are never run: numba replaces each call inside a kernel by the
# implementation its overload returns for the state's type.
def find(S, X, ids, n, wp, q, k, nbd, nbs):  # pragma: no cover - compiled only
    raise NotImplementedError("mbi_cli.llr.search.find runs inside compiled kernels only")


def find2(S, X, ids, n, wp, q1, q2, k, nbd, nbs):  # pragma: no cover - compiled only
    raise NotImplementedError("mbi_cli.llr.search.find2 runs inside compiled kernels only")


def relevance_changed(S, nbs, kk, eps):  # pragma: no cover - compiled only
    raise NotImplementedError("runs inside compiled kernels only")


def inserted(S, X, eps, ids, n, slot, wp, evict_oldest):  # pragma: no cover - compiled only
    raise NotImplementedError("runs inside compiled kernels only")


def least(S, eps, ids, n, evict_oldest):  # pragma: no cover - compiled only
    raise NotImplementedError("runs inside compiled kernels only")


def removed(S, slot, sid):  # pragma: no cover - compiled only
    raise NotImplementedError("runs inside compiled kernels only")


def moved(S, src, dst, sid):  # pragma: no cover - compiled only
    raise NotImplementedError("runs inside compiled kernels only")


def stepped(S, X, ids, n, next_id, wp):  # pragma: no cover - compiled only
    raise NotImplementedError("runs inside compiled kernels only")


@overload(find, jit_options=_OPTIONS)
def _find(S, X, ids, n, wp, q, k, nbd, nbs):
    if _is_scan(S):

        def find_scan(S, X, ids, n, wp, q, k, nbd, nbs):
            return scan.knn(X, ids, n, wp, q, k, nbs, nbd, S[0])

        return find_scan
    if _is_tree(S):

        def find_tree(S, X, ids, n, wp, q, k, nbd, nbs):
            nbi = np.empty(max(k, 1), dtype=np.int64)
            return tree.knn(S, wp, q, k, nbd, nbi, nbs)

        return find_tree
    _unknown(S)


@overload(find2, jit_options=_OPTIONS)
def _find2(S, X, ids, n, wp, q1, q2, k, nbd, nbs):
    if _is_scan(S):

        def find2_scan(S, X, ids, n, wp, q1, q2, k, nbd, nbs):
            # one pass over memory for both points: the step's main saving on a scan
            scan.distances2(X, n, wp, q1, q2, S[0], S[1])
            k1 = scan.select(S[0], ids, n, k, nbs[0], nbd[0])
            k2 = scan.select(S[1], ids, n, k, nbs[1], nbd[1])
            return k1, k2

        return find2_scan
    if _is_tree(S):

        def find2_tree(S, X, ids, n, wp, q1, q2, k, nbd, nbs):
            nbi = np.empty(max(k, 1), dtype=np.int64)
            k1 = tree.knn(S, wp, q1, k, nbd[0], nbi, nbs[0])
            k2 = tree.knn(S, wp, q2, k, nbd[1], nbi, nbs[1])
            return k1, k2

        return find2_tree
    _unknown(S)


@overload(relevance_changed, jit_options=_OPTIONS)
def _relevance_changed(S, nbs, kk, eps):
    if _is_scan(S):
        return lambda S, nbs, kk, eps: None
    if _is_tree(S):

        def changed_tree(S, nbs, kk, eps):
            for i in range(kk):
                tree.heap_update(S, nbs[i], eps[nbs[i]])

        return changed_tree
    _unknown(S)


@overload(inserted, jit_options=_OPTIONS)
def _inserted(S, X, eps, ids, n, slot, wp, evict_oldest):
    if _is_scan(S):
        return lambda S, X, eps, ids, n, slot, wp, evict_oldest: None
    if _is_tree(S):

        def inserted_tree(S, X, eps, ids, n, slot, wp, evict_oldest):
            tree.insert(X, eps, ids, n, slot, wp, evict_oldest, S)

        return inserted_tree
    _unknown(S)


@overload(least, jit_options=_OPTIONS)
def _least(S, eps, ids, n, evict_oldest):
    if _is_scan(S):

        def least_scan(S, eps, ids, n, evict_oldest):
            return scan.least(eps, ids, n, evict_oldest)

        return least_scan
    if _is_tree(S):

        def least_tree(S, eps, ids, n, evict_oldest):
            return tree.heap_pop(S)  # keyed by (relevance or 0, id): the same sample

        return least_tree
    _unknown(S)


@overload(removed, jit_options=_OPTIONS)
def _removed(S, slot, sid):
    if _is_scan(S):
        return lambda S, slot, sid: None
    if _is_tree(S):

        def removed_tree(S, slot, sid):
            tree.remove(S, slot, sid)

        return removed_tree
    _unknown(S)


@overload(moved, jit_options=_OPTIONS)
def _moved(S, src, dst, sid):
    if _is_scan(S):
        return lambda S, src, dst, sid: None
    if _is_tree(S):

        def moved_tree(S, src, dst, sid):
            tree.move(S, src, dst, sid)

        return moved_tree
    _unknown(S)


@overload(stepped, jit_options=_OPTIONS)
def _stepped(S, X, ids, n, next_id, wp):
    if _is_scan(S):
        return lambda S, X, ids, n, next_id, wp: None
    if _is_tree(S):

        def stepped_tree(S, X, ids, n, next_id, wp):
            tree.maintain(X, ids, n, next_id, wp, S)

        return stepped_tree
    _unknown(S)
