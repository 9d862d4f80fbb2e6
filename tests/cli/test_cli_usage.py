"""Usage mistakes look like click's own: a usage line, the error, a --help hint, exit 2, and
no traceback (the ``mbi`` command in a subprocess, as a user types it)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]


@pytest.mark.parametrize(
    ("args", "error"),
    [
        (["imitate", "--bogus"], "No such option: --bogus"),
        (["evaluate"], "Missing argument"),
        (["frobnicate"], "No such command 'frobnicate'"),
        (["imitate", "-c", "c.yaml", "-r", "r.h5", "--inverse-out", "a.h5", "--run-out",
          "b.h5", "-n", "0"], "--episodes"),
        (["imitate", "[--inverse", "models/inverse.h5]"], "Error"),
    ],
)  # fmt: skip
def test_usage_mistakes_are_short_and_exit_2(args, error):
    r = subprocess.run([*MBI, *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "Usage: mbi" in r.stderr
    assert error in r.stderr and "--help" in r.stderr
    assert len(r.stderr.strip().splitlines()) <= 6


def test_one_config_spelling_the_old_one_still_works_with_a_note(tmp_path):
    out = tmp_path / "demos.h5"
    args = ["--set", "teacher.n_per_direction=1"]
    r = subprocess.run([*MBI, "record", "pendulum", "--out", str(out), *args],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0 and "deprecated" in r.stderr and out.is_file()
    r = subprocess.run([*MBI, "record", "-c", "pendulum", "--out", str(out), *args],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 5 and "exists already" in r.stderr and "--force" in r.stderr
    before = out.stat().st_mtime_ns
    r = subprocess.run([*MBI, "record", "-c", "pendulum", "--out", str(out), "--force", *args],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0 and "deprecated" not in r.stderr and out.stat().st_mtime_ns > before
    r = subprocess.run([*MBI, "record", "pendulum", "-c", "pendulum", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 2 and "once" in r.stderr


def test_run_without_out_goes_to_a_new_folder_and_latest_points_there(tmp_path):
    sets = ["--set", "teacher.n_per_direction=1", "--set", "run.episodes=1"]
    for _ in range(2):
        r = subprocess.run([*MBI, "run", "-c", "pendulum", *sets], cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)  # fmt: skip
        assert r.returncode == 0, r.stderr
    folders = sorted(p for p in (tmp_path / "runs").iterdir() if not p.is_symlink())
    assert len(folders) == 2 and all((f / "run.h5").is_file() for f in folders)
    latest = tmp_path / "runs" / "latest"
    assert latest.is_symlink() and latest.resolve() == folders[-1].resolve()


def test_tracking_baseline_needs_no_inverse_output(tmp_path):
    d, r = tmp_path / "demos.h5", tmp_path / "ref.h5"
    edro = ["-c", "edro", "--set", "episode.duration_s=1"]
    assert subprocess.run([*MBI, "record", *edro, "-o", str(d)], timeout=300).returncode == 0
    assert subprocess.run([*MBI, "fit-reference", str(d), *edro, "-o", str(r)],
                          timeout=300).returncode == 0  # fmt: skip
    run = tmp_path / "run.h5"
    p = subprocess.run([*MBI, "imitate", *edro, "-r", str(r), "--controller", "tracking",
                        "--demos", str(d), "--run-out", str(run), "-n", "1"],
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert run.is_file() and sorted(f.name for f in tmp_path.iterdir()) == sorted(
        ["demos.h5", "ref.h5", "run.h5"]
    )
    p = subprocess.run([*MBI, "imitate", *edro, "-r", str(r), "--run-out", str(run)],
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert p.returncode == 2 and "--inverse-out" in p.stderr


@pytest.mark.slow
@pytest.mark.parametrize("config", ["pendulum", "edro", "edro-obstacle"])
def test_tables_fit_80_columns(tmp_path, config):
    env = dict(os.environ, COLUMNS="80")
    sets = ["--set", "run.episodes=2", "--set", "episode.duration_s=6"]
    r = subprocess.run([*MBI, "run", "-c", config, "--out", str(tmp_path), *sets], env=env,
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = subprocess.run([*MBI, "evaluate", str(tmp_path / "run.h5"), "--demos",
                        str(tmp_path / "demos.h5")], env=env, capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    widths = [len(line.rstrip()) for line in r.stdout.splitlines()]
    assert max(widths) <= 80 and "…" not in r.stdout, r.stdout
    assert "successful" in r.stdout  # a verdict for every plant
