"""mbi reproduce: the paper's experiments write their figures and a Markdown table."""

from __future__ import annotations

import subprocess
import sys

import pytest

MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]


def test_fig1_writes_its_figure_and_numbers(tmp_path):
    r = subprocess.run([*MBI, "reproduce", "fig1", "--out", str(tmp_path)], capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    md = (tmp_path / "RESULTS.md").read_text()
    assert md.count("| (") == 4 and "fig1.png" in md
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
