"""Lockstep evaluation from a frozen model: episode k is exactly the one-by-one episode k."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.core.episode import DEADLINE_MISS, GUARD, SATURATED
from mbi_cli.errors import InputError
from mbi_cli.imitation.lockstep import frozen_one_by_one, imitate_frozen, plant_seed
from mbi_cli.imitation.loop import episode_steps, imitate, initial_states
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.llr import reference_step
from mbi_cli.plants import make_plant, record_demos

CONFIG = "configs/pendulum.yaml"
N = 8
KEEP = np.uint8(0xFF ^ DEADLINE_MISS)  # every flag but the deadline miss


@pytest.fixture(scope="module")
def setup():
    cfg = load_config(CONFIG)
    box = load_config(CONFIG, ["episode.initial.kind=box"])
    ref = fit_reference(record_demos(cfg), cfg)
    inv = new_inverse(cfg)
    imitate(make_plant(cfg), ref, inv, cfg, episodes=3, seed=0)
    starts = initial_states(box, N, seed=7)
    lock = imitate_frozen(lambda: make_plant(box), ref, inv, box, starts, seed=3)
    return box, ref, inv, starts, lock


def _memory(model):
    return model.inputs, model.outputs, model.relevance, model.ids, model.n_inserted


def _same_episode(a, b):
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.desired, b.desired)
    np.testing.assert_array_equal(a.u, b.u)
    # a deadline miss depends on the machine's load, not on the models
    np.testing.assert_array_equal(a.flags & KEEP, b.flags & KEEP)
    np.testing.assert_array_equal(a.memory_size, b.memory_size)
    np.testing.assert_array_equal(a.t, b.t)
    assert a.index == b.index and a.interrupted == b.interrupted


def test_lockstep_equals_the_loop_one_episode_at_a_time(setup):
    cfg, ref, inv, starts, lock = setup
    before = _memory(inv)
    one = frozen_one_by_one(lambda: make_plant(cfg), ref, inv, cfg, starts, seed=3)
    assert len(lock) == len(one) == N
    for a, b in zip(lock, one, strict=True):
        assert a.n_steps == episode_steps(cfg)
        np.testing.assert_array_equal(a.state[0], b.state[0])
        _same_episode(a, b)
    for x, y in zip(before, _memory(inv), strict=True):  # frozen: nothing learned
        np.testing.assert_array_equal(x, y)
    # the episodes differ from one another and the flags are exercised
    assert len({ep.state[-1].tobytes() for ep in lock}) == N
    assert any(np.any(ep.flags & SATURATED) for ep in lock)


def test_lockstep_equals_a_plain_model_query_loop(setup):
    # reference_step + inverse.predict_with_info + clip + Pendulum.step, written out
    cfg, ref, inv, starts, lock = setup
    sys_ = cfg.system
    lo, hi = np.asarray(sys_.u_low, float), np.asarray(sys_.u_high, float)
    for k, ep in enumerate(lock):
        plant = make_plant(cfg)
        plant.reset(seed=plant_seed(3, k))
        s, _ = plant.reset(state=starts[k])
        for t in range(ep.n_steps):
            ds, desired, g_ref = reference_step(ref, s)
            u, g_inv = inv.predict_with_info(np.concatenate([s, ds]))
            ua = np.minimum(np.maximum(u, lo), hi)
            flag = (GUARD if g_ref or g_inv else 0) | (SATURATED if np.any(ua != u) else 0)
            np.testing.assert_array_equal(ep.desired[t], desired)
            np.testing.assert_array_equal(ep.u[t], ua)
            assert ep.flags[t] & KEEP == flag
            s, _ = plant.step(ua)
            np.testing.assert_array_equal(ep.state[t + 1], s)


def test_first_step_equals_the_learning_loop(setup):
    # imitate (learning on, on a copy) learns nothing before its first input: step 0 agrees
    cfg, ref, inv, starts, lock = setup
    for k in range(2):
        res = imitate(make_plant(cfg), ref, copy.deepcopy(inv), cfg, episodes=1, seed=3,
                      initial=starts[k : k + 1])  # fmt: skip
        ep = res.episodes[0]
        np.testing.assert_array_equal(ep.state[:2], lock[k].state[:2])
        np.testing.assert_array_equal(ep.desired[0], lock[k].desired[0])
        np.testing.assert_array_equal(ep.u[0], lock[k].u[0])


def test_one_episode_and_a_list_of_states(setup):
    cfg, ref, inv, starts, lock = setup
    single = imitate_frozen(lambda: make_plant(cfg), ref, inv, cfg, starts[2:3].tolist(), seed=3)
    assert len(single) == 1 and single[0].index == 0
    _same_episode(single[0], dataclasses.replace(lock[2], index=0))


@pytest.mark.parametrize(
    "bad, words",
    [
        (np.zeros(2), "shape (N, 2)"),
        (np.zeros((3, 3)), "shape (N, 2)"),
        (np.zeros((0, 2)), "N >= 1"),
        (np.array([[0.0, np.nan]]), "NaN"),
    ],
)
def test_bad_initial_states_are_refused(setup, bad, words):
    cfg, ref, inv, _, _ = setup
    with pytest.raises(InputError, match="initial_states") as err:
        imitate_frozen(lambda: make_plant(cfg), ref, inv, cfg, bad, seed=0)
    assert words in str(err.value)


def test_models_that_cannot_run_frozen_are_refused(setup):
    cfg, ref, inv, starts, _ = setup
    with pytest.raises(InputError, match="at least"):
        imitate_frozen(lambda: make_plant(cfg), ref, new_inverse(cfg), cfg, starts, seed=0)
    with pytest.raises(InputError, match="inverse: maps"):
        imitate_frozen(lambda: make_plant(cfg), ref, ref, cfg, starts, seed=0)
