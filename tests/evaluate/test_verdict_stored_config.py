"""A run is judged by its own criterion, by one given on purpose, or not at all: never by a
guess. Before: a run whose stored config no longer validated (its plant package not installed)
was judged by a default "first periodic state within +-0.1 for 1 s"."""

from __future__ import annotations

import uuid

import numpy as np
import pytest

from mbi_cli.cli import main
from mbi_cli.core.episode import EpisodeLog
from mbi_cli.errors import ConfigError
from mbi_cli.evaluate import evaluate_run
from mbi_cli.io.runs import RunLog, read_run, write_run
from mbi_cli.pipeline import evaluate

TS = 0.1


def _episode(alpha: float, T: int = 30) -> EpisodeLog:
    """Hanging for 1 s, then alpha held at ``alpha`` rad to the end."""
    a = np.full(T + 1, 3.0)
    a[10:] = alpha
    state = np.column_stack([a, np.zeros(T + 1)])
    return EpisodeLog(
        index=0, t=TS * np.arange(T), state=state, desired=state[1:].copy(), u=np.zeros((T, 1)),
        step_time=np.full(T, 1e-4), flags=np.zeros(T, np.uint8), memory_size=np.arange(1, T + 1),
    )  # fmt: skip


def _run(config_yaml: str, alpha: float = 0.08) -> RunLog:
    return RunLog(
        episodes=[_episode(alpha)], Ts=TS, state_names=("alpha", "alpha_dot"),
        units=("rad", "rad/s"), periodic=np.array([True, False]), input_names=("u",),
        input_units=("V",), config_yaml=config_yaml,
    )  # fmt: skip


def _missing_plant() -> str:
    """A plant type name no installed plugin can have."""
    from mbi_cli.core import registry

    name = f"cartpole_{uuid.uuid4().hex[:8]}"
    assert name not in registry.available()
    return name


def _unvalidatable(plant: str) -> str:
    # its own criterion: |alpha| <= 0.05 for 1 s. alpha = 0.08 fails it (a +-0.1 guess passes)
    return (
        f"plant: {{type: {plant}}}\nsystem: {{Ts: {TS}}}\n"
        "success: {kind: bands, bands: {alpha: [-0.05, 0.05]}, hold_s: 1.0}\n"
    )


def test_a_run_whose_config_does_not_validate_is_an_error_not_a_guess(tmp_path, capsys):
    plant = _missing_plant()
    run = _run(_unvalidatable(plant))
    with pytest.raises(ConfigError, match=plant):
        evaluate_run(run)
    path = tmp_path / "run.h5"
    write_run(path, run)
    with pytest.raises(ConfigError, match="does not validate"):
        evaluate(path)
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", str(path)])
    out, err = capsys.readouterr()
    assert exc.value.code == 3, (out, err)  # a config error
    assert plant in err and "--set success.kind=bands" in " ".join(err.split())
    assert "success" not in out.lower()  # no table, no rate


def test_a_whole_criterion_given_on_purpose_judges_it(tmp_path):
    plant = _missing_plant()
    path = tmp_path / "run.h5"
    write_run(path, _run(_unvalidatable(plant)))
    # the stored bands, asked for by name: 0.08 rad is outside +-0.05
    res, _ = evaluate(path, overrides=["success.kind=bands"])
    assert res["summary"]["success_criterion"] == {
        "bands": {"alpha": [-0.05, 0.05]}, "hold_s": 1.0
    }  # fmt: skip
    assert res["episodes"][0]["success"] is False
    assert res["summary"]["n_success"] == 0
    # another band on purpose
    res, _ = evaluate(path, overrides=["success.bands.alpha=[-0.1, 0.1]"])
    assert res["episodes"][0]["success"] is True
    # plots work too (the goal box is the criterion given, not the unreadable one)
    res, paths = evaluate(path, tmp_path / "plots", overrides=["success.hold_s=0.5"])
    assert res["summary"]["success_criterion"]["hold_s"] == 0.5
    assert {p.name for p in paths} >= {"phase_plane.png", "learning_curve.png"}
    # anything but success.* needs the run's config to validate
    with pytest.raises(ConfigError, match=f"unknown plant type '{plant}'"):
        evaluate(path, overrides=["success.kind=bands", "inverse.k=5"])


def test_no_criterion_left_after_the_overrides_is_an_error(tmp_path):
    path = tmp_path / "run.h5"
    text = f"plant: {{type: {_missing_plant()}}}\nsystem: {{Ts: {TS}}}\n"  # success from the plant
    write_run(path, _run(text))
    with pytest.raises(ConfigError, match="no criterion to judge by"):
        evaluate(path, overrides=["success.hold_s=2"])
    with pytest.raises(ConfigError, match="'theta' is not a state"):
        evaluate(path, overrides=["success.kind=bands", "success.bands.theta=[-1, 1]"])


def test_a_run_log_without_a_config_is_not_judged():
    res = evaluate_run(_run(""))
    assert res["episodes"][0]["success"] is None
    assert res["summary"]["n_success"] is None
    assert res["summary"]["success_rate"] is None
    assert res["summary"]["success_criterion"] is None
    # an explicit criterion still judges it
    res = evaluate_run(_run(""), success_angle=0.1)
    assert res["episodes"][0]["success"] is True


def test_a_valid_stored_config_is_judged_by_its_own_bands(tmp_path):
    text = f"system: {{Ts: {TS}}}\nsuccess: {{kind: bands, bands: {{alpha: [-0.05, 0.05]}}}}\n"
    path = tmp_path / "run.h5"
    write_run(path, _run(text))
    run = read_run(path)
    assert evaluate_run(run)["episodes"][0]["success"] is False
    assert evaluate_run(_run(text, alpha=0.04))["episodes"][0]["success"] is True
