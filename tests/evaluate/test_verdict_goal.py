"""Goal-reaching Gymnasium tasks: an episode the environment terminated at its goal is a
success with ``success.goal: terminated``; one it truncated, or that ran its length, is not.

Before, MountainCarContinuous-v0 (which terminates once the car reaches position 0.45) was
always judged a failure: the hold window of the bands includes the step before the goal,
and ``hold_s: 0`` is refused. All on the real environment, through the real imitation loop,
driven by a scripted energy-pumping teacher (full throttle along the velocity).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from mbi_cli.config import config_from_yaml_text, load_config
from mbi_cli.errors import ConfigError, DataFormatError
from mbi_cli.evaluate.metrics import band_analysis, evaluate_run, summary_table
from mbi_cli.imitation.loop import run_episode
from mbi_cli.io.runs import RunLog, read_run, write_run
from mbi_cli.plants import make_plant

pytest.importorskip("gymnasium")

# One step of MountainCarContinuous-v0 is taken to last 1 s (it has no dt).
CAR = """
system:
  Ts: 1.0
  state_names: [position, velocity]
  u_low: [-1.0]
  u_high: [1.0]
plant: {type: gymnasium, env_id: MountainCarContinuous-v0}
teacher: {duration_s: 300.0, start: {state: [-0.5, 0.0], spread: [0.1, 0.0]}}
episode: {duration_s: 300.0, initial: {kind: state, state: [-0.5, 0.0]}}
"""
BANDS = "success: {kind: bands, bands: {position: [0.45, 0.7]}, hold_s: 1.0}\n"
GOAL = "success: {goal: terminated}\n"
GOAL_AND_BANDS = "success: {kind: bands, bands: {position: [0.45, 0.7]}, goal: terminated}\n"


class EnergyTeacher:
    """The scripted hand in the loop's controller slot: u = sign(velocity) at full throttle
    (learns nothing; its desired state is the state itself)."""

    inverse = ()
    periodic = np.zeros(2, dtype=bool)

    def start_episode(self) -> None:
        pass

    def act(self, s, prev_s, prev_u):
        return s.copy(), np.array([1.0 if s[1] >= 0 else -1.0]), 0

    def learn_last(self, prev_s, s, prev_u) -> None:
        pass


def _episode(text: str, *overrides: str):
    cfg = config_from_yaml_text(text, "car.yaml", overrides)
    plant = make_plant(cfg)
    try:
        plant.reset(seed=0)
        n = int(round(cfg.episode.duration_s / cfg.system.Ts))
        ep = run_episode(plant, EnergyTeacher(), index=0, n_steps=n, initial_state=[-0.5, 0.0])
    finally:
        plant.close()
    return cfg, ep


@pytest.fixture(scope="module")
def reached():
    """The energy teacher from the valley floor reaches the goal (measured: step 106)."""
    return _episode(CAR + GOAL)[1]


def _row(ep, text: str) -> dict:
    cfg = config_from_yaml_text(text, "car.yaml")
    return evaluate_run(RunLog.from_config(cfg, [ep]))["episodes"][0]


def test_the_run_log_records_that_the_environment_terminated_the_episode(reached):
    assert reached.end == "terminated" and not reached.interrupted
    assert reached.n_steps == 106
    assert reached.state[-1, 0] >= 0.45 > reached.state[-2, 0]  # the goal, reached at the end


def test_bands_alone_judge_the_goal_a_failure_the_goal_criterion_a_success(reached):
    # the old verdict, still what bands with a hold say: s_105 is in the window, short of 0.45
    assert _row(reached, CAR + BANDS)["success"] is False
    row = _row(reached, CAR + GOAL)
    assert row["success"] is True and row["end"] == "terminated"
    assert row["time_to_success_s"] == pytest.approx(106.0)  # when it terminated
    row = _row(reached, CAR + GOAL_AND_BANDS)  # and its last state is in the bands
    assert row["success"] is True and row["time_to_success_s"] == pytest.approx(106.0)
    # a terminal state outside the bands is another ending (e.g. a fallen pole): no success
    other = CAR + "success: {kind: bands, bands: {position: [-1.3, 0.0]}, goal: terminated}\n"
    assert _row(reached, other)["success"] is False


def test_a_truncated_episode_and_one_that_ran_its_length_are_no_success():
    # the environment's time limit cuts the climb at 50 steps
    cfg, cut = _episode(CAR + GOAL, "plant.make_kwargs.max_episode_steps=50",
                        "episode.duration_s=50.0")  # fmt: skip
    assert cut.end == "truncated" and cut.n_steps == 50
    row = evaluate_run(RunLog.from_config(cfg, [cut]))["episodes"][0]
    assert row["success"] is False and row["time_to_success_s"] is None
    # mbi's own episode length ends it first
    cfg, short = _episode(CAR + GOAL, "episode.duration_s=60.0")
    assert short.end == "duration" and short.n_steps == 60
    assert evaluate_run(RunLog.from_config(cfg, [short]))["episodes"][0]["success"] is False


def test_the_end_is_written_and_read_back_and_older_files_read_as_unknown(reached, tmp_path):
    cfg = config_from_yaml_text(CAR + GOAL, "car.yaml")
    path = tmp_path / "run.h5"
    write_run(path, RunLog.from_config(cfg, [reached]))
    back = read_run(path)
    assert back.episodes[0].end == "terminated"
    result = evaluate_run(back)
    assert result["summary"]["n_success"] == 1 and result["summary"]["ends"] == {"terminated": 1}
    table = summary_table(result)
    assert "the plant terminated them (their goal)" in str(table.caption)
    assert "episode ends: 1 terminated" in str(table.caption)

    with h5py.File(path, "a") as f:  # as a file written before mbi recorded the end
        del f["episodes/ep_000"].attrs["end"]
    old = read_run(path)
    assert old.episodes[0].end is None
    # not recorded is not terminated: no success by guessing
    assert evaluate_run(old)["episodes"][0]["success"] is False
    assert evaluate_run(old)["summary"]["ends"] == {"unknown": 1}

    with h5py.File(path, "a") as f:
        f["episodes/ep_000"].attrs["end"] = "exploded"
    with pytest.raises(DataFormatError, match="attribute 'end' is 'exploded'"):
        read_run(path)


def test_band_analysis_says_the_same_as_the_evaluation(reached):
    from mbi_cli.evaluate.metrics import SuccessBands

    cfg = config_from_yaml_text(CAR + GOAL, "car.yaml")
    crit = SuccessBands.from_config(cfg.success, cfg.system.state_names)
    assert crit.describe() == {"bands": {}, "hold_s": 1.0, "goal": "terminated"}
    assert band_analysis(reached, 1.0, crit) == (True, pytest.approx(106.0))


def test_a_goal_on_a_plant_that_never_terminates_is_refused():
    with pytest.raises(ConfigError, match="success.goal: terminated: the pendulum plant never"):
        load_config("pendulum", ["success.goal=terminated"])


def test_how_an_episode_ended_from_its_last_step():
    from mbi_cli.core.episode import episode_end

    assert episode_end(False, None) == "duration"  # no step at all: nothing ended it early
    assert episode_end(False, {"done": False, "terminated": False}) == "duration"
    assert episode_end(False, {"done": True, "terminated": True}) == "terminated"
    assert episode_end(False, {"done": True, "truncated": True}) == "truncated"
    assert episode_end(False, {"done": True}) == "plant"  # a plant that does not say why
    assert episode_end(True, {"done": True, "terminated": True}) == "interrupted"
