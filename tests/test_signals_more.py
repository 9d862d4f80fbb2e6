"""The signals that end a process besides SIGINT and SIGTERM (issue 22): a closed terminal or
SSH session (SIGHUP), SIGQUIT, SIGUSR1, SIGUSR2, SIGALRM. Each stops ``mbi imitate`` at the
next step like SIGTERM: zero volts sent to the rig, both files saved, no lock file left,
exit code 128 + the signal's number. One the program ignores (``nohup``) is left alone.

Real signals to real ``mbi`` processes, driving the device emulator over a pseudo-terminal."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.hardware.from_config import emulator
from mbi_cli.io.runs import read_run
from mbi_cli.llr import LLR

from .paths import ROOT

CONFIG = str(ROOT / "configs" / "pendulum.yaml")
DEMOS = ROOT / "data" / "pendulum" / "demos.h5"
MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]


@pytest.fixture
def emu():
    e = emulator(load_config(CONFIG))
    e.start()
    yield e
    e.stop()


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith((".tmp", ".probe", ".lock")))


#: The signals mbi handles where their disposition is the default one.
_EXTRA = [getattr(signal, n) for n in ("SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM")]


def _default_dispositions() -> None:
    # the premise of these tests, whoever started the suite: a shell without job control
    # starts its background jobs with SIGQUIT (and SIGINT) ignored, and an ignored signal is
    # left alone by mbi (see test_an_ignored_sighup_is_left_alone)
    for sig in _EXTRA:
        signal.signal(sig, signal.SIG_DFL)


def _start(cmd: list[str], emu, commands: int = 30, **kw) -> subprocess.Popen:
    """Start ``cmd`` (its signals at their default dispositions unless ``preexec_fn`` says
    otherwise) and return once the emulator has received ``commands`` commands from it (the
    control loop is running)."""
    kw.setdefault("preexec_fn", _default_dispositions)
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
    deadline = time.monotonic() + 120  # a bound on a hang, not a timing requirement
    while emu.counters.commands_received < commands:
        if p.poll() is not None or time.monotonic() > deadline:
            out, err = p.communicate()
            raise AssertionError(f"the loop never ran (exit {p.returncode}):\n{out}\n{err}")
        time.sleep(0.02)
    return p


def _imitate(ref: Path, out: Path, emu) -> list[str]:
    return [*MBI, "imitate", "-c", CONFIG, "-r", str(ref), "--inverse-out", str(out / "inv.h5"),
            "--run-out", str(out / "run.h5"), "-n", "1000",
            "--plant", f"serial:{emu.path}"]  # fmt: skip


def _finish(p: subprocess.Popen) -> tuple[int, str, str]:
    try:
        out, err = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        raise AssertionError(f"still running 60 s after the signal:\n{err}") from None
    return p.returncode, out, err


def _check_saved(out: Path) -> None:
    model = LLR.load(out / "inv.h5", kinds=("inverse",))
    log = read_run(out / "run.h5")
    assert log.meta["interrupted"] and log.episodes and log.episodes[-1].interrupted
    assert len(model) == int(log.episodes[-1].memory_size[-1]) > 0
    assert _leftovers(out) == []


@pytest.mark.parametrize("name", ["SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM"])
def test_a_signal_that_ends_the_process_stops_imitate_like_sigterm(reference, tmp_path, emu,
                                                                   name):  # fmt: skip
    """They killed mbi at once (exit 129 for SIGHUP, no files, lock files left, the device's
    last command +0.061 V): now the loop stops, zero is sent, both files are saved."""
    sig = getattr(signal, name)
    p = _start(_imitate(reference, tmp_path, emu), emu)
    p.send_signal(sig)
    rc, out, err = _finish(p)
    assert rc == 128 + sig, f"exit {rc}\n{out}\n{err}"
    assert "Traceback" not in err and "interrupted" in err
    _check_saved(tmp_path)
    np.testing.assert_array_equal(emu.last_command, np.zeros(1))  # sent by mbi, not the watchdog


def test_sigint_and_sigterm_keep_exit_code_130(reference, tmp_path, emu):
    p = _start(_imitate(reference, tmp_path, emu), emu)
    p.send_signal(signal.SIGTERM)
    rc, out, err = _finish(p)
    assert rc == 130, err
    _check_saved(tmp_path)
    np.testing.assert_array_equal(emu.last_command, np.zeros(1))


def _ignore_sighup() -> None:
    _default_dispositions()
    signal.signal(signal.SIGHUP, signal.SIG_IGN)  # what nohup does before exec


def test_an_ignored_sighup_is_left_alone(reference, tmp_path, emu):
    """Under nohup a closed terminal must not stop the run: the loop goes on after SIGHUP
    (60 more commands reach the device) and SIGTERM still stops it with 130."""
    p = _start(_imitate(reference, tmp_path, emu), emu, preexec_fn=_ignore_sighup)
    p.send_signal(signal.SIGHUP)
    seen = emu.counters.commands_received
    deadline = time.monotonic() + 60
    while emu.counters.commands_received < seen + 60 and time.monotonic() < deadline:
        assert p.poll() is None, p.communicate()
        time.sleep(0.02)
    assert emu.counters.commands_received >= seen + 60
    p.send_signal(signal.SIGTERM)
    rc, _, err = _finish(p)
    assert rc == 130, err
    _check_saved(tmp_path)


_LIBRARY_RUN = """
import sys
from mbi_cli import pipeline, signals
from mbi_cli.config import load_config
cfg = load_config(sys.argv[1])
outcome = pipeline.imitate_files(cfg, sys.argv[2], sys.argv[3] + "/inv.h5",
                                 sys.argv[3] + "/run.h5", episodes=1000,
                                 plant_spec="serial:" + sys.argv[4])
print("interrupted", outcome.result.interrupted, "by", signals.stopped_by())
"""


def test_library_use_stops_at_a_sighup_too(reference, tmp_path, emu):
    """mbi as a library (no handlers installed): within the loop a SIGHUP at its default
    disposition stops the run like SIGINT, and the caller gets the saved result."""
    cmd = [sys.executable, "-c", _LIBRARY_RUN, CONFIG, str(reference), str(tmp_path), emu.path]
    p = _start(cmd, emu)
    p.send_signal(signal.SIGHUP)
    rc, out, err = _finish(p)
    assert rc == 0, err
    assert out.strip() == f"interrupted True by {int(signal.SIGHUP)}"
    _check_saved(tmp_path)
    np.testing.assert_array_equal(emu.last_command, np.zeros(1))
