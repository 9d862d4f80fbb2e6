"""``plant.type: gymnasium``: observation mapping, state setting, clipping, episode ends, bad
configs, and the shipped Pendulum-v1 and Reacher-v5 configs end to end, on the real
environments (skipped where Gymnasium, or for MuJoCo its imageio, is not installed)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import config_from_yaml_text, load_config, resolve_config_path
from mbi_cli.errors import ConfigError, InputError, PlantError
from mbi_cli.plants import make_plant

from ..paths import ROOT

PENDULUM = ROOT / "mbi_cli" / "configs" / "gym-pendulum.yaml"
REACHER = ROOT / "mbi_cli" / "configs" / "gym-reacher.yaml"


@pytest.fixture(scope="module")
def gym():
    return pytest.importorskip("gymnasium")


@pytest.fixture(scope="module")
def mujoco_envs(gym):
    pytest.importorskip("mujoco")
    pytest.importorskip("imageio")  # Gymnasium's MuJoCo environments import it


def _pendulum(*overrides: str):
    cfg = load_config(PENDULUM, overrides)
    return cfg, make_plant(cfg)


# A cart-pole that falls: InvertedPendulum-v5 terminates once |theta| > 0.2 rad.
INVERTED = """
system:
  Ts: 0.04
  state_names: [x, theta, x_dot, theta_dot]
  u_low: [-3.0]
  u_high: [3.0]
plant:
  type: gymnasium
  env_id: InvertedPendulum-v5
teacher:
  kind: lqr
  n_demos: 3
  duration_s: 1.0
  start: {spread: [0.2, 0.05, 0.0, 0.0]}
episode:
  duration_s: 2.0
  initial: {kind: state, state: [0.0, 0.1, 0.0, 0.0]}
success: {kind: bands, bands: {theta: [-0.05, 0.05]}, hold_s: 0.5}
run: {episodes: 2}
"""


# -- without Gymnasium -----------------------------------------------------------------------


def test_the_module_imports_without_gymnasium_and_says_how_to_install_it():
    code = (
        "import sys\n"
        "sys.modules['gymnasium'] = None  # as if not installed: importing it fails\n"
        "import mbi_cli.plants.gym.spec\n"
        "from mbi_cli.config import load_config\n"
        "from mbi_cli.errors import ConfigError\n"
        "try:\n"
        f"    load_config({str(PENDULUM)!r})\n"
        "except ConfigError as exc:\n"
        "    print(exc)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "plant.type" in r.stdout and "pip install 'mbi-cli[gym]'" in r.stdout, r.stdout


# -- observation mapping and state setting ---------------------------------------------------


def test_angles_come_from_atan2_of_sine_and_cosine_columns(gym):
    _, plant = _pendulum()
    s = plant.state_of(np.array([math.cos(2.0), math.sin(2.0), 0.5], dtype=np.float32))
    np.testing.assert_allclose(s, [2.0, 0.5], atol=1e-6)
    assert plant.state_of([-1.0, 0.0, 0.0])[0] == -math.pi  # pi wraps to -pi
    assert plant.state_of([math.cos(-3.0), math.sin(-3.0), 0.0])[0] == pytest.approx(-3.0)
    with pytest.raises(PlantError, match="reads column 2"):
        plant.state_of([1.0, 0.0])


@pytest.mark.parametrize("theta", [-math.pi, -3.0, -0.05, 0.0, 1.0, 3.1])
def test_classic_control_state_round_trips_through_unwrapped_state(gym, theta):
    _, plant = _pendulum()
    s, _ = plant.reset(seed=1, state=[theta, -2.5])
    np.testing.assert_array_equal(plant.env.unwrapped.state, [theta, -2.5])
    np.testing.assert_allclose(s, [theta, -2.5], atol=1e-6)  # float32 observations


def test_reset_without_a_state_starts_where_the_environment_draws(gym):
    _, plant = _pendulum()
    s1, _ = plant.reset(seed=3)
    s2, _ = plant.reset(seed=3)
    np.testing.assert_array_equal(s1, s2)
    assert abs(s1[1]) <= 1.0  # Pendulum-v1 draws theta_dot in [-1, 1]
    with pytest.raises(InputError, match="expected 2 finite values"):
        plant.reset(state=[0.0, np.nan])


def test_mujoco_state_round_trips_through_set_state(mujoco_envs):
    cfg = load_config(REACHER)
    plant = make_plant(cfg)
    want = np.array([-2.0, 1.5, 3.0, -4.0])
    s, _ = plant.reset(seed=0, state=want)
    np.testing.assert_allclose(s, want, atol=1e-12)
    data = plant.env.unwrapped.data
    np.testing.assert_array_equal(data.qpos, [-2.0, 1.5, 0.0955, 0.1577])  # target constants
    np.testing.assert_array_equal(data.qvel, [3.0, -4.0, 0.0, 0.0])


def test_null_entries_keep_what_the_environment_reset_drew(mujoco_envs, gym):
    cfg = load_config(REACHER, ["plant.set_state.qpos=[q0, q1, null, null]"])
    plant = make_plant(cfg)
    plant.reset(seed=7, state=[0.1, 0.2, 0.0, 0.0])
    other = gym.make("Reacher-v5")
    other.reset(seed=7)
    np.testing.assert_array_equal(plant.env.unwrapped.data.qpos[2:], other.unwrapped.data.qpos[2:])
    assert plant.env.unwrapped.data.qpos[0] == 0.1


# -- inputs and episode ends -----------------------------------------------------------------


def test_inputs_are_clipped_to_the_limits_and_flagged(gym):
    _, plant = _pendulum()
    plant.reset(state=[1.0, 0.0])
    clipped, info = plant.step([5.0])
    assert info["saturated"], info
    assert not info["done"], info
    plant.reset(state=[1.0, 0.0])
    at_limit, info = plant.step(np.array([2.0]))
    assert not info["saturated"]
    np.testing.assert_array_equal(clipped, at_limit)
    # narrower system limits than the action space: those clip
    _, narrow = _pendulum("system.u_low=[-1.0]", "system.u_high=[1.0]")
    narrow.reset(state=[1.0, 0.0])
    s1, info = narrow.step([-2.0])
    plant.reset(state=[1.0, 0.0])
    assert info["saturated"]
    np.testing.assert_array_equal(s1, plant.step([-1.0])[0])


def test_truncation_ends_the_episode_until_the_next_reset(gym):
    _, plant = _pendulum("plant.make_kwargs.max_episode_steps=3", "episode.duration_s=0.15",
                         "teacher.duration_s=0.15")  # fmt: skip
    with pytest.raises(PlantError, match="before reset"):
        plant.step([0.0])
    plant.reset(state=[0.5, 0.0])
    infos = [plant.step([0.0])[1] for _ in range(3)]
    assert [i["truncated"] for i in infos] == [False, False, True]
    assert [i["done"] for i in infos] == [False, False, True]
    assert not any(i["terminated"] for i in infos)
    with pytest.raises(PlantError, match="has ended"):
        plant.step([0.0])
    plant.reset(state=[0.5, 0.0])
    assert not plant.step([0.0])[1]["done"]


def test_termination_ends_an_imitation_episode_early_and_it_is_learned(mujoco_envs, tmp_path):
    cfg = config_from_yaml_text(INVERTED, "inverted.yaml")
    plant = make_plant(cfg)
    plant.reset(state=[0.0, 0.19, 0.0, 2.0])
    info = plant.step([0.0])[1]
    assert info["terminated"], info
    assert info["done"], info
    assert not info["truncated"], info

    out = pipeline.run_all(cfg, tmp_path)
    first = out.imitation.run.episodes[0]
    # random bootstrap inputs topple the pole long before the episode's 50 steps
    assert first.n_steps < 50 and first.info.get("plant_done") and not first.interrupted
    assert abs(first.state[-1][1]) > 0.2
    assert first.memory_size[-1] == first.n_steps  # the last transition learned too
    assert out.evaluation["episodes"][0]["success"] is False


# -- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("overrides", "path", "message"),
    [
        (["plant.env_id=Pendulum-v9"], "plant.env_id", "not a registered.*Pendulum-v1"),
        (["plant.env_id=gymnasium.envs:Pendulum-v1"], "plant.env_id", "no 'module:' prefix"),
        (["plant.env_id=CartPole-v1", "plant.make_kwargs=null"], "plant.env_id",
         r"Discrete\(2\); mbi needs a 1-D Box"),
        (["plant.observation.theta.atan2=[5, 0]"], "plant.observation.theta",
         "column 5 does not exist.*3 columns"),
        (["plant.observation.omega=2"], "plant.observation.omega", "not a state"),
        (["plant.observation.theta=[1]"], "plant.observation", "theta: expected {column: i}"),
        (["system.u_high=[3.0]"], "system.u_high", r"outside Pendulum-v1's action space \[-2, 2\]"),
        (["system.u_low=[-2.0, -2.0]", "system.u_high=[2.0, 2.0]", "system.input_names=[a, b]",
          "system.input_units=['', '']"], "system.u_low", "takes 1 inputs"),
        (["system.Ts=0.03"], "system.Ts", "dt = 0.05 s"),
        (["plant.set_state.kind=mujoco"], "plant.set_state.kind", "not a MuJoCo environment"),
        (["plant.set_state.state=[theta, 0.0]"], "plant.set_state.state",
         "theta_dot.*set by no entry"),
        (["plant.set_state.state=[theta]"], "plant.set_state.state", "expected 2 entries"),
        (["plant.set_state.qpos=[theta]"], "plant.set_state.qpos", "not used by kind unwrapped"),
        (["plant.make_kwargs.gravity=10.0"], "plant.env_id", "cannot make Pendulum-v1"),
        (["episode.duration_s=12.0"], "episode.duration_s", "truncates after 200 steps"),
        (["teacher.r=[1.0, 1.0]"], "teacher.r", "expected 1 values"),
    ],
)  # fmt: skip
def test_bad_configs_name_the_key(gym, overrides, path, message):
    with pytest.raises(ConfigError, match=rf"{path}: .*{message}"):
        load_config(PENDULUM, overrides)


def test_a_teacher_for_another_environment_is_refused(mujoco_envs):
    with pytest.raises(ConfigError, match="teacher.kind: pendulum_swing_up.*Reacher-v5"):
        load_config(REACHER, ["teacher.kind=pendulum_swing_up"])


def test_mujoco_state_layouts_are_checked(mujoco_envs):
    with pytest.raises(ConfigError, match=r"plant.set_state.qvel: expected 4 entries"):
        load_config(REACHER, ["plant.set_state.qvel=[q0_dot, q1_dot]"])
    with pytest.raises(ConfigError, match="plant.set_state.qpos: item 2: 'x' is not a state"):
        load_config(REACHER, ["plant.set_state.qpos=[q0, q1, x, null]"])
    text = INVERTED.replace("state_names: [x, theta, x_dot, theta_dot]", "state_names: [x, th]")
    text = text.replace("[0.2, 0.05, 0.0, 0.0]", "[0.2, 0.05]").replace(
        "[0.0, 0.1, 0.0, 0.0]", "[0.0, 0.1]"
    )
    with pytest.raises(ConfigError, match="plant.observation: required: .* 4 columns"):
        config_from_yaml_text(text, "inverted.yaml")


# -- shipped configs and teachers ------------------------------------------------------------


@pytest.mark.parametrize("name", ["gym-pendulum", "gym-reacher"])
def test_shipped_configs_load_by_name_and_round_trip(gym, mujoco_envs, name):
    path = resolve_config_path(name)
    assert path.name == f"{name}.yaml"
    cfg = load_config(path)
    assert cfg.plant.type == "gymnasium"
    assert config_from_yaml_text(cfg.to_yaml(), "again") == cfg


def test_make_kwargs_reach_the_environment(gym):
    _, plant = _pendulum("plant.make_kwargs.g=9.81")
    assert plant.env.unwrapped.g == 9.81


def test_the_linearised_lqr_matches_the_known_pendulum_model(gym):
    import scipy.linalg

    from mbi_cli.plants.gym.spec import lqr_gain

    _, plant = _pendulum()
    K = lqr_gain(plant, np.zeros(2), np.array([1.0, 0.1]), np.array([0.1]))
    dt, a, b = 0.05, 15.0, 3.0  # theta'' = 3 g / (2 l) sin(theta) + 3 u / (m l^2), semi-implicit
    A = np.array([[1 + a * dt * dt, dt], [a * dt, 1.0]])
    B = np.array([[b * dt * dt], [b * dt]])
    Q, R = np.diag([1.0, 0.1]), np.array([[0.1]])
    X = scipy.linalg.solve_discrete_are(A, B, Q, R)
    np.testing.assert_allclose(K, np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A), rtol=1e-3)


def test_the_swing_up_teacher_records_states_only_and_ends_upright(gym):
    from mbi_cli.plants import record_demos

    cfg = load_config(PENDULUM)
    demos = record_demos(cfg)
    assert len(demos) == 10
    for d in demos:
        assert d.state.shape == (101, 2)
        assert abs(abs(d.state[0, 0]) - math.pi) <= 0.2 + 1e-9  # from near hanging
        assert np.all(np.abs(d.state[-7:, 0]) <= 0.1)  # upright over the last 0.3 s
        assert d.direction in ("cw", "ccw")
    assert {d.direction for d in demos} == {"cw", "ccw"}


def test_pendulum_v1_runs_the_whole_product(gym, tmp_path):
    cfg = load_config(PENDULUM, ["run.episodes=3"])
    out = pipeline.run_all(cfg, tmp_path)
    assert out.reference_report.n_samples == 1000
    ev = out.evaluation
    assert ev["plant"] == "gymnasium"
    assert ev["summary"]["n_success"] >= 2, [e["success"] for e in ev["episodes"]]
    assert ev["episodes"][-1]["success"]


def _learn_then_random_starts(config_path: Path, tmp_path: Path) -> tuple[dict, dict]:
    cfg = load_config(config_path)
    out = pipeline.run_all(cfg, tmp_path / "learn")
    rnd = load_config(config_path, ["episode.initial.kind=box"])
    pipeline.imitate_files(rnd, out.reference, tmp_path / "inv.h5", tmp_path / "rnd.h5",
                           inverse_path=out.inverse, episodes=50, seed=1000)  # fmt: skip
    ev, _ = pipeline.evaluate(tmp_path / "rnd.h5")
    return out.evaluation["summary"], ev["summary"]


@pytest.mark.slow
def test_pendulum_v1_learns_from_hanging_then_swings_up_from_random_starts(gym, tmp_path):
    learning, random_starts = _learn_then_random_starts(PENDULUM, tmp_path)
    assert learning["success_rate"] >= 0.9
    assert random_starts["success_rate"] >= 0.95


@pytest.mark.slow
def test_reacher_v5_learns_then_reaches_from_random_poses(mujoco_envs, tmp_path):
    learning, random_starts = _learn_then_random_starts(REACHER, tmp_path)
    assert learning["success_rate"] >= 0.8
    assert random_starts["success_rate"] >= 0.9


def test_a_config_stored_in_a_file_never_makes_its_environment():
    """Evaluating a run log re-reads the config inside it: that text is not the user's, so
    its plant must not be made (an env id or make_kwargs path named in a hostile file)."""
    from mbi_cli.core.registry import stored_config

    text = PENDULUM.read_text()
    assert "env_id: Pendulum-v1" in text
    text = text.replace("env_id: Pendulum-v1", "env_id: NoSuchEnv-v0")
    with pytest.raises(ConfigError, match="NoSuchEnv"):
        config_from_yaml_text(text, "user.yaml")
    with stored_config():
        cfg = config_from_yaml_text(text, "run.h5 (its config)")
    assert cfg.plant.env_id == "NoSuchEnv-v0"
