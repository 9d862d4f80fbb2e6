"""``reference.preprocess.mode: auto`` and a velocity that is a finite difference of its
position (issue 17: auto read the arm's and Gymnasium's exact, differenced velocities as
noise, so their configs had to say ``off``): such a chain with an exact position is left as
recorded and reported; a noisy position, or a measured velocity, is conditioned as before;
the arm's and Pendulum-v1's references are the same under auto as under off."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli import steps
from mbi_cli.config import load_config
from mbi_cli.core.angles import wrap_angle
from mbi_cli.imitation.preprocess import chains_of, condition_states

from .test_preprocess import PAIR, TS, noisy, smooth_motion


def _differenced(kind: str, dtype=np.float64) -> np.ndarray:
    """A bang-bang motion's exact angle (full acceleration +-12 rad/s^2, switching every
    0.5 s, integrated finely) with its velocity differenced, as a simulator reports it."""
    fine = 30
    a = np.where((np.arange(300 * fine) // (15 * fine)) % 2 == 0, 12.0, -12.0)
    h = TS / fine
    v_fine = 1.0 + np.cumsum(a) * h
    p = (2.6 + np.cumsum(v_fine) * h)[::fine]  # the angle at each sample, through +-pi
    d = np.diff(p) / TS
    v = {"backward": np.r_[0.0, d], "forward": np.r_[d, d[-1]],
         "central": np.r_[d[0], (p[2:] - p[:-2]) / (2 * TS), d[-1]]}[kind]  # fmt: skip
    return np.column_stack([wrap_angle(p), v]).astype(dtype).astype(np.float64)


@pytest.mark.parametrize("kind", ["backward", "forward", "central"])
def test_a_differenced_velocity_of_an_exact_position_is_left_as_recorded(kind):
    z = _differenced(kind)
    out, info = condition_states(z, TS, PAIR)
    np.testing.assert_array_equal(out, z)  # bit for bit
    np.testing.assert_array_equal(info.noise_std, [0.0, 0.0])
    # reported where the rule decided: a central difference is close enough to the
    # instantaneous velocity that the first fit finds no noise at all
    assert info.differenced == ((1,) if kind != "central" else ())


def test_a_float32_observation_s_differenced_velocity_is_still_recognised():
    # Gymnasium's observations are float32: the difference holds to ~1e-6 of the rate
    z = _differenced("backward", np.float32)
    out, info = condition_states(z, TS, PAIR)
    assert info.differenced == (1,)
    np.testing.assert_array_equal(out, z)


def test_without_the_rule_the_same_chain_shows_velocity_noise(monkeypatch):
    # the case the rule exists for: the first fit calls the differencing noise
    from mbi_cli.imitation import preprocess

    monkeypatch.setattr(preprocess, "_differenced", lambda z, Ts: False)
    out, info = condition_states(_differenced("backward"), TS, PAIR)
    assert info.noise_std[0] == 0.0 and info.noise_std[1] > 0.0
    assert info.differenced == ()


def test_a_noisy_position_or_a_measured_velocity_is_conditioned_as_before():
    truth = smooth_motion()
    z = noisy(truth, (0.01, 0.0))  # noise on the angle, the velocity its difference
    p = np.unwrap(z[:, 0])
    z[:, 1] = np.r_[0.0, np.diff(p) / TS]
    _, info = condition_states(z, TS, PAIR)
    assert info.differenced == () and info.noise_std[0] > 0.005
    z = noisy(truth, (0.0, 0.05), seed=4)  # a measured velocity: not a difference
    _, info = condition_states(z, TS, PAIR)
    assert info.differenced == () and info.noise_std[1] > 0.02


def test_an_encoder_s_quantised_position_with_its_difference_is_conditioned_as_before(
    monkeypatch,
):
    from mbi_cli.imitation import preprocess

    z = _differenced("backward")
    quantum = 2 * np.pi / 1024
    p = np.round(np.unwrap(z[:, 0]) / quantum) * quantum
    z = np.column_stack([wrap_angle(p), np.r_[0.0, np.diff(p) / TS]])
    out, info = condition_states(z, TS, PAIR)
    monkeypatch.setattr(preprocess, "_differenced", lambda z, Ts: False)
    before, info_before = condition_states(z, TS, PAIR)
    assert info.differenced == ()
    np.testing.assert_array_equal(out, before)
    np.testing.assert_array_equal(info.noise_std, info_before.noise_std)


def test_a_position_alone_or_too_short_a_chain_is_unaffected():
    out, info = condition_states(_differenced("backward")[:2], TS, PAIR)
    assert info.differenced == ()
    single = chains_of(["x"], [True])
    _, info = condition_states(_differenced("backward")[:, :1], TS, single)
    assert info.differenced == ()


@pytest.mark.parametrize("config", ["edro", "gym-pendulum"])
def test_auto_gives_the_reference_off_gives_for_exact_simulators(config):
    pytest.importorskip("gymnasium") if config.startswith("gym") else None
    cfg = load_config(config, ["teacher.seed=3"])
    demos = steps.record(cfg)
    auto, rep = steps.fit_reference(demos, load_config(config, [
        "teacher.seed=3", "reference.preprocess.mode=auto"]))  # fmt: skip
    off, _ = steps.fit_reference(demos, load_config(config, [
        "teacher.seed=3", "reference.preprocess.mode=off"]))  # fmt: skip
    np.testing.assert_array_equal(auto.inputs, off.inputs)
    np.testing.assert_array_equal(auto.outputs, off.outputs)
    names = cfg.system.state_names
    found = {names[j] for d in rep.conditioning.demos for j in d.differenced}
    assert found == {n for n in names if n.endswith("_dot")}
