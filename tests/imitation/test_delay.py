"""Measurement delay: the estimate, the forward model, and Algorithm 3 under a late sensor."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.errors import ConfigError, InputError
from mbi_cli.evaluate.metrics import SuccessBands, band_analysis
from mbi_cli.imitation.delay import LinearForward, estimate_delay, min_transitions
from mbi_cli.imitation.lockstep import frozen_one_by_one, imitate_frozen
from mbi_cli.imitation.loop import imitate, initial_states
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.llr import LLR
from mbi_cli.plants import make_plant, record_demos

CONFIG = "configs/pendulum.yaml"


def _linear_system(delay: int, steps: int = 40, seed: int = 0):
    """y_{t+1} = y_t + A y_t + B u_{t-delay} + c, random inputs: (y0, y1, windows)."""
    rng = np.random.default_rng(seed)
    A = np.array([[0.0, 0.05], [-0.3, -0.02]])
    B = np.array([[0.0], [0.4]])
    c = np.array([0.01, -0.02])
    u = rng.uniform(-1, 1, (steps, 1))
    y = np.zeros((steps + 1, 2))
    for t in range(steps):
        cause = u[t - delay] if t >= delay else np.zeros(1)
        y[t + 1] = y[t] + A @ y[t] + B @ cause + c
    D = 3
    rows = range(D, steps)
    windows = np.array([[u[t - j] for j in range(D + 1)] for t in rows])
    return y[D:steps], y[D + 1 : steps + 1], windows


@pytest.mark.parametrize("delay", [0, 1, 2, 3])
def test_the_estimate_finds_the_lag_of_an_affine_system_exactly(delay):
    y0, y1, windows = _linear_system(delay)
    est = estimate_delay(y0, y1, windows, [False, False])
    assert est.delay == delay, est
    assert est.unexplained[delay] < 1e-20, est.unexplained
    others = [f for j, f in enumerate(est.unexplained) if j != delay]
    assert min(others) > 0.05, est.unexplained  # the wrong lags explain the input's part badly
    assert est.transitions == len(y0) and f"{delay} sample(s)" in est.describe()


def test_the_estimate_refuses_too_few_transitions_and_wrong_shapes():
    y0, y1, windows = _linear_system(1)
    need = min_transitions([False, False], 1)
    assert need == 1 + 2 + 1 + 2
    with pytest.raises(InputError, match=f"need at least {need}"):
        estimate_delay(y0[: need - 1], y1[: need - 1], windows[: need - 1], [False, False])
    with pytest.raises(InputError, match="expected"):
        estimate_delay(y0, y1[:-1], windows, [False, False])
    with pytest.raises(InputError, match="never change"):
        estimate_delay(y0 * 0, y0 * 0, windows, [False, False])


def test_the_linear_forward_model_reproduces_an_affine_map_with_angles_exactly():
    rng = np.random.default_rng(3)
    periodic = np.array([True, False])
    f = LinearForward(2, 1, periodic)
    W = np.array([[0.1, -0.2], [0.3, 0.05], [0.0, 0.7], [0.02, -0.4], [0.5, 1.5]])

    def truth(s, u):  # affine in [1, sin a, cos a, v, u]
        return np.array([1.0, np.sin(s[0]), np.cos(s[0]), s[1], u[0]]) @ W

    for _ in range(30):
        s, u = np.array([rng.uniform(-np.pi, np.pi), rng.normal()]), rng.normal(size=1)
        f.learn(s, u, truth(s, u))
    for _ in range(5):
        s, u = np.array([rng.uniform(-np.pi, np.pi), rng.normal()]), rng.normal(size=1)
        np.testing.assert_allclose(f.predict(s, u), truth(s, u), atol=1e-6)


def _first_episode(seed: int, sets: list[str]):
    c = load_config(CONFIG, [f"teacher.seed={seed}", f"inverse.bootstrap.seed={seed}", *sets])
    ref = fit_reference(record_demos(c), c)
    inv = new_inverse(c)
    res = imitate(make_plant(c), ref, inv, c, episodes=1, seed=seed)
    crit = SuccessBands.from_config(c.success, c.system.state_names)
    ok = band_analysis(res.episodes[0], c.system.Ts, crit, c.system.periodic_mask)[0]
    return ok, res, c, ref, inv


# seeds not used while the delay handling was developed (0-19)
@pytest.mark.parametrize("delay", [1, 2])
def test_a_late_sensor_is_estimated_and_the_first_episode_swings_up(delay):
    sets = [f"plant.sensor.delay_samples={delay}"]
    for seed in (20, 21, 22):
        ok, res, *_ = _first_episode(seed, sets)
        assert res.delay == delay and res.delay_estimate.delay == delay, res.message
        assert "measurement delay estimated" in res.message
        assert ok, (seed, res.message)


def test_the_paper_step_fails_under_one_sample_of_delay():
    # the effect the delay handling answers: the same seeds with inverse.delay: 0
    sets = ["plant.sensor.delay_samples=1", "inverse.delay=0"]
    oks = [_first_episode(seed, sets)[0] for seed in (20, 21, 22)]
    assert not any(oks), oks


def test_auto_on_a_prompt_sensor_is_the_papers_algorithm_bit_for_bit():
    a_ok, a, *_ = _first_episode(4, [])
    b_ok, b, *_ = _first_episode(4, ["inverse.delay=0"])
    assert a.delay == 0 and a.delay_estimate.delay == 0 and b.delay_estimate is None
    np.testing.assert_array_equal(a.episodes[0].u, b.episodes[0].u)
    np.testing.assert_array_equal(a.episodes[0].state, b.episodes[0].state)
    np.testing.assert_array_equal(a.inverse.inputs, b.inverse.inputs)


def test_the_memory_keeps_its_delay_and_a_contradicting_config_is_refused(tmp_path):
    ok, res, c, ref, inv = _first_episode(20, ["plant.sensor.delay_samples=1"])
    assert inv.meta == {"delay_samples": 1}
    path = tmp_path / "inverse.h5"
    inv.save(path, kind="inverse")
    back = LLR.load(path)
    assert back.meta == {"delay_samples": 1}
    again = imitate(make_plant(c), ref, back, c, episodes=1, seed=3)  # auto: the file's delay
    assert again.delay == 1 and again.delay_estimate is None
    stated = load_config(CONFIG, ["plant.sensor.delay_samples=1", "inverse.delay=2"])
    with pytest.raises(InputError, match="learned with a delay of 1"):
        imitate(make_plant(stated), ref, back, stated, episodes=1, seed=3)
    back.meta.clear()
    with pytest.raises(InputError, match="does not say which delay"):
        imitate(make_plant(c), ref, back, c, episodes=1, seed=3)


def test_frozen_runs_under_a_delay_predict_the_state_and_match_one_by_one():
    ok, res, c, ref, inv = _first_episode(21, ["plant.sensor.delay_samples=2"])
    imitate(make_plant(c), ref, inv, c, episodes=4, seed=1)
    box = load_config(CONFIG, ["plant.sensor.delay_samples=2", "episode.initial.kind=box"])
    starts = initial_states(box, 6, seed=9)
    before = inv.inputs.copy()
    lock = imitate_frozen(lambda: make_plant(box), ref, inv, box, starts, seed=2)
    one = frozen_one_by_one(lambda: make_plant(box), ref, inv, box, starts, seed=2)
    np.testing.assert_array_equal(inv.inputs, before)  # frozen: nothing learned
    for a, b in zip(lock, one, strict=True):
        np.testing.assert_array_equal(a.u, b.u)
    crit = SuccessBands.from_config(box.success, box.system.state_names)
    up = [band_analysis(e, box.system.Ts, crit, box.system.periodic_mask)[0] for e in lock]
    assert sum(up) >= 5, up


def test_inverse_delay_is_checked_in_the_config():
    with pytest.raises(ConfigError, match="inverse.delay"):
        load_config(CONFIG, ["inverse.delay=soon"])
    with pytest.raises(ConfigError, match="inverse.delay"):
        load_config(CONFIG, ["inverse.delay=-1"])
    assert load_config(CONFIG, ["inverse.delay=2"]).inverse.delay == 2
    assert load_config(CONFIG).inverse.delay == "auto"


@pytest.mark.slow
def test_the_arm_loop_passes_with_a_late_sensor_estimated():
    """The tilted loop at one sample of delay (measured: seeds 5-12, 8 of 8 last episodes)."""
    import tempfile
    from pathlib import Path

    from mbi_cli import pipeline

    cfg = load_config("configs/edro.yaml", ["teacher.seed=8", "run.seed=8",
                                            "plant.sensor.delay_samples=1"])  # fmt: skip
    with tempfile.TemporaryDirectory() as d:
        out = pipeline.run_all(cfg, Path(d) / "run")
    assert out.imitation.result.delay == 1, out.imitation.result.message
    last = out.evaluation["arm"]["episodes"][-1]
    assert last["success"], last


def test_a_link_slower_than_a_period_is_reported_with_the_delay_learned():
    from mbi_cli.pipeline import link_warnings

    cfg = load_config(CONFIG)  # Ts 0.03 s
    assert link_warnings({"rtt_p99_s": 0.02}, cfg, 0) == []
    assert link_warnings({}, cfg, 0) == []  # no round trips measured (a simulator)
    (msg,) = link_warnings({"rtt_p99_s": 0.045}, cfg, 1)
    assert "p99 45.0 ms" in msg and "1.5 periods of 30 ms" in msg
    assert "a delay of 1 sample(s)" in msg and "inverse.delay: auto" in msg


def test_an_estimate_without_evidence_says_so_and_one_with_evidence_does_not():
    # the affine system's inputs explain its changes exactly: conclusive
    y0, y1, windows = _linear_system(1)
    est = estimate_delay(y0, y1, windows, [False, False])
    assert est.conclusive and est.p_value < 1e-6 and "weak evidence" not in est.describe()
    # changes that are pure noise, independent of the inputs: nothing explains them
    rng = np.random.default_rng(5)
    noise = rng.normal(size=y1.shape)
    weak = estimate_delay(y0, y0 + noise, windows, [False, False])
    assert not weak.conclusive and weak.p_value > 1e-3, weak
    assert "weak evidence" in weak.describe() and weak.as_dict()["p_value"] == weak.p_value


def test_heavy_noise_lengthens_the_bootstrap_until_the_delay_has_evidence():
    # teacher seed 61 with noise (0.02, 0.5): from 12 bootstrap transitions the estimate was 1
    # (no lag explained anything); the bootstrap now runs on until the inputs are significant
    noise = "plant.sensor.noise_std=[0.02,0.5]"
    _, res, c, *_ = _first_episode(61, [noise])
    assert res.delay == 0 and res.delay_estimate.conclusive, res.message
    assert c.inverse.bootstrap_steps < res.delay_estimate.transitions
    _, late, *_ = _first_episode(61, [noise, "plant.sensor.delay_samples=1"])
    assert late.delay == 1 and late.delay_estimate.conclusive, late.message
