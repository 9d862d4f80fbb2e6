"""An episode that starts inside its success bands and stays there learned nothing: it is
reported as started in band and is no success unless ``success.count_started_in_band``.

Before, over the serial emulator, episodes after the first started upright and the table
said "3/3 episodes successful" with times to success of 0.00 s. The episodes here are the
pendulum's (alpha, alpha_dot) with known answers: one swing-up from hanging, two that start
upright and stay.
"""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.core.episode import EpisodeLog
from mbi_cli.evaluate.metrics import (
    SuccessBands,
    band_analysis,
    episode_verdict,
    evaluate_run,
    summary_table,
)
from mbi_cli.io.runs import RunLog, write_run

TS = 0.03  # configs/pendulum.yaml's


def _episode(alpha, index: int) -> EpisodeLog:
    alpha = np.asarray(alpha, dtype=float)
    T = alpha.size - 1
    state = np.column_stack([alpha, np.zeros(T + 1)])
    return EpisodeLog(
        index=index, t=TS * np.arange(T), state=state, desired=state[1:].copy(),
        u=np.zeros((T, 1)), step_time=np.full(T, 1e-4), flags=np.zeros(T, np.uint8),
        memory_size=np.arange(1, T + 1), end="duration",
    )  # fmt: skip


def _swing_up(index: int = 0) -> EpisodeLog:
    alpha = np.full(101, -3.0)  # hanging, then upright from s_40 (t = 1.2 s) to the end
    alpha[40:] = 0.02
    return _episode(alpha, index)


def _upright(index: int) -> EpisodeLog:
    return _episode(np.full(101, 0.01), index)  # upright from s_0 on


def _run(*overrides: str) -> RunLog:
    cfg = load_config("pendulum", list(overrides))
    return RunLog.from_config(cfg, [_swing_up(0), _upright(1), _upright(2)])


def test_episodes_that_start_upright_are_reported_and_not_counted():
    result = evaluate_run(_run())
    s, rows = result["summary"], result["episodes"]
    assert s["n_success"] == 1  # was 3: the two upright starts counted at t = 0.00
    assert s["n_judged"] == 1  # they are neither successes nor failures of learning
    assert s["success_rate"] == 1.0
    assert s["n_started_in_band"] == 2
    assert rows[0]["success"] is True
    assert rows[0]["started_in_band"] is False
    assert rows[0]["time_to_success_s"] == pytest.approx(1.2)
    for r in rows[1:]:
        assert r["started_in_band"] is True
        assert r["success"] is None
        assert r["time_to_success_s"] is None
    assert s["median_time_to_success_s"] == pytest.approx(1.2)  # of the real success only

    table = summary_table(result)
    caption = " ".join(str(table.caption).split())
    assert "1/1 episodes successful" in caption
    assert "2 started in the bands and stayed (start): not judged" in caption
    ok_column = [str(c) for c in table.columns[1].cells]
    assert ok_column[:3] == ["[green]yes[/]", "[yellow]start[/]", "[yellow]start[/]"]


def test_the_config_may_count_them():
    result = evaluate_run(_run("success.count_started_in_band=true"))
    s, rows = result["summary"], result["episodes"]
    assert s["n_success"] == 3
    assert s["n_judged"] == 3
    assert s["n_started_in_band"] == 2
    assert [r["time_to_success_s"] for r in rows[1:]] == [0.0, 0.0]
    assert all(r["started_in_band"] for r in rows[1:])
    assert s["success_criterion"]["count_started_in_band"] is True
    assert "counted as successes" in str(summary_table(result).caption)


def test_leaving_the_band_and_coming_back_is_a_success():
    alpha = np.full(101, 0.01)
    alpha[10:30] = 1.0  # knocked out, then back up from s_30 (t = 0.9 s)
    ep = _episode(alpha, 0)
    crit = SuccessBands(((0, -0.1, 0.1),), 1.0, ("alpha",))
    v = episode_verdict(ep, TS, crit)
    assert v.success and not v.started_in_band
    assert v.time_to_success_s == pytest.approx(0.9)


def test_every_caller_of_band_analysis_agrees():
    # reproduce.py, scripts and benchmarks judge with band_analysis: the same verdicts
    crit = SuccessBands(((0, -0.1, 0.1),), 1.0, ("alpha",))
    assert band_analysis(_upright(1), TS, crit) == (False, None)
    counted = SuccessBands(((0, -0.1, 0.1),), 1.0, ("alpha",), count_started_in_band=True)
    assert band_analysis(_upright(1), TS, counted) == (True, 0.0)
    assert band_analysis(_swing_up(), TS, crit) == (True, pytest.approx(1.2))


def test_mbi_evaluate_of_a_run_file_and_its_override(tmp_path):
    path = tmp_path / "run.h5"
    write_run(path, _run())
    result, _ = pipeline.evaluate(path)
    assert result["summary"]["n_success"] == 1 and result["summary"]["n_started_in_band"] == 2
    result, _ = pipeline.evaluate(path, overrides=["success.count_started_in_band=true"])
    assert result["summary"]["n_success"] == 3
