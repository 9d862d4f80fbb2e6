"""LLR estimator: known answers, periodicity, the oracle, small memories, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.errors import InputError, NotFittedError
from mbi_cli.llr import LLR

from ..llr_oracle import OracleLLR


@pytest.mark.parametrize("d_in", [1, 2, 4, 12])
@pytest.mark.parametrize("d_out", [1, 3, 6])
def test_affine_maps_are_reproduced_exactly(d_in, d_out):
    rng = np.random.default_rng(100 * d_in + d_out)
    A = rng.normal(size=(d_in, d_out))
    c = rng.normal(size=d_out)
    X = rng.uniform(-2, 2, size=(max(300, 30 * d_in), d_in))
    Y = X @ A + c
    k = 2 * (d_in + 1) + 2
    model = LLR(d_in, d_out, k=k, weights=rng.uniform(0.5, 2.0, d_in)).add(X, Y)
    Q = rng.uniform(-1.5, 1.5, size=(50, d_in))
    want = Q @ A + c
    got = model.predict(Q)
    scale = np.abs(want).max(axis=1, keepdims=True) + 1.0
    assert np.max(np.abs(got - want) / scale) < 1e-9
    # one query at a time agrees with the batch
    np.testing.assert_allclose(model.predict(Q[0]), got[0], rtol=0, atol=1e-12)


def test_affine_map_learned_online_stays_exact_and_irrelevant():
    rng = np.random.default_rng(3)
    A, c = rng.normal(size=(3, 2)), rng.normal(size=2)
    model = LLR(3, 2, k=8, n_max=100, gamma=0.9, adjust=True)
    for x in rng.uniform(-1, 1, size=(400, 3)):
        model.learn(x, x @ A + c)
    assert len(model) == 100
    Q = rng.uniform(-0.8, 0.8, size=(20, 3))
    np.testing.assert_allclose(model.predict(Q), Q @ A + c, atol=1e-9)
    # once the memory can fit the plane, new samples have no residual: their relevance is ~0
    # (the first few, inserted while the fit was underdetermined, keep theirs: they are never
    # the least relevant and so stay in memory)
    late = model.ids >= 20
    assert late.sum() > 50
    assert model.relevance[late].max() < 1e-18


def _angle_function(theta):
    return np.stack([np.sin(theta) + 0.5 * np.cos(2 * theta), np.cos(theta)], axis=-1)


def test_periodic_input_is_continuous_across_pi():
    rng = np.random.default_rng(7)
    theta = rng.uniform(-np.pi, np.pi, 300)
    model = LLR(1, 2, k=8, periodic=[True]).add(theta[:, None], _angle_function(theta))
    eps = 1e-7
    left = model.predict([np.pi - eps])
    right = model.predict([-np.pi + eps])
    at = model.predict([np.pi])
    np.testing.assert_allclose(left, right, atol=1e-5)
    np.testing.assert_allclose(at, left, atol=1e-5)
    np.testing.assert_allclose(at, _angle_function(np.array(np.pi)), atol=5e-3)
    # an angle outside [-pi, pi) is the same angle
    np.testing.assert_allclose(model.predict([np.pi + 0.3]), model.predict([-np.pi + 0.3]))
    # the non-periodic model breaks at the seam: its neighbours sit on one side only
    flat = LLR(1, 2, k=8).add(theta[:, None], _angle_function(theta))
    assert np.abs(flat.predict([np.pi + 0.5]) - _angle_function(np.array(np.pi + 0.5))).max() > 0.1


@pytest.mark.parametrize("phi", [0.3, 1.0, np.pi / 2, 2.5, np.pi, -2.0])
def test_periodic_prediction_is_invariant_to_rotating_the_samples(phi):
    rng = np.random.default_rng(11)
    theta = rng.uniform(-np.pi, np.pi, 200)
    v = rng.uniform(-1, 1, 200)
    X = np.stack([theta, v], axis=1)
    Y = np.stack([np.sin(theta) * v, np.cos(3 * theta)], axis=1)
    base = LLR(2, 2, k=10, periodic=[True, False], weights=[1.0, 0.5]).add(X, Y)
    Xr = X.copy()
    Xr[:, 0] = X[:, 0] + phi
    rotated = LLR(2, 2, k=10, periodic=[True, False], weights=[1.0, 0.5]).add(Xr, Y)
    Q = np.stack([rng.uniform(-np.pi, np.pi, 40), rng.uniform(-1, 1, 40)], axis=1)
    Qr = Q.copy()
    Qr[:, 0] += phi
    np.testing.assert_allclose(rotated.predict(Qr), base.predict(Q), atol=1e-9)


@pytest.mark.parametrize("adjust", [True, False])
@pytest.mark.parametrize("guard", [True, False])
def test_kernels_match_the_numpy_oracle_on_a_random_stream(adjust, guard):
    rng = np.random.default_rng(42 + 2 * adjust + guard)
    d_in, d_out, k, n_max = 3, 2, 7, 150
    w = [1.0, 0.7, 1.3]
    per = [True, False, False]
    fast = LLR(d_in, d_out, k=k, weights=w, periodic=per, n_max=n_max, gamma=0.9,
               adjust=adjust, guard=guard)  # fmt: skip
    slow = OracleLLR(d_in, d_out, k, w, per, n_max, 0.9, adjust, guard)

    def target(x):
        return np.stack([np.sin(2 * x[0]) + x[1] ** 2, x[2] * np.cos(x[0])]) + 0.05 * rng.normal(
            size=2
        )

    for step in range(2000):
        x = np.array([rng.uniform(-4, 4), rng.uniform(-1, 1), rng.uniform(-1, 1)])
        y = target(x)
        if len(fast) > 0 and step % 50 == 0:
            assert list(fast.neighbours(x)) == [s["id"] for s in slow.neighbours(x)]
        info = fast.learn(x, y)
        assert info["evicted_id"] == slow.learn(x, y)
        if step % 100 == 99:
            Q = np.stack(
                [rng.uniform(-5, 5, 10), rng.uniform(-1.5, 1.5, 10), rng.uniform(-1.5, 1.5, 10)],
                axis=1,
            )
            want = np.array([slow.predict(q) for q in Q])
            np.testing.assert_allclose(fast.predict(Q), want, rtol=0, atol=1e-10)
    by_id = {s["id"]: s for s in slow.samples}
    assert sorted(fast.ids) == sorted(by_id)
    for i, sid in enumerate(fast.ids):
        np.testing.assert_allclose(fast.outputs[i], by_id[sid]["y"], rtol=0, atol=1e-10)
        assert fast.relevance[i] == pytest.approx(by_id[sid]["eps"], rel=1e-8, abs=1e-14)


def test_oldest_first_replacement_matches_the_oracle():
    rng = np.random.default_rng(5)
    fast = LLR(2, 1, k=5, n_max=40, replace="oldest")
    slow = OracleLLR(2, 1, 5, [1, 1], [False, False], 40, 0.9, True, False, replace="oldest")
    for _ in range(300):
        x = rng.uniform(-1, 1, 2)
        y = np.array([np.sin(3 * x[0]) * x[1]])
        assert fast.learn(x, y)["evicted_id"] == slow.learn(x, y)
    assert sorted(fast.ids) == list(range(260, 300))


def test_memory_smaller_than_k_and_duplicates():
    model = LLR(2, 1, k=10)
    with pytest.raises(NotFittedError, match="empty"):
        model.predict([0.0, 0.0])
    model.add([1.0, 2.0], [5.0])
    np.testing.assert_array_equal(model.predict([3.0, -1.0]), [5.0])
    # duplicates only: no spread, the prediction is the mean of the k oldest (ties go to the
    # older sample), never NaN
    dup = LLR(2, 1, k=4).add(np.ones((6, 2)), np.arange(6.0)[:, None])
    np.testing.assert_allclose(dup.predict([0.0, 0.0]), [1.5])
    # collinear inputs (rank-deficient fit): finite and right on the line
    t = np.linspace(0, 1, 10)
    line = LLR(2, 1, k=6).add(np.stack([t, 2 * t], 1), (3 * t)[:, None])
    assert np.isfinite(line.predict([0.5, 1.0])).all()
    np.testing.assert_allclose(line.predict([0.5, 1.0]), [1.5], atol=1e-6)
    # nearly collinear inputs (the pendulum's d_alpha ~ Ts * alpha_dot near rest): the
    # direction off the line is dropped instead of fitted to rounding-level differences
    wobble = 1e-9 * np.sin(37 * t)
    near = np.stack([t, 2 * t + wobble], 1)
    y = (3 * t + 1e-6 * np.cos(11 * t))[:, None]
    off = [0.5, 1.3]  # 0.3 off the line
    assert abs(LLR(2, 1, k=10).add(near, y).predict(off)[0] - 1.5) < 1e-3
    assert abs(LLR(2, 1, k=10, rcond=0.0).add(near, y).predict(off)[0] - 1.5) > 0.1
    # fewer samples than unknowns: finite, and exact for a constant function
    few = LLR(4, 2, k=15).add(np.eye(4)[:3], np.ones((3, 2)))
    np.testing.assert_allclose(few.predict(np.zeros(4)), [1.0, 1.0], rtol=0, atol=1e-12)
    # ... and for an affine one, anywhere on the samples' affine hull (the plane through them)
    few = LLR(4, 1, k=15).add(np.eye(4)[:3], np.array([[2.0], [3.0], [5.0]]))
    hull = [[0.5, 0.5, 0, 0], [1 / 3, 1 / 3, 1 / 3, 0], [1.5, 0, -0.5, 0]]
    np.testing.assert_allclose(few.predict(hull), [[2.5], [10 / 3], [0.5]], rtol=0, atol=1e-9)


def test_learning_into_an_empty_memory():
    model = LLR(1, 1, k=3, n_max=2)
    info = model.learn([0.0], [1.0])
    assert info == {"relevance": 0.0, "evicted_id": None, "n_neighbours": 0}
    model.learn([1.0], [2.0])
    info = model.learn([2.0], [4.0])
    assert info["evicted_id"] is not None and len(model) == 2


def test_extrapolation_guard_clamps_to_the_neighbours_box():
    x = np.linspace(0, 1, 21)[:, None]
    y = 2 * x + 1
    free = LLR(1, 1, k=5).add(x, y)
    safe = LLR(1, 1, k=5, guard=True).add(x, y)
    np.testing.assert_allclose(free.predict([3.0]), [7.0])
    pred, guarded = safe.predict_with_info([3.0])
    np.testing.assert_allclose(pred, [3.0])  # the value at x = 1, the edge of the neighbours
    assert guarded
    pred, guarded = safe.predict_with_info([0.52])
    np.testing.assert_allclose(pred, [2.04])
    assert not guarded
    _, flags = safe.predict_with_info(np.array([[0.5], [-1.0], [2.0]]))
    assert flags.tolist() == [False, True, True]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"k": 0}, "k: expected an integer >= 1"),
        ({"k": 2.5}, "k: expected an integer"),
        ({"gamma": 0.0}, r"gamma: expected a number in \(0, 1\]"),
        ({"gamma": 1.5}, "gamma"),
        ({"n_max": 0}, "n_max"),
        ({"weights": [1.0, -1.0]}, "weights"),
        ({"weights": [1.0]}, "weights"),
        ({"periodic": [True]}, "periodic"),
        ({"replace": "random"}, "replace"),
        ({"rcond": 1.0}, "rcond"),
    ],
)
def test_bad_hyperparameters(kwargs, match):
    args = {"n_inputs": 2, "n_outputs": 1, "k": 3} | kwargs
    with pytest.raises(InputError, match=match):
        LLR(**args)


def test_bad_samples_and_queries():
    model = LLR(2, 1, k=3, n_max=10).add(
        np.zeros((3, 2)) + [[0, 0], [1, 0], [0, 1]], np.ones((3, 1))
    )
    before = (model.inputs, model.outputs, model.relevance)
    for bad_x, match in [
        ([np.nan, 0.0], "x: contains NaN or inf"),
        ([0.0, np.inf], "x: contains NaN or inf"),
        ([0.0, 0.0, 0.0], r"x: expected shape \(2,\)"),
        (np.zeros((2, 3)), r"x: expected shape"),
    ]:
        with pytest.raises(InputError, match=match):
            model.predict(bad_x)
        with pytest.raises(InputError, match="x: "):
            model.learn(bad_x if np.ndim(bad_x) == 1 else bad_x[0], [1.0])
    with pytest.raises(InputError, match="y: contains NaN or inf"):
        model.learn([0.5, 0.5], [np.nan])
    with pytest.raises(InputError, match=r"y: expected shape \(1,\)"):
        model.learn([0.5, 0.5], [1.0, 2.0])
    with pytest.raises(InputError, match="X: contains NaN"):
        model.add([[np.nan, 0.0]], [[1.0]])
    with pytest.raises(InputError, match="3 inputs but 2 outputs"):
        model.add(np.zeros((3, 2)), np.zeros((2, 1)))
    with pytest.raises(InputError, match="exceeds n_max"):
        model.add(np.zeros((8, 2)), np.zeros((8, 1)))
    # nothing was changed by the rejected calls
    for a, b in zip(before, (model.inputs, model.outputs, model.relevance), strict=True):
        np.testing.assert_array_equal(a, b)


def test_query_and_learn_equals_predict_then_learn():
    rng = np.random.default_rng(9)
    kw = {"k": 6, "weights": [1.0, 0.5], "periodic": [True, False], "n_max": 60, "guard": True}
    a, b = LLR(2, 1, **kw), LLR(2, 1, **kw)
    for _ in range(10):
        x = rng.uniform(-3, 3, 2)
        a.learn(x, [np.sin(x[0])])
        b.learn(x, [np.sin(x[0])])
    for _ in range(300):
        q, x = rng.uniform(-4, 4, 2), rng.uniform(-4, 4, 2)
        y = [np.sin(x[0]) * x[1] + 0.01 * rng.normal()]
        want, want_guard = a.predict_with_info(q)
        want_info = a.learn(x, y)
        got, got_guard, got_info = b.query_and_learn(q, x, y)
        np.testing.assert_array_equal(got, want)
        assert got_guard == want_guard and got_info == want_info
    np.testing.assert_array_equal(a.outputs, b.outputs)
    np.testing.assert_array_equal(a.relevance, b.relevance)
    with pytest.raises(InputError, match="q: contains NaN"):
        b.query_and_learn([np.nan, 0.0], [0.0, 0.0], [0.0])


def test_control_stepper_equals_the_separate_calls():
    rng = np.random.default_rng(21)
    ref = LLR(2, 2, k=10, weights=[1.0, 0.1], periodic=[True, False])
    ref.add(np.stack([rng.uniform(-np.pi, np.pi, 300), rng.uniform(-10, 10, 300)], 1),
            rng.normal(size=(300, 2)))  # fmt: skip
    kw = {"k": 15, "weights": [1.0, 0.1, 1.0, 0.1], "periodic": [True, False, False, False],
          "n_max": 100, "gamma": 0.9}  # fmt: skip
    a, b = LLR(4, 1, **kw), LLR(4, 1, **kw)
    for _ in range(30):
        x = rng.normal(size=4)
        a.learn(x, [x[3]])
        b.learn(x, [x[3]])
    from mbi_cli.llr import ControlStepper

    stepper = ControlStepper(ref, b)
    prev_s, prev_u = None, None
    for _ in range(300):
        s = np.array([rng.uniform(-4, 4), rng.uniform(-10, 10)])  # alpha possibly unwrapped
        ds, g_ref = ref.predict_with_info(s)
        want_des = s + ds
        want_des[0] = (want_des[0] + np.pi) % (2 * np.pi) - np.pi
        q = np.concatenate([s, ds])
        if prev_s is None:
            want_u, want_g = a.predict_with_info(q)
            want_info = None
        else:
            dprev = s - prev_s
            dprev[0] = (dprev[0] + np.pi) % (2 * np.pi) - np.pi
            want_u, want_g, want_info = a.query_and_learn(
                q, np.concatenate([prev_s, dprev]), prev_u
            )
        des, u, got_g_ref, got_g_inv = stepper(s, prev_s, prev_u)
        np.testing.assert_allclose(des, want_des, rtol=0, atol=1e-12)
        np.testing.assert_allclose(u, want_u, rtol=0, atol=1e-9)
        assert (got_g_ref, got_g_inv) == (g_ref, want_g)
        if want_info is not None and want_info["evicted_id"] is not None:
            assert want_info["evicted_id"] not in set(b.ids)
        prev_s, prev_u = s, rng.uniform(-3, 3, 1)
        if rng.uniform() < 0.1:
            prev_s = None
    np.testing.assert_allclose(a.outputs, b.outputs, atol=1e-9)
    with pytest.raises(InputError, match="bounded memory"):
        ControlStepper(ref, LLR(4, 1, k=3))


def test_adopt_memory_runs_saved_samples_with_new_settings():
    rng = np.random.default_rng(4)
    old = LLR(2, 1, k=4, n_max=50, guard=False)
    for _ in range(80):
        x = rng.uniform(-1, 1, 2)
        old.learn(x, [x[0] - x[1] ** 2])
    new = LLR(2, 1, k=8, n_max=60, guard=True, gamma=0.5).adopt_memory(old)
    for name in ("inputs", "outputs", "relevance", "ids"):
        np.testing.assert_array_equal(getattr(new, name), getattr(old, name))
    assert new.k == 8 and new.guard and new.n_inserted == old.n_inserted
    assert new.predict_with_info([3.0, 0.0])[1]  # the new guard acts
    with pytest.raises(InputError, match="exceed n_max"):
        LLR(2, 1, k=4, n_max=10).adopt_memory(old)
    with pytest.raises(InputError, match="maps 2 -> 1"):
        LLR(3, 1, k=4).adopt_memory(old)
