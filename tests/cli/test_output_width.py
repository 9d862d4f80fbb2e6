"""Every line every command prints fits 80 columns (COLUMNS=80), help included.

Messages on stderr (``error:``, ``warning:``, ``note:``) are one line each whatever their
length, on purpose: a log keeps one message per line (``mbi_cli.cli.err_console``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from mbi_cli import cli

from ..inproc import run_mbi
from ..paths import ROOT

WIDTH = 80
ONE_LINE = ("error:", "warning:", "note:", "interrupted:")


@pytest.fixture
def columns80(monkeypatch):
    monkeypatch.setenv("COLUMNS", str(WIDTH))
    monkeypatch.setattr(cli.console, "width", WIDTH)
    monkeypatch.setattr(cli.err_console, "width", WIDTH)


def _check(capsys, *argv, code: int = 0) -> str:
    """Run ``mbi argv``; assert its exit code and that every line fits; return stdout."""
    rc, out, err = run_mbi(capsys, *argv, squash=False)
    assert rc == code, (argv, out, err)
    _fits(out, argv)
    _fits("\n".join(ln for ln in err.splitlines() if not ln.startswith(ONE_LINE)), argv)
    return out


def _fits(text: str, argv) -> None:
    long = [ln for ln in text.splitlines() if len(ln) > WIDTH]
    assert not long, (argv, long)


def _commands() -> list[list[str]]:
    from typer.main import get_command

    def walk(cmd, path):
        yield path
        for name, sub in sorted(getattr(cmd, "commands", {}).items()):
            yield from walk(sub, [*path, name])

    return list(walk(get_command(cli.app), []))


def test_the_help_of_every_command_fits_and_says_what_it_takes(capsys, columns80):
    commands = _commands()
    assert ["run"] in commands and ["config", "keys"] in commands and ["view"] in commands
    for path in commands:
        out = _check(capsys, *path, "--help")
        assert "Usage: mbi" in out
        for placeholder in ("<bool>", "[[", " range>"):
            assert placeholder not in out, (path, placeholder)
        if path != ["import"]:  # an argument's type column keeps Typer's <list[Path]>
            assert "<list[" not in out, path


def test_the_listings_fit(capsys, columns80, tmp_path):
    out = _check(capsys, "configs")
    assert out.splitlines()[0].startswith("edro-figure8     EdRo arm of Section V-B")
    _check(capsys, "plants")
    for plant in ("pendulum", "edro", "gymnasium"):
        _check(capsys, "config", "keys", "--plant", plant)
    _check(capsys, "init", tmp_path / "configs")


@pytest.mark.slow
def test_every_command_s_output_fits(capsys, columns80, tmp_path):
    pend = ["-c", "pendulum", "--set", "episode.duration_s=2"]
    d, r, i, run = (tmp_path / f"{n}.h5" for n in ("demos", "ref", "inv", "run"))
    _check(capsys, "record", *pend, "-o", d)
    _check(capsys, "fit-reference", d, *pend, "-o", r)
    _check(capsys, "imitate", *pend, "-r", r, "--inverse-out", i, "--run-out", run, "-n", "2")
    _check(capsys, "evaluate", run, "--demos", d)
    _check(capsys, "evaluate", run, "--demos", d, "--plots", tmp_path / "plots")
    for f in (d, r, i, run):
        _check(capsys, "inspect", f, "--show-config")
    _check(capsys, "export", d, "-o", tmp_path / "demos.csv")
    _check(capsys, "import", tmp_path / "demos.csv", *pend, "-o", tmp_path / "again.h5")
    _check(capsys, "view", run, "--save", tmp_path / "run.rrd")
    _check(capsys, "run", *pend, "-n", "1", "-o", tmp_path / "run-folder")
    tiny = ["--set", "teacher.n_per_direction=2", "--set", "run.episodes=1"]
    _check(capsys, "sweep", *pend, *tiny, "--grid", "inverse.k=10", "--seeds", "0",
           "-o", tmp_path / "sweep", "-j", "1")  # fmt: skip
    _check(capsys, "inspect", tmp_path / "sweep" / "sweep.h5")
    _check(capsys, "export", tmp_path / "sweep" / "sweep.h5", "-o", tmp_path / "sweep.csv")
    _check(capsys, "reproduce", "fig1", "-o", tmp_path / "fig1")
    _check(capsys, "evaluate", tmp_path / "nope.h5", code=4)


@pytest.mark.slow
def test_the_emulator_s_lines_fit(tmp_path):
    env = {**os.environ, "COLUMNS": str(WIDTH), "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", "from mbi_cli.launch import main; main()",
           "emulate", "-c", "pendulum", "--link", str(tmp_path / "tty")]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, start_new_session=True)  # fmt: skip
    try:
        # SIGINT once it says it serves (the link can exist a moment before the line is out:
        # under load the test stopped it in between)
        import selectors

        seen = ""
        deadline = time.monotonic() + 60
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            while "serving" not in seen and time.monotonic() < deadline:
                if sel.select(timeout=0.5):
                    line = proc.stdout.readline()
                    if not line:
                        break
                    seen += line
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        out = seen + out
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert "serving pendulum" in out and "stopped" in out, (out, err)
    _fits(out, "emulate")
