"""A minimal Gymnasium config must not run to a meaningless "success": before, the config
below went through ``mbi run`` with exit 0, recording 10 identical demonstrations of 2 steps
(leave-one-demo-out RMSE 2.4e-16) and running 10 episodes of 4 steps (the core's 4 s default
at the guessed Ts = 1 s) with no success criterion, MountainCarContinuous-v0 having no dt.

Now: the episode and demonstration lengths are required for Gymnasium; a missing Ts says
what the environment's step is; identical (or motionless) demonstrations are an error at
record and at fit-reference naming the file; a run without a criterion warns, on stderr and
in the run log.
"""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import config_from_yaml_text
from mbi_cli.core.demo import Demo
from mbi_cli.errors import ConfigError, DataFormatError
from mbi_cli.io.demos import DemoSet, write_demos
from mbi_cli.io.runs import read_run

from ..inproc import run_mbi

pytest.importorskip("gymnasium")

MINIMAL = """\
system:
  Ts: 1.0
  state_names: [position, velocity]
  u_low: [-1.0]
  u_high: [1.0]
plant:
  type: gymnasium
  env_id: MountainCarContinuous-v0
"""
LENGTHS = "episode: {duration_s: 30.0}\nteacher: {duration_s: 20.0}\n"
SPREAD = "teacher: {duration_s: 20.0, n_demos: 4, start: {spread: [0.3, 0.0]}}\n"


_mbi = run_mbi


def test_the_minimal_config_is_refused_by_mbi_run(tmp_path, capsys):
    cfg = tmp_path / "car.yaml"
    cfg.write_text(MINIMAL)
    code, out, err = _mbi(capsys, "run", "-c", cfg, "--out", tmp_path / "out")
    assert code == 3, out  # was 0 (then 1, before exit codes per error kind)
    assert "episode.duration_s: required for plant.type gymnasium" in err
    assert "the default 4 s would be 4 steps of system.Ts = 1 s" in err
    assert "MountainCarContinuous-v0 truncates after 999 steps" in err
    assert not (tmp_path / "out" / "run.h5").exists()


def test_the_demonstration_length_is_required_too():
    with pytest.raises(ConfigError, match=r"teacher.duration_s: required .* default 2 s would"):
        config_from_yaml_text(MINIMAL + "episode: {duration_s: 30.0}\n", "car.yaml")


def test_a_missing_ts_says_what_the_environment_steps():
    no_ts = MINIMAL.replace("  Ts: 1.0\n", "")
    with pytest.raises(ConfigError, match=r"system.Ts: required.*MountainCarContinuous-v0 has "
                       r"no dt.*set system.Ts to the period one step stands for"):  # fmt: skip
        config_from_yaml_text(no_ts + LENGTHS, "car.yaml")
    pendulum = no_ts.replace("MountainCarContinuous-v0", "Pendulum-v1").replace(
        "[position, velocity]", "[theta, theta_dot]"
    )
    # an environment with a dt gives it (tests/plants/test_gym_defaults.py): the error is the next
    # thing this config lacks, no longer Ts
    with pytest.raises(ConfigError, match=r"p.yaml: plant.observation: required") as exc:
        config_from_yaml_text(pendulum, "p.yaml")
    assert "Ts" not in str(exc.value)
    # and a Ts that disagrees with the environment's dt stays an error
    with pytest.raises(ConfigError, match=r"system.Ts: .*dt = 0.05 s"):
        config_from_yaml_text(pendulum.replace("system:\n", "system:\n  Ts: 0.1\n") + LENGTHS,
                              "p.yaml")  # fmt: skip


def test_identical_demonstrations_are_refused_at_record(tmp_path):
    cfg = config_from_yaml_text(MINIMAL + LENGTHS, "car.yaml")  # every demo from (0, 0)
    out = tmp_path / "demos.h5"
    with pytest.raises(ConfigError, match=r"car.yaml: teacher: .*demos.h5 \(not written\) are "
                       r"degenerate: all 10 demonstrations are the same path"):  # fmt: skip
        pipeline.record(cfg, out)
    assert not out.exists()


def _demos_file(path, cfg, states) -> None:
    demos = [Demo(t=np.arange(len(s)) * cfg.system.Ts, state=s, direction="", source="test")
             for s in states]  # fmt: skip
    write_demos(path, DemoSet.from_config(demos, cfg, source=str(path)))


def test_degenerate_demonstrations_are_refused_at_fit_reference(tmp_path):
    cfg = config_from_yaml_text(MINIMAL + LENGTHS, "car.yaml")
    path = tmp_path / "same.h5"
    path_ = np.column_stack([np.linspace(-0.5, -0.3, 21), np.full(21, 0.01)])
    _demos_file(path, cfg, [path_, path_.copy(), path_.copy()])
    with pytest.raises(DataFormatError, match=r"same.h5: degenerate demonstrations: all 3 "):
        pipeline.fit_reference(path, cfg, tmp_path / "ref.h5")
    still = tmp_path / "still.h5"
    _demos_file(still, cfg, [np.tile([-0.5, 0.0], (21, 1)), np.tile([-0.4, 0.0], (21, 1))])
    with pytest.raises(DataFormatError, match=r"still.h5: .*every transition .* is ~0"):
        pipeline.fit_reference(still, cfg, tmp_path / "ref.h5")
    assert not (tmp_path / "ref.h5").exists()
    # different starts: fitted
    _demos_file(path, cfg, [path_, path_ + [0.05, 0.0]])
    assert pipeline.fit_reference(path, cfg, tmp_path / "ref.h5").n_demos == 2


def test_a_run_without_a_success_criterion_warns_and_the_run_log_says_so(tmp_path, capsys):
    cfg = tmp_path / "car.yaml"
    cfg.write_text(MINIMAL + SPREAD + "episode: {duration_s: 20.0}\nrun: {episodes: 2}\n")
    code, out, err = _mbi(capsys, "run", "-c", cfg, "--out", tmp_path / "out")
    assert code == 0, err
    assert "no success criterion" in out  # the table says it
    assert "warning: " in err and "no success criterion (success.kind: none" in err
    meta = read_run(tmp_path / "out" / "run.h5").meta
    assert any("no success criterion" in w for w in meta["warnings"])
