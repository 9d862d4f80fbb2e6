"""A Gymnasium config names its environment and little else (issue 20): ``Ts`` is the
environment's ``dt``, the input limits its action space, the states the ``observation``
mapping's keys (periodic for ``atan2``), the file's own ``system`` keys win, and an
environment without ``dt`` still needs ``system.Ts`` (an error that says so)."""

from __future__ import annotations

import pytest

from mbi_cli.config import config_from_yaml_text, load_config
from mbi_cli.errors import ConfigError

from ..paths import ROOT

pytest.importorskip("gymnasium")


PENDULUM = """
plant:
  type: gymnasium
  env_id: Pendulum-v1
  observation: {theta: {atan2: [1, 0]}, theta_dot: 2}
teacher: {kind: pendulum_swing_up, duration_s: 5.0, start: {state: [3.14159, 0.0]}}
episode: {duration_s: 8.0, initial: {kind: state, state: [-3.14159, 0.0]}}
success: {kind: bands, bands: {theta: [-0.1, 0.1]}}
"""


def test_the_system_comes_from_the_environment():
    s = config_from_yaml_text(PENDULUM).system
    assert (s.name, s.Ts) == ("Pendulum-v1", 0.05)  # PendulumEnv.dt
    assert (s.u_low, s.u_high) == ((-2.0,), (2.0,))  # its action space Box(-2, 2, (1,))
    assert s.state_names == ("theta", "theta_dot")
    assert s.periodic == (True, False)  # theta is atan2(sin, cos)
    # the shipped, hand-written config declares the same system (but for names and units)
    full = load_config(ROOT / "configs" / "gym-pendulum.yaml").system
    assert (full.Ts, full.u_low, full.u_high, full.state_names, full.periodic) == (
        s.Ts, s.u_low, s.u_high, s.state_names, s.periodic,
    )  # fmt: skip


def test_the_file_s_own_system_keys_win():
    text = PENDULUM + "system: {u_low: [-1.0], u_high: [1.5], units: [rad, rad/s]}\n"
    s = config_from_yaml_text(text).system
    assert (s.u_low, s.u_high, s.units, s.Ts) == ((-1.0,), (1.5,), ("rad", "rad/s"), 0.05)
    # a Ts the environment does not step at is still refused (checked against dt)
    with pytest.raises(ConfigError, match=r"system.Ts.*dt = 0.05 s"):
        config_from_yaml_text(PENDULUM + "system: {Ts: 0.02}\n")


MOUNTAIN_CAR = """
plant: {type: gymnasium, env_id: MountainCarContinuous-v0, observation: null}
teacher: {kind: lqr, duration_s: 5.0, start: {state: [-0.5, 0.0]}, target: [0.45, 0.0]}
episode: {duration_s: 5.0}
success: {kind: bands, bands: {obs0: [0.45, 0.6]}, goal: terminated}
"""


def test_an_environment_without_dt_needs_ts_and_says_so():
    with pytest.raises(ConfigError, match=r"system.Ts: required.*has no dt"):
        config_from_yaml_text(MOUNTAIN_CAR)
    s = config_from_yaml_text(MOUNTAIN_CAR + "system: {Ts: 0.1}\n").system
    assert (s.Ts, s.u_low, s.u_high) == (0.1, (-1.0,), (1.0,))
    # observation: null reads every column: [position, velocity]
    assert (s.state_names, s.periodic) == (("obs0", "obs1"), (False, False))
    # states the file names are its own, and so is their periodicity (default: none)
    text = MOUNTAIN_CAR.replace("obs0: [0.45", "x: [0.45")
    named = config_from_yaml_text(text + "system: {Ts: 0.1, state_names: [x, v]}\n").system
    assert (named.state_names, named.periodic) == (("x", "v"), (False, False))


def test_a_stored_config_is_read_as_written_without_making_the_environment(tmp_path):
    from mbi_cli.core.registry import stored_config

    cfg = config_from_yaml_text(PENDULUM)
    with stored_config():  # as inside a file: nothing named there is made
        again = config_from_yaml_text(cfg.to_yaml())
    assert again.system == cfg.system
