"""The ``mbi`` command line end to end: the pendulum pipeline, bad input, Ctrl-C."""

from __future__ import annotations

import contextlib
import json
import os
import pty
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from mbi_cli.cli import app, main
from mbi_cli.io.runs import read_run
from mbi_cli.llr import LLR

from ..inproc import run_mbi
from ..paths import ROOT

CONFIG = str(ROOT / "configs" / "pendulum.yaml")
SHORT = ["--set", "run.episodes=2", "--set", "episode.duration_s=3.0"]


_mbi = run_mbi  # (exit code, stdout, stderr), whitespace squashed: rich wraps long lines


@pytest.mark.slow
def test_mbi_run_end_to_end_and_evaluate_json(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["run", "-c", CONFIG, "--out", str(tmp_path), *SHORT])
    assert res.exit_code == 0, res.output
    for name in ("demos", "reference", "inverse", "run"):
        assert (tmp_path / f"{name}.h5").stat().st_size > 0
    for png in ("phase_plane.png", "episode_000.png", "learning_curve.png"):
        assert (tmp_path / "plots" / png).stat().st_size > 10_000
    assert "episodes successful" in " ".join(res.output.split())

    res = runner.invoke(app, ["evaluate", str(tmp_path / "run.h5"), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)["summary"]
    assert summary["episodes"] == 2
    assert summary["success_rate"] == 1.0
    assert 0.3 < summary["median_time_to_success_s"] < 2.5
    assert set(summary["tracking_rmse"]) == {"alpha", "alpha_dot"}
    assert summary["tracking_rmse"]["alpha"] < 0.1

    res = runner.invoke(app, ["inspect", str(tmp_path / "inverse.h5"), "--config"])
    flat = " ".join(res.output.split())  # rich wraps at 80 columns, where the path ends
    assert res.exit_code == 0 and "inverse file" in flat and "n_max" in flat


def test_the_four_commands_one_by_one_and_reuse_of_the_inverse_model(tmp_path, capsys):
    d, r, i, run = (tmp_path / f"{n}.h5" for n in ("demos", "ref", "inv", "run"))
    assert _mbi(capsys, "record", "-c", CONFIG, "--out", d)[0] == 0
    code, out, _ = _mbi(capsys, "fit-reference", d, "--config", CONFIG, "--out", r)
    assert code == 0 and "660 samples" in out and "leave-one-demo-out" in out
    flat = " ".join(out.split())  # the ridge auto chose, with the candidates' table
    assert "reference.ridge: auto -> 1e-12" in flat and "chosen by perturbed rollouts" in flat
    # the pendulum's unregularised field stays on its paths: kept, no other ridge tried
    assert flat.count("<- chosen") == 1 and flat.count(" +- ") == 1
    args = ["imitate", "-c", CONFIG, "--reference", r, "--inverse-out", i, "--force"]
    code, out, _ = _mbi(capsys, *args, "--run-out", run, "-n", "3", "--set",
                        "inverse.weights=auto")  # fmt: skip
    assert code == 0 and "inverse.weights: auto -> [" in " ".join(out.split())
    assert len(read_run(run).episodes) == 3 and len(LLR.load(i)) == 399
    # a second run starting from the saved inverse model needs no bootstrap
    run2 = tmp_path / "run2.h5"
    code, *_ = _mbi(capsys, *args, "--inverse", i, "--run-out", run2, "-n", "1")
    assert code == 0
    ep = read_run(run2).episodes[0]
    assert not (ep.flags & 4).any() and np.all(np.abs(ep.state[-30:, 0]) < 0.1)


def _write_yaml(path: Path, text: str) -> str:
    path.write_text(text)
    return str(path)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A demos file and a reference file, made once."""
    root = tmp_path_factory.mktemp("files")
    demos, ref = root / "demos.h5", root / "ref.h5"
    main(["record", "-c", CONFIG, "--out", str(demos)])
    main(["fit-reference", str(demos), "--config", CONFIG, "--out", str(ref)])
    return demos, ref


def test_bad_configs_name_the_key_and_the_file(tmp_path, capsys):
    out = tmp_path / "demos.h5"
    bad = _write_yaml(tmp_path / "bad.yaml", "inverse:\n  kk: 3\n")
    code, _, err = _mbi(capsys, "record", "-c", bad, "--out", out)
    assert code == 3 and "bad.yaml" in err and "inverse.kk" in err and not out.exists()
    wrong = _write_yaml(tmp_path / "wrong.yaml", "inverse:\n  gamma: abc\n")
    code, _, err = _mbi(capsys, "record", "-c", wrong, "--out", out)
    assert code == 3 and "inverse.gamma" in err and "(0, 1]" in err
    code, _, err = _mbi(capsys, "record", "-c", CONFIG, "--out", out, "--set", "reference.k=zero")
    assert code == 3 and "reference.k" in err
    code, _, err = _mbi(capsys, "record", "-c", tmp_path / "nope.yaml", "--out", out)
    assert code == 3 and "nope.yaml" in err


def test_bad_demonstration_files_leave_the_output_untouched(tmp_path, capsys, files):
    demos, ref = files
    out = tmp_path / "ref.h5"
    out.write_bytes(b"previous model")

    def fit(path, *extra):
        return _mbi(capsys, "fit-reference", path, "-c", CONFIG, "--out", out, "--force", *extra)

    nan = tmp_path / "nan.h5"
    nan.write_bytes(demos.read_bytes())
    with h5py.File(nan, "a") as f:
        f["demos/demo_003/state"][5, 1] = np.nan
    code, _, err = fit(nan)
    assert code == 4 and "demo_003" in err and "NaN" in err

    code, _, err = fit(demos, "--set", "system.Ts=0.05")
    assert code == 4 and "Ts=0.03" in err and "0.05" in err

    code, _, err = fit(ref)
    assert code == 4 and "'reference' file" in err and "'demos'" in err

    code, _, err = fit(tmp_path / "missing.h5")
    assert code == 4 and "missing.h5" in err and "no such file" in err

    cut = tmp_path / "cut.h5"
    data = demos.read_bytes()
    cut.write_bytes(data[: len(data) // 3])
    code, _, err = fit(cut)
    assert code == 4 and "cut.h5" in err

    assert out.read_bytes() == b"previous model"


def test_mismatched_models_are_refused_before_anything_is_written(tmp_path, capsys, files):
    demos, ref = files
    inv_out, run_out = tmp_path / "inv.h5", tmp_path / "run.h5"
    inv_out.write_bytes(b"old inverse")
    args = ["imitate", "-c", CONFIG, "--inverse-out", inv_out, "--run-out", run_out, "--force"]

    three = tmp_path / "three.h5"
    LLR(3, 3, k=2).add(np.eye(3), np.eye(3)).save(three, kind="reference")
    code, _, err = _mbi(capsys, *args, "--reference", three)
    assert code == 4 and "maps 3 -> 3" in err and "alpha" in err

    code, _, err = _mbi(capsys, *args, "--reference", demos)
    assert code == 4 and "'demos' file" in err and "'reference'" in err

    code, _, err = _mbi(capsys, *args, "--reference", ref, "--inverse", ref)
    assert code == 4 and "'reference' file, expected 'inverse'" in err

    assert inv_out.read_bytes() == b"old inverse" and not run_out.exists()


_ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]|\x1b\][^\x07]*\x07")


@contextlib.contextmanager
def _on_a_pty(cmd: list[str]) -> Iterator[tuple[subprocess.Popen, Callable[[], str]]]:
    """Run ``cmd`` with stdout and stderr on a pseudo-terminal (rich then draws its live
    progress); yields the process and a function returning its output so far, escape
    sequences removed. A thread drains the terminal so that the process never blocks."""
    master, slave = pty.openpty()
    env = dict(os.environ, COLUMNS="200", TERM="xterm")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=slave,
                            stderr=slave, env=env)  # fmt: skip
    os.close(slave)
    chunks: list[bytes] = []

    def drain() -> None:
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the process closed its end
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()

    def output() -> str:
        return _ANSI.sub("", b"".join(chunks).decode(errors="replace"))

    try:
        yield proc, output
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        reader.join(timeout=10)
        os.close(master)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_saves_the_model_and_the_log_intact(tmp_path, files, sig):
    _, ref = files
    inv, run = tmp_path / "inv.h5", tmp_path / "run.h5"
    cmd = [sys.executable, "-c", "from mbi_cli.cli import main; main()", "imitate",
           "--config", CONFIG, "--reference", str(ref), "--inverse-out", str(inv),
           "--run-out", str(run), "-n", "2000"]  # fmt: skip
    # on a terminal, mbi imitate shows its progress, memory size included: the signal goes
    # once the inverse memory is full (several episodes in), whatever the machine's speed
    with _on_a_pty(cmd) as (proc, output):
        deadline = time.monotonic() + 120
        while "memory=1000" not in output() and proc.poll() is None:
            assert time.monotonic() < deadline, "no full memory after 120 s:\n" + output()
            time.sleep(0.05)
        proc.send_signal(sig)
        proc.wait(timeout=60)
    text = output()
    assert proc.returncode == 130, text
    assert "interrupted" in text
    log = read_run(run)
    assert log.meta["interrupted"], log.meta
    assert len(log.episodes) >= 2
    assert log.episodes[-1].interrupted
    model = LLR.load(inv)
    assert len(model) == 1000


def test_fit_reference_reads_the_shipped_example_by_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # no file called "pendulum" here
    code, out, err = run_mbi(capsys, "fit-reference", "pendulum", "-c", "pendulum", "--out",
                             "ref.h5")  # fmt: skip
    assert code == 0, err
    assert "660 samples from 10 demonstrations" in out
