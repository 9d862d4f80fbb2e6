"""The exact neighbour index (mbi_cli.llr.index) against the scan and the numpy oracle.

The index must change nothing but time: over long learning streams (periodic inputs, metric
weights, quantised inputs with many equal distances and relevances, adjustment on and off,
both replacement rules) every prediction, learning result and eviction, and the whole memory
(inputs, outputs, relevances, ids, slot by slot), must equal the scan's bit for bit. Tiny
index parameters make the rare paths frequent: rebuilds every few steps, builds that span
many steps while samples are evicted, big nodes split across steps, a full buffer.
"""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.errors import InputError
from mbi_cli.llr import LLR, ControlStepper, scan
from mbi_cli.llr import index as kdindex
from mbi_cli.llr.metric import wrap_inputs

from ..llr_oracle import OracleLLR

#: rebuild every few steps, split nodes across steps, a small buffer that fills up
TINY = kdindex.IndexParams(leaf=2, btrig_c=1, btrig_min=4, btrig_max=8, bcap=9, quota_min=2,
                           chunk=2)  # fmt: skip
SMALL = kdindex.IndexParams(leaf=4, btrig_c=1, btrig_min=8, btrig_max=64, bcap=80,
                            quota_min=8, chunk=4)  # fmt: skip


def _pair(params=None, **kw) -> tuple[LLR, LLR]:
    scan = LLR(**kw, index="scan")
    tree = LLR(**kw, index="kdtree")
    if params is not None:
        tree._index_params = params  # tuning for the test: make rebuilds frequent
    return scan, tree


def _same_memory(a: LLR, b: LLR) -> None:
    """Slot by slot, not just as sets: the index must not change the memory layout."""
    assert len(a) == len(b) and a.n_inserted == b.n_inserted
    np.testing.assert_array_equal(a.ids, b.ids)
    np.testing.assert_array_equal(a.inputs, b.inputs)
    np.testing.assert_array_equal(a.outputs, b.outputs)
    np.testing.assert_array_equal(a.relevance, b.relevance)


def _boundary_ties(model: LLR, q: np.ndarray) -> bool:
    """Whether the k-th and (k+1)-th distances to q are equal (the id decides membership)."""
    n = len(model)
    if n <= model.k:
        return False
    qw = q.copy()
    wrap_inputs(qw, model._period)
    dist = np.empty(n)
    scan.distances(model._X, n, model._wp, qw, dist)
    dist.sort()
    return bool(dist[model.k - 1] == dist[model.k])


def _walk(rng, d, periodic, steps, scale=0.4, quant=None):
    """A random walk of inputs (wrapped on periodic axes), optionally quantised."""
    x = rng.normal(size=d)
    for _ in range(steps):
        x = x + scale * rng.normal(size=d)
        x = np.where(periodic, (x + np.pi) % (2 * np.pi) - np.pi, x)
        yield x if quant is None else np.round(x / quant) * quant


def _target(x, rng, d_out):
    base = np.array([np.sin(x).sum(), np.cos(x[0]) * x[-1], x[:2].sum()])[:d_out]
    return base + 0.01 * rng.normal(size=d_out)


def _run_stream(scan: LLR, tree: LLR, xs, rng, check_every=25, ties_at=0):
    """Drive both models with the same stream; compare every result and, every
    ``check_every`` steps, the memories and a fresh neighbour query. Returns how many checked
    queries had ties at the k-th neighbour."""
    d_in, d_out = scan.n_inputs, scan.n_outputs
    ties = 0
    for t, x in enumerate(xs):
        y = _target(x, rng, d_out)
        if len(scan) > 0 and t % 3 == 0:  # the control loop's call: query then learn
            q = x + 0.3 * rng.normal(size=d_in)
            pa, ga, ia = scan.query_and_learn(q, x, y)
            pb, gb, ib = tree.query_and_learn(q, x, y)
            np.testing.assert_array_equal(pa, pb)
            assert ga == gb and ia == ib, (t, ia, ib)
        else:
            ia, ib = scan.learn(x, y), tree.learn(x, y)
            assert ia == ib, (t, ia, ib)
        if t % check_every == check_every - 1:
            _same_memory(scan, tree)
            q = x + rng.normal(size=d_in)
            if ties_at and _boundary_ties(scan, x):
                ties += 1
            np.testing.assert_array_equal(scan.neighbours(q), tree.neighbours(q))
            np.testing.assert_array_equal(scan.neighbours(x), tree.neighbours(x))
            Q = x + rng.normal(size=(4, d_in))
            np.testing.assert_array_equal(scan.predict(Q), tree.predict(Q))
    _same_memory(scan, tree)
    return ties


CASES = {
    # name: (d_in, periodic, quant, k, n_max, adjust, guard, replace, params, steps)
    "periodic-tiny": (3, [True, False, True], None, 5, 120, True, False, "relevance", TINY, 2500),
    "quantised-ties": (4, [True, False, False, True], 0.5, 15, 300, True, True, "relevance",
                       SMALL, 3000),
    "quantised-noadjust": (6, [False, True, False, False, True, False], 1.0, 10, 400, False,
                           False, "relevance", TINY, 3000),
    "oldest-first": (4, [True, True, False, False], 0.5, 8, 250, True, False, "oldest", SMALL,
                     2000),
    "arm-sized": (12, [True] * 3 + [False] * 9, None, 40, 2000, True, True, "relevance", None,
                  3000),
    "unbounded": (2, [True, False], 0.25, 7, None, True, False, "relevance", SMALL, 1500),
}  # fmt: skip


@pytest.mark.parametrize("case", list(CASES))
def test_index_equals_the_scan_over_long_streams(case):
    d, per, quant, k, n_max, adjust, guard, replace, params, steps = CASES[case]
    rng = np.random.default_rng(sum(map(ord, case)))
    w = rng.uniform(0.2, 3.0, d)
    kw = dict(n_inputs=d, n_outputs=2, k=k, weights=w, periodic=per, n_max=n_max, gamma=0.9)
    scan, tree = _pair(params, **kw, adjust=adjust, guard=guard, replace=replace)
    ties = _run_stream(scan, tree, _walk(rng, d, np.array(per), steps, quant=quant), rng,
                       ties_at=quant is not None)  # fmt: skip
    st = tree._index[0]
    # the paths that matter were taken: rebuilds with evictions during them, and (tiny
    # parameters) big nodes split across steps and a full buffer
    assert st[kdindex.ST_BUILDS] >= (2 if params is None else 10)
    if params is TINY:
        assert st[kdindex.ST_FORCED] > 0
    if quant is not None:
        assert ties > 0  # quantised inputs: the id decided which sample was the k-th


def test_resumable_splits_and_builds_across_evictions_are_exact():
    # big nodes (chunk 4) are split over several steps while learning continues; a low quota
    # keeps every build running for many steps, so evictions hit the generation being built
    params = kdindex.IndexParams(leaf=4, btrig_c=2, btrig_min=16, btrig_max=128, bcap=4096,
                                 quota_min=1, chunk=16)  # fmt: skip
    rng = np.random.default_rng(11)
    per = np.array([True, False, False])
    scan, tree = _pair(params, n_inputs=3, n_outputs=1, k=6, periodic=per, n_max=500)
    logged = 0
    for t, x in enumerate(_walk(rng, 3, per, 4000, quant=0.25)):
        y = _target(x, rng, 1)
        assert scan.learn(x, y) == tree.learn(x, y)
        st = tree._index[0]
        if st[kdindex.ST_PHASE] != kdindex.PHASE_IDLE:
            logged = max(logged, int(st[kdindex.ST_LOG]))
        if t % 200 == 199:
            _same_memory(scan, tree)
    assert logged > 0  # samples of a generation under construction were evicted
    assert tree._index[0][kdindex.ST_BUILDS] >= 10
    _same_memory(scan, tree)


def test_heap_eviction_with_equal_relevances_picks_the_oldest():
    # added samples all have relevance 0: eviction must go by age, as the scan's does
    rng = np.random.default_rng(3)
    X = np.round(rng.uniform(-2, 2, size=(300, 2)) * 2) / 2
    Y = rng.normal(size=(300, 1))
    scan, tree = _pair(SMALL, n_inputs=2, n_outputs=1, k=5, n_max=300)
    scan.add(X, Y)
    tree.add(X, Y)
    evicted = []
    for x in rng.uniform(-2, 2, size=(200, 2)):
        a, b = scan.learn(x, [0.0]), tree.learn(x, [0.0])
        assert a == b
        evicted.append(b["evicted_id"])
    _same_memory(scan, tree)
    assert evicted[:20] == sorted(evicted[:20])  # the relevance-0 samples, oldest first


@pytest.mark.parametrize("replace", ["relevance", "oldest"])
def test_index_matches_the_numpy_oracle_with_exact_ties(replace):
    # dyadic inputs and weights: every distance is exact in any summation order, so the
    # oracle's ties (numpy sums) are the kernels' ties, and the order must match exactly
    rng = np.random.default_rng(21)
    d, k, n_max = 3, 6, 120
    w = [1.0, 0.5, 2.0]
    tree = LLR(d, 2, k=k, weights=w, n_max=n_max, gamma=0.75, replace=replace, index="kdtree")
    tree._index_params = TINY
    slow = OracleLLR(d, 2, k, w, [False] * d, n_max, 0.75, True, False, replace=replace)
    ties = 0
    for step in range(1200):
        x = np.round(rng.uniform(-3, 3, d) * 4) / 4
        y = np.array([x[0] * x[1], np.sin(x[2])])
        if len(tree) > k and step % 10 == 0:
            want = [s["id"] for s in slow.neighbours(x)]
            assert list(tree.neighbours(x)) == want
            ties += _boundary_ties(tree, x)
            np.testing.assert_allclose(tree.predict(x), slow.predict(x), rtol=0, atol=1e-9)
        assert tree.learn(x, y)["evicted_id"] == slow.learn(x, y)
    assert ties > 0
    assert sorted(tree.ids) == sorted(s["id"] for s in slow.samples)


def test_index_matches_the_numpy_oracle_on_a_periodic_stream():
    rng = np.random.default_rng(8)
    w, per = [1.0, 0.7, 1.3], [True, False, False]
    tree = LLR(3, 2, k=7, weights=w, periodic=per, n_max=150, gamma=0.9, guard=True,
               index="kdtree")  # fmt: skip
    tree._index_params = SMALL
    slow = OracleLLR(3, 2, 7, w, per, 150, 0.9, True, True)
    for step in range(1500):
        x = np.array([rng.uniform(-4, 4), rng.uniform(-1, 1), rng.uniform(-1, 1)])
        y = np.array([np.sin(2 * x[0]) + x[1] ** 2, x[2] * np.cos(x[0])])
        if len(tree) > 0 and step % 25 == 0:
            assert list(tree.neighbours(x)) == [s["id"] for s in slow.neighbours(x)]
            q = x + rng.normal(size=3)
            np.testing.assert_allclose(tree.predict(q), slow.predict(q), rtol=0, atol=1e-10)
        assert tree.learn(x, y)["evicted_id"] == slow.learn(x, y)
    assert tree._index[0][kdindex.ST_BUILDS] > 10


def test_auto_switches_to_the_index_at_its_size_and_not_below():
    d = 4
    at = kdindex.auto_threshold(d)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(at + 50, d))
    Y = rng.normal(size=(at + 50, 1))
    small = LLR(d, 1, k=5, n_max=at - 1)  # can never reach the size: always the scan
    small.add(X[: at - 1], Y[: at - 1])
    small.learn(X[at], Y[at])
    assert small._index is None
    auto, scan = LLR(d, 1, k=5, n_max=at + 20), LLR(d, 1, k=5, n_max=at + 20, index="scan")
    for m in (auto, scan):
        m.add(X[: at - 2], Y[: at - 2])
    for i in range(at - 2, at + 40):  # crosses the threshold, then fills and evicts
        before = len(auto)
        a, b = auto.learn(X[i], Y[i]), scan.learn(X[i], Y[i])
        assert a == b
        # the first call that finds the memory at the size builds the index and uses it
        assert (auto._index is not None) == (before >= at)
    assert auto._index is not None and scan._index is None
    _same_memory(scan, auto)
    assert kdindex.auto_threshold(12) > kdindex.auto_threshold(4)  # d considered


def test_one_kernel_set_picks_the_search_by_its_state():
    """The kernels are written once (mbi_cli.llr.search): the index module holds the search
    only, each kernel is compiled for the states it met, and a state of no known search is a
    typing error that names the module, not a wrong answer."""
    from numba.core.errors import TypingError

    from mbi_cli.llr import kernels

    assert not any(hasattr(kdindex, name) for name in (
        "predict_one", "predict_batch", "learn_one", "query_and_learn", "control_step",
        "reference_desired", "neighbours"))  # fmt: skip
    rng = np.random.default_rng(12)
    per = np.array([True, False])
    scan, tree = _pair(SMALL, n_inputs=2, n_outputs=1, k=5, periodic=per, n_max=300)
    _run_stream(scan, tree, _walk(rng, 2, per, 500), rng)
    kinds = {type(sig[-1]).__name__ for sig in kernels.learn_one.signatures}
    assert {"Array", "Tuple"} <= kinds
    with pytest.raises(TypingError, match="no neighbour search"):
        kernels.predict_one(
            scan._X, scan._Y, scan._ids, len(scan), scan._wp, scan._hp, np.zeros(2),
            np.empty(1), np.zeros(3, dtype=np.int64)[0],
        )  # fmt: skip


def test_save_load_and_adopt_rebuild_the_index(tmp_path):
    rng = np.random.default_rng(4)
    per = np.array([True, False])
    scan, tree = _pair(SMALL, n_inputs=2, n_outputs=1, k=5, periodic=per, n_max=200)
    _run_stream(scan, tree, _walk(rng, 2, per, 600, quant=0.5), rng)
    scan.save(tmp_path / "a.h5")
    tree.save(tmp_path / "b.h5")
    a, b = LLR.load(tmp_path / "a.h5"), LLR.load(tmp_path / "b.h5")
    assert b._index is None  # derived state: not in the file
    _same_memory(a, b)
    a.index, b.index = "scan", "kdtree"
    a._index_at, b._index_at = scan._index_at, tree._index_at
    _run_stream(a, b, _walk(rng, 2, per, 400, quant=0.5), rng)
    adopted = LLR(**{**tree.hyperparameters(), "index": "kdtree"}).adopt_memory(b)
    assert adopted._index is None
    _run_stream(a, adopted, _walk(rng, 2, per, 300, quant=0.5), rng)


def test_add_into_an_indexed_memory():
    rng = np.random.default_rng(9)
    scan, tree = _pair(SMALL, n_inputs=3, n_outputs=1, k=6)  # unbounded: add and learn
    X = np.round(rng.normal(size=(500, 3)) * 2) / 2
    Y = rng.normal(size=(500, 1))
    for lo, hi in [(0, 100), (100, 105), (105, 106), (106, 500)]:  # small adds go to the buffer
        scan.add(X[lo:hi], Y[lo:hi])
        tree.add(X[lo:hi], Y[lo:hi])
        Q = rng.normal(size=(20, 3))
        np.testing.assert_array_equal(scan.predict(Q), tree.predict(Q))
        for q in Q[:5]:
            np.testing.assert_array_equal(scan.neighbours(q), tree.neighbours(q))
    _run_stream(scan, tree, _walk(rng, 3, np.zeros(3, bool), 300, quant=0.5), rng)


@pytest.mark.parametrize("indexed", ["inverse", "both", "reference"])
def test_control_stepper_through_the_index_equals_the_scan(indexed):
    rng = np.random.default_rng(13)
    d = 2
    per = np.array([True, False])
    Xr = rng.uniform(-3, 3, size=(400, d))
    Yr = 0.1 * np.stack([Xr[:, 1], -np.sin(Xr[:, 0])], axis=1)

    def models(ref_index, inv_index):
        ref = LLR(d, d, k=8, periodic=per, guard=True, index=ref_index).add(Xr, Yr)
        inv = LLR(2 * d, 1, k=10, periodic=np.r_[per, [False, False]], n_max=300, guard=True,
                  index=inv_index)  # fmt: skip
        inv._index_params = SMALL
        inv.add(rng.uniform(-1, 1, size=(50, 2 * d)), rng.uniform(-1, 1, size=(50, 1)))
        return ControlStepper(ref, inv), ref, inv

    ref_index = "kdtree" if indexed in ("both", "reference") else "scan"
    inv_index = "kdtree" if indexed in ("both", "inverse") else "scan"
    state = rng.bit_generator.state
    fast, ref_f, inv_f = models(ref_index, inv_index)
    rng.bit_generator.state = state
    plain, ref_p, inv_p = models("scan", "scan")
    s, prev_s, prev_u = rng.uniform(-3, 3, d), None, None
    for t in range(1500):
        a = fast(s, prev_s, prev_u)
        b = plain(s, prev_s, prev_u)
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
        prev_s, prev_u = s, np.clip(a[1], -2, 2)
        s = a[0] + 0.05 * rng.normal(size=d) if t % 200 else rng.uniform(-3, 3, d)
        if t % 200 == 0:
            prev_s = None  # a new episode: nothing to learn at its first step
    _same_memory(inv_p, inv_f)
    assert (ref_f._index is not None) == (ref_index == "kdtree")
    assert (inv_f._index is not None) == (inv_index == "kdtree")


def test_bad_index_choice():
    with pytest.raises(InputError, match="index"):
        LLR(2, 1, k=3, index="hnsw")


def _big_memory_pair(n_max: int, d: int, rng):
    """Two full memories of quantised samples with quantised relevances (many ties)."""
    per = np.arange(d) < d // 4
    kw = dict(n_inputs=d, n_outputs=3, k=40, weights=rng.uniform(0.5, 5.0, d), periodic=per,
              n_max=n_max, gamma=0.95, guard=True)  # fmt: skip
    scan, tree = LLR(**kw, index="scan"), LLR(**kw)  # "auto": the index at this size
    X = np.round(rng.normal(size=(n_max, d)) * 8) / 8
    Y = np.tanh(X[:, :3]) + 0.05 * rng.normal(size=(n_max, 3))
    eps = np.round(rng.exponential(size=n_max) * 4) / 4
    for m in (scan, tree):
        m.add(X, Y)
        m._eps[:n_max] = eps  # relevances as a learned memory has them (add sets 0)
    return scan, tree, per


def _big_stream(scan, tree, per, steps, rng):
    d = scan.n_inputs
    evictions = 0
    xs = _walk(rng, d, per, steps, scale=0.2, quant=1 / 8)
    for t, x in enumerate(xs):
        q = x + 0.1 * rng.normal(size=d)
        y = np.tanh(x[:3]) + 0.05 * rng.normal(size=3)
        pa, ga, ia = scan.query_and_learn(q, x, y)
        pb, gb, ib = tree.query_and_learn(q, x, y)
        np.testing.assert_array_equal(pa, pb)
        assert ga == gb and ia == ib, (t, ia, ib)
        evictions += ia["evicted_id"] is not None
        if t % 2000 == 1999:
            _same_memory(scan, tree)
    _same_memory(scan, tree)
    assert tree._index is not None and scan._index is None
    assert evictions == steps
    return tree._index[0][kdindex.ST_BUILDS]


def test_index_equals_the_scan_on_a_full_memory_of_20000():
    rng = np.random.default_rng(2024)
    scan, tree, per = _big_memory_pair(20_000, 12, rng)
    assert _big_stream(scan, tree, per, 2000, rng) >= 2  # at least one rebuild while learning


@pytest.mark.slow
def test_index_equals_the_scan_at_1e5_over_10000_steps():
    rng = np.random.default_rng(7)
    scan, tree, per = _big_memory_pair(100_000, 12, rng)
    assert _big_stream(scan, tree, per, 10_000, rng) >= 2
