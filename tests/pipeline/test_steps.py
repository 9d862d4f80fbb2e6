"""The four steps in memory (mbi_cli.steps) give what the file pipeline gives, write nothing,
and check what they are given."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mbi_cli import pipeline, steps
from mbi_cli.config import load_config
from mbi_cli.errors import DataFormatError, InputError
from mbi_cli.io.demos import DemoSet, read_demos


def _drop_paths(d):
    if isinstance(d, dict):
        return {k: _drop_paths(v) for k, v in d.items()
                if k not in ("source", "meta") and not k.startswith("step_time")}  # fmt: skip
    if isinstance(d, list):
        return [_drop_paths(v) for v in d]
    return d


def test_in_memory_steps_equal_the_file_pipeline(tmp_path, monkeypatch):
    cfg = load_config("pendulum", ["run.episodes=2", "run.seed=7"])
    monkeypatch.chdir(tmp_path)
    demos = steps.record(cfg)
    reference, report = steps.fit_reference(demos, cfg)
    run, inverse, result = steps.imitate(cfg, reference)
    evaluation = steps.evaluate(run, demos)
    assert list(tmp_path.iterdir()) == []  # nothing written
    assert report.path is None and report.n_demos == len(demos.demos)

    files = pipeline.run_all(cfg, tmp_path / "files")
    recorded = read_demos(files.demos).demos
    np.testing.assert_array_equal(np.concatenate([d.state for d in demos.demos]),
                                  np.concatenate([d.state for d in recorded]))  # fmt: skip
    assert report.loo_rmse == files.reference_report.loo_rmse
    assert len(inverse) == len(pipeline.load_inverse(files.inverse, cfg))
    for mine, theirs in zip(run.episodes, files.imitation.run.episodes, strict=True):
        np.testing.assert_array_equal(mine.state, theirs.state)
        np.testing.assert_array_equal(mine.u, theirs.u)
        np.testing.assert_array_equal(mine.flags, theirs.flags)
    assert _drop_paths(evaluation) == _drop_paths(files.evaluation)
    assert evaluation["summary"]["success_rate"] is not None
    assert result.message == files.imitation.result.message


def test_the_steps_check_what_they_are_given():
    cfg = load_config("pendulum")
    demos = steps.record(cfg)
    renamed = dataclasses.replace(demos, state_names=("theta", "omega"), source="lab.h5")
    with pytest.raises(DataFormatError, match="lab.h5"):
        steps.fit_reference(renamed, cfg)
    with pytest.raises(InputError, match="expected a DemoSet"):
        steps.fit_reference(list(demos.demos), cfg)
    few = DemoSet.from_config([demos.demos[0]], cfg, source="one.h5")
    short = load_config("pendulum", [f"reference.k={len(few.demos[0].state) + 5}"])
    with pytest.raises(DataFormatError, match="one.h5: .* fewer than reference.k"):
        steps.fit_reference(few, short)
    with pytest.raises(InputError, match="expected a RunLog"):
        steps.evaluate({"episodes": []})
