"""A state that does not follow the reference gets random inputs until it moves
(``inverse.stuck_s``, :mod:`mbi_cli.imitation.stuck`)."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli import steps
from mbi_cli.config import load_config
from mbi_cli.core.episode import BOOTSTRAP
from mbi_cli.imitation.stuck import MIN_STEPS, StuckWatch
from mbi_cli.plants import make_plant

PERIODIC = np.array([True, False])


def watch(steps_: int = 3) -> StuckWatch:
    return StuckWatch(np.array([0.1, 1.0]), PERIODIC, steps_)


def test_a_state_asked_to_move_that_stays_put_counts_and_motion_resets_it():
    w = watch(3)
    s = np.array([1.0, 0.0])
    desired = np.array([1.5, 0.0])  # 5 typical steps asked of the first state
    assert w.update(None, s, desired) == 0  # nothing asked before the first step
    counts = [w.update(s, s, desired) for _ in range(4)]
    assert counts == [1, 2, 3, 4]
    assert w.exploring
    moved = s + np.array([0.1, 0.0])  # a fifth of what was asked: it follows
    assert w.update(s, moved, desired) == 0 and not w.exploring


def test_small_asks_a_tenth_followed_and_unwatched_states_do_not_count():
    w = watch(1)
    # the second state moves on by 0.5 each step (asked nothing): no stall of everything
    s0, s1, s2 = (np.array([0.0, 0.5 * t]) for t in range(3))
    w.update(None, s0, np.array([0.05, 0.5]))  # half a typical step asked: not a stuck ask
    assert w.update(s0, s1, np.array([0.5, 1.0])) == 0
    # 0.5 asked, 0.04 moved (under a tenth): stuck
    assert w.update(s1, s2 + np.array([0.04, 0.0]), np.array([0.5, 1.0])) == 1
    # a state that never changed in the demonstrations is not watched
    u = StuckWatch(np.array([0.0, 1.0]), PERIODIC, 1)
    u.update(None, s0, np.array([2.0, 0.5]))
    assert u.update(s0, s1, np.array([2.0, 1.0])) == 0


def test_changes_on_the_circle_are_wrapped():
    w = watch(1)
    s = np.array([np.pi - 0.01, 0.0])
    on = s + np.array([0.0, 0.5])  # the second state moves on
    across = np.array([-np.pi + 0.01, 0.0])  # 0.02 rad away across +-pi, not 2 pi - 0.02
    w.update(None, s, across)
    assert w.update(s, on, across) == 0  # 0.02 asked: under one typical step (0.1)


def test_amplitude_doubles_from_the_bootstraps_to_the_whole_range():
    w = watch(2)
    s, desired = np.zeros(2), np.array([1.0, 0.0])
    w.update(None, s, desired)
    amps = []
    for _ in range(5):
        w.update(s, s, desired)
        amps.append(w.amplitude(0.25) if w.exploring else None)
    assert amps == [None, 0.25, 0.5, 1.0, 1.0]


def test_from_reference_uses_the_median_demonstrated_change_range_and_seconds():
    inputs = np.array([[3.0, -1.0], [-3.0, 5.0], [0.0, 2.0]])
    outputs = np.array([[0.1, -2.0], [-0.3, 4.0], [0.2, 0.0]])
    w = StuckWatch.from_reference(inputs, outputs, PERIODIC, Ts=0.05, stuck_s=0.3)
    np.testing.assert_allclose(w.scale, [0.2, 2.0])
    np.testing.assert_array_equal(w.low, [-np.inf, -1.0])  # the angle: nowhere outside
    np.testing.assert_array_equal(w.high, [np.inf, 5.0])
    assert w.steps == 6
    coarse = StuckWatch.from_reference(inputs, outputs, PERIODIC, Ts=1.0, stuck_s=0.3)
    assert coarse.steps == MIN_STEPS  # one sample that did not follow may be a reversal


def test_inside_the_demonstrated_range_a_state_is_left_to_the_model_unless_all_stall():
    # an obstacle on the path stops a joint where the demonstrations went, while the other
    # joint moves on: no random pushes
    w = StuckWatch(np.array([0.1, 1.0]), np.array([False, False]), 1, np.array([0.0, -5.0]),
                   np.array([1.0, 5.0]))  # fmt: skip
    desired = np.array([0.9, 0.0])
    inside, outside = np.array([0.5, 0.0]), np.array([1.5, 0.0])
    step = np.array([0.0, 0.5])  # the other state moves
    w.update(None, inside, desired)
    assert w.update(inside, inside + step, desired) == 0
    w.update(None, outside, desired)
    assert w.update(outside, outside + step, desired) == 1
    # nothing moves at all while asked to move by a tenth of a typical step: a stall
    w.update(None, inside, inside + np.array([0.011, 0.0]))
    assert w.update(inside, inside, inside + np.array([0.011, 0.0])) == 1
    # asked for less than that: the reference's own resting point, not a stall
    w.update(None, inside, inside + np.array([0.009, 0.0]))
    assert w.update(inside, inside, inside + np.array([0.009, 0.0])) == 0


class StaysWhereItIs:
    """The simulated arm as a rig over a link that cannot reset it: every episode after the
    first begins where the last one ended (the real ``serial:`` plant does the same with
    the edro-legacy protocol; this runs the same physics without waiting for real time)."""

    def __init__(self, plant):
        self.plant, self.last = plant, None

    def __getattr__(self, name):
        return getattr(self.plant, name)

    def reset(self, *, seed=None, state=None):
        if self.last is None:  # the rig stands at the config's initial state at first
            self.last, _ = self.plant.reset(seed=seed, state=state)
        # as the serial plant says of a reset it could only read
        return self.last.copy(), {"saturated": False, "reset": "read"}

    def step(self, u):
        self.last, info = self.plant.step(u)
        return self.last, info


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 4])
def test_the_arm_that_fell_onto_its_stop_is_freed(seed):
    """EdRo, ``plant.rig: typical``, no resets: the bootstrap lets gravity pull the shoulder
    (delta) onto its stop (~1.5 rad, the demonstrations keep it in 0.03-0.41), where dry
    friction holds it whatever the learned inputs are. Without ``stuck_s`` it stays there
    for every episode (measured: seeds 1 and 4, 0 of 10 episodes pass); with it (``auto``,
    the default, acts since every reset was only read) the arm leaves the stop and the
    later episodes pass the loop's criterion (9 of 10 on both)."""
    runs = {}
    for stuck in ("auto", "null"):  # auto: on, since the plant says it could not reset
        cfg = load_config(
            "edro",
            ["plant.rig=typical", f"inverse.stuck_s={stuck}", f"run.seed={seed}",
             f"inverse.bootstrap.seed={seed}"],
        )  # fmt: skip
        demos = steps.record(cfg)
        ref, _ = steps.fit_reference(demos, cfg)
        plant = StaysWhereItIs(make_plant(cfg))
        run, _, res = steps.imitate(cfg, ref, plant=plant, episodes=4)
        ev = steps.evaluate(run, demos)
        runs[stuck] = (run, [bool(e.get("success")) for e in ev["episodes"]])
        if stuck == "null":
            assert res.explored == 0 and "inverse.stuck_s" not in res.message
        else:  # the run says what it did, and the shoulder is the joint it freed
            assert res.explored > 0 and "delta" in res.stuck_states, res.stuck_states
            assert "did not follow the reference, standing still (inverse.stuck_s)" in res.message
    off, passed_off = runs["null"]
    delta = [e.state[:, 2] for e in off.episodes[1:]]
    assert min(d.min() for d in delta) > 1.4, "without stuck_s the shoulder stays on its stop"
    assert not any(passed_off)
    assert not any(np.any(e.flags & BOOTSTRAP) for e in off.episodes[1:])
    on, passed_on = runs["auto"]
    # measured, episodes 1-4: 0111 on seed 1, 0011 on seed 4 (and 0111, 0011 on seeds 0, 6)
    assert sum(passed_on[1:]) >= 1, passed_on
    assert on.episodes[-1].state[:, 2].max() < 0.6  # back where the demonstrations are


@pytest.mark.slow
def test_auto_leaves_a_plant_that_resets_as_it_was():
    """In a simulator every episode starts from its initial state: ``auto`` does nothing there
    (the arm's shoulder falls onto its stop in the first episode's bootstrap here, and 0.3
    explores it)."""
    logs = {}
    for stuck in ("auto", "null", "0.3"):
        cfg = load_config("edro", [f"inverse.stuck_s={stuck}"])
        ref, _ = steps.fit_reference(steps.record(cfg), cfg)
        run, _, res = steps.imitate(cfg, ref, episodes=2)
        logs[stuck] = (np.concatenate([e.u for e in run.episodes]), res.explored)
    np.testing.assert_array_equal(logs["auto"][0], logs["null"][0])
    assert logs["auto"][1] == 0
    assert logs["0.3"][1] > 0 and not np.array_equal(logs["0.3"][0], logs["null"][0])
