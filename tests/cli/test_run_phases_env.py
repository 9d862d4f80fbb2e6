"""``$MBI_PHASES``: ``mbi run`` writes the CPU seconds of each of its stages there (issue 21:
``benchmarks/cli_times.py`` shows where a warm run's time goes); without it, nothing."""

from __future__ import annotations

import json

from ..inproc import run_mbi
from ..paths import PENDULUM_CONFIG

SHORT = ["-n", "1", "--set", "teacher.n_per_direction=1", "--set", "episode.duration_s=1"]


def test_each_stage_s_cpu_seconds_in_order(tmp_path, monkeypatch, capsys):
    phases = tmp_path / "phases.json"
    monkeypatch.setenv("MBI_PHASES", str(phases))
    code, out, err = run_mbi(capsys, "run", "-c", PENDULUM_CONFIG, "-o", tmp_path / "run", *SHORT)
    assert code == 0, err
    cpu = json.loads(phases.read_text())
    assert list(cpu) == [
        "start-up and imports", "record", "fit-reference", "kernels loaded", "imitate",
        "evaluate", "summary on screen", "plots", "write evaluation.json", "files listed",
    ]  # fmt: skip
    assert all(v >= 0 for v in cpu.values()) and cpu["plots"] > 0
    # the summary comes before the plots are drawn, the files written after
    assert out.index("episodes successful") < out.index("plot: ")
    assert "plots" not in out.split("evaluate", 1)[1].split("reference:")[0]  # not a stage shown


def test_nothing_is_written_without_it(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("MBI_PHASES", raising=False)
    code, _, err = run_mbi(capsys, "run", "-c", PENDULUM_CONFIG, "-o", tmp_path / "run", *SHORT)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
