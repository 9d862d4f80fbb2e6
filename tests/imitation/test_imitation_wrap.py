"""Algorithm 3 on the pendulum from states either side of the seam at +-pi, against the
numpy oracle.

Hanging down, alpha = pi and alpha = -pi are the same point, and the demonstrations start
there on both sides. Every step of the imitation loop must be what Algorithm 3 computes with
the literal numpy LLR of ``tests/llr_oracle.py`` (wrapped metric, wrapped state changes),
replayed on the logged states: the desired state from the reference model fitted to the
demonstrations, and, after the bootstrap, the input from an inverse model that learned the
same transitions in the same order. A metric that does not wrap picks other neighbours near
the seam, so the desired states there differ.
"""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.core.episode import BOOTSTRAP
from mbi_cli.imitation.choose import with_ridge
from mbi_cli.imitation.loop import imitate
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.plants import make_plant, record_demos

from ..llr_oracle import OracleLLR

CONFIG = "configs/pendulum.yaml"
STARTS = np.array([[np.pi - 0.05, 0.0], [-np.pi + 0.05, 0.0], [np.pi - 0.1, 1.5],
                   [-np.pi + 0.1, -1.5]])  # fmt: skip


def _wrap(v):
    return (v + np.pi) % (2 * np.pi) - np.pi


def _wrap_change(d):
    return np.array([_wrap(d[0]), d[1]])


def _oracle(d_in, d_out, section, periodic, n_max=None):
    return OracleLLR(d_in, d_out, section.k, section.weights, periodic, n_max,
                     getattr(section, "gamma", 0.9), getattr(section, "adjust", False),
                     section.guard, ridge=section.ridge, rcond=section.rcond)  # fmt: skip


@pytest.fixture(scope="module")
def setup():
    cfg = load_config(CONFIG)
    demos = record_demos(cfg)
    ref = fit_reference(demos, cfg)
    cfg = with_ridge(cfg, ref.ridge)  # the oracle is built with the ridge auto chose
    inv = new_inverse(cfg)
    res = imitate(make_plant(cfg), ref, inv, cfg, episodes=len(STARTS), seed=0, initial=STARTS)
    return cfg, demos, res


def test_demonstrations_and_imitation_cross_the_seam(setup):
    """The case is real: samples lie on both sides of +-pi, and so do the runs' states."""
    _, demos, res = setup
    alpha0 = np.array([d.state[0, 0] for d in demos])
    assert (alpha0 > 3.0).any() and (alpha0 < -3.0).any()
    for ep, start in zip(res.episodes, STARTS, strict=True):
        np.testing.assert_allclose(ep.state[0], start, atol=1e-12)
        near = ep.state[:, 0][np.abs(ep.state[:, 0]) > 2.5]
        assert (near > 0).any() and (near < 0).any()  # swung through the seam


def test_each_step_is_algorithm_3_with_the_oracle(setup):
    cfg, demos, res = setup
    per = [True, False]
    o_ref = _oracle(2, 2, cfg.reference, per)
    for d in demos:  # every transition s_t -> wrap(s_t+1 - s_t), in order
        for s, s_next in zip(d.state[:-1], d.state[1:], strict=True):
            o_ref.samples.append({"id": o_ref.next_id, "x": s.copy(),
                                  "y": np.array([_wrap(s_next[0] - s[0]), s_next[1] - s[1]]),
                                  "eps": 0.0})  # fmt: skip
            o_ref.next_id += 1
    o_inv = _oracle(4, 1, cfg.inverse, per + [False, False], n_max=cfg.inverse.n_max)
    u_low, u_high = cfg.system.u_low[0], cfg.system.u_high[0]
    checked = 0
    for ep in res.episodes:
        prev = None
        for t in range(ep.n_steps):
            s, at = ep.state[t], f"episode {ep.index}, step {t}"
            ds = o_ref.predict(s)
            want_des = np.array([_wrap(s[0] + ds[0]), s[1] + ds[1]])
            np.testing.assert_allclose(ep.desired[t], want_des, rtol=0, atol=1e-9, err_msg=at)
            if not ep.flags[t] & BOOTSTRAP:  # the query sees the memory before this learning
                u = np.clip(o_inv.predict(np.concatenate([s, ds])), u_low, u_high)
                np.testing.assert_allclose(ep.u[t], u, rtol=0, atol=1e-8, err_msg=at)
                checked += 1
            if prev is not None:
                o_inv.learn(np.concatenate([prev, _wrap_change(s - prev)]), ep.u[t - 1])
            prev = s
        o_inv.learn(np.concatenate([prev, _wrap_change(ep.state[-1] - prev)]), ep.u[-1])
    assert checked > 0.8 * sum(ep.n_steps for ep in res.episodes)


def test_the_pendulum_swings_up_from_either_side(setup):
    _, _, res = setup
    for ep in res.episodes:
        assert np.all(np.abs(ep.state[-34:, 0]) <= 0.1), f"episode {ep.index} not upright"
