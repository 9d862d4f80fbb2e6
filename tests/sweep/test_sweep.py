"""``mbi sweep``: option parsing, parallel runs equal to serial ones, resuming, the Dask
engine, and Ctrl-C (exit 130 with the table of the finished runs)."""

from __future__ import annotations

import glob
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from mbi_cli.errors import ConfigError, InputError
from mbi_cli.sweep import parse_grid, parse_seeds, read_table, sweep

from ..inproc import run_mbi
from ..paths import ROOT

# each run ~1 s: 2 episodes of 2 s after 4 demonstrations
TINY = ["run.episodes=2", "teacher.n_per_direction=2", "episode.duration_s=2"]
GRID = ["inverse.k=10,15"]
SEEDS = "0-1"
MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]


def _same_table(a: dict, b: dict) -> None:
    """Equal columns, wall times aside (runs are deterministic per seed)."""
    assert list(a) == list(b)
    for key in a:
        if key.startswith("wall_s"):
            continue
        x, y = np.asarray(a[key]), np.asarray(b[key])
        assert x.dtype == y.dtype, key
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), key
        else:
            assert np.array_equal(x, y), key


def _group_alive(pgid: int) -> bool:
    """Whether a process of group ``pgid`` still runs (a moment allowed for exits)."""
    for _ in range(50):
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return False
        time.sleep(0.1)
    return True


# -- options -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("specs", "error"),
    [
        (["inverse.k"], "--grid inverse.k: expected key=v1,v2,..."),
        (["inverse.k="], "no values after '='"),
        (["inverse.k=10,,20"], "--grid inverse.k=10,,20: value 2 is empty"),
        (["inverse.k=10,10"], "value '10' is given twice"),
        (["run.seed=1,2"], "run.seed is set by --seeds"),
        (["teacher.seed=1"], "teacher.seed is set by --seeds"),
        (["9k=1"], "'9k' is not a dotted config key"),
        (["reference.weights=[1,0.1"], "unbalanced brackets or quotes"),
        (["inverse.k=10", "inverse.k=15"], "--grid inverse.k: given twice"),
        (["inverse.k={a: 1}"], "expected a scalar or a list, got a mapping"),
    ],
)
def test_grid_mistakes_name_the_option_and_what_was_expected(specs, error):
    with pytest.raises(InputError) as exc:
        parse_grid(specs)
    assert error in str(exc.value)


def test_grid_values_are_read_like_set_values():
    axes = parse_grid(
        ["inverse.k=10, 15", "reference.weights=[1,0.1],[1, 0.2]", "inverse.replace=oldest"]
    )
    assert [a.key for a in axes] == ["inverse.k", "reference.weights", "inverse.replace"]
    assert axes[0].values == (10, 15)
    assert axes[1].values == ([1, 0.1], [1, 0.2]) and axes[1].raw == ("[1,0.1]", "[1, 0.2]")
    assert axes[2].values == ("oldest",)
    assert parse_grid({"inverse.gamma": [0.8, 0.9]})[0].values == (0.8, 0.9)
    assert parse_grid(None) == [] and parse_grid([]) == []


@pytest.mark.parametrize(
    ("text", "seeds"), [("0-3", [0, 1, 2, 3]), ("7", [7]), ("0-1, 5", [0, 1, 5])]
)
def test_seeds(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize(
    ("text", "error"),
    [
        ("3-1", "3-1 ends before it starts (1 < 3)"),
        ("a-b", "expected A-B (inclusive, e.g. 0-9)"),
        ("-1", "expected A-B"),
        ("", "expected A-B"),
        ("1,0-2", "seed 1 is given twice"),
    ],
)
def test_seed_mistakes(text, error):
    with pytest.raises(InputError) as exc:
        parse_seeds(text)
    assert error in str(exc.value) and "--seeds" in str(exc.value)


def _mbi(capsys, *argv: str) -> tuple[int, str]:
    code, out, err = run_mbi(capsys, *argv, squash=False)
    return code, " ".join((out + err).split())


@pytest.mark.parametrize(
    ("args", "error"),
    [
        (["--grid", "inverse.k=10,,15", "--seeds", "0"], "value 2 is empty"),
        (["--grid", "inverse.k=10", "--seeds", "2-1"], "ends before it starts"),
        (["--seeds", "0", "--engine", "ray"], "--engine ray: not available"),
        (["--seeds", "0", "--engine", "spark"], "--engine: expected one of local, dask"),
        (["--seeds", "0", "--scheduler", "tcp://127.0.0.1:1"], "only with --engine dask"),
    ],
)
def test_cli_usage_mistakes_exit_2_before_any_run(capsys, tmp_path, args, error):
    code, text = _mbi(capsys, "sweep", "-c", "pendulum", "-o", tmp_path / "s", *args)
    assert code == 2 and error in text and "Usage: mbi sweep" in text
    assert not (tmp_path / "s").exists()


def test_a_bad_grid_value_is_a_config_error_naming_the_grid_option(capsys, tmp_path):
    code, text = _mbi(capsys, "sweep", "-c", "pendulum", "--grid", "inverse.k=10,abc",
                      "--seeds", "0", "-o", tmp_path / "s")  # fmt: skip
    assert code == 3 and "--grid inverse.k=abc: inverse.k: expected an integer" in text
    with pytest.raises(ConfigError, match="unknown key inverse.kk"):
        sweep("pendulum", ["inverse.kk=1"], "0", tmp_path / "s")
    with pytest.raises(InputError, match="run.seed is set by --seeds"):
        sweep("pendulum", None, "0", tmp_path / "s", overrides=["run.seed=3"])


# -- sweeps --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The tiny sweep (2 grid values x 2 seeds) with one worker."""
    out = tmp_path_factory.mktemp("sweep") / "serial"
    seen = []
    result = sweep("pendulum", GRID, SEEDS, out, overrides=TINY, workers=1, on_progress=seen.append)
    return out, result, seen


def test_a_sweep_writes_every_run_and_one_table(serial):
    out, result, seen = serial
    t = result.table
    assert result.n_planned == 4 and result.n_run == 4 and result.n_skipped == 0
    assert not result.interrupted and result.n_failed == 0
    assert list(t["inverse.k"]) == [10, 10, 15, 15] and list(t["seed"]) == [0, 1, 0, 1]
    assert list(t["status"]) == ["ok"] * 4 and list(t["n_steps"]) == [134] * 4
    assert np.all(np.isfinite(t["tracking_rmse.alpha"])) and np.all(t["wall_s"] > 0)
    # the seed varies the demonstrations and the bootstrap: no two runs alike
    assert len(set(np.round(t["tracking_rmse.alpha"], 12))) == 4
    for name in t["run"]:
        files = sorted(p.name for p in (out / "runs" / name).iterdir())
        assert files == ["demos.h5", "evaluation.json", "inverse.h5", "reference.h5", "run.h5"]
        record = json.loads((out / "runs" / name / "evaluation.json").read_text())
        assert record["status"] == "ok" and "teacher:" in record["config_yaml"]
    assert [p.done for p in seen] == [0, 1, 2, 3, 4] and seen[-1].total == 4
    # the summary: mean and t-interval over the two seeds of each grid point
    s = result.summary
    assert list(s["inverse.k"]) == [10, 15] and list(s["n_ok"]) == [2, 2]
    x = t["tracking_rmse.alpha"][:2]
    half = 12.706204736174707 * np.std(x, ddof=1) / np.sqrt(2)  # t(0.975, 1)
    assert s["tracking_rmse.alpha.mean"][0] == pytest.approx(x.mean())
    assert s["tracking_rmse.alpha.ci_high"][0] == pytest.approx(x.mean() + half)
    # the file holds the same, for read_table and for plain h5py (as pandas would read it)
    runs, summary = read_table(out / "sweep.h5")
    _same_table(runs, t)
    _same_table(summary, s)
    with h5py.File(out / "sweep.h5") as f:
        g = f["runs"]
        kinds = json.loads(g.attrs["columns"])
        cols = {k: g.attrs[k] if kind == "str" else g[k][()] for k, kind in kinds.items()}
        assert list(cols["run"]) == list(t["run"]) and g["seed"].fletcher32
        assert f.attrs["mbi_format"] == "sweep/1" and "inverse:" in f.attrs["config"]


def test_two_workers_give_the_same_table_as_one(serial, tmp_path):
    _, one, _ = serial
    two = sweep("pendulum", GRID, SEEDS, tmp_path / "two", overrides=TINY, workers=2)
    assert two.n_run == 4
    _same_table(two.table, one.table)
    _same_table(two.summary, one.summary)


@pytest.mark.slow
def test_resume_skips_finished_runs_and_redoes_the_missing_and_partial(serial, tmp_path):
    src, one, _ = serial
    out = tmp_path / "copy"
    shutil.copytree(src, out)
    again = sweep("pendulum", GRID, SEEDS, out, overrides=TINY, workers=2)
    assert (again.n_skipped, again.n_run) == (4, 0)
    _same_table(again.table, one.table)
    runs = out / "runs"
    shutil.rmtree(runs / one.table["run"][1])  # a run deleted
    (runs / one.table["run"][2] / "evaluation.json").unlink()  # one stopped before its end
    (runs / one.table["run"][2] / "run.h5").unlink()
    mtime = (runs / one.table["run"][0] / "run.h5").stat().st_mtime_ns
    again = sweep("pendulum", GRID, SEEDS, out, overrides=TINY, workers=2)
    assert (again.n_skipped, again.n_run) == (2, 2)
    _same_table(again.table, one.table)
    assert (runs / one.table["run"][0] / "run.h5").stat().st_mtime_ns == mtime  # not touched
    # another config (here one --set more) is another experiment: its run is redone
    again = sweep("pendulum", ["inverse.k=10"], "0", out, overrides=[*TINY, "inverse.gamma=0.8"])
    assert (again.n_skipped, again.n_run) == (0, 1) and again.table["run"][0] == one.table["run"][0]


def test_a_failed_run_is_in_the_table_and_tried_again_on_resume(tmp_path):
    # 4 demonstrations hold 264 transitions, fewer than reference.k = 300: fit-reference fails
    grid = ["reference.k=10,300"]
    res = sweep("pendulum", grid, "0", tmp_path / "s", overrides=TINY, workers=1)
    assert list(res.table["status"]) == ["ok", "failed"] and res.n_failed == 1
    assert "reference.k = 300" in res.table["error"][1]
    assert np.isnan(res.table["success_rate"][1]) and res.table["n_steps"][1] == -1
    assert list(res.summary["n_ok"]) == [1, 0] and list(res.summary["n_failed"]) == [0, 1]
    again = sweep("pendulum", grid, "0", tmp_path / "s", overrides=TINY, workers=1)
    assert (again.n_skipped, again.n_run, again.n_failed) == (1, 1, 1)


@pytest.mark.slow
def test_the_dask_engine_gives_the_same_table(serial, tmp_path):
    pytest.importorskip("distributed")
    _, one, _ = serial
    res = sweep("pendulum", GRID, SEEDS, tmp_path / "dask", overrides=TINY, workers=2,
                engine="dask")  # fmt: skip
    assert res.n_run == 4
    _same_table(res.table, one.table)
    with h5py.File(tmp_path / "dask" / "sweep.h5") as f:
        assert f.attrs["engine"] == "dask"


@pytest.mark.slow
def test_ctrl_c_exits_130_with_the_table_of_the_finished_runs(serial, tmp_path):
    _, one, _ = serial
    out = tmp_path / "s"
    args = ["sweep", "-c", "pendulum", "-o", str(out), "--seeds", SEEDS, "-j", "1"]
    for g in GRID:
        args += ["--grid", g]
    for s in TINY:
        args += ["--set", s]
    env = dict(os.environ)  # the same mbi_cli as this process (installed or source)
    # a session of its own: Ctrl-C in a terminal signals the whole group, workers included
    proc = subprocess.Popen([*MBI, *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while not glob.glob(str(out / "runs" / "*" / "evaluation.json")):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr + stdout
    runs, _ = read_table(out / "sweep.h5")
    finished = sorted(Path(p).parent.name for p in glob.glob(str(out / "runs/*/evaluation.json")))
    assert 1 <= len(runs["run"]) < 4 and sorted(runs["run"]) == finished
    with h5py.File(out / "sweep.h5") as f:
        assert f.attrs["interrupted"] == 1
    assert not _group_alive(proc.pid)  # no worker left behind
    res = sweep("pendulum", GRID, SEEDS, out, overrides=TINY, workers=1)
    assert res.n_skipped == len(finished) and res.n_run == 4 - len(finished)
    _same_table(res.table, one.table)
