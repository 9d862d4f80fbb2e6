"""Faults of a bad day in the lab (issue 8, items 1-3, 8, 9): a failing serial link, a full
or read-only disk, awkward output paths, two writers, signals at any moment, SIGKILL.

Everything runs for real: the device emulator on a pseudo-terminal, HDF5 files on disk,
``mbi`` in subprocesses, small tmpfs mounts for a full or read-only file system (those tests
skip where mounting is not allowed)."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.core.episode import NOT_LEARNED
from mbi_cli.errors import InputError, OutputError, PlantError
from mbi_cli.hardware.emulator import Faults
from mbi_cli.hardware.from_config import emulator
from mbi_cli.imitation.loop import episode_steps
from mbi_cli.io.demos import read_demos
from mbi_cli.io.runs import read_run
from mbi_cli.llr import LLR
from mbi_cli.storage.outputs import lock_output, write_atomic

from ..disks import fill, tmpfs
from ..paths import ROOT

CONFIG = str(ROOT / "configs" / "pendulum.yaml")
DEMOS = ROOT / "data" / "pendulum" / "demos.h5"
SHORT = ["episode.duration_s=1.0"]
MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]


def _leftovers(folder: Path) -> list[str]:
    """Temporary, probe and lock files mbi may leave in ``folder`` (should be none)."""
    return sorted(p.name for p in folder.iterdir() if p.name.endswith((".tmp", ".probe", ".lock")))


def _assert_saved(inv: Path, run: Path) -> None:
    """Both files load, and the model holds what the log says was learned last."""
    model = LLR.load(inv, kinds=("inverse",))
    log = read_run(run)
    sizes = [int(ep.memory_size[-1]) for ep in log.episodes if ep.n_steps]
    if sizes:
        assert len(model) == sizes[-1]


# -- 1. a bad serial link never loses the run ---------------------------------------------


def _serial_run(cfg, ref: Path, out: Path, faults: Faults, episodes: int = 1):
    """imitate over the emulator with ``faults``; returns (message, emulator input at end)."""
    emu = emulator(cfg, faults=faults)
    emu.start()
    try:
        try:
            outcome = pipeline.imitate_files(
                cfg, ref, out / "inv.h5", out / "run.h5", episodes=episodes,
                plant_spec=f"serial:{emu.path}",
            )  # fmt: skip
            message = outcome.result.message
        except PlantError as exc:
            message = str(exc)
        time.sleep(3 * cfg.system.Ts)  # the zero command reaches the device
        u_end = emu.u_applied
    finally:
        emu.stop()
    return message, u_end


def test_lost_frames_with_no_round_trip_keep_the_run(reference, tmp_path):
    """The case that lost every run: frames that show the command was not applied (no
    round trip, rtt None). Both files are saved, the run log says what happened."""
    cfg = load_config(CONFIG, SHORT)
    message, u_end = _serial_run(cfg, reference, tmp_path, Faults(drop=0.5, seed=6))
    # the run went on through the losses (the seed's drops leave no 0.2 s without a frame)
    assert message.startswith(f"completed 1 episode(s) of {episode_steps(cfg)} steps"), message
    assert "measurement delay estimated" in message and ": 0 sample(s)" in message
    _assert_saved(tmp_path / "inv.h5", tmp_path / "run.h5")
    log = read_run(tmp_path / "run.h5")
    assert log.meta["message"] == message, log.meta
    assert log.meta["link"]["lost"] > 0, log.meta["link"]
    assert log.meta["link"]["not_learned"] > 0, log.meta["link"]
    assert log.meta["link"]["rtt_fits_period"] is True, log.meta["link"]  # a pty: far below Ts
    ep = log.episodes[0]
    assert np.count_nonzero(ep.flags & NOT_LEARNED) > 0
    rtt = ep.extras["rtt_s"]
    assert np.isnan(rtt).any() and np.nanmin(rtt) > 0  # unknown round trips are NaN, not 0
    np.testing.assert_array_equal(u_end, np.zeros(1))


@pytest.mark.slow
def test_twenty_runs_over_a_bad_link_all_end_saved(reference, tmp_path):
    """20 runs at drop 0.5, corrupt 0.1 and delay spikes (0.2 x 50 ms): each ends with a
    message, both files load, and the device is left at zero volts."""
    cfg = load_config(CONFIG, ["episode.duration_s=0.6"])
    mixes = [
        {"drop": 0.5},
        {"corrupt_frames": 0.1},
        {"delay": 0.2, "delay_s": 0.05},
        {"drop": 0.2, "corrupt_frames": 0.1, "delay": 0.2, "delay_s": 0.05},
    ]
    for i in range(20):
        out = tmp_path / f"r{i:02d}"
        out.mkdir()
        faults = Faults(**mixes[i % len(mixes)], seed=100 + i)
        message, u_end = _serial_run(cfg, reference, out, faults)
        # completed, or stopped by the link with both files saved and named
        saved = "saved the inverse model" in message and str(out / "run.h5") in message
        assert message.startswith("completed 1 episode(s) of ") or saved, (i, message)
        _assert_saved(out / "inv.h5", out / "run.h5")
        np.testing.assert_array_equal(u_end, np.zeros(1), err_msg=f"run {i}: {faults}")


def test_a_link_dead_from_the_start_still_saves_both_files(reference, tmp_path):
    """Every frame corrupt: the first reset fails; both files are written (0 episodes) and
    the error names them."""
    cfg = load_config(CONFIG, SHORT)
    message, u_end = _serial_run(cfg, reference, tmp_path, Faults(corrupt_frames=1.0, seed=1))
    assert "saved the inverse model" in message and str(tmp_path / "run.h5") in message
    assert read_run(tmp_path / "run.h5").episodes == []
    assert len(LLR.load(tmp_path / "inv.h5", kinds=("inverse",))) == 0


def test_nothing_learned_is_an_error(reference, tmp_path):
    """Every frame late (so no transition may be learned from): the run completes, but says
    that nothing was learned and fails (item 9)."""
    cfg = load_config(CONFIG, ["episode.duration_s=0.5"])
    emu = emulator(cfg, faults=Faults(delay=1.0, delay_s=0.05, seed=2))
    emu.start()
    try:
        with pytest.raises(PlantError, match="nothing was learned") as exc:
            pipeline.imitate_files(cfg, reference, tmp_path / "inv.h5", tmp_path / "run.h5",
                                   episodes=2, plant_spec=f"serial:{emu.path}")  # fmt: skip
    finally:
        emu.stop()
    assert str(tmp_path / "run.h5") in str(exc.value)
    log = read_run(tmp_path / "run.h5")
    assert "nothing was learned" in log.meta["message"]
    assert all((ep.flags & NOT_LEARNED).all() for ep in log.episodes)


# -- 2. outputs checked before the run; failures are one clear message ---------------------


def test_disk_full_is_one_message_and_keeps_the_old_file(reference, tmp_path):
    with tmpfs(tmp_path / "small", "1m", untested="a full disk") as disk:
        old = disk / "ref.h5"
        old.write_bytes(reference.read_bytes())
        before = old.read_bytes()
        fill(disk, leave=8192)
        cfg = load_config(CONFIG)
        with pytest.raises(OutputError, match="disk space|No space") as exc:
            pipeline.fit_reference(DEMOS, cfg, old)
        assert str(old) in str(exc.value) and "unchanged" in str(exc.value)
        assert old.read_bytes() == before
        assert _leftovers(disk) == []
        r = subprocess.run([*MBI, "fit-reference", str(DEMOS), "-c", CONFIG, "-o", str(old), "-f"],
                           capture_output=True, text=True, timeout=120)  # fmt: skip
        assert r.returncode == 5, r.stderr
        assert "Traceback" not in r.stderr and r.stderr.startswith("error:")
        assert "disk space" in r.stderr or "No space" in r.stderr
        assert old.read_bytes() == before and _leftovers(disk) == []


_WRITE_WITH_FSIZE_LIMIT = """
import resource, signal, sys
from mbi_cli.errors import OutputError
from mbi_cli.storage.outputs import write_atomic
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, 50_000))
try:
    write_atomic(sys.argv[1], b"x" * 200_000, "test file")
except OutputError as exc:
    print(exc)
"""


def test_write_error_midway_leaves_no_temporary(tmp_path):
    """An I/O error while the bytes go out (a file-size limit hit after 50 kB of 200 kB)
    removes the temporary file and keeps the previous one."""
    target = tmp_path / "blob.h5"
    target.write_bytes(b"old")
    r = subprocess.run([sys.executable, "-c", _WRITE_WITH_FSIZE_LIMIT, str(target)],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "could not write the test file" in r.stdout and "unchanged" in r.stdout
    assert target.read_bytes() == b"old" and _leftovers(tmp_path) == []


def test_read_only_output_is_found_before_the_run(reference, tmp_path):
    with tmpfs(tmp_path / "ro", "1m", "ro", untested="a read-only disk") as ro:
        steps: list[int] = []
        cfg = load_config(CONFIG, SHORT)
        with pytest.raises(OutputError, match="Read-only") as exc:
            pipeline.imitate_files(cfg, reference, tmp_path / "inv.h5", ro / "run.h5",
                                   on_step=lambda *a: steps.append(1))  # fmt: skip
        assert steps == [] and "run log" in str(exc.value)
        assert not (tmp_path / "inv.h5").exists()


@pytest.mark.parametrize("kind", ["folder", "fifo", "hardlink", "parent_is_file"])
def test_unusable_output_paths_are_refused_up_front(reference, tmp_path, kind):
    target = tmp_path / "run.h5"
    if kind == "folder":
        target.mkdir()
    elif kind == "fifo":
        os.mkfifo(target)
    elif kind == "hardlink":
        (tmp_path / "other.h5").write_bytes(b"x")
        os.link(tmp_path / "other.h5", target)
    else:
        (tmp_path / "afile").write_bytes(b"x")
        target = tmp_path / "afile" / "run.h5"
    cfg = load_config(CONFIG, SHORT)
    with pytest.raises(OutputError, match=str(target)):
        pipeline.imitate_files(cfg, reference, tmp_path / "inv.h5", target)
    assert not (tmp_path / "inv.h5").exists()


def test_same_file_for_two_outputs_is_refused(reference, tmp_path):
    cfg = load_config(CONFIG, SHORT)
    with pytest.raises(OutputError, match="both"):
        pipeline.imitate_files(cfg, reference, tmp_path / "x.h5", tmp_path / "x.h5")


def test_stale_temporaries_of_a_killed_writer_are_removed(reference, tmp_path):
    out = tmp_path / "ref.h5"
    for name in (".ref.h5.abc123.tmp", ".ref.h5.lock", ".ref.h5.zz.probe"):
        (tmp_path / name).write_bytes(b"left by a killed process")
    (tmp_path / ".other.h5.abc.tmp").write_bytes(b"not ours")
    pipeline.fit_reference(DEMOS, load_config(CONFIG), out)
    LLR.load(out, kinds=("reference",))
    assert _leftovers(tmp_path) == [".other.h5.abc.tmp"]


# -- 8. outputs keep what they were: mode, symlinks; one writer at a time ------------------


def test_rewrite_keeps_mode_and_writes_through_a_symlink(reference, tmp_path):
    real = tmp_path / "store" / "ref.h5"
    real.parent.mkdir()
    pipeline.fit_reference(DEMOS, load_config(CONFIG), real)
    os.chmod(real, 0o600)
    link = tmp_path / "ref.h5"
    link.symlink_to(real)
    ino = real.stat().st_ino
    pipeline.fit_reference(DEMOS, load_config(CONFIG, ["reference.k=12"]), link)
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert (real.stat().st_mode & 0o777) == 0o600
    assert real.stat().st_ino != ino  # replaced, not edited in place
    assert LLR.load(link, kinds=("reference",)).k == 12


_HOLD_LOCK = """
import sys, time
from mbi_cli.storage.outputs import lock_output
with lock_output(sys.argv[1], "run log"):
    print("locked", flush=True)
    time.sleep(30)
"""


def test_a_second_writer_of_the_same_output_is_refused(reference, tmp_path):
    out = tmp_path / "ref.h5"
    pipeline.fit_reference(DEMOS, load_config(CONFIG), out)
    before = out.read_bytes()
    holder = subprocess.Popen([sys.executable, "-c", _HOLD_LOCK, str(out)],
                              stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(OutputError, match=f"another mbi process \\(pid {holder.pid}\\)"):
            pipeline.fit_reference(DEMOS, load_config(CONFIG), out)
        r = subprocess.run([*MBI, "fit-reference", str(DEMOS), "-c", CONFIG, "-o", str(out), "-f"],
                           capture_output=True, text=True, timeout=120)  # fmt: skip
        assert r.returncode == 5 and "another mbi process" in r.stderr
        assert "Traceback" not in r.stderr
    finally:
        holder.kill()
        holder.wait()
    assert out.read_bytes() == before
    pipeline.fit_reference(DEMOS, load_config(CONFIG), out)  # the lock died with its holder
    assert _leftovers(tmp_path) == []


def test_lock_is_reentrant_within_a_process(tmp_path):
    with lock_output(tmp_path / "a.h5"), lock_output(tmp_path / "a.h5"):
        write_atomic(tmp_path / "a.h5", b"data")
    assert (tmp_path / "a.h5").read_bytes() == b"data" and _leftovers(tmp_path) == []


def test_emulator_link_is_never_someone_elses(tmp_path):
    cfg = load_config(CONFIG)
    link = tmp_path / "pty"
    first = emulator(cfg, link=str(link))
    try:
        with pytest.raises(InputError, match="already points to"):
            emulator(cfg, link=str(link))  # a second emulator on a live link
        assert os.readlink(link) == first.pty_path
        os.remove(link)  # the user re-points the link elsewhere...
        link.symlink_to(tmp_path / "elsewhere")
    finally:
        first.stop()
    assert link.is_symlink()  # ...and the first emulator's stop leaves it alone
    second = emulator(cfg, link=str(link))  # a dangling link (a killed emulator's) is reused
    try:
        assert os.readlink(link) == second.pty_path
    finally:
        second.stop()
    assert not link.is_symlink() and not link.exists()
    (tmp_path / "plain").write_text("mine")
    with pytest.raises(InputError, match="not a symlink"):
        emulator(cfg, link=str(tmp_path / "plain"))
    assert (tmp_path / "plain").read_text() == "mine"


# -- 3. signals: from the first line of main, a signal stops mbi with 130 ------------------


def _imitate_cmd(ref: Path, out: Path) -> list[str]:
    return [*MBI, "imitate", "-c", CONFIG, "-r", str(ref), "--inverse-out",
            str(out / "inv.h5"), "--run-out", str(out / "run.h5"), "-n", "2000"]  # fmt: skip


def _handles_sigterm(pid: int) -> bool | None:
    """Whether process ``pid`` catches SIGTERM (its mask of caught signals in /proc); None
    where /proc does not say."""
    try:
        with open(f"/proc/{pid}/status") as f:
            caught = next(line for line in f if line.startswith("SigCgt:"))
    except (OSError, StopIteration):
        return None
    return bool(int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1)


def _signal_at(cmd: list[str], delay: float, sig: int) -> tuple[int, float, str]:
    """Send ``sig`` ``delay`` s after starting ``cmd``, but never before its first line ran.

    Python catches no SIGTERM by itself: mbi does from the first line of its main. Before
    that, on a loaded machine still in Python's own start-up, a signal is Python's to handle
    (exit -15, or a KeyboardInterrupt traceback), and the test would not be testing mbi.
    """
    t_start = time.monotonic()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    while _handles_sigterm(p.pid) is False and p.poll() is None:
        if time.monotonic() - t_start > 60:
            p.kill()
            raise AssertionError(f"mbi installed no SIGTERM handler in 60 s: {p.communicate()}")
        time.sleep(0.001)
    time.sleep(max(delay - (time.monotonic() - t_start), 0.0))
    t0 = time.monotonic()
    p.send_signal(sig)
    try:
        _, err = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        _, err = p.communicate()
        raise AssertionError(f"still running 30 s after {sig!r} at {delay:.2f} s") from None
    return p.returncode, time.monotonic() - t0, err


def _check_signal_outcome(out: Path, rc: int, took: float, err: str, label: str) -> None:
    assert rc == 130, f"{label}: exit {rc}\n{err}"
    assert took < 5.0, f"{label}: took {took:.1f} s to stop"
    assert "Traceback" not in err and "Exception ignored" not in err, f"{label}:\n{err}"
    if (out / "inv.h5").exists() or (out / "run.h5").exists():
        _assert_saved(out / "inv.h5", out / "run.h5")
    assert _leftovers(out) == [], label


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_start_up_exits_130(reference, tmp_path, sig):
    """During the imports of the command line, before any handler of the old code."""
    rc, took, err = _signal_at(_imitate_cmd(reference, tmp_path), 0.15, sig)
    _check_signal_outcome(tmp_path, rc, took, err, f"{sig!r} at 0.15 s")


@pytest.mark.slow
def test_signals_at_random_moments_always_stop_with_130(reference, tmp_path):
    """10 signals spread over start-up, JIT warm-up and the loop (the warm-up used to swallow
    them and the run finished with exit 0)."""
    rng = random.Random(8)
    for i in range(10):
        out = tmp_path / f"s{i:02d}"
        out.mkdir()
        sig = (signal.SIGINT, signal.SIGTERM)[i % 2]
        delay = rng.uniform(0.2, 2.5)
        rc, took, err = _signal_at(_imitate_cmd(reference, out), delay, sig)
        _check_signal_outcome(out, rc, took, err, f"{sig!r} at {delay:.2f} s")


@pytest.mark.slow
def test_sigkill_at_random_moments_of_mbi_run_never_damages_earlier_files(tmp_path):
    """SIGKILL at 20 random moments of ``mbi run`` onto the outputs of a complete run: the
    files there always load, and no temporary or lock file piles up."""
    out = tmp_path / "run"
    sets = ["--set", "teacher.n_per_direction=2", "--set", "run.episodes=3"]
    cmd = [*MBI, "run", "-c", CONFIG, "--out", str(out), "--force", *sets]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    t0 = time.monotonic()
    subprocess.run(cmd, capture_output=True, timeout=300)
    full = time.monotonic() - t0
    rng = random.Random(20)
    names = {"demos", "reference", "inverse", "run", "evaluation"}  # evaluation.json too
    for i in range(20):
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.1, full))
        p.kill()
        p.wait()
        read_demos(out / "demos.h5")
        LLR.load(out / "reference.h5", kinds=("reference",))
        _assert_saved(out / "inverse.h5", out / "run.h5")
        # SIGKILL can leave the locks it held and the temporary file it was writing; the
        # next run reuses and removes them, so they never pile up
        left = _leftovers(out)
        assert len(left) <= 6, (i, left)  # a lock per output and one temporary
        assert all(n.split(".")[1] in names for n in left), (i, left)
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert _leftovers(out) == []
