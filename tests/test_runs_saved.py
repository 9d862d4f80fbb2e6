"""A run is never lost (issue 22, "Runs lost"): a link lost mid-step, a final save that
fails (a full disk, an output turned into a folder, a second hard link, a planted symlink).

Everything is real: the pendulum simulator or the device emulator on a pseudo-terminal,
HDF5 files on disk, ``mbi`` in subprocesses, a file-size limit (RLIMIT_FSIZE) or a small
tmpfs for a full disk (the tmpfs tests skip where mounting is not allowed)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.errors import PlantError
from mbi_cli.hardware.emulator import Faults
from mbi_cli.hardware.from_config import emulator
from mbi_cli.io.runs import read_run
from mbi_cli.llr import LLR
from mbi_cli.plants import make_plant

ROOT = Path(__file__).resolve().parents[1]
CONFIG = str(ROOT / "configs" / "pendulum.yaml")
DEMOS = ROOT / "data" / "pendulum" / "demos.h5"
MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("saved") / "ref.h5"
    pipeline.fit_reference(DEMOS, load_config(CONFIG), out)
    return out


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
