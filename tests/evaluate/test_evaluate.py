"""Metrics, table and plots of a run, checked on hand-built episodes with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from rich.console import Console

from mbi_cli.core.demo import Demo
from mbi_cli.core.episode import BOOTSTRAP, DEADLINE_MISS, GUARD, SATURATED, EpisodeLog
from mbi_cli.errors import InputError
from mbi_cli.evaluate import evaluate_run, summary_table, upright_analysis
from mbi_cli.evaluate.plots import _break_wraps, plot_run
from mbi_cli.io.demos import DemoSet
from mbi_cli.io.runs import RunLog

TS = 0.1
NAMES = ("alpha", "alpha_dot")


def _episode(alpha, index: int = 0, desired=None, u=None, step_time=None, flags=None):
    """An episode whose measured alpha is ``alpha`` (T+1 values); alpha_dot = 0."""
    alpha = np.asarray(alpha, dtype=float)
    T = alpha.size - 1
    state = np.column_stack([alpha, np.zeros(T + 1)])
    return EpisodeLog(
        index=index,
        t=TS * np.arange(T),
        state=state,
        desired=state[1:].copy() if desired is None else np.asarray(desired, dtype=float),
        u=np.zeros((T, 1)) if u is None else np.asarray(u, dtype=float).reshape(T, 1),
        step_time=np.full(T, 1e-4) if step_time is None else np.asarray(step_time, dtype=float),
        flags=np.zeros(T, np.uint8) if flags is None else np.asarray(flags, dtype=np.uint8),
        memory_size=np.arange(1, T + 1),
    )


#: The stored config of the hand-built runs: the pendulum's layout, judged |alpha| <= 0.1 for
#: 1 s (a run log without a config is not judged at all)
CONFIG = f"""
system: {{Ts: {TS}}}
success: {{kind: bands, bands: {{alpha: [-0.1, 0.1]}}, hold_s: 1.0}}
"""


def _run(*episodes, meta=None, config_yaml: str = CONFIG) -> RunLog:
    return RunLog(
        episodes=list(episodes),
        Ts=TS,
        state_names=NAMES,
        units=("rad", "rad/s"),
        periodic=np.array([True, False]),
        input_names=("u",),
        input_units=("V",),
        meta=meta or {},
        config_yaml=config_yaml,
    )


def _swing(T: int = 30, upright_from: int = 12) -> np.ndarray:
    """alpha: hanging (3.0 rad) for s_0 .. s_{upright_from-1}, then 0.05 rad."""
    alpha = np.full(T + 1, 3.0)
    alpha[upright_from:] = 0.05
    return alpha


def test_a_perfect_episode_has_zero_tracking_error():
    ep = _episode(_swing())
    row = evaluate_run(_run(ep))["episodes"][0]
    assert row["tracking_rmse"] == {"alpha": 0.0, "alpha_dot": 0.0}


def test_success_and_time_to_upright_exactly():
    # Ts = 0.1 s, T = 30 steps: states at 0.0 .. 3.0 s; the last 1.0 s is s_20 .. s_30.
    res = evaluate_run(_run(_episode(_swing(30, 12))))
    row = res["episodes"][0]
    assert row["success"] is True
    assert row["time_to_success_s"] == pytest.approx(1.2, abs=1e-12)
    assert row["n_steps"] == 30 and row["duration_s"] == pytest.approx(3.0)

    # Upright only from s_20 (t = 2.0 s): still a full second upright.
    ok, t_up = upright_analysis(_episode(_swing(30, 20)), TS, 0)
    assert ok, (ok, t_up)
    assert t_up == pytest.approx(2.0, abs=1e-12)
    # Upright from s_21: s_20 lies in the last second and is not upright.
    assert upright_analysis(_episode(_swing(30, 21)), TS, 0) == (False, None)

    # A single excursion inside the last second fails; one before it only delays t_up.
    late = _swing(30, 5)
    late[25] = 0.5
    assert upright_analysis(_episode(late), TS, 0) == (False, None)
    early = _swing(30, 5)
    early[15] = -0.5
    ok, t_up = upright_analysis(_episode(early), TS, 0)
    assert ok, (ok, t_up)
    assert t_up == pytest.approx(1.6, abs=1e-12)

    # The bound is inclusive, and angles are compared wrapped (2 pi - 0.05 is upright).
    edge = _swing(30, 10)
    edge[10:] = 0.1
    edge[-1] = 2 * math.pi - 0.05
    ok, t_up = upright_analysis(_episode(edge), TS, 0)
    assert ok, (ok, t_up)
    assert t_up == pytest.approx(1.0, abs=1e-12)


def test_starting_upright_and_too_short_episodes():
    # upright from s_0 on learned nothing: no success (evaluate/test_verdict_started_in_band.py)
    assert upright_analysis(_episode(np.zeros(31)), TS, 0) == (False, None)
    # 0.5 s upright is not a 1.0 s hold
    assert upright_analysis(_episode(np.r_[3.0, np.zeros(5)]), TS, 0) == (False, None)
    assert upright_analysis(_episode(np.zeros(1)), TS, 0) == (False, None)
    # a looser criterion passes what the default fails
    short = _run(_episode(np.r_[3.0, np.zeros(5)]))
    assert evaluate_run(short, hold_s=0.4)["episodes"][0]["success"] is True
    assert evaluate_run(short)["episodes"][0]["success"] is False


def test_tracking_error_wraps_around_pi():
    ep = _episode([3.0, -3.1], desired=[[3.1, 0.0]])
    rmse = evaluate_run(_run(ep))["episodes"][0]["tracking_rmse"]
    assert rmse["alpha"] == pytest.approx(2 * math.pi - 6.2, abs=1e-12)  # ~0.083, not 6.2
    assert rmse["alpha_dot"] == 0.0


def test_step_quantities_and_pooled_summary():
    flags = [SATURATED, SATURATED | GUARD, BOOTSTRAP, DEADLINE_MISS]
    a = _episode(
        _swing(4, 2),
        index=0,
        desired=np.column_stack([_swing(4, 2)[1:] + 1.0, np.zeros(4)]),
        u=[3.0, -3.0, 3.0, -3.0],
        step_time=[1e-3, 2e-3, 3e-3, 0.2],  # the last step misses the 0.1 s deadline
        flags=flags,
    )
    b = _episode(_swing(30, 12), index=1, u=np.zeros(30))
    res = evaluate_run(_run(a, b))
    ra, rb = res["episodes"]
    assert ra["tracking_rmse"]["alpha"] == pytest.approx(1.0)
    assert ra["rms_input"] == pytest.approx(3.0)
    assert (ra["saturated_fraction"], ra["guard_fraction"], ra["bootstrap_fraction"]) == (
        0.5,
        0.25,
        0.25,
    )
    assert ra["deadline_misses"] == 1
    assert ra["step_time_median_ms"] == pytest.approx(2.5)
    assert ra["step_time_p99_ms"] == pytest.approx(np.percentile([1, 2, 3, 200], 99))
    assert ra["final_memory_size"] == 4 and ra["success"] is False

    s = res["summary"]
    assert s["episodes"] == 2 and s["n_success"] == 1 and s["success_rate"] == 0.5
    assert s["median_time_to_success_s"] == pytest.approx(1.2)
    assert s["tracking_rmse"]["alpha"] == pytest.approx(math.sqrt(4 / 34))  # pooled steps
    assert s["rms_input"] == pytest.approx(math.sqrt(36 / 34))
    assert s["saturated_fraction"] == pytest.approx(2 / 34)
    assert s["deadline_misses"] == 1 and s["n_steps"] == 34
    assert s["success_criterion"] == {"bands": {"alpha": [-0.1, 0.1]}, "hold_s": 1.0}
    assert s["state_units"] == {"alpha": "rad", "alpha_dot": "rad/s"}


def test_result_is_json_without_nan():
    empty = _episode(np.zeros(1), index=2)  # interrupted before its first step
    empty.interrupted = True
    res = evaluate_run(_run(_episode(_swing()), empty, meta={"interrupted": True}))
    text = json.dumps(res, allow_nan=False)
    back = json.loads(text)
    row = back["episodes"][1]
    assert row["n_steps"] == 0 and row["tracking_rmse"]["alpha"] is None
    assert row["success"] is False and row["time_to_success_s"] is None
    assert back["summary"]["interrupted"] is True
    # nothing succeeds: median is None, not NaN
    res = evaluate_run(_run(_episode(np.full(31, 3.0))))
    assert res["summary"]["median_time_to_success_s"] is None
    assert res["summary"]["success_rate"] == 0.0
    json.dumps(evaluate_run(_run()), allow_nan=False)  # no episodes at all


def test_bad_arguments():
    with pytest.raises(InputError, match="success_angle"):
        evaluate_run(_run(_episode(_swing())), success_angle=-1)
    with pytest.raises(InputError, match="angle_dim"):
        evaluate_run(_run(_episode(_swing())), angle_dim="beta")


def test_summary_table_renders_and_collapses():
    many = _run(*[_episode(_swing(30, 12), index=i) for i in range(30)])
    console = Console(record=True, width=100)
    console.print(summary_table(evaluate_run(many), max_rows=6))
    text = console.export_text()
    assert "all" in text and "100%" in text and "..." in text and "24 episodes not shown" in text
    assert "[rad]" in text and "alpha_dot" in text
    lines = [ln for ln in text.splitlines() if ln.strip().split(" ")[0].isdigit()]
    assert [int(ln.split()[0]) for ln in lines][:6] == [0, 1, 2, 27, 28, 29]


def test_plots_are_written_as_png(tmp_path):
    demos = DemoSet(
        [Demo(TS * np.arange(31), np.column_stack([_swing(), np.zeros(31)]), "cw", "t")],
        TS,
        NAMES,
        ("rad", "rad/s"),
        np.array([True, False]),
    )
    wrap = np.linspace(2.5, 4.0, 31)  # crosses +pi: the phase-plane line must break there
    wrap = (wrap + math.pi) % (2 * math.pi) - math.pi
    flags = np.zeros(30, np.uint8)
    flags[:3] = BOOTSTRAP
    flags[5] = SATURATED
    run = _run(_episode(_swing(), 0, flags=flags), _episode(wrap, 1))
    paths = plot_run(run, tmp_path / "plots", demos=demos, episode=1)
    assert [p.name for p in paths] == ["phase_plane.png", "episode_001.png", "learning_curve.png"]
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    with pytest.raises(InputError, match="no episode 7"):
        plot_run(run, tmp_path / "plots", episode=7)
    x, y = _break_wraps(wrap, np.arange(31.0))
    assert x.size == 32 and np.isnan(x).sum() == 1 and np.isnan(y).sum() == 1


def test_plots_with_many_episodes(tmp_path):
    run = _run(*[_episode(_swing(30, 5 + i % 10), index=i) for i in range(15)])
    paths = plot_run(run, tmp_path)
    assert [p.name for p in paths] == ["phase_plane.png", "episode_000.png", "learning_curve.png"]
    assert all(p.stat().st_size > 5000 for p in paths)
