"""``mbi sweep`` killed with SIGKILL (issue 22): its workers die with it. They went on with the
queued runs (5 more finished) and were alive 60 s later. Real processes, a real SIGKILL."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mbi_cli.io.runs import read_run
from mbi_cli.llr import LLR
from mbi_cli.sweep import RECORD_NAME

from ..paths import ROOT

MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]
# long imitations (many episodes), so that the kill lands while both runs are in the loop
LONG = ["--set", "teacher.n_per_direction=2", "--set", "episode.duration_s=2",
        "--set", "run.episodes=3000"]  # fmt: skip

pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc (Linux)")


def _children(pid: int) -> list[int]:
    """Pids whose parent is ``pid``."""
    kids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        with contextlib.suppress(OSError, ValueError, IndexError):
            stat = (entry / "stat").read_text()
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(entry.name))
    return kids


def _descendants(pid: int) -> list[int]:
    """Pids below ``pid``: the sweep's workers are its fork server's children."""
    found, todo = [], [pid]
    while todo:
        kids = _children(todo.pop())
        found += kids
        todo += kids
    return found


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of ``pid`` (0 once it has ended)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has ended


def _wait_gone(pids: list[int], bound_s: float) -> list[int]:
    """Wait until none of ``pids`` runs (at most ``bound_s``, a bound on a hang); the rest."""
    deadline = time.monotonic() + bound_s
    while time.monotonic() < deadline:
        left = [p for p in pids if _alive(p)]
        if not left:
            return []
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def _kill_all(pids: list[int]) -> None:
    for p in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(p, signal.SIGKILL)


def test_sigkill_of_the_sweep_takes_its_workers_along(tmp_path):
    """6 runs on 2 workers; SIGKILL to the sweep once both running runs are imitating: both
    workers (and every other child) are gone once they saved (bound: 120 s), no run finishes
    afterwards, no queued run starts, and the stopped runs saved their model and log
    (stopped at a step, as by SIGTERM: the locks released)."""
    out = tmp_path / "sweep"
    cmd = [*MBI, "sweep", "-c", "pendulum", "--grid", "inverse.k=10,15,20", "--seeds", "0-1",
           "--out", str(out), "--workers", "2", *LONG]  # fmt: skip
    # stderr to a file, never a pipe nobody reads while waiting: once the sweep's progress
    # filled it, a stopped worker's last line blocked it for good (and it never saved)
    err_path = tmp_path / "stderr.txt"
    err = err_path.open("w")
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err,
                         start_new_session=True)  # fmt: skip
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 180  # a bound on a hang, not a timing requirement
        while len(list(out.glob("runs/*/reference.h5"))) < 2:
            assert p.poll() is None, err_path.read_text()[-3000:]
            assert time.monotonic() < deadline, "the runs never reached imitation"
            time.sleep(0.1)
        workers = _descendants(p.pid)
        # the 2 workers (and the resource tracker; the fork server whose children they are)
        assert len(workers) >= 2, workers
        # into the imitation loop (3000 episodes: it lasts minutes): two workers have spent 4 s
        # of CPU since the references were written (loading, warm-up: well under 1 s); CPU
        # time, not a sleep, so that a loaded machine only makes the wait longer
        spent = {w: _cpu_s(w) for w in workers}
        while sum(_cpu_s(w) - spent[w] >= 4.0 for w in workers) < 2:
            assert p.poll() is None, err_path.read_text()[-3000:]
            assert time.monotonic() < deadline, "the workers never got into the loop"
            time.sleep(0.1)
        imitating = sorted(f.parent for f in out.glob("runs/*/reference.h5"))
        p.send_signal(signal.SIGKILL)
        p.wait()
        # a bound on a hang: each stopped run saves its files first (a log of hundreds of
        # episodes takes seconds to write on a loaded machine)
        left = _wait_gone(workers, 120.0)
        assert left == [], f"workers still alive 120 s after the sweep's SIGKILL: {left}"
        assert list(out.glob(f"runs/*/{RECORD_NAME}")) == []  # no run finished after
        assert sorted(f.parent for f in out.glob("runs/*/demos.h5")) == imitating  # none began
        saved = 0
        for folder in imitating:  # stopped at a step, saved, unlocked
            if not (folder / "run.h5").exists():  # killed before its loop began: nothing to save
                continue
            model = LLR.load(folder / "inverse.h5", kinds=("inverse",))
            log = read_run(folder / "run.h5")
            assert log.meta["interrupted"]
            assert len(model) == int(log.episodes[-1].memory_size[-1])
            assert [f.name for f in folder.iterdir() if f.name.endswith(".lock")] == []
            saved += 1
        assert saved >= 1, err_path.read_text()[-3000:]
    finally:
        _kill_all([p.pid, *workers])
        err.close()


_MIDDLE = """
import os, subprocess, sys
child = subprocess.Popen([sys.executable, "-c", sys.argv[1], str(os.getpid()), sys.argv[2]])
print(child.pid, flush=True)
child.wait()
"""

_WATCHED = """
import sys, time
from pathlib import Path
from mbi_cli.sweep import die_with_parent
die_with_parent(int(sys.argv[1]), pdeathsig=False)  # the portable watcher alone
Path(sys.argv[2]).write_text("watching")
time.sleep(300)
"""


def test_the_portable_watcher_alone_ends_an_orphaned_worker(tmp_path):
    """Without Linux's PR_SET_PDEATHSIG (as on macOS), the thread watching the parent's pid
    ends the worker once its parent is SIGKILLed (by SIGTERM, which ends a process outside
    the imitation loop at once)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    ready = tmp_path / "ready"
    middle = subprocess.Popen([sys.executable, "-c", _MIDDLE, _WATCHED, str(ready)],
                              stdout=subprocess.PIPE, text=True, env=env)  # fmt: skip
    child = int(middle.stdout.readline())
    try:
        deadline = time.monotonic() + 60
        while not ready.exists():
            assert time.monotonic() < deadline and _alive(child)
            time.sleep(0.05)
        middle.kill()
        middle.wait()
        assert _wait_gone([child], 20.0) == []
    finally:
        _kill_all([middle.pid, child])


def test_a_watched_sweep_that_is_a_zombie_counts_as_gone():
    """A worker forked by the fork server watches the sweep's pid, not its parent: a sweep
    killed but not yet reaped by its own parent (a zombie) has ended all the same."""
    from mbi_cli.sweep import _gone

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.monotonic() + 60
    while _alive(child.pid):  # exited, not reaped: a zombie
        assert time.monotonic() < deadline
        time.sleep(0.05)
    try:
        assert Path(f"/proc/{child.pid}/stat").exists()  # still there, as a zombie
        assert _gone(child.pid, was_parent=False)
    finally:
        child.wait()
    assert _gone(child.pid, was_parent=False)  # reaped: no such process
    assert not _gone(os.getpid(), was_parent=False)
