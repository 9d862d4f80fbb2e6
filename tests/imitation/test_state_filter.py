"""``inverse.state_filter``: heavy velocity noise, the models asked at filtered states; ``auto``
turns it on from the reference file's noise estimate and chooses the gains online."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.errors import ConfigError
from mbi_cli.evaluate.metrics import SuccessBands, success_rate
from mbi_cli.imitation.delay import LinearForward
from mbi_cli.imitation.loop import imitate
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.imitation.state_filter import CANDIDATES, StateFilter, state_filter_for
from mbi_cli.io.inspect import chosen_lines
from mbi_cli.llr import LLR
from mbi_cli.pipeline import load_inverse
from mbi_cli.plants import make_plant, record_demos

CONFIG = "configs/pendulum.yaml"
NOISE = "plant.sensor.noise_std=[0.02,0.5]"


def _random_starts(sets: list[str], seed: int, n: int = 100) -> float:
    base = [f"teacher.seed={seed}", f"inverse.bootstrap.seed={seed}", NOISE, *sets]
    cfg = load_config(CONFIG, base)
    box = load_config(CONFIG, [*base, "episode.initial.kind=box"])
    ref = fit_reference(record_demos(cfg), cfg)
    inv = new_inverse(cfg)
    imitate(make_plant(cfg), ref, inv, cfg, episodes=10, seed=seed)
    res = imitate(make_plant(box), ref, inv, box, episodes=n, seed=1000 + seed)
    crit = SuccessBands.from_config(cfg.success, cfg.system.state_names)
    return success_rate(res.episodes, cfg.system.Ts, crit, cfg.system.periodic_mask)[0]


@pytest.mark.slow
def test_auto_filtering_recovers_random_starts_under_heavy_noise():
    # teacher seed 47 (auto's rule was set on seeds 40-44): 200 starts measured 0.995 with
    # the filter, 0.784 without (seeds 45-49: 0.954-0.995 against 0.784-0.910)
    on = _random_starts([], 47, 200)
    off = _random_starts(["inverse.state_filter=null"], 47, 200)
    assert on >= 0.95 and on - off >= 0.1, (on, off)


def test_the_filter_needs_one_gain_per_state_in_0_1():
    with pytest.raises(ConfigError, match="inverse.state_filter"):
        load_config(CONFIG, ["inverse.state_filter=[1.0]"])
    with pytest.raises(ConfigError, match="inverse.state_filter"):
        load_config(CONFIG, ["inverse.state_filter=[1.0,0.0]"])
    with pytest.raises(ConfigError, match="inverse.state_filter"):
        load_config(CONFIG, ["inverse.state_filter=often"])
    assert load_config(CONFIG).inverse.state_filter == "auto"


def test_a_filtered_run_learns_smoother_transitions_than_the_measurements():
    base = ["teacher.seed=46", "inverse.bootstrap.seed=46", NOISE]
    spread = {}
    for name, sets in (("off", ["inverse.state_filter=null"]), ("auto", [])):
        cfg = load_config(CONFIG, [*base, *sets])
        ref = fit_reference(record_demos(cfg), cfg)
        inv = new_inverse(cfg)
        imitate(make_plant(cfg), ref, inv, cfg, episodes=2, seed=46)
        # the learned velocity changes: measurement noise of 0.5 rad/s makes them ~0.7 rad/s
        # rougher per step than the plant's own (~0.1 rad/s per step near rest)
        spread[name] = float(np.median(np.abs(np.diff(inv.inputs[:, 3]))))
    assert spread["auto"] < 0.8 * spread["off"], spread


def test_the_noise_correction_removes_the_slope_bias_of_noisy_regressors():
    # v' = 0.9 v + 0.5 u, v measured with noise of std 0.5 (signal std ~0.6): least squares
    # on the measurements shrinks the slope 0.9 towards 1 - (1 - 0.9) ... by var / (var +
    # noise); with the noise variance known the slope comes back
    rng = np.random.default_rng(2)
    v, u = 0.0, rng.uniform(-1, 1, 20000)
    rows = []
    for t in range(len(u)):
        v_next = 0.9 * v + 0.5 * u[t]
        rows.append((v + rng.normal(0, 0.5), u[t], v_next + rng.normal(0, 0.5)))
        v = v_next
    slopes = {}
    for name, var in (("plain", None), ("corrected", np.array([0.25]))):
        f = LinearForward(1, 1, np.array([False]), noise_var=var)
        for y0, ut, y1 in rows:
            f.learn(np.array([y0]), np.array([ut]), np.array([y1 - y0]))
        # d(change)/d(v) = slope - 1
        slopes[name] = (
            1 + f.predict(np.array([1.0]), np.zeros(1))[0] - f.predict(np.zeros(1), np.zeros(1))[0]
        )
    assert abs(slopes["corrected"] - 0.9) < 0.02, slopes
    assert slopes["plain"] < 0.75, slopes  # var(v) ~0.33: 0.9 * 0.33 / 0.58 ~ 0.51


def _kalman_gain(a: float, q: float, r: float) -> float:
    """The steady-state Kalman gain of x' = a x + w (var q), y = x + v (var r)."""
    P = q
    for _ in range(1000):
        Pm = a * a * P + q
        K = Pm / (Pm + r)
        P = (1 - K) * Pm
    return K


@pytest.mark.parametrize(("q", "r"), [(0.01, 0.05), (0.002, 0.2), (0.2, 0.05), (0.01, 0.0)])
def test_auto_picks_a_candidate_next_to_the_kalman_gain(q, r):
    # position p' = p + 0.1 v, velocity v' = 0.9 v + 2 u + w (var q); only v is measured
    # noisily (var r). The least-innovation gain among the candidates is one of the two
    # around the steady-state Kalman gain (0.31, 0.043, 0.82, 1)
    rng = np.random.default_rng(7)
    f = StateFilter(2, 1, np.array([False, False]), 1.0, free=[1], noise_std=[0.0, np.sqrt(r)])
    p, v, prev, cause = 0.0, 0.0, None, None
    for _ in range(600):
        y = np.array([p, v + rng.normal(0, np.sqrt(r)) if r else v])
        f.step(y, prev, cause, needed=6)
        u = rng.uniform(-1, 1, 1)  # the input that moves y to the next measurement
        prev, cause = y, u
        p, v = p + 0.1 * v, 0.9 * v + 2.0 * u[0] + rng.normal(0, np.sqrt(q))
    K = _kalman_gain(0.9, q, r)
    above = min((c for c in CANDIDATES if c >= K - 1e-9), default=1.0)
    below = max((c for c in CANDIDATES if c <= K + 1e-9), default=min(CANDIDATES))
    assert f.choices > 0 and f.gains[0] == 1.0  # the position as measured
    assert f.gains[1] in (above, below), (f.gains, K, f.scores)


def _noisy_run(tmp_path, sets=(), episodes=2, inverse=None):
    cfg = load_config(CONFIG, ["teacher.seed=43", "inverse.bootstrap.seed=43", NOISE, *sets])
    ref = fit_reference(record_demos(cfg), cfg)
    inv = new_inverse(cfg, ref) if inverse is None else inverse
    res = imitate(make_plant(cfg), ref, inv, cfg, episodes=episodes, seed=43)
    return cfg, ref, res


def test_auto_is_on_for_noisy_demonstrations_and_its_choice_travels_with_the_file(tmp_path):
    cfg, ref, res = _noisy_run(tmp_path)
    noise = ref.chosen["sensor_noise"]
    assert noise["names"] == ["alpha", "alpha_dot"] and 0.01 < noise["value"][0] < 0.03
    info = res.inverse.chosen["state_filter"]
    assert info["filtered"] == ["alpha_dot"] and info["value"][0] == 1.0
    assert info["value"][1] in CANDIDATES and res.state_filter == info["value"]
    assert len(info["innovation"]["alpha_dot"]) == len(CANDIDATES)
    lines = "\n".join(chosen_lines(ref.chosen) + chosen_lines(res.inverse.chosen, "inverse"))
    assert "sensor noise in the demonstrations: alpha 0.0" in lines
    assert "inverse.state_filter: auto -> [1, " in lines and "alpha_dot: one-step" in lines
    path = tmp_path / "inv.h5"
    res.inverse.save(path, kind="inverse")
    assert LLR.load(path).chosen["state_filter"] == info
    # the file's gains are where a continued run starts; a config number drops the choice
    assert load_inverse(path, cfg).chosen["state_filter"] == info
    fixed = load_config(CONFIG, [NOISE, "inverse.state_filter=[1.0,0.5]"])
    assert "state_filter" not in load_inverse(path, fixed).chosen


def test_auto_on_clean_demonstrations_is_the_papers_step_bit_for_bit():
    runs = []
    for sets in ([], ["inverse.state_filter=null"]):
        cfg = load_config(CONFIG, ["teacher.seed=3", "inverse.bootstrap.seed=3", *sets])
        ref = fit_reference(record_demos(cfg), cfg)
        assert "sensor_noise" not in ref.chosen
        runs.append(imitate(make_plant(cfg), ref, new_inverse(cfg, ref), cfg, episodes=2, seed=3))
    a, b = runs
    assert a.state_filter is None and "state_filter" not in a.inverse.chosen
    for ea, eb in zip(a.episodes, b.episodes, strict=True):
        np.testing.assert_array_equal(ea.u, eb.u)
    np.testing.assert_array_equal(a.inverse.inputs, b.inverse.inputs)


def test_a_velocity_differenced_from_an_encoder_is_left_as_measured():
    # its noise is the counts', differenced: filtered, random starts lost (0.984 vs 0.991)
    sets = ["plant.sensor.encoder_counts=1024", "plant.sensor.velocity=difference"]
    cfg = load_config(CONFIG, ["teacher.seed=43", *sets])
    ref = fit_reference(record_demos(cfg), cfg)
    noise = ref.chosen["sensor_noise"]
    assert noise["differenced"] == ["alpha_dot"] and noise["value"][1] > 0
    assert state_filter_for(cfg, ref) is None
    # the same chain with a sensor's own velocity noise is filtered
    cfg = load_config(CONFIG, ["teacher.seed=43", NOISE])
    ref = fit_reference(record_demos(cfg), cfg)
    assert ref.chosen["sensor_noise"]["differenced"] == []
    assert state_filter_for(cfg, ref).free == (1,)


def test_the_replay_of_candidate_gains_is_the_filter_run_step_by_step():
    # the batched replay (all candidates at once, the model's rows split) against a plain
    # loop through the forward model's own predict, on an angle and a velocity
    rng = np.random.default_rng(4)
    per = np.array([True, False])
    f = StateFilter(2, 1, per, 1.0, free=[1], noise_std=[0.01, 0.3])
    a, w, prev, cause = 3.0, 0.0, None, None
    for t in range(300):
        if t == 150:  # a new episode: the replay restarts at its first measurement
            prev, cause, a, w = None, None, -2.0, 1.0
            f.start_episode()
        y = np.array([(a + rng.normal(0, 0.01) + np.pi) % (2 * np.pi) - np.pi,
                      w + rng.normal(0, 0.3)])  # fmt: skip
        f.step(y, prev, cause, needed=7)
        u = rng.uniform(-1, 1, 1)
        prev, cause = y, u
        a, w = a + 0.05 * w, w - 0.2 * np.sin(a) + 0.5 * u[0]
    G = np.array([[1.0, c] for c in CANDIDATES])
    wrap = lambda v: np.where(per, (v + np.pi) % (2 * np.pi) - np.pi, v)  # noqa: E731
    want = np.zeros(G.shape)
    for r, g in enumerate(G):
        hat, last = None, None
        for y0, u, y1 in f._window:
            if hat is None or not np.array_equal(y0, last):
                hat = y0.copy()
            pred = wrap(hat + f.forward.predict(hat, u))
            nu = wrap(y1 - pred)
            want[r] += nu * nu
            hat, last = wrap(pred + g * nu), y1
    np.testing.assert_allclose(f.innovations(G), want / len(f._window), rtol=1e-9)


def test_a_frozen_evaluation_filters_with_what_the_run_learned_and_learns_nothing(tmp_path):
    import functools

    from mbi_cli.imitation.lockstep import imitate_frozen
    from mbi_cli.imitation.loop import initial_states

    cfg, ref, res = _noisy_run(tmp_path, episodes=4)
    box = load_config(CONFIG, ["teacher.seed=43", NOISE, "episode.initial.kind=box"])
    starts = initial_states(box, 6, 1043)
    inv = res.inverse
    before = (inv.inputs.copy(), inv.outputs.copy(), dict(inv.chosen))
    logs = {}
    for name, sets in (("auto", []), ("off", ["inverse.state_filter=null"])):
        c = load_config(CONFIG, ["teacher.seed=43", NOISE, "episode.initial.kind=box", *sets])
        logs[name] = imitate_frozen(functools.partial(make_plant, c), ref, inv, c, starts,
                                    seed=1043)  # fmt: skip
    np.testing.assert_array_equal(inv.inputs, before[0])  # nothing learned
    np.testing.assert_array_equal(inv.outputs, before[1])
    assert inv.chosen == before[2]
    # the same plants and noise: the filtered inputs differ from the raw ones after the
    # first steps, and never on an episode's first (nothing to filter along yet)
    for a, b in zip(logs["auto"], logs["off"], strict=True):
        np.testing.assert_array_equal(a.u[0], b.u[0])
        assert not np.array_equal(a.u, b.u)
