"""The config schema: loading, round trip, error messages, overrides."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mbi_cli.config import Config, config_from_yaml_text, load_config, parse_override
from mbi_cli.core import registry
from mbi_cli.errors import ConfigError
from mbi_cli.plants import (
    EdroArm,
    EdroParams,
    JointLimits,
    Obstacle,
    Pendulum,
    PendulumParams,
    make_plant,
)

from .. import unregistered
from ..paths import ROOT

CONFIG = ROOT / "configs" / "pendulum.yaml"


def _write(tmp_path: Path, text: str, name: str = "cfg.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_pendulum_config_has_the_papers_values():
    cfg = load_config(CONFIG)
    assert cfg.source == str(CONFIG)
    s = cfg.system
    assert (s.name, s.Ts, s.u_low, s.u_high) == ("pendulum", 0.03, (-3.0,), (3.0,))
    assert s.state_names == ("alpha", "alpha_dot") and s.periodic == (True, False)
    assert cfg.plant.type == "pendulum" and cfg.plant.params == PendulumParams()
    assert cfg.reference.k == 10
    inv = cfg.inverse
    assert (inv.k, inv.n_max, inv.gamma) == (15, 1000, 0.9)
    assert inv.bootstrap.rule == "random" and inv.bootstrap_steps == 15
    assert cfg.teacher.n_per_direction == 5 and cfg.teacher.duration_s == 2.0
    assert len(cfg.reference.weights) == 2 and len(inv.weights) == 4
    # The file states the defaults, so Config() is the same configuration.
    assert cfg == Config()


def test_round_trip_through_yaml(tmp_path):
    cfg = load_config(CONFIG, ["inverse.gamma=0.95", "plant.sensor.encoder_counts=4096"])
    text = cfg.to_yaml()
    again = config_from_yaml_text(text, source="roundtrip")
    assert again == cfg
    assert load_config(_write(tmp_path, text)) == cfg
    assert again.to_yaml() == text


def test_config_is_frozen():
    cfg = load_config(CONFIG)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.inverse.k = 3  # type: ignore[misc]


def test_unknown_key_names_file_and_key_path(tmp_path):
    path = _write(tmp_path, "inverse:\n  k: 15\n  kk: 3\n")
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: unknown key inverse.kk")
    assert "n_max" in msg  # lists what is allowed
    with pytest.raises(ConfigError, match=r"unknown key plant\.params\.Q"):
        config_from_yaml_text("plant:\n  params:\n    Q: 1\n")
    with pytest.raises(ConfigError, match=r"unknown key rference"):
        config_from_yaml_text("rference: {k: 3}\n")


def test_wrong_type_names_file_key_and_value(tmp_path):
    path = _write(tmp_path, "inverse:\n  gamma: abc\n", "pendulum.yaml")
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    assert str(exc.value) == f"{path}: inverse.gamma: expected a number in (0, 1], got 'abc'"


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("reference:\n  k: 0\n", "reference.k: expected an integer >= 1, got 0"),
        ("reference:\n  k: true\n", "reference.k: expected an integer >= 1, got True"),
        ("inverse:\n  k: 2.5\n", "inverse.k: expected an integer >= 1"),
        ("inverse:\n  gamma: 0\n", "inverse.gamma: expected a number in (0, 1]"),
        ("inverse:\n  gamma: 1.01\n", "inverse.gamma"),
        ("system:\n  Ts: -0.03\n", "system.Ts: expected a number in [0.0001, 10]"),
        (
            "system:\n  u_low: [3.0]\n  u_high: [-3.0]\n",
            "system.u_low: item 0: expected u_low < u_high",
        ),
        ("reference:\n  weights: [1.0, 0.1, 1.0]\n", "reference.weights: expected 2 values"),
        ("inverse:\n  weights: [1.0, 0.1]\n", "inverse.weights: expected 4 values"),
        ("inverse:\n  weights: [1.0, 0.0, 1.0, 0.1]\n", "inverse.weights: item 1"),
        ("system:\n  periodic: [true]\n", "system.periodic: expected 2 values"),
        ("plant:\n  sensor:\n    noise_std: [0.1]\n", "plant.sensor.noise_std: expected 2 values"),
        (
            "plant:\n  type: edro\nsystem:\n  state_names: [a, b]\n  units: [r, r]\n"
            "  periodic: [false, false]\n",
            "plant.type: the EdRo arm has 6 states",
        ),
        (
            "episode:\n  initial:\n    kind: list\n",
            "episode.initial.states: expected a list of states for kind: list",
        ),
        ("plant:\n  params:\n    J: -1\n", "plant.params.J: expected a number > 0"),
        ("inverse:\n  n_max: 10\n", "inverse.n_max: expected n_max >= k = 15"),
        (
            "inverse:\n  bootstrap:\n    rule: zero\n",
            "inverse.bootstrap.rule: expected one of random",
        ),
        (
            "episode:\n  initial:\n    box: {alpha: [1, -1]}\n",
            "episode.initial.box: alpha: expected [low, high]",
        ),
        (
            "episode:\n  initial:\n    kind: hanging\n",
            "episode.initial.kind: expected one of state, box, list, demo_start",
        ),
        (
            "episode:\n  initial:\n    box: {beta: [0, 1]}\n    kind: box\n",
            "episode.initial.box: 'beta' is not a state",
        ),
        ("success:\n  bands: {gamma: [0, 1]}\n", "success.bands: 'gamma' is not a state"),
        ("inverse:\n  adjust: 1\n", "inverse.adjust: expected true or false, got 1"),
        ("inverse: 3\n", "inverse: expected a mapping of keys, got 3"),
        ("- 1\n- 2\n", "top level: expected a mapping of sections"),
    ],
)
def test_invalid_values_are_rejected(text, needle):
    with pytest.raises(ConfigError) as exc:
        config_from_yaml_text(text, source="configs/bad.yaml")
    assert str(exc.value).startswith("configs/bad.yaml: ")
    assert needle in str(exc.value)


def test_an_unknown_plant_type_lists_the_known_ones():
    name = unregistered.plant_type()  # never one an installed plugin may provide
    with pytest.raises(ConfigError) as exc:
        config_from_yaml_text(f"plant:\n  type: {name}\n", source="configs/bad.yaml")
    known = registry.available()
    assert {"edro", "gymnasium", "pendulum"} <= set(known), known
    assert str(exc.value).startswith("configs/bad.yaml: "), str(exc.value)
    want = f"plant.type: unknown plant type '{name}' (expected one of: {', '.join(known)})"
    assert want in str(exc.value)


def test_yaml_problems(tmp_path):
    with pytest.raises(ConfigError, match=r"cannot read"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match=r"^x\.yaml: invalid YAML at line \d+"):
        config_from_yaml_text("inverse:\n  k: [1,\n", source="x.yaml")
    with pytest.raises(ConfigError, match=r"duplicate key 'k'"):
        config_from_yaml_text("inverse:\n  k: 1\n  k: 2\n", source="x.yaml")


def test_partial_file_takes_defaults_and_scientific_notation_is_a_number():
    cfg = config_from_yaml_text("plant:\n  params:\n    J: 2e-4\n")
    assert cfg.plant.params.J == 2e-4 and cfg.plant.params.m == 0.055
    assert cfg.inverse == Config().inverse
    assert config_from_yaml_text("") == Config()


def test_parse_override():
    assert parse_override("inverse.gamma=0.95") == (("inverse", "gamma"), 0.95)
    assert parse_override("inverse.bootstrap.steps=null") == (
        ("inverse", "bootstrap", "steps"),
        None,
    )
    assert parse_override("reference.weights=[1, 0.2]") == (("reference", "weights"), [1, 0.2])
    assert parse_override("system.name = edro") == (("system", "name"), "edro")
    assert parse_override("plant.params.J=1e-4") == (("plant", "params", "J"), 1e-4)
    for bad in ("inverse.gamma", "=3", "a..b=1", "inverse.k=", "inverse={k: 3}"):
        with pytest.raises(ConfigError, match=r"^--set "):
            parse_override(bad)


def test_overrides_are_applied_and_validated_like_the_file():
    cfg = load_config(CONFIG, ["inverse.k=20", "inverse.bootstrap.steps=5", "run.episodes=3"])
    assert (cfg.inverse.k, cfg.inverse.bootstrap_steps, cfg.run.episodes) == (20, 5, 3)
    with pytest.raises(ConfigError) as exc:
        load_config(CONFIG, ["inverse.kk=3"])
    assert str(exc.value).startswith("--set inverse.kk=3: unknown key inverse.kk")
    with pytest.raises(ConfigError) as exc:
        load_config(CONFIG, ["inverse.gamma=abc"])
    assert (
        str(exc.value)
        == "--set inverse.gamma=abc: inverse.gamma: expected a number in (0, 1], got 'abc'"
    )
    with pytest.raises(ConfigError, match=r"^--set inverse\.k\.x=1: inverse\.k is a value"):
        load_config(CONFIG, ["inverse.k.x=1"])
    with pytest.raises(ConfigError, match=r"^--set nosuch\.key=1: unknown key nosuch"):
        load_config(CONFIG, ["nosuch.key=1"])
    # An error in a key the overrides did not touch still names the file.
    with pytest.raises(ConfigError, match=r"^configs/bad\.yaml: inverse\.gamma"):
        config_from_yaml_text("inverse:\n  gamma: 2\n", "configs/bad.yaml", ["inverse.k=3"])


def test_make_plant_from_config():
    cfg = load_config(CONFIG, ["plant.substeps=10", "episode.initial.kind=box"])
    plant = make_plant(cfg)
    assert isinstance(plant, Pendulum)
    assert plant.substeps == 10 and plant.Ts == 0.03
    s, _ = plant.reset(seed=0)
    assert abs(s[1]) <= 10.0


# -- the EdRo arm --------------------------------------------------------------------------

EDRO = CONFIG.parent / "edro.yaml"
EDRO_OBSTACLE = CONFIG.parent / "edro-obstacle.yaml"


def test_edro_config_has_the_papers_values():
    cfg = load_config(EDRO)
    s = cfg.system
    assert (s.name, s.Ts, s.n_state, s.n_input) == ("edro", 0.05, 6, 3)
    assert s.u_low == (-12.0,) * 3 and s.u_high == (12.0,) * 3
    assert s.periodic == (False,) * 6
    assert cfg.plant.type == "edro" and cfg.plant.params == EdroParams()
    assert cfg.plant.joint_limits == JointLimits() and cfg.plant.obstacles == ()
    assert cfg.reference.k == 15
    inv = cfg.inverse
    assert (inv.k, inv.n_max, inv.gamma) == (40, 1000, 0.95)
    assert len(cfg.reference.weights) == 6 and len(inv.weights) == 12
    assert cfg.teacher.duration_s == 10.0 and cfg.teacher.path.kind == "tilted_loop"
    assert cfg.teacher.path.loops == 3.0
    assert cfg.episode.initial.kind == "demo_start"
    again = config_from_yaml_text(cfg.to_yaml(), source="roundtrip")
    assert again == cfg


def test_edro_obstacle_config_round_trips():
    cfg = load_config(EDRO_OBSTACLE)
    (box,) = cfg.plant.obstacles
    assert box == Obstacle((0.36, 0.0, 0.35), (0.04, 0.02, 0.04), 5.0)
    assert config_from_yaml_text(cfg.to_yaml()) == cfg
    # Everything else is configs/edro.yaml, but for the reference's ridge (the loop's is auto;
    # the obstacle's runs keep 1e-12 by hand, see the config's comment)
    edro = load_config(EDRO)
    assert (cfg.reference.ridge, edro.reference.ridge) == (1e-12, "auto")
    assert dataclasses.replace(cfg.plant, obstacles=()) == edro.plant
    same = dataclasses.replace(edro.reference, ridge=cfg.reference.ridge)
    assert dataclasses.replace(cfg, plant=edro.plant) == dataclasses.replace(edro, reference=same)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        (
            "plant.obstacles=[{center: [2.0, 0.0, 0.3], half_size: [0.05, 0.05, 0.05]}]",
            "plant.obstacles: item 0: the box at [2.0, 0.0, 0.3] (half sizes [0.05, 0.05, 0.05]) "
            "is outside the arm's workspace",
        ),
        (
            "plant.obstacles=[{center: [0.0, 0.0, 0.12], half_size: [0.05, 0.05, 0.05]}]",
            "plant.obstacles: item 0: the box at [0.0, 0.0, 0.12] (half sizes [0.05, 0.05, 0.05])"
            " encloses the shoulder",
        ),
        (
            "plant.obstacles=[{centre: [0.3, 0.0, 0.3], half_size: [0.05, 0.05, 0.05]}]",
            "plant.obstacles: item 0: unknown key 'centre'",
        ),
        (
            "plant.obstacles=[{center: [0.3, 0.0], half_size: [0.05, 0.05, 0.05]}]",
            "plant.obstacles: item 0: center: expected a list of 3 numbers",
        ),
        (
            "plant.obstacles=[{center: [0.3, 0.0, 0.3], half_size: [0.05, 0.0, 0.05]}]",
            "plant.obstacles: item 0: half_size: item 1: expected a number > 0",
        ),
        (
            "plant.obstacles=[{center: [0.3, 0.0, 0.3], half_size: [0.1, 0.1, 0.1], "
            "appear_at_s: -1}]",
            "plant.obstacles: item 0: appear_at_s: expected a number >= 0",
        ),
        ("plant.sensor.noise_std=[0.0, 0.0]", "plant.sensor.noise_std: expected 3 values"),
        ("plant.params.K=0", "plant.params.K: expected a number > 0"),
        ("plant.joint_limits.phi=[1.0, -1.0]", "plant.joint_limits.phi: expected [low, high]"),
        ("plant.joint_limits.phi=[1.0, 1.0]", "plant.joint_limits: JointLimits.phi"),
        ("system.periodic=[true, false, false, false, false, false]", "system.periodic: the EdRo"),
        ("system.state_names=[a, b, c, d, e]", "system.units: expected 5 values"),
        ("reference.weights=[1, 1, 1]", "reference.weights: expected 6 values"),
        ("inverse.weights=[1, 1, 1, 1, 1, 1]", "inverse.weights: expected 12 values"),
        (
            "episode.initial.kind=hanging",
            "episode.initial.kind: expected one of state, box, list, demo_start",
        ),
        ("episode.initial.state=[0.1, 0.2]", "episode.initial.state: expected 6 values"),
        ("episode.initial.spread=[0.1, 0.1]", "episode.initial.spread: expected 6 values"),
        ("teacher.path.kind=bow", "teacher.path.kind: expected one of tilted_loop, circle"),
        (
            "teacher.path.tilted_loop.center=[0.6, 0.0, 0.3]",
            "teacher.path.tilted_loop: teacher path 'tilted_loop': the point",
        ),
        (
            "plant.joint_limits.alpha=[-0.2, 0.2]",
            "teacher.path.tilted_loop: teacher path 'tilted_loop': sample 0 violates the joint "
            "limit of alpha",
        ),
        ("teacher.path.circle.radius=-0.1", "teacher.path.circle.radius: expected a number > 0"),
    ],
)
def test_invalid_edro_values_are_rejected(override, needle):
    with pytest.raises(ConfigError) as exc:
        load_config(EDRO, [override])
    assert needle in str(exc.value), str(exc.value)


def test_edro_path_out_of_reach_names_the_file(tmp_path):
    text = EDRO.read_text(encoding="utf-8").replace("radius: 0.08", "radius: 0.5")
    text = text.replace("kind: tilted_loop", "kind: circle")
    path = _write(tmp_path, text, "edro.yaml")
    with pytest.raises(ConfigError, match=rf"^{path}: teacher\.path\.circle: .* out of reach"):
        load_config(path)


def test_make_plant_builds_the_edro_arm_at_the_demo_start():
    from mbi_cli.plants import record_demos

    cfg = load_config(EDRO)
    plant = make_plant(cfg)
    assert isinstance(plant, EdroArm) and plant.substeps == 10 and plant.Ts == 0.05
    np.testing.assert_array_equal(plant.u_high, [12.0, 12.0, 12.0])
    s, _ = plant.reset(seed=0)
    demo = record_demos(cfg)[0]
    np.testing.assert_allclose(s, demo.state[0], atol=1e-12)
    assert np.all(s[1::2] == 0.0)
    spread = load_config(EDRO, ["episode.initial.spread=[0.1, 0, 0.1, 0, 0.1, 0]"])
    s1, _ = make_plant(spread).reset(seed=1)
    assert 0 < np.abs(s1 - demo.state[0]).max() <= 0.1
    state = load_config(
        EDRO, ["episode.initial.kind=state", "episode.initial.state=[0.1, 0, 0.2, 0, 0.3, 0]"]
    )
    np.testing.assert_allclose(make_plant(state).reset()[0], [0.1, 0, 0.2, 0, 0.3, 0])
    box = make_plant(load_config(EDRO_OBSTACLE))
    assert len(box.obstacles) == 1 and box.reset()[1]["obstacles_active"] == (False,)


# -- absurd but valid numbers: bounds with messages (issue 8, item 4) ------------------------


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("inverse.n_max=1000000000000", "inverse.n_max: expected an integer <= 10000000"),
        ("inverse.n_max=1e12", "inverse.n_max: expected an integer >= 1, got 1000000000000.0"),
        ("inverse.k=1000000000", "inverse.k: expected an integer <= 100000"),
        ("reference.k=1000000000", "reference.k: expected an integer <= 100000"),
        ("inverse.bootstrap.steps=100000000000", "inverse.bootstrap.steps: expected an integer"),
        ("system.Ts=1e-300", "system.Ts: expected a number in [0.0001, 10], got 1e-300"),
        ("system.Ts=1e300", "system.Ts: expected a number in [0.0001, 10]"),
        ("system.u_low=[-1e308]", "system.u_low: item 0: expected a number in [-1e+06, 1e+06]"),
        ("system.u_high=[1e308]", "system.u_high: item 0: expected a number in [-1e+06, 1e+06]"),
        ("episode.duration_s=1e12", "episode.duration_s: expected a number in (0, 86400]"),
        ("teacher.duration_s=1e12", "teacher.duration_s: expected a number in (0, 86400]"),
        (
            "teacher.n_per_direction=10000000",
            "teacher.n_per_direction: expected an integer <= 1000",
        ),
        ("run.episodes=10000000", "run.episodes: expected an integer <= 100000"),
        ("run.seed=" + "9" * 400, "run.seed: expected an integer <= 9223372036854775807, got an"),
        (
            "plant.params.J=1e300",
            "plant.params.J: expected a number > 0 of magnitude at most 1e+09",
        ),
        ("plant.substeps=1000000000", "plant.substeps: expected an integer <= 10000"),
        ("serial.timeout_s=1e300", "serial.timeout_s: expected a number in (0, 3600]"),
        ("system.state_names=[" + ", ".join(["a"] * 2000) + "]", "at most 1000"),
    ],
)
def test_absurd_values_have_bounds_and_messages(override, needle):
    with pytest.raises(ConfigError) as exc:
        load_config(CONFIG, [override])
    msg = str(exc.value)
    assert msg.startswith("--set ") and needle in msg, msg
    assert "\n" not in msg and len(msg) < 300


def test_work_a_config_asks_for_is_bounded():
    # each value is within its own bounds, but together they ask for too many steps
    with pytest.raises(ConfigError, match=r"episode\.duration_s: expected at most 10_000_000"):
        load_config(CONFIG, ["system.Ts=0.0001", "episode.duration_s=86400"])
    with pytest.raises(ConfigError, match=r"run\.episodes: .* control steps, expected at most"):
        load_config(CONFIG, ["episode.duration_s=3000", "run.episodes=1000"])
    with pytest.raises(ConfigError, match=r"teacher\.n_per_direction: .* samples, expected at"):
        load_config(CONFIG, ["teacher.n_per_direction=1000", "teacher.duration_s=1000"])
    load_config(CONFIG, ["teacher.n_per_direction=1000"])  # large but bounded: fine


@pytest.mark.parametrize("depth", [25, 5000, 100_000])
def test_deeply_nested_yaml_is_a_config_error(tmp_path, depth):
    path = _write(tmp_path, "system:\n  state_names: " + "[" * depth + "]" * depth + "\n")
    with pytest.raises(ConfigError, match=rf"^{path}: YAML nested too deeply"):
        load_config(path)
    with pytest.raises(ConfigError, match=r"^--set system\.state_names=\[\[\[.*: YAML nested"):
        load_config(CONFIG, ["system.state_names=" + "[" * depth + "]" * depth])


def test_a_huge_config_text_and_an_alias_bomb_are_refused(tmp_path):
    path = _write(tmp_path, "# " + "x" * (1 << 21) + "\n")
    with pytest.raises(ConfigError, match=r"characters, more than the 1048576"):
        load_config(path)
    bomb = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"{c}: &{c} [{', '.join([f'*{p}'] * 9)}]\n"
        for p, c in zip("abcdefgh", "bcdefghi", strict=True)
    )
    with pytest.raises(ConfigError, match=r"unknown key a"):  # aliases are shared, not copied
        config_from_yaml_text(bomb, source="bomb.yaml")
