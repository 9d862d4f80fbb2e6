"""The exact samples Algorithm 3 learns: ``[s_{t-1}, wrap(s_t - s_{t-1})] -> u_{t-1}``.

The inverse model runs without sample adjustment and with room for every sample, so its
memory, in insertion order, is exactly the list of what the loop learned. That list must be
every transition of the run log whose frame was not lost, in time order, built from the
logged states and applied inputs: the bootstrap steps (random inputs), the steps under the
inverse model, the last transition of each episode (learned after the loop) and the
transitions right after a lost frame.
"""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.core.episode import BOOTSTRAP, NOT_LEARNED
from mbi_cli.imitation.loop import imitate
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.plants import record_demos
from mbi_cli.plants.pendulum.sim import Pendulum

CONFIG = "configs/pendulum.yaml"
N_STEPS = 50  # 1.5 s per episode
LOST_AT = {3, 4, 20, N_STEPS - 1, N_STEPS + 10}  # global step numbers whose frame is lost


class _LosesFrames(Pendulum):
    """The simulated pendulum behind a link that loses the frames of chosen steps (as a
    serial plant reports them: the state is still returned, marked ``not_learned``)."""

    def step(self, u):
        s, info = super().step(u)
        self._k = getattr(self, "_k", -1) + 1
        info["not_learned"] = self._k in LOST_AT
        return s, info


def _wrap(v: np.ndarray) -> np.ndarray:
    return (v + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def run():
    overrides = ["inverse.adjust=false", f"episode.duration_s={N_STEPS * 0.03}"]
    cfg = load_config(CONFIG, overrides)
    ref = fit_reference(record_demos(cfg), cfg)
    inv = new_inverse(cfg)
    plant = _LosesFrames(cfg.plant.params, Ts=cfg.system.Ts)
    res = imitate(plant, ref, inv, cfg, episodes=2, seed=0)
    return cfg, res, inv


def test_the_loop_learns_each_kept_transition_once_in_order(run):
    cfg, res, inv = run
    want_x, want_u, where = [], [], []
    for ep in res.episodes:
        assert ep.n_steps == N_STEPS
        for t in range(ep.n_steps):
            if ep.flags[t] & NOT_LEARNED:
                continue
            s, s_next = ep.state[t], ep.state[t + 1]
            d = s_next - s
            d[0] = _wrap(d[0])  # alpha is periodic
            want_x.append(np.concatenate([s, d]))
            want_u.append(ep.u[t])
            where.append((ep.index, t))
    order = np.argsort(inv.ids)
    got_x, got_u = inv.inputs[order], inv.outputs[order]
    assert len(got_x) == len(want_x) == 2 * N_STEPS - len(LOST_AT)
    for i, (e, t) in enumerate(where):
        np.testing.assert_allclose(got_x[i], want_x[i], rtol=0, atol=1e-12,
                                   err_msg=f"sample {i}: episode {e}, step {t}")  # fmt: skip
        np.testing.assert_array_equal(got_u[i], want_u[i], err_msg=f"episode {e}, step {t}")


def test_the_run_covers_the_cases_that_matter(run):
    """What the first test compares includes bootstrap steps, lost frames (during the
    bootstrap, mid-episode and on an episode's last step), episode ends and a seam crossing."""
    cfg, res, inv = run
    first, second = res.episodes
    boot = np.flatnonzero(first.flags & BOOTSTRAP)
    # two lost frames in the bootstrap lengthen it by two steps
    assert boot.tolist() == list(range(cfg.inverse.bootstrap_steps + 2))
    lost = [np.flatnonzero(ep.flags & NOT_LEARNED).tolist() for ep in res.episodes]
    assert lost == [[3, 4, 20, N_STEPS - 1], [10]]
    assert not (second.flags & BOOTSTRAP).any()
    # the first episode's last transition is lost, the second's is learned after the loop
    assert len(inv) == inv.n_inserted == 2 * N_STEPS - len(LOST_AT)
    # alpha crossed +-pi in learned transitions: the wrap of the change is exercised
    crossed = [
        t for ep in res.episodes for t in range(ep.n_steps)
        if abs(ep.state[t + 1, 0] - ep.state[t, 0]) > np.pi and not ep.flags[t] & NOT_LEARNED
    ]  # fmt: skip
    assert crossed
