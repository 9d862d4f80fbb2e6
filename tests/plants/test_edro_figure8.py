"""A self-crossing path end to end: the figure-eight of configs/edro-figure8.yaml is imitated
whole (both lobes, at the demonstrated pace), and `mbi evaluate` says so."""

from __future__ import annotations

import json
import re

import pytest
from typer.testing import CliRunner

from mbi_cli import pipeline
from mbi_cli.cli import app
from mbi_cli.config import load_config

from ..paths import ROOT

FIGURE8 = ROOT / "configs" / "edro-figure8.yaml"


@pytest.fixture(scope="module")
def figure8(tmp_path_factory):
    """Demos, reference and a 10-episode run of the figure-eight (seed 0)."""
    out = tmp_path_factory.mktemp("figure8")
    cfg = load_config(FIGURE8)
    demos, ref, inv, run = (out / f"{n}.h5" for n in ("demos", "ref", "inv", "run"))
    pipeline.record(cfg, demos)
    pipeline.fit_reference(demos, cfg, ref)
    pipeline.imitate_files(cfg, ref, inv, run, episodes=10, seed=0, demos_path=demos)
    return out, demos, run


@pytest.mark.slow
def test_the_figure_eight_is_imitated_whole_after_ten_episodes(figure8):
    out, demos, run = figure8
    result, plots = pipeline.evaluate(run, out / "plots", demos)
    arm = result["arm"]["summary"]
    assert arm["evaluated_episode"] == 9
    assert arm["ee_coverage"] >= 0.95  # both lobes, nothing skipped
    assert 0.8 <= arm["period_ratio"] <= 1.2  # one figure per demonstrated period, not a lobe
    assert arm["ee_path_mean_m"] <= 0.010
    assert arm["ee_coverage_p95_m"] <= 0.010 and arm["ee_path_p95_m"] <= 0.020
    last = result["episodes"][-1]
    assert last["success"] is True and result["arm"]["episodes"][-1]["success"] is True
    s = result["summary"]
    assert s["ee_coverage"] == arm["ee_coverage"]  # the arm's numbers in the run's summary
    assert s["success_rate"] >= 0.5 and "coverage >= 0.95" in s["success_by"]
    assert {p.name for p in plots} >= {"learning_curve.png", "arm_paths.png", "arm_joints.png"}


@pytest.mark.slow
def test_mbi_evaluate_prints_the_arm_verdict(figure8):
    _, demos, run = figure8
    runner = CliRunner()
    res = runner.invoke(app, ["evaluate", str(run), "--demos", str(demos)])
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())  # rich wraps long lines
    assert "episodes successful (the edro plant's metrics: coverage >= 0.95 within 10 mm" in text
    assert re.search(r"arm success: \d+/10 episodes \(coverage >= 0\.95", text)
    res = runner.invoke(app, ["evaluate", str(run), "--demos", str(demos), "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    rows = data["arm"]["episodes"]
    assert [r["success"] for r in rows] == [r["success"] for r in data["episodes"]]
    assert data["summary"]["n_success"] == sum(r["success"] for r in rows)
    assert {"ee_coverage", "ee_coverage_p95_m"} <= set(rows[-1])
