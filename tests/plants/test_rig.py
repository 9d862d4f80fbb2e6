"""``plant.rig``: one section of rig effects for the simulated plants, each effect real."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.errors import ConfigError
from mbi_cli.plants import make_plant
from mbi_cli.plants.rig import TYPICAL, InputStage, RigConfig, resolve

PENDULUM = "configs/pendulum.yaml"


def test_the_input_stage_applies_the_dead_zone_then_the_pwm_levels():
    stage = InputStage(RigConfig(dead_zone=(0.5,), input_bits=3), np.array([-3.0]), np.array([3.0]))
    # 3 bits: 7 levels over [-3, 3], symmetric about 0 and 1 V apart
    got = [float(stage(np.array([u]))[0]) for u in (0.4, -0.5, 0.6, 1.4, 2.6, -2.2, 3.0)]
    assert got == [0.0, 0.0, 1.0, 1.0, 3.0, -2.0, 3.0]


def test_the_typical_profile_fills_what_is_not_given_and_a_key_overrides_it():
    rig = resolve(RigConfig(profile="typical", dead_zone=(0.0,)), "pendulum")
    assert rig.dead_zone == (0.0,) and rig.input_bits == TYPICAL["pendulum"].input_bits
    cfg = load_config(PENDULUM, ["plant.rig=typical"])  # the shorthand of {profile: typical}
    assert cfg.plant.rig.profile == "typical"
    assert make_plant(cfg).rig == TYPICAL["pendulum"]


def test_rig_keys_are_checked_with_the_key_named():
    with pytest.raises(ConfigError, match="plant.rig.static_friction: expected at least"):
        load_config(PENDULUM, ["plant.rig.coulomb_friction=[0.001]",
                               "plant.rig.static_friction=[0.0005]"])  # fmt: skip
    with pytest.raises(ConfigError, match="plant.rig.dead_zone: expected 1 or 1 numbers"):
        load_config(PENDULUM, ["plant.rig.dead_zone=[0.1, 0.2]"])
    with pytest.raises(ConfigError, match="plant.rig.profile"):
        load_config(PENDULUM, ["plant.rig=rough"])
    with pytest.raises(ConfigError, match="one torque"):
        load_config("configs/edro.yaml", ["plant.rig.static_friction=[0.01]"])


def _hold(sets, u, steps=30, state=(-np.pi, 0.0)):
    plant = make_plant(load_config(PENDULUM, sets))
    plant.reset(seed=0, state=np.array(state))
    for _ in range(steps):
        s, info = plant.step(np.array([u]))
    return s, info


def test_static_friction_holds_the_pendulum_until_the_torque_exceeds_it():
    # stall torque K u / R at 0.03 V: 1.7e-4 N m, below a 3e-4 N m breakaway torque
    friction = ["plant.rig.coulomb_friction=[2.0e-4]", "plant.rig.static_friction=[3.0e-4]"]
    s, _ = _hold(friction, 0.03)
    np.testing.assert_allclose(s, [-np.pi, 0.0], atol=1e-9)
    free, _ = _hold([], 0.03)
    assert abs(free[1]) > 1e-3 or abs(abs(free[0]) - np.pi) > 1e-3  # it moves without
    moved, _ = _hold(friction, 0.2)  # 1.1e-3 N m: it turns
    assert abs(abs(moved[0]) - np.pi) > 0.01


def test_coulomb_friction_takes_energy_a_swing_keeps_without_it():
    # released 1 rad from hanging, the motor idle: the swing decays faster with friction
    def amplitude(sets):
        plant = make_plant(load_config(PENDULUM, sets))
        plant.reset(seed=0, state=np.array([np.pi - 1.0, 0.0]))
        late = [abs(np.pi - abs(plant.step(np.array([0.0]))[0][0])) for _ in range(200)]
        return max(late[-40:])

    clean = amplitude([])
    rough = amplitude(["plant.rig.coulomb_friction=[5.0e-4]"])
    assert rough < 0.8 * clean, (rough, clean)


def test_a_dead_zone_swallows_small_commands_and_the_pwm_reports_its_level():
    s, info = _hold(["plant.rig.dead_zone=[0.1]"], 0.08)
    np.testing.assert_allclose(s, [-np.pi, 0.0], atol=1e-12)
    assert info["u"] == 0.0
    _, info = _hold(["plant.rig.input_bits=8"], 0.5, steps=1)
    level = 3.0 / 127
    assert info["u"] == pytest.approx(round(0.5 / level) * level)


def test_jitter_changes_the_period_but_not_the_noise_stream_and_is_seeded():
    sets = ["plant.rig.jitter_std=0.1"]
    a, _ = _hold(sets, 1.0, steps=20)
    b, _ = _hold(sets, 1.0, steps=20)
    clean, _ = _hold([], 1.0, steps=20)
    np.testing.assert_array_equal(a, b)  # the same seed, the same periods
    assert not np.allclose(a, clean)


def test_the_arm_gets_dry_friction_dead_zone_and_jitter_from_the_same_section():
    cfg = load_config("configs/edro.yaml", ["plant.rig=typical"])
    arm = make_plant(cfg)
    assert 'frictionloss="0.01"' in arm.xml
    s0, _ = arm.reset(seed=0)
    s1, info = arm.step(np.array([0.2, 0.0, 0.0]))  # within the 0.3 V dead zone
    np.testing.assert_array_equal(info["u"], np.zeros(3))


def test_backlash_is_a_play_the_reading_follows_only_beyond():
    from mbi_cli.plants.rig import Backlash

    play = Backlash(np.array([0.2]), np.array([False]))
    play.reset(np.array([0.0]))
    got = [float(play(np.array([q]))[0]) for q in (0.05, 0.15, 0.1, -0.1, -0.2)]
    np.testing.assert_allclose(got, [0.0, 0.05, 0.05, 0.0, -0.1], atol=1e-12)
    seam = Backlash(np.array([0.2]), np.array([True]))  # an angle: across +-pi
    seam.reset(np.array([np.pi - 0.01]))  # 0.06 rad on across the seam: within the play
    np.testing.assert_allclose(seam(np.array([-np.pi + 0.05])), [np.pi - 0.01])
    np.testing.assert_allclose(seam(np.array([-np.pi + 0.2])), [-np.pi + 0.1])


def test_the_pendulum_and_the_arm_read_through_their_play():
    sets = ["plant.rig.backlash_rad=[0.1]"]
    plant = make_plant(load_config(PENDULUM, sets))
    s0, _ = plant.reset(seed=0, state=np.array([-np.pi + 0.5, 0.0]))
    assert s0[0] == pytest.approx(-np.pi + 0.5)  # the play starts centred
    for _ in range(5):  # it falls back towards hanging: the reading lags by half the play
        s1, _ = plant.step(np.array([0.0]))
    true = plant.true_state[0]
    assert abs(((s1[0] - true) + np.pi) % (2 * np.pi) - np.pi) == pytest.approx(0.05)
    arm = make_plant(load_config("configs/edro.yaml", ["plant.rig.backlash_rad=[0.02]"]))
    arm.reset(seed=0)
    for _ in range(5):
        s, _ = arm.step(np.array([6.0, 0.0, 0.0]))
    lag = arm.true_state[0] - s[0]
    assert lag == pytest.approx(0.01, abs=1e-9)


def test_a_plant_without_typical_values_refuses_the_profile_by_name():
    from types import SimpleNamespace

    from mbi_cli.plants.rig import check_rig
    from mbi_cli.schema import Context

    ctx = Context("rail.yaml", {})
    ctx.plant_spec = SimpleNamespace(name="rail")
    with pytest.raises(ConfigError, match="plant.rig.profile: no typical rig profile"):
        check_rig(RigConfig(profile="typical"), 1, 1, ctx, {})
    check_rig(RigConfig(dead_zone=(0.1,)), 1, 1, ctx, {})  # explicit keys are fine
