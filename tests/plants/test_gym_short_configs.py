"""Gymnasium tasks from configs of at most ten lines, through the whole pipeline (record,
fit-reference, imitate, evaluate) on the real environments: MountainCarContinuous-v0 (the
shipped configs/gym-mountaincar.yaml, the teacher kind ``pump``) and Pendulum-v1 (seven
lines). Every other key comes from the environment or the defaults.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mbi_cli.config import config_from_yaml_text, load_config
from mbi_cli.errors import ConfigError
from mbi_cli.io.demos import read_demos
from mbi_cli.plants import record_demos

from ..inproc import run_mbi
from ..paths import ROOT

pytest.importorskip("gymnasium")

CAR = ROOT / "configs" / "gym-mountaincar.yaml"
PENDULUM = """\
system: {state_names: [theta, theta_dot], periodic: [true, false]}
plant: {type: gymnasium, env_id: Pendulum-v1, observation: {theta: {atan2: [1, 0]}, theta_dot: {column: 2}}}
teacher: {kind: pendulum_swing_up, duration_s: 5.0, start: {state: [3.14159, 0.0], spread: [0.2, 0.3]}, q: [1.0, 0.1], r: [0.1]}
reference: {k: 10, weights: [1.0, 0.3]}
inverse: {weights: [1.0, 0.3, 1.0, 0.3]}
episode: {duration_s: 8.0, initial: {kind: state, state: [-3.14159, 0.0]}}
success: {kind: bands, bands: {theta: [-0.1, 0.1]}, hold_s: 1.0}
"""  # noqa: E501


def _content_lines(text: str) -> int:
    return sum(1 for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#"))


def _run(capsys, config, out, *extra) -> dict:
    code, stdout, err = run_mbi(capsys, "run", "-c", config, "-o", out, "-f", *extra)
    assert code == 0, (stdout, err)
    # the car starts at rest, where the field is small but gets going: no warning that
    # imitation "would never leave" the start (it warned before the field was followed)
    assert "never leave it" not in err and "warning" not in err, err
    return json.loads((out / "evaluation.json").read_text())["summary"]


@pytest.mark.parametrize("seed", [0, 3])
def test_mountain_car_from_the_shipped_ten_line_config(capsys, tmp_path, seed):
    assert len(CAR.read_text().splitlines()) <= 10 and _content_lines(CAR.read_text()) == 5
    s = _run(capsys, CAR, tmp_path / "car", "--seed", seed, "--set", f"teacher.seed={seed}")
    assert s["success_rate"] == 1.0 and s["n_judged"] == 10
    demos = read_demos(tmp_path / "car" / "demos.h5")
    # the teacher reaches the flag (terminated) in every demonstration, well before 300 s
    assert all(len(d.state) - 1 < 200 for d in demos.demos)
    # imitation reaches it about as fast as the hand did (measured: 82-136 steps vs ~110)
    teacher = np.median([len(d.state) - 1 for d in demos.demos])
    assert s["median_time_to_success_s"] < 1.5 * teacher


def test_pendulum_from_a_seven_line_config(capsys, tmp_path):
    assert _content_lines(PENDULUM) == 7
    cfg = tmp_path / "pendulum.yaml"
    cfg.write_text(PENDULUM)
    s = _run(capsys, cfg, tmp_path / "pend", "--seed", "4", "--set", "teacher.seed=9")
    assert s["success_rate"] == 1.0 and s["n_judged"] == 10


def test_the_pump_teacher_pushes_along_the_motion_and_names_a_real_state():
    cfg = load_config(str(CAR), ["teacher.n_demos=2"])
    for d in record_demos(cfg):
        v = np.diff(d.state[:, 0])  # the car's displacement per step
        # full throttle with the velocity: the swings grow until the flag (0.45) is reached
        assert d.state[-1, 0] >= 0.45 and np.ptp(d.state[:, 0]) > 1.0 and np.any(v < 0)
    with pytest.raises(ConfigError, match=r"teacher.velocity: 'speed' is not a state"):
        config_from_yaml_text(CAR.read_text(), "car.yaml", ["teacher.velocity=speed"])


POLICY = '''
def act(obs):
    """Full throttle along the car's velocity: obs is the env's own [position, velocity]."""
    return [1.0 if obs[1] >= 0 else -1.0]


def broken(obs):
    return [float("nan")]
'''


def test_a_policy_of_your_own_is_replayed_as_the_teacher(capsys, tmp_path):
    """teacher.kind policy runs a function on the environment's observations: the pump's
    rule written as a policy records the pump's first demonstration state for state, and
    the run from its demonstrations reaches the flag."""
    (tmp_path / "expert.py").write_text(POLICY)
    policy = f"teacher.policy={tmp_path / 'expert.py'}:act"
    cfg = load_config(str(CAR), ["teacher.kind=policy", policy, "teacher.n_demos=3"])
    pump = load_config(str(CAR), ["teacher.n_demos=3"])
    mine, theirs = record_demos(cfg), record_demos(pump)
    # demo 0 starts at rest and the pump's first push there is +1, as the policy's
    np.testing.assert_array_equal(mine[0].state, theirs[0].state)
    assert all(d.state[-1, 0] >= 0.45 for d in mine)
    s = _run(capsys, CAR, tmp_path / "run", "--set", "teacher.kind=policy", "--set", policy)
    assert s["success_rate"] == 1.0
    bad = [
        ("teacher.policy=null", "teacher.policy: required for kind policy"),
        ("teacher.policy=expert", "expected 'file.py:function'"),
        (f"teacher.policy={tmp_path / 'none.py'}:act", "no such Python file"),
        (f"teacher.policy={tmp_path / 'expert.py'}:missing", "has no function 'missing'"),
        (f"teacher.policy={tmp_path / 'expert.py'}:broken", "expected 1 finite action"),
    ]
    for override, message in bad:
        code, _, err = run_mbi(capsys, "record", "-c", CAR, "--set", "teacher.kind=policy",
                               "--set", override, "-o", tmp_path / "d.h5")  # fmt: skip
        assert code != 0 and message in err, (override, err)
        assert not (tmp_path / "d.h5").exists()
