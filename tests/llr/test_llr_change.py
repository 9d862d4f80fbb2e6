"""``replace="adaptive"``: the paper's relevance-based memory that notices a changed function
and then evicts its oldest samples (:mod:`mbi_cli.llr.change`)."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.errors import InputError
from mbi_cli.llr import LLR
from mbi_cli.llr.change import LONG, RATIO, SHORT, WARM, ChangeWatch
from mbi_cli.llr.illustration import DOMAIN, fig1_function, learn_stream


def test_the_watch_notices_a_step_in_the_error_and_flushes_n_max_evictions():
    w = ChangeWatch()
    for _ in range(WARM + 100):
        w.update(1.0, 50)
    assert w.changes == 0 and not w.oldest_first
    t = 0
    while not w.oldest_first:  # the error grows tenfold
        w.update(10.0, 50)
        t += 1
    # known answer: after t steps at 10 the averages are 10 - 9 (1 - 1/SHORT)^t and
    # 10 - 9 (1 - 1/LONG)^t; the first t where the first exceeds RATIO x the second
    steps = np.arange(1, 200)
    short = 10 - 9 * (1 - 1 / SHORT) ** steps
    long = 10 - 9 * (1 - 1 / LONG) ** steps
    assert w.changes == 1 and t == steps[np.argmax(short > RATIO * long)]
    for _ in range(49):
        w.update(10.0, 50)
    assert w.oldest_first  # 50 evictions take the oldest
    w.update(10.0, 50)
    assert not w.oldest_first and w.long == pytest.approx(w.short)  # a new baseline
    for _ in range(LONG):
        w.update(10.0, 50)
    assert w.changes == 1  # the new level is the new normal


def test_the_watch_travels_in_meta_and_refuses_bad_values():
    w = ChangeWatch()
    for e in [1.0] * 300 + [50.0] * 40:
        w.update(e, 100)
    back = ChangeWatch.from_meta(w.as_meta())
    assert (back.short, back.long, back.seen, back.flush) == (w.short, w.long, w.seen, w.flush)
    assert back.flush > 0
    bad = ChangeWatch.from_meta({"change_short": "x", "change_long": 1.0, "change_seen": -3,
                                 "change_flush": float("inf")})  # fmt: skip
    assert (bad.short, bad.long, bad.seen, bad.flush) == (None, None, 0, 0)


def _stream(seed: int, n: int, shift_at: int | None = None):
    rng = np.random.default_rng(seed)
    x = rng.uniform(DOMAIN[0], DOMAIN[1], n)
    y = fig1_function(x)
    if shift_at is not None:
        y[shift_at:] += 1.0  # the function changes: every old sample is wrong by 1
    return x, y


def test_a_stationary_stream_is_the_papers_memory_bit_for_bit():
    # Fig. 1's deterministic panel (seed 0): no change is noticed, the memory is the paper's
    x, y = _stream(0, 1000)
    rel = learn_stream(x, y, k=5, n_max=70, gamma=0.95, adjust=False, replace="relevance")
    ada = learn_stream(x, y, k=5, n_max=70, gamma=0.95, adjust=False, replace="adaptive")
    assert ada.watch.changes == 0 and ada.watch.seen == 1000
    np.testing.assert_array_equal(ada.ids, rel.ids)
    np.testing.assert_array_equal(ada.outputs, rel.outputs)


@pytest.mark.parametrize("index", ["scan", "kdtree"])
def test_after_a_change_the_old_samples_go_and_the_new_function_is_learned(index):
    # 120 samples after the change (n_max 70): measured on seeds 3, 6, 9, the paper's rule
    # keeps 13, 11, 12 of the old function's samples, adaptive none; RMSE 0.079 vs 0.215
    x, y = _stream(3, 820, shift_at=700)
    kw = dict(k=5, n_max=70, gamma=0.95, adjust=True, index=index)
    models = {r: learn_stream(x, y, replace=r, **kw) for r in ("relevance", "oldest", "adaptive")}
    ada = models["adaptive"]
    assert ada.watch.changes >= 1
    # known answer: once n_max evictions took the oldest, no sample from before the change
    assert ada.ids.min() >= 700, ada.ids.min()
    old_rel = int(np.sum(models["relevance"].ids < 700))
    assert old_rel > 5, old_rel  # the paper's rule keeps samples of the old function
    grid = np.linspace(DOMAIN[0], DOMAIN[1], 401)
    truth = fig1_function(grid) + 1.0
    rmse = {r: float(np.sqrt(np.mean((m.predict(grid[:, None])[:, 0] - truth) ** 2)))
            for r, m in models.items()}  # fmt: skip
    assert rmse["adaptive"] < 0.7 * rmse["relevance"], rmse


def test_the_index_and_the_scan_evict_the_same_samples_through_a_change():
    x, y = _stream(5, 1200, shift_at=500)
    kw = dict(k=5, n_max=60, gamma=0.95, adjust=True, replace="adaptive")
    scan = learn_stream(x, y, index="scan", **kw)
    tree = learn_stream(x, y, index="kdtree", **kw)
    assert scan.watch.changes == tree.watch.changes >= 1
    np.testing.assert_array_equal(np.sort(scan.ids), np.sort(tree.ids))


def test_a_saved_adaptive_memory_goes_on_watching(tmp_path):
    x, y = _stream(4, 800, shift_at=400)
    model = learn_stream(x[:430], y[:430], k=5, n_max=70, gamma=0.95, replace="adaptive")
    assert model.watch.oldest_first  # in the middle of its flush
    model.save(tmp_path / "m.h5")
    back = LLR.load(tmp_path / "m.h5")
    assert back.replace == "adaptive" and back.watch.as_meta() == model.watch.as_meta()
    for xi, yi in zip(x[430:], y[430:], strict=True):
        model.learn([xi], [yi])
        back.learn([xi], [yi])
    np.testing.assert_array_equal(back.ids, model.ids)
    with pytest.raises(InputError, match="replace: expected 'relevance', 'oldest' or 'adaptive'"):
        LLR(1, 1, 5, replace="newest")


@pytest.mark.slow
def test_the_pendulum_relearns_a_weakened_motor_faster_than_with_the_papers_rule():
    # K x 0.35 after 10 nominal episodes, 15 after, teacher seeds 60-63 (not used while the
    # rule was set on 0-19): measured success after the change 0.55 adaptive, 0.38 relevance,
    # 0.58 oldest-first (scripts/memory_experiment.py --seeds 4 --first-seed 60 --after 15)
    from mbi_cli.config import load_config
    from mbi_cli.evaluate.metrics import SuccessBands, band_analysis
    from mbi_cli.imitation.loop import imitate
    from mbi_cli.imitation.models import fit_reference, new_inverse
    from mbi_cli.plants import make_plant, record_demos

    wins = {}
    for replace in ("relevance", "adaptive"):
        ok = 0
        for seed in (60, 61, 62, 63):
            base = [f"teacher.seed={seed}", f"inverse.bootstrap.seed={seed}",
                    f"inverse.replace={replace}"]  # fmt: skip
            cfg = load_config("configs/pendulum.yaml", base)
            weak = load_config("configs/pendulum.yaml", [*base, "plant.params.K=" + repr(
                cfg.plant.params.K * 0.35)])  # fmt: skip
            ref = fit_reference(record_demos(cfg), cfg)
            inv = new_inverse(cfg, ref)
            imitate(make_plant(cfg), ref, inv, cfg, episodes=10, seed=seed)
            res = imitate(make_plant(weak), ref, inv, weak, episodes=15, seed=10_000 + seed)
            crit = SuccessBands.from_config(cfg.success, cfg.system.state_names)
            ok += sum(band_analysis(e, cfg.system.Ts, crit, cfg.system.periodic_mask)[0]
                      for e in res.episodes)  # fmt: skip
            if replace == "adaptive":  # every sample learned, in the loop's fused step too
                assert inv.watch.seen == inv._next_id and inv.watch.changes >= 1
        wins[replace] = ok
    assert wins["adaptive"] >= wins["relevance"] + 6, wins
