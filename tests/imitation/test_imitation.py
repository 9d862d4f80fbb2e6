"""Algorithm 3 on the simulated pendulum: it really swings up, and learning carries over."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.core.episode import BOOTSTRAP, NOT_LEARNED
from mbi_cli.imitation.loop import imitate
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.llr import LLR
from mbi_cli.plants import make_plant, record_demos
from mbi_cli.plants.pendulum.sim import Pendulum

CONFIG = "configs/pendulum.yaml"


def _upright(ep, Ts=0.03, tol=0.1, hold_s=1.0) -> bool:
    alpha = np.abs(ep.state[1:, 0])
    return bool(np.all(alpha[-int(round(hold_s / Ts)) :] <= tol))


@pytest.fixture(scope="module")
def setup():
    cfg = load_config(CONFIG)
    return cfg, fit_reference(record_demos(cfg), cfg)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_first_episode_from_hanging_rest_swings_up(setup, seed):
    cfg, ref = setup
    inv = new_inverse(cfg)
    res = imitate(make_plant(cfg), ref, inv, cfg, episodes=1, seed=seed)
    ep = res.episodes[0]
    assert ep.state[0, 0] == pytest.approx(-np.pi) and ep.state[0, 1] == 0.0
    assert np.count_nonzero(ep.flags & BOOTSTRAP) == cfg.inverse.bootstrap_steps
    assert _upright(ep)


def test_after_ten_episodes_random_states_succeed(setup, tmp_path):
    cfg, ref = setup
    inv = new_inverse(cfg)
    plant = make_plant(cfg)
    first = imitate(plant, ref, inv, cfg, episodes=10, seed=0)
    assert sum(_upright(e) for e in first.episodes) >= 9
    assert len(inv) == cfg.inverse.n_max
    inv.save(tmp_path / "inverse.h5", kind="inverse")

    uni = load_config(CONFIG, ["episode.initial.kind=box"])
    res = imitate(plant, ref, inv, uni, episodes=200, seed=123)
    starts = np.array([e.state[0] for e in res.episodes])
    assert starts[:, 0].min() < -2.5 and starts[:, 0].max() > 2.5
    assert np.abs(starts[:, 1]).max() > 8
    rate = np.mean([_upright(e) for e in res.episodes])
    assert rate >= 0.98

    # the saved model, reloaded, is competent from the first step: no bootstrap, swings up
    reloaded = LLR.load(tmp_path / "inverse.h5")
    again = imitate(plant, ref, reloaded, cfg, episodes=1, seed=5)
    assert not (again.episodes[0].flags & BOOTSTRAP).any()
    assert _upright(again.episodes[0])


def test_keyboard_interrupt_keeps_what_was_done(setup):
    cfg, ref = setup
    inv = new_inverse(cfg)
    calls = {"n": 0}

    def on_step(ep, t, err, mem):
        calls["n"] += 1
        if ep == 1 and t > 0.5:
            raise KeyboardInterrupt

    res = imitate(make_plant(cfg), ref, inv, cfg, episodes=3, seed=0, on_step=on_step)
    assert res.interrupted and len(res.episodes) == 2
    last = res.episodes[-1]
    assert last.interrupted and 0 < last.n_steps < 40
    assert last.state.shape == (last.n_steps + 1, 2)
    assert len(inv) > 0 and "interrupted" in res.message


class _FlakyLink(Pendulum):
    """The simulated pendulum behind a link that loses every 7th state frame (as a serial
    plant reports it) and reports a per-step number, as the arm's contact force."""

    def step(self, u):
        s, info = super().step(u)
        self._k = getattr(self, "_k", 0) + 1
        info["not_learned"] = self._k % 7 == 0
        info["state_age_s"] = 0.001 * (self._k % 3)
        return s, info


def test_lost_frames_are_not_learned_from_and_extras_are_logged(setup, tmp_path):
    cfg, ref = setup
    plant = _FlakyLink(cfg.plant.params, Ts=cfg.system.Ts)
    inv = new_inverse(cfg)
    res = imitate(plant, ref, inv, cfg, episodes=2, seed=0)
    eps = res.episodes
    lost = sum(int(np.count_nonzero(e.flags & NOT_LEARNED)) for e in eps)
    assert lost == sum(e.n_steps for e in eps) // 7
    assert inv.n_inserted == sum(e.n_steps for e in eps) - lost  # one sample per transition
    assert set(eps[0].extras) == {"state_age_s"}
    np.testing.assert_allclose(eps[0].extras["state_age_s"][:3], [0.001, 0.002, 0.0])
    from mbi_cli.io.runs import RunLog, read_run, write_run

    write_run(tmp_path / "run.h5", RunLog.from_config(cfg, eps))
    back = read_run(tmp_path / "run.h5")
    np.testing.assert_array_equal(
        back.episodes[1].extras["state_age_s"], eps[1].extras["state_age_s"]
    )
