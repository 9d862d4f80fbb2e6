"""``mbi sweep --seeds``: each run's seed is both ``run.seed`` and ``teacher.seed``, so the runs
of a grid point differ in their demonstrations, not only in the loop's initial states and
bootstrap inputs (which ``run.seed`` alone would vary). Checked on the planned runs, with the
demonstrations each run's config records, without running the sweep."""

from __future__ import annotations

import numpy as np

from mbi_cli.config import config_from_yaml_text, load_config
from mbi_cli.plants import record_demos
from mbi_cli.sweep import parse_grid, plan_runs

TINY = ["teacher.n_per_direction=1"]
SEEDS = [0, 1, 7]


def _run_config(run: dict):
    # what a sweep worker builds its run from (sweep._execute)
    return config_from_yaml_text(run["config_yaml"], source=run["source"])


def test_every_run_seeds_the_teacher_and_the_loop_with_its_own_seed(tmp_path):
    runs, base_yaml = plan_runs("pendulum", parse_grid(["inverse.k=10,15"]), SEEDS, TINY,
                                tmp_path)  # fmt: skip
    assert [(r["params"]["inverse.k"], r["seed"]) for r in runs] == [
        (10, 0), (10, 1), (10, 7), (15, 0), (15, 1), (15, 7)
    ]  # fmt: skip
    for run in runs:
        cfg = _run_config(run)
        assert (cfg.run.seed, cfg.teacher.seed) == (run["seed"], run["seed"]), run["name"]
        assert cfg.inverse.k == run["params"]["inverse.k"]
    base = config_from_yaml_text(base_yaml)
    assert (base.run.seed, base.teacher.seed) == (0, 0)  # the packaged defaults


def test_the_runs_of_one_grid_point_record_different_demonstrations(tmp_path):
    runs, _ = plan_runs("pendulum", [], SEEDS, TINY, tmp_path)
    recorded = [record_demos(_run_config(run)) for run in runs]
    for run, demos in zip(runs, recorded, strict=True):
        # the known answer: the teacher with that seed, set directly
        want = record_demos(load_config("pendulum", [*TINY, f"teacher.seed={run['seed']}"]))
        assert len(demos) == len(want) == 2
        for a, b in zip(demos, want, strict=True):
            np.testing.assert_array_equal(a.state, b.state)
    starts = {demos[0].state[0].tobytes() for demos in recorded}
    assert len(starts) == len(SEEDS)  # no two runs start their demonstrations alike
