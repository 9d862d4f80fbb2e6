"""mbi reproduce: the paper's experiments write their figures and a Markdown table."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from mbi_cli.llr.illustration import fig1_experiment

MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]


def _fig1_rows(md: str) -> dict[str, tuple[str, float, float]]:
    """The table's rows: label -> (description, RMSE, kept fraction in x >= 0)."""
    rows = {}
    for line in md.splitlines():
        m = re.fullmatch(r"\| \(([a-d])\) (.+) \| (\d+\.\d{4}) \| ([01]\.\d{2}) \|", line)
        if m:
            rows[m[1]] = (m[2], float(m[3]), float(m[4]))
    return rows


def test_fig1_writes_its_figure_and_numbers(tmp_path):
    r = subprocess.run([*MBI, "reproduce", "fig1", "--out", str(tmp_path)], capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    md = (tmp_path / "RESULTS.md").read_text()
    rows = _fig1_rows(md)
    assert sorted(rows) == ["a", "b", "c", "d"], md
    # the numbers are those of the experiment (seed 0, the default), as rounded there
    result = fig1_experiment(seed=0)
    head = f"## Fig. 1 (seed 0: {result.n_stream} samples, n_max {result.n_max}, k {result.k}, "
    assert md.startswith(head + "gamma 0.95, noise std 0.1)\n"), md
    for p in result.panels:
        description, rmse, kept = rows[p.label]
        assert description == p.description, rows
        assert rmse == pytest.approx(p.rmse, abs=5e-5), (p.label, rmse, p.rmse)
        assert kept == pytest.approx(p.nonlinear_fraction, abs=5e-3), (p.label, kept)
    # and they show the paper's Fig. 1: memory management keeps the samples where the
    # function is nonlinear and fits it almost exactly, oldest-first replacement does not;
    # adjustment halves the error of noisy samples, which stays above the noiseless one
    rmse = {label: row[1] for label, row in rows.items()}
    kept = {label: row[2] for label, row in rows.items()}
    assert rmse["a"] < 0.02, rmse
    assert rmse["a"] <= 0.7 * rmse["b"], rmse
    assert kept["a"] >= 0.93, kept
    assert kept["a"] >= kept["b"] + 0.2, kept
    assert rmse["c"] < rmse["d"], rmse
    assert rmse["c"] > rmse["a"], rmse
    assert "![Fig. 1](fig1.png)" in md
    assert (tmp_path / "fig1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "fig1.png").stat().st_size > 10_000


def test_unknown_experiment_is_a_usage_error():
    r = subprocess.run([*MBI, "reproduce", "fig9"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "fig1" in r.stderr


@pytest.mark.slow
def test_pendulum_reproduces_the_swing_up(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    from mbi_cli.reproduce import reproduce

    md = reproduce("pendulum", tmp_path / "out", seeds=1)
    assert "| 0 | yes | 10/10 |" in md
    rate = float(md.split("| 0 | yes | 10/10 | ")[1].split(" of ")[0])
    assert rate >= 0.98
    assert (tmp_path / "out" / "first_episode.png").is_file()
    assert list((tmp_path / "cache" / "mbi").glob("bang-bang-*.json"))  # computed once, kept


@pytest.mark.slow
def test_arm_reproduces_the_paths_and_the_obstacle(tmp_path):
    from mbi_cli.reproduce import reproduce

    md = reproduce("arm", tmp_path)
    rows = {ln.split(" | ")[0].strip("| "): ln.split(" | ") for ln in md.splitlines()
            if ln.startswith(("| loop", "| figure8", "| mbi", "| tracking"))}  # fmt: skip
    assert float(rows["figure8"][4]) >= 0.95 and rows["figure8"][6] == "yes"
    assert rows["loop"][6] == "yes"
    # imitation presses less against the box than the clock-driven tracker
    assert float(rows["mbi"][3]) < float(rows["tracking"][3])
    assert (tmp_path / "figure8-arm_paths.png").is_file()
