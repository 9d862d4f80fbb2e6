"""Record -> fit-reference -> imitate -> evaluate through the device emulator on a real
pseudo-terminal: the pendulum over mbi-line (also with lost and corrupt frames) and the arm
over the EdRo legacy protocol; and a pulled cable saves everything and says so."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.errors import PlantError
from mbi_cli.hardware.emulator import Faults
from mbi_cli.hardware.from_config import emulator
from mbi_cli.io.demos import read_demos
from mbi_cli.io.runs import read_run
from mbi_cli.llr import LLR
from mbi_cli.plants.edro.sim import end_effector

from ..paths import ROOT

PENDULUM = ["teacher.n_per_direction=2", "episode.duration_s=3.0"]


def _emulated(cfg, **kw):
    emu = emulator(cfg, **kw)
    emu.start()
    return emu


@pytest.fixture(scope="module")
def pendulum_files(tmp_path_factory):
    """Demonstrations recorded by hand (the passive emulator replays the teacher) and the
    reference model fitted to them."""
    out = tmp_path_factory.mktemp("hw")
    cfg = load_config("configs/pendulum.yaml", PENDULUM)
    emu = _emulated(cfg, passive=True)
    try:
        saved = pipeline.record_hand(cfg, f"serial:{emu.path}", out / "demos.h5", n_demos=4,
                                     duration_s=2.0)  # fmt: skip
    finally:
        emu.stop()
    assert saved is not None and len(saved.demos) == 4
    pipeline.fit_reference(out / "demos.h5", cfg, out / "ref.h5")
    return cfg, out


@pytest.mark.slow
@pytest.mark.parametrize("faults", [None, Faults(drop=0.05, corrupt_frames=0.01, seed=3)])
def test_pendulum_over_mbi_line_swings_up(pendulum_files, faults):
    cfg, out = pendulum_files
    emu = _emulated(cfg, faults=faults or Faults())
    try:
        pipeline.imitate_files(cfg, out / "ref.h5", out / "inv.h5", out / "run.h5",
                               episodes=2, plant_spec=f"serial:{emu.path}")  # fmt: skip
    finally:
        emu.stop()
    result, _ = pipeline.evaluate(out / "run.h5")
    s = result["summary"]
    assert s["success_rate"] == 1.0
    if faults is None:
        assert s["frames_lost"] == 0 and s["frames_corrupt"] == 0
    else:  # counted, not learned from, and control went on
        assert s["frames_lost"] > 0 and s["frames_corrupt"] > 0
        assert s["not_learned_fraction"] > 0.02
        inv = LLR.load(out / "inv.h5")
        steps = sum(ep["n_steps"] for ep in result["episodes"])
        assert inv.n_inserted < steps
    assert read_run(out / "run.h5").meta["plant"].startswith("serial:")


@pytest.mark.slow
def test_a_pulled_cable_saves_the_model_and_the_log(pendulum_files, tmp_path):
    cfg, out = pendulum_files
    emu = _emulated(cfg, faults=Faults(disconnect_after_s=2.0))
    try:
        with pytest.raises(PlantError, match=r"lost.*saved the inverse model.*run log"):
            pipeline.imitate_files(cfg, out / "ref.h5", tmp_path / "inv.h5",
                                   tmp_path / "run.h5", episodes=3,
                                   plant_spec=f"serial:{emu.path}")  # fmt: skip
    finally:
        emu.stop()
    log = read_run(tmp_path / "run.h5")
    assert log.meta["interrupted"], log.meta
    assert log.episodes[-1].interrupted
    assert 0 < sum(e.n_steps for e in log.episodes) < 3 * 100
    assert len(LLR.load(tmp_path / "inv.h5")) > 0


@pytest.mark.slow
def test_arm_over_the_edro_legacy_protocol(tmp_path):
    short = ["teacher.duration_s=3.25", "teacher.path.loops=1", "episode.duration_s=3.0",
             "serial.reset_pause_s=0.4"]  # fmt: skip
    cfg = load_config("configs/edro.yaml", short)
    emu = _emulated(cfg, passive=True)
    try:
        saved = pipeline.record_hand(cfg, f"serial:{emu.path}", tmp_path / "demos.h5",
                                     n_demos=1, duration_s=3.2)  # fmt: skip
    finally:
        emu.stop()
    demo = saved.demos[0].state
    assert demo.shape[1] == 6 and np.ptp(demo[:, 0]) > 0.3  # the base swept its range
    pipeline.fit_reference(tmp_path / "demos.h5", cfg, tmp_path / "ref.h5")
    emu = _emulated(cfg)
    try:
        pipeline.imitate_files(cfg, tmp_path / "ref.h5", tmp_path / "inv.h5",
                               tmp_path / "run.h5", episodes=1, plant_spec=f"serial:{emu.path}",
                               demos_path=tmp_path / "demos.h5")  # fmt: skip
    finally:
        emu.stop()
    result, _ = pipeline.evaluate(tmp_path / "run.h5", None, tmp_path / "demos.h5")
    assert result["summary"]["episodes"] == 1 and result["episodes"][0]["n_steps"] == 60
    # the path metric is this run's: recomputed from the logged joint angles and the
    # recorded demonstration (one loop: no first period to skip), the demonstrated path
    # resampled densely (brute force)
    arm = result["arm"]["episodes"][0]
    ee = end_effector(read_run(tmp_path / "run.h5").episodes[0].state[1:, 0::2],
                      cfg.plant.params)  # fmt: skip
    path = end_effector(demo[:, 0::2], cfg.plant.params)
    f = np.linspace(0.0, 1.0, 201)[:, None, None]
    dense = (path[:-1] + f * (path[1:] - path[:-1])).reshape(-1, 3)
    d = np.array([np.linalg.norm(dense - p, axis=1).min() for p in ee])
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1).max()
    assert abs(arm["ee_path_mean_m"] - d.mean()) <= seg / 400 + 1e-12
    assert abs(arm["ee_path_p95_m"] - np.percentile(d, 95)) <= seg / 400 + 1e-12
    assert 0 < arm["ee_path_mean_m"] <= arm["ee_path_p95_m"]


def test_the_port_can_come_from_the_config(tmp_path):
    cfg = load_config("configs/pendulum.yaml", [f"serial.port={tmp_path}/no-such-port"])
    with pytest.raises(PlantError, match="no-such-port"), pipeline.open_plant(cfg):
        pass  # the config's serial.port is opened when no --plant is given


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_hand_recording_keeps_the_saved_demos(tmp_path, sig):
    cfg = load_config("configs/pendulum.yaml", PENDULUM)
    emu = _emulated(cfg, passive=True)
    out = tmp_path / "demos.h5"
    cmd = [sys.executable, "-c", "from mbi_cli.cli import main; main()", "record",
           "configs/pendulum.yaml", *sum((["--set", o] for o in PENDULUM), []),
           "--plant", f"serial:{emu.path}", "--duration", "1.0", "--out", str(out)]  # fmt: skip
    try:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)  # fmt: skip
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not out.exists():
            time.sleep(0.1)
        time.sleep(1.5)  # inside a later demonstration
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        emu.stop()
    assert proc.returncode == 0, stdout + stderr
    saved = read_demos(out)
    assert len(saved.demos) >= 2  # the first ones, and the one in progress
    np.testing.assert_array_equal(emu.u_applied, np.zeros(1))  # motors at zero
