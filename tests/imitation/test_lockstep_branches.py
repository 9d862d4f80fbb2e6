"""Lockstep evaluation where its episodes part ways: sensor noise seeded per episode, a plant
that ends its episode early, a plant whose link fails mid-episode, and the inverse model
searched through its index. Each lockstep episode must equal, bit for bit, the same episode
run alone through the loop (``frozen_one_by_one``), and the known answers below."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.core.episode import DEADLINE_MISS
from mbi_cli.errors import PlantError
from mbi_cli.imitation.lockstep import frozen_one_by_one, imitate_frozen, plant_seed
from mbi_cli.imitation.loop import episode_steps, imitate, initial_states
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.llr import LLR
from mbi_cli.plants import make_plant, record_demos

CONFIG = "configs/pendulum.yaml"
NOISY = ["episode.initial.kind=box", "plant.sensor.noise_std=[0.01,0.1]"]
KEEP = np.uint8(0xFF ^ DEADLINE_MISS)  # a deadline miss depends on the machine's load
SEED = 3


class Scripted:
    """A real pendulum whose episode ends (``info["done"]``) after step ``done_at``, or
    whose link fails (PlantError) on step ``fail_at``; both counted from 1 after a reset."""

    def __init__(self, plant, done_at: int | None = None, fail_at: int | None = None):
        self._plant, self.done_at, self.fail_at = plant, done_at, fail_at
        self.steps = 0

    def __getattr__(self, name):
        return getattr(self._plant, name)

    def reset(self, *, seed=None, state=None):
        self.steps = 0
        return self._plant.reset(seed=seed, state=state)

    def step(self, u):
        self.steps += 1
        if self.steps == self.fail_at:
            raise PlantError(f"link lost at step {self.steps}")
        s, info = self._plant.step(u)
        if self.steps == self.done_at:
            info = {**info, "done": True}
        return s, info


@pytest.fixture(scope="module")
def models():
    cfg = load_config(CONFIG)
    ref = fit_reference(record_demos(cfg), cfg)
    inv = new_inverse(cfg)
    imitate(make_plant(cfg), ref, inv, cfg, episodes=3, seed=0)
    return load_config(CONFIG, NOISY), ref, inv


def _factory(cfg, script: list[dict]):
    """Makes the plants of episodes 0, 1, ... in turn, episode k scripted by ``script[k]``
    (lockstep and the loop both make them in episode order)."""
    count = itertools.count()
    return lambda: Scripted(make_plant(cfg), **script[next(count)])


def _same(a, b):
    assert a.index == b.index and a.interrupted == b.interrupted and a.info == b.info
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.desired, b.desired)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.flags & KEEP, b.flags & KEEP)
    np.testing.assert_array_equal(a.memory_size, b.memory_size)
    np.testing.assert_array_equal(a.t, b.t)


def _both(cfg, ref, inv, script, starts):
    lock = imitate_frozen(_factory(cfg, script), ref, inv, cfg, starts, seed=SEED)
    one = frozen_one_by_one(_factory(cfg, script), ref, inv, cfg, starts, seed=SEED)
    assert len(lock) == len(one) == len(script)
    for a, b in zip(lock, one, strict=True):
        _same(a, b)
    return lock


def test_each_episode_has_its_own_sensor_noise(models):
    cfg, ref, inv = models
    starts = initial_states(cfg, 3, seed=7)
    starts[1] = starts[0]  # same true start: only the noise tells episodes 0 and 1 apart
    lock = _both(cfg, ref, inv, [{}] * 3, starts)
    assert not np.array_equal(lock[0].state[0], lock[1].state[0])
    for k, ep in enumerate(lock):  # the known answer: noise seeded with plant_seed(SEED, k)
        plant = make_plant(cfg)
        plant.reset(seed=plant_seed(SEED, k))
        s0, _ = plant.reset(state=starts[k])
        np.testing.assert_array_equal(ep.state[0], s0)
        s1, _ = plant.step(ep.u[0])
        np.testing.assert_array_equal(ep.state[1], s1)


def test_a_plant_that_ends_or_fails_ends_only_its_own_episode(models):
    cfg, ref, inv = models
    n = episode_steps(cfg)
    script = [{}, {"done_at": 10}, {"fail_at": 20}, {"done_at": n}, {"done_at": 1},
              {"fail_at": 1}, {}]  # fmt: skip
    lock = _both(cfg, ref, inv, script, initial_states(cfg, len(script), seed=11))
    assert [ep.n_steps for ep in lock] == [n, 10, 19, n, 1, 0, n]
    assert [ep.interrupted for ep in lock] == [False, False, True, False, False, True, False]
    assert [ep.info for ep in lock] == [
        {}, {"plant_done": True}, {"plant_error": "link lost at step 20"}, {},
        {"plant_done": True}, {"plant_error": "link lost at step 1"}, {},
    ]  # fmt: skip


def test_the_index_path_gives_the_loop_and_the_scan(models):
    cfg, ref, inv = models
    kd = LLR(**{**inv.hyperparameters(), "index": "kdtree"}).adopt_memory(inv)
    assert inv._ix() is None and kd._ix() is not None  # the scan here, the index there
    script = [{}, {"done_at": 15}, {}, {"fail_at": 30}, {}]
    starts = initial_states(cfg, len(script), seed=5)
    lock = _both(cfg, ref, kd, script, starts)
    scan = imitate_frozen(_factory(cfg, script), ref, inv, cfg, starts, seed=SEED)
    for a, b in zip(lock, scan, strict=True):
        _same(a, b)
    assert len({ep.state[-1].tobytes() for ep in lock}) == len(script)
