"""check_plant (as Gymnasium's check_env): every registered plant passes it, the plant the
docs once showed (4 of the protocol's 10 attributes) does not, and each way a plant can break
what the loop relies on is named."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.core import registry
from mbi_cli.core.angles import wrap_angle
from mbi_cli.errors import PlantError
from mbi_cli.plants import make_plant
from mbi_cli.plants.check import check_plant

# a packaged config per built-in plant (gymnasium: a small classic-control environment)
CONFIGS = {"pendulum": "pendulum", "edro": "edro", "gymnasium": "gym-pendulum"}


def test_every_registered_plant_passes():
    assert set(CONFIGS) == set(registry.BUILTIN)  # a new plant needs a config here
    for name, config in CONFIGS.items():
        cfg = load_config(config)
        assert cfg.plant.type == name
        check_plant(make_plant(cfg), cfg)


@pytest.mark.parametrize(
    ("config", "sets"),
    [
        ("pendulum", ["plant.sensor.noise_std=[0.01, 0.1]", "plant.sensor.encoder_counts=512",
                      "plant.sensor.velocity=difference", "plant.sensor.velocity_filter_s=0.05",
                      "plant.sensor.delay_samples=2"]),
        ("edro", ["plant.sensor.noise_std=[0.01, 0.01, 0.01]", "plant.sensor.delay_samples=1"]),
        ("edro-obstacle", []),
        ("gym-reacher", []),
    ],
)  # fmt: skip
def test_the_plants_pass_with_their_sensors_and_variants_too(config, sets):
    cfg = load_config(config, sets)
    check_plant(make_plant(cfg), cfg)


class OldRail:  # docs/library.md's plant before check_plant: 4 of the 10 attributes
    n_state, n_input, periodic = 2, 1, np.zeros(2, bool)

    def __init__(self, Ts):
        self.Ts, self.c, self.s = Ts, 0.5, np.zeros(2)

    def reset(self, *, seed=None, state=None):
        self.s = np.array(state, float)
        return self.s, {}

    def step(self, u):
        u = float(np.clip(np.ravel(u)[0], -2, 2))
        x, v = self.s
        self.s = np.array([x + self.Ts * v, v + self.Ts * (u - self.c * v)])
        return self.s, {}


def test_the_docs_old_rail_is_told_which_attributes_it_lacks():
    with pytest.raises(PlantError) as exc:
        check_plant(OldRail(0.05))
    text = str(exc.value)
    assert text.startswith("OldRail: does not follow the Plant protocol")
    assert "missing attributes state_names, units, input_names, input_units, u_low, u_high" in text
    assert "it has 4 of the 10 the protocol declares: periodic, Ts, n_state, n_input" in text


class Good:
    """A noisy pendulum-like plant with the pendulum config's layout: passes."""

    state_names, units = ("alpha", "alpha_dot"), ("rad", "rad/s")
    input_names, input_units = ("u",), ("V",)
    n_state, n_input, Ts = 2, 1, 0.03

    def __init__(self):
        self.periodic = np.array([True, False])
        self.u_low, self.u_high = np.array([-3.0]), np.array([3.0])
        self.rng = np.random.default_rng()
        self.s = np.zeros(2)

    def reset(self, *, seed=None, state=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.s = np.array(self.rng.uniform(-3, 3, 2) if state is None else state, float)
        return self.measured(), {}

    def measured(self):
        m = self.s + self.rng.normal(0.0, 1e-3, 2)
        return np.array([wrap_angle(m[0]), m[1]])

    def step(self, u):
        u = float(np.ravel(u)[0])
        uc = min(max(u, -3.0), 3.0)
        a, w = self.s
        w = w + self.Ts * (uc - np.sin(a))
        self.s = np.array([wrap_angle(a + self.Ts * w), w])
        return self.measured(), {"saturated": uc != u}


_SHARED = np.random.default_rng()  # a generator that reset(seed=) does not reseed


class GlobalNoise(Good):
    def measured(self):
        return np.array([wrap_angle(self.s[0]), self.s[1] + _SHARED.normal(0.0, 1e-3)])


class SameBuffer(Good):
    def __init__(self):
        super().__init__()
        self.out = np.zeros(2)

    def measured(self):
        self.out[:] = wrap_angle(self.s[0]), self.s[1]
        return self.out


class NoFlag(Good):
    def step(self, u):
        return super().step(u)[0], {}


class AlwaysSaturated(Good):
    def step(self, u):
        return super().step(u)[0], {"saturated": True}


class Unwrapped(Good):
    def measured(self):
        return self.s + np.array([2 * np.pi, 0.0])


class IntegerFlags(Good):
    def step(self, u):
        s, info = super().step(u)
        return s, {**info, "done": 0}


class TerminatedAlone(Good):
    def step(self, u):
        s, info = super().step(u)
        return s, {**info, "terminated": True}


class Terminates(Good):
    def step(self, u):
        s, info = super().step(u)
        return s, {**info, "terminated": True, "done": True}


class Column(Good):
    def measured(self):
        return super().measured().reshape(2, 1)


class Ints(Good):
    def measured(self):
        return np.zeros(2, dtype=int)


class StateOnly(Good):
    def reset(self, *, seed=None, state=None):
        return super().reset(seed=seed, state=state)[0]


class Diverges(Good):
    def step(self, u):
        s, info = super().step(u)
        return s * np.nan, info


class SlowClock(Good):
    Ts = 0.05


class Wider(Good):
    def __init__(self):
        super().__init__()
        self.u_low, self.u_high = np.array([-12.0]), np.array([12.0])


class Renamed(Good):
    state_names = ("theta", "omega")


class Crashes(Good):
    def step(self, u):
        raise ZeroDivisionError("the model")


def test_a_good_plant_passes():
    check_plant(Good(), load_config("pendulum"))
    check_plant(Good())


@pytest.mark.parametrize(
    ("plant", "says"),
    [
        (GlobalNoise, "the same seed (0) and inputs gave different states at reset"),
        (SameBuffer, "the state reset returned was changed by a later call"),
        (NoFlag, "step(u above u_high) did not set info['saturated']"),
        (AlwaysSaturated, "step 1: info['saturated'] is set for an input within the limits"),
        (Unwrapped, "periodic state dimensions outside [-pi, pi)"),
        (IntegerFlags, "info['done'] is 0, expected True or False"),
        (TerminatedAlone, "info['terminated'] without info['done']"),
        (Terminates, "the plant's PlantSpec does not say terminates=True"),
        (Column, "returned the state an array of shape (2, 1)"),
        (Ints, "dtype int64, expected a float array of shape (2,)"),
        (StateOnly, "], expected a tuple (state, info)"),
        (Diverges, "step 1 returned a state that is not finite"),
        (SlowClock, "Ts is 0.05 s, but system.Ts is 0.03 s"),
        (Wider, "u_low [-12.] differs from system.u_low [-3.0]"),
        (Renamed, "state_names ('theta', 'omega') differ from system.state_names"),
        (Crashes, "raised ZeroDivisionError: the model"),
    ],
)
def test_each_broken_promise_is_named(plant, says):
    with pytest.raises(PlantError) as exc:
        check_plant(plant(), load_config("pendulum"))
    text = str(exc.value)
    assert text.startswith(f"{plant.__name__}: does not follow the Plant protocol"), text
    assert says in text, text
