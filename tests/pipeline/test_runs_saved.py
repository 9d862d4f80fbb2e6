"""A run is never lost (issue 22, "Runs lost"): a link lost mid-step, a final save that
fails (a full disk, an output turned into a folder, a second hard link, a planted symlink).

Everything is real: the pendulum simulator or the device emulator on a pseudo-terminal,
HDF5 files on disk, ``mbi`` in subprocesses, a file-size limit (RLIMIT_FSIZE) or a small
tmpfs for a full disk (the tmpfs tests skip where mounting is not allowed)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.errors import PlantError, RunNotSavedError
from mbi_cli.hardware.emulator import Faults
from mbi_cli.hardware.from_config import emulator
from mbi_cli.io.runs import read_run
from mbi_cli.llr import LLR
from mbi_cli.plants import make_plant

from ..disks import fill, tmpfs
from ..paths import ROOT

CONFIG = str(ROOT / "configs" / "pendulum.yaml")
DEMOS = ROOT / "data" / "pendulum" / "demos.h5"
MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith((".tmp", ".probe", ".lock")))


def _memory_and_log(inv: Path, run: Path) -> tuple[int, int]:
    """(samples in the saved inverse model, the run log's last memory_size)."""
    model = LLR.load(inv, kinds=("inverse",))
    sizes = [int(ep.memory_size[-1]) for ep in read_run(run).episodes if ep.n_steps]
    return len(model), sizes[-1]


# -- a link lost in the middle of a step ----------------------------------------------------


class _DyingLink:
    """The pendulum simulator behind a link that dies in its ``fail_at``-th step (counted
    over the whole run), as a serial plant does: PlantError from ``step``."""

    def __init__(self, config, fail_at: int):
        self._plant = make_plant(config)
        self._left = fail_at
        for name in ("state_names", "units", "input_names", "input_units", "periodic", "Ts",
                     "u_low", "u_high", "n_state", "n_input"):  # fmt: skip
            setattr(self, name, getattr(self._plant, name))

    def reset(self, *, seed=None, state=None):
        return self._plant.reset(seed=seed, state=state)

    def step(self, u):
        self._left -= 1
        if self._left <= 0:
            raise PlantError("the test link died while waiting for the next state")
        return self._plant.step(u)


@pytest.mark.parametrize("fail_at", [5, 60, 163])
def test_a_link_lost_in_a_step_logs_the_memory_it_left(reference, tmp_path, fail_at):
    """The step in which the link dies has already learned the previous transition (whose
    end state is logged): the log's last memory_size counts it, as the saved model does."""
    cfg = load_config(CONFIG, ["episode.duration_s=1.0"])  # 33 steps an episode (Ts = 0.03 s)
    with pytest.raises(PlantError, match="test link died"):
        pipeline.imitate_files(cfg, reference, tmp_path / "inv.h5", tmp_path / "run.h5",
                               episodes=5, plant_spec=_DyingLink(cfg, fail_at))  # fmt: skip
    model, logged = _memory_and_log(tmp_path / "inv.h5", tmp_path / "run.h5")
    log = read_run(tmp_path / "run.h5")
    assert sum(ep.n_steps for ep in log.episodes) == fail_at - 1
    assert log.episodes[-1].interrupted
    assert model == logged  # it held one sample more
    if fail_at == 5:  # bootstrap: every transition is a new sample, the 4th learned in step 5
        assert model == 4


@pytest.mark.slow
def test_a_pulled_cable_leaves_model_and_log_agreeing(reference, tmp_path):
    """Over the emulator on a pty, the cable pulled at three moments: each time the saved
    model holds exactly the log's last memory_size (it held one sample more)."""
    cfg = load_config(CONFIG, ["episode.duration_s=1.0"])
    for i, after in enumerate((2.0, 2.37, 2.74)):
        out = tmp_path / f"r{i}"
        out.mkdir()
        emu = emulator(cfg, faults=Faults(disconnect_after_s=after, seed=i))
        emu.start()
        try:
            with pytest.raises(PlantError, match="lost"):
                pipeline.imitate_files(cfg, reference, out / "inv.h5", out / "run.h5",
                                       episodes=20, plant_spec=f"serial:{emu.path}")  # fmt: skip
        finally:
            emu.stop()
        model, logged = _memory_and_log(out / "inv.h5", out / "run.h5")
        assert model == logged > 0, (after, model, logged)


# -- a final save that fails: each output its own attempt, a rescue, a message -------------


def _sabotaged_run(cfg, ref: Path, out: Path, sabotage, *, overwrite: bool = False, **kw):
    """imitate_files on the simulator, ``sabotage()`` called once in step 10; returns the
    RunNotSavedError it must end with."""
    done = []

    def on_step(ep, t, err, mem):
        if not done and t >= 10 * cfg.system.Ts:
            done.append(sabotage())

    with pytest.raises(RunNotSavedError) as exc:
        pipeline.imitate_files(cfg, ref, out / "inv.h5", out / "run.h5", on_step=on_step,
                               overwrite=overwrite, **kw)  # fmt: skip
    assert done
    return exc.value


def _where(exc: RunNotSavedError) -> dict[str, Path | None]:
    return {s.what: s.path for s in exc.saved}


def _assert_rescued_beside(exc: RunNotSavedError, what: str, asked: Path) -> Path:
    where = _where(exc)[what]
    assert where is not None and where.parent == asked.parent and where != asked
    assert where.name.startswith(f"{asked.stem}.rescued-") and where.suffix == asked.suffix
    assert f"could not be written to {asked}" in str(exc) and f"saved to {where}" in str(exc)
    return where


SHORT = ["episode.duration_s=1.0", "run.episodes=2"]


def test_an_output_turned_into_a_folder_mid_run_is_rescued_beside_it(reference, tmp_path):
    """The run log's path became a folder during the run: the inverse model is still saved
    where asked, the run log beside it, and the message says where each went."""
    cfg = load_config(CONFIG, SHORT)
    exc = _sabotaged_run(cfg, reference, tmp_path, lambda: (tmp_path / "run.h5").mkdir())
    assert _where(exc)["inverse model"] == tmp_path / "inv.h5"
    run = _assert_rescued_beside(exc, "run log", tmp_path / "run.h5")
    assert "is a folder" in str(exc) and "LOST" not in str(exc)
    model, logged = _memory_and_log(tmp_path / "inv.h5", run)
    assert model == logged > 0
    assert read_run(run).meta["inverse_out"] == str(tmp_path / "inv.h5")
    assert (tmp_path / "run.h5").is_dir() and _leftovers(tmp_path) == []


def test_a_second_hard_link_made_mid_run_is_not_split(reference, tmp_path):
    """--force onto an old run log that got a second hard link meanwhile: replacing it would
    split the two names, so the new log goes beside it and both names keep the old bytes."""
    cfg = load_config(CONFIG, SHORT)
    old = tmp_path / "run.h5"
    old.write_bytes(b"the previous run log")
    other = tmp_path / "backup.h5"
    exc = _sabotaged_run(cfg, reference, tmp_path, lambda: os.link(old, other), overwrite=True)
    run = _assert_rescued_beside(exc, "run log", old)
    assert "hard links" in str(exc)
    assert old.read_bytes() == other.read_bytes() == b"the previous run log"
    assert os.stat(old).st_ino == os.stat(other).st_ino
    model, logged = _memory_and_log(tmp_path / "inv.h5", run)
    assert model == logged > 0


@pytest.mark.parametrize("overwrite", [False, True])
def test_a_symlink_planted_at_an_absent_output_is_never_written_through(
    reference, tmp_path, overwrite
):
    """A user's precious.txt became the run's inverse model: now the link that appeared is
    refused (with --force too), the target and the link are untouched, and the model is
    rescued beside it."""
    cfg = load_config(CONFIG, SHORT)
    precious = tmp_path / "elsewhere" / "precious.txt"
    precious.parent.mkdir()
    precious.write_text("mine")
    out = tmp_path / "out"
    out.mkdir()
    inv = out / "inv.h5"
    exc = _sabotaged_run(cfg, reference, out, lambda: inv.symlink_to(precious),
                         overwrite=overwrite)  # fmt: skip
    assert precious.read_text() == "mine"
    assert inv.is_symlink() and os.readlink(inv) == str(precious)
    rescued = _assert_rescued_beside(exc, "inverse model", inv)
    assert "symlink" in str(exc) and "appeared" in str(exc)
    assert _where(exc)["run log"] == out / "run.h5"
    model, logged = _memory_and_log(rescued, out / "run.h5")
    assert model == logged > 0
    assert read_run(out / "run.h5").meta["inverse_out"] == str(rescued)  # where it really is
    assert _leftovers(out) == [] and sorted(p.name for p in precious.parent.iterdir()) == [
        "precious.txt"
    ]  # no lock file, no temporary beside the target either


def test_a_file_that_appeared_at_an_absent_output_is_not_replaced(reference, tmp_path):
    cfg = load_config(CONFIG, SHORT)
    exc = _sabotaged_run(cfg, reference, tmp_path,
                         lambda: (tmp_path / "run.h5").write_text("someone's"))  # fmt: skip
    _assert_rescued_beside(exc, "run log", tmp_path / "run.h5")
    assert "appeared" in str(exc) and "--force" in str(exc)
    assert (tmp_path / "run.h5").read_text() == "someone's"


def test_a_symlink_repointed_mid_run_is_not_followed(reference, tmp_path):
    """An output that was a symlink at the start is written through it (the link stays); one
    re-pointed meanwhile is not written through: its new target is untouched."""
    cfg = load_config(CONFIG, SHORT)
    store = tmp_path / "store"
    store.mkdir()
    (store / "inv.h5").write_bytes(b"old model")
    (store / "other").write_text("not the model")
    link = tmp_path / "inv.h5"
    link.symlink_to(store / "inv.h5")

    def repoint():
        link.unlink()
        link.symlink_to(store / "other")

    exc = _sabotaged_run(cfg, reference, tmp_path, repoint, overwrite=True)
    assert (store / "other").read_text() == "not the model"
    assert (store / "inv.h5").read_bytes() == b"old model"
    _assert_rescued_beside(exc, "inverse model", link)
    assert "was a symlink to" in str(exc)


# -- a full disk ------------------------------------------------------------------------------

_UNTESTED = (
    "a disk filled during the run and a small disk are not tested; the file-size-limit test "
    "covers the failing save"
)


def test_a_disk_filled_during_the_run_then_ctrl_c_saves_the_run_elsewhere(reference, tmp_path):
    """The issue's case: the disk fills during ``mbi imitate`` over the emulator, then Ctrl-C.
    Both outputs fail where asked (and beside it: the same disk), both are saved under
    $XDG_STATE_HOME/mbi/rescued/, and the one-line error says so; exit 1, zero volts sent."""
    state = tmp_path / "state"
    cfg = load_config(CONFIG)
    with tmpfs(tmp_path / "small", "2m", untested=_UNTESTED) as disk:
        emu = emulator(cfg)
        emu.start()
        try:
            cmd = [*MBI, "imitate", "-c", CONFIG, "-r", str(reference), "--inverse-out",
                   str(disk / "inv.h5"), "--run-out", str(disk / "run.h5"), "-n", "20",
                   "--plant", f"serial:{emu.path}"]  # fmt: skip
            env = {**os.environ, "XDG_STATE_HOME": str(state)}
            p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True, env=env)  # fmt: skip
            while emu.counters.commands_received < 40:
                assert p.poll() is None, p.communicate()
                time.sleep(0.02)
            fill(disk, leave=4096)
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=60)
            time.sleep(0.1)
            last = emu.last_command
        finally:
            emu.stop()
        assert p.returncode == 5, out + err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: the run could not be saved")
        assert "Traceback" not in err and "LOST" not in err and "interrupted" in err
        assert not (disk / "inv.h5").exists() and not (disk / "run.h5").exists()
        assert _leftovers(disk) == []
    rescued = sorted((state / "mbi" / "rescued").glob("*/*.h5"))
    assert [p.name for p in rescued] == ["inv.h5", "run.h5"]
    assert all(str(p) in err for p in rescued)
    model, logged = _memory_and_log(*rescued)
    assert model == logged > 0
    assert read_run(rescued[1]).meta["interrupted"]
    np.testing.assert_array_equal(last, np.zeros(1))


def test_a_small_disk_is_refused_before_the_run(reference, tmp_path):
    """A 300 KiB disk cannot hold 20 episodes' outputs: refused before the first step, one
    line naming the space needed and free; 1 episode fits and is saved."""
    with tmpfs(tmp_path / "small", "300k", untested=_UNTESTED) as disk:
        cmd = [*MBI, "imitate", "-c", CONFIG, "-r", str(reference), "--inverse-out",
               str(disk / "inv.h5"), "--run-out", str(disk / "run.h5")]  # fmt: skip
        r = subprocess.run([*cmd, "-n", "20"], capture_output=True, text=True, timeout=120)
        assert r.returncode == 5 and r.stderr.startswith("error:"), r.stderr
        assert "not enough disk space" in r.stderr and "20 episode(s)" in r.stderr
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert sorted(os.listdir(disk)) == []
        r = subprocess.run([*cmd, "-n", "1"], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        model, logged = _memory_and_log(disk / "inv.h5", disk / "run.h5")
        assert model == logged > 0


_FSIZE_RUN = """
import resource, signal, sys
from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.errors import RunNotSavedError
cfg = load_config(sys.argv[1], ["episode.duration_s=0.3"])
limit = int(sys.argv[5])
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # as mbi's command line does
def on_step(ep, t, err, mem):  # after the up-front check: the limit comes mid-run
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
try:
    pipeline.imitate_files(cfg, sys.argv[2], sys.argv[4] + "/inv.h5", sys.argv[4] + "/run.h5",
                           inverse_path=sys.argv[3], episodes=1, on_step=on_step)
except RunNotSavedError as exc:
    print(exc)
    print([(s.what, None if s.path is None else str(s.path)) for s in exc.saved])
"""


def test_a_failing_save_does_not_stop_the_next_output(reference, tmp_path):
    """A file-size limit (RLIMIT_FSIZE, needs no root) under the inverse model's size but
    over the run log's: the model fails where asked and at every rescue path, and is said to
    be lost; the run log still gets its attempt and is saved (it was never attempted)."""
    big = tmp_path / "big-inverse.h5"
    cfg = load_config(CONFIG, ["episode.duration_s=2.0"])
    pipeline.imitate_files(cfg, reference, big, tmp_path / "warm-run.h5", episodes=4)
    size = big.stat().st_size
    out = tmp_path / "out"
    out.mkdir()
    limit = size - 4096
    env = {**os.environ, "XDG_STATE_HOME": str(tmp_path / "state")}
    r = subprocess.run([sys.executable, "-c", _FSIZE_RUN, CONFIG, str(reference), str(big),
                        str(out), str(limit)], capture_output=True, text=True, timeout=300,
                       env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr
    message, where = r.stdout.strip().splitlines()
    assert message.startswith("the run could not be saved whole (inverse model lost)")
    assert "LOST" in message and "File too large" in message
    assert where == str([("inverse model", None), ("run log", str(out / "run.h5"))])
    log = read_run(out / "run.h5")
    assert log.episodes and log.meta["inverse_out"] is None  # the log says it is not there
    assert (out / "run.h5").stat().st_size < limit
    assert not (out / "inv.h5").exists() and _leftovers(out) == []


def test_a_file_size_limit_below_the_outputs_is_refused_up_front(reference, tmp_path):
    script = (
        "import resource, sys\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (20000, resource.RLIM_INFINITY))\n"
        "from mbi_cli.launch import main; main()\n"
    )
    r = subprocess.run([sys.executable, "-c", script, "imitate", "-c", CONFIG, "-r",
                        str(reference), "--inverse-out", str(tmp_path / "inv.h5"), "--run-out",
                        str(tmp_path / "run.h5"), "-n", "3"],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 5 and "file-size limit" in r.stderr and "ulimit -f" in r.stderr
    assert "Traceback" not in r.stderr and sorted(os.listdir(tmp_path)) == []
