"""Metrics registered by name: values with known answers in every evaluation, clear errors,
and none registered leaves the evaluation as it was."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mbi_cli.core.episode import EpisodeLog
from mbi_cli.errors import InputError, MbiError
from mbi_cli.evaluate import evaluate_run
from mbi_cli.evaluate.registry import Metric, metrics, register_metric, unregister_metric
from mbi_cli.io.runs import RunLog

TS = 0.1


def _episode(index: int, u: list[float]) -> EpisodeLog:
    T = len(u)
    state = np.column_stack([np.linspace(3.0, 0.0, T + 1), np.zeros(T + 1)])
    return EpisodeLog(index=index, t=TS * np.arange(T), state=state, desired=state[1:].copy(),
                      u=np.asarray(u, dtype=float).reshape(T, 1), step_time=np.full(T, 1e-4),
                      flags=np.zeros(T, np.uint8), memory_size=np.arange(1, T + 1))  # fmt: skip


def _run(*episodes: EpisodeLog) -> RunLog:
    return RunLog(episodes=list(episodes), Ts=TS, state_names=("alpha", "alpha_dot"),
                  units=("rad", "rad/s"), periodic=np.array([True, False]), input_names=("u",),
                  input_units=("V",), meta={}, config_yaml=f"system: {{Ts: {TS}}}\n")  # fmt: skip


@pytest.fixture
def registered():
    added: list[str] = []

    def add(metric: Metric, **kw) -> Metric:
        added.append(metric.name)
        return register_metric(metric, **kw)

    yield add
    for name in added:
        unregister_metric(name)


def _effort(ep: EpisodeLog, run: RunLog) -> float | None:
    u = np.asarray(ep.u, dtype=float).reshape(ep.n_steps, run.n_input)
    return float(np.sum(u**2) * run.Ts) if ep.n_steps else None


def test_a_registered_metric_is_in_every_episode_and_the_summary(registered):
    registered(Metric("effort", _effort, "sum of u^2 Ts", unit="V^2 s", sweep=True))
    run = _run(_episode(0, [1.0, -2.0, 0.5]), _episode(1, [3.0, 0.0]))
    res = evaluate_run(run)
    # by hand: (1 + 4 + 0.25) * 0.1 = 0.525 and 9 * 0.1 = 0.9; the run: their mean
    assert [r["effort"] for r in res["episodes"]] == pytest.approx([0.525, 0.9], abs=1e-15)
    assert res["summary"]["effort"] == pytest.approx((0.525 + 0.9) / 2, abs=1e-15)
    assert res["summary"]["registered_metrics"] == {
        "effort": {"description": "sum of u^2 Ts", "unit": "V^2 s", "sweep": True}
    }


def test_its_own_summary_and_undefined_episodes(registered):
    def first_u(ep, run):
        return float(ep.u[0, 0]) if ep.u[0, 0] > 0 else None  # undefined for a negative start

    registered(Metric("first_u", first_u, summary=lambda values: max(v or 0 for v in values)))
    res = evaluate_run(_run(_episode(0, [2.0, 1.0]), _episode(1, [-1.0]), _episode(2, [5.0])))
    assert [r["first_u"] for r in res["episodes"]] == [2.0, None, 5.0]
    assert res["summary"]["first_u"] == 5.0
    unregister_metric("first_u")
    registered(Metric("first_u", first_u))  # default: the mean of the defined ones
    res = evaluate_run(_run(_episode(0, [2.0]), _episode(1, [-1.0]), _episode(2, [5.0])))
    assert res["summary"]["first_u"] == 3.5


def test_without_registered_metrics_the_evaluation_has_no_trace_of_them():
    assert metrics() == []
    res = evaluate_run(_run(_episode(0, [1.0, 2.0])))
    assert "registered_metrics" not in res["summary"]
    assert set(res["episodes"][0]) >= {"tracking_rmse", "rms_input"}


def test_bad_metrics_are_refused_with_their_name(registered):
    with pytest.raises(InputError, match="identifier"):
        Metric("input effort", _effort)
    with pytest.raises(InputError, match="function"):
        Metric("effort", 3.0)
    registered(Metric("effort", _effort))
    with pytest.raises(InputError, match="'effort' is already registered"):
        register_metric(Metric("effort", _effort))
    register_metric(Metric("effort", lambda ep, run: 1.0), replace=True)
    assert evaluate_run(_run(_episode(0, [1.0])))["summary"]["effort"] == 1.0

    registered(Metric("rms_input", _effort))  # a built-in key of the evaluation
    with pytest.raises(InputError, match="'rms_input': the name of a built-in key"):
        evaluate_run(_run(_episode(0, [1.0])))
    unregister_metric("rms_input")

    registered(Metric("broken", lambda ep, run: 1 / 0))
    with pytest.raises(MbiError, match="metric 'broken' failed: ZeroDivisionError"):
        evaluate_run(_run(_episode(0, [1.0])))
    unregister_metric("broken")

    registered(Metric("nan", lambda ep, run: math.nan if ep.index == 1 else 0.0))
    with pytest.raises(MbiError, match="metric 'nan', episode 1: expected a finite number"):
        evaluate_run(_run(_episode(0, [1.0]), _episode(1, [1.0])))
    unregister_metric("nan")

    registered(Metric("text", lambda ep, run: "high"))
    with pytest.raises(MbiError, match="metric 'text', episode 0: .* got 'high'"):
        evaluate_run(_run(_episode(0, [1.0])))


def test_a_sweep_column_cannot_take_a_table_name(registered):
    from mbi_cli.sweep import _sweep_metrics

    registered(Metric("effort", _effort, sweep=True))
    registered(Metric("quiet", _effort))  # not a sweep column
    assert _sweep_metrics() == ["effort"]
    registered(Metric("wall_s", _effort, sweep=True))
    with pytest.raises(InputError, match="'wall_s': the name of a column of the sweep's table"):
        _sweep_metrics()
