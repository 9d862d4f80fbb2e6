"""``mbi import`` of a Minari dataset (issue 20): written here by Minari's own DataCollector
around Gymnasium's Pendulum-v1 (no network), driven by a scripted swing-up (energy pumping,
then a PD near upright); imported through configs/gym-pendulum.yaml's observation mapping,
the states are the environment's own; fitted, the reference is the one the same demos give
through CSV; imitated, the pendulum swings up; a broken source is one line."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.errors import DataFormatError
from mbi_cli.io.demos import read_demos
from mbi_cli.io.importers import import_demos

from ..csv_twin import assert_fits_like_csv
from ..paths import ROOT

gym = pytest.importorskip("gymnasium")
minari = pytest.importorskip("minari")
pytest.importorskip("jax")  # Minari's DataCollector needs it

CONFIG = ROOT / "configs" / "gym-pendulum.yaml"
DATASET = "mbi/pendulum-swingup-v0"


def _swing_up(theta: float, theta_dot: float, a: float = 15.0) -> float:
    """Energy pumping at the 2 N m limit, a PD within 0.5 rad of upright (Pendulum-v1)."""
    if abs(theta) < 0.5:
        return float(np.clip(-10.0 * theta - 2.3 * theta_dot, -2.0, 2.0))
    energy = 0.5 * theta_dot**2 + a * math.cos(theta)
    push = 10.0 * (a - energy) * (1.0 if theta_dot >= 0 else -1.0)
    return float(np.clip(push if abs(theta_dot) > 0.05 else 2.0, -2.0, 2.0))


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("minari")
    mp = pytest.MonkeyPatch()
    mp.setenv("MINARI_DATASETS_PATH", str(root))
    env = minari.DataCollector(gym.make("Pendulum-v1", g=10.0), record_infos=False)
    truth = []
    for ep in range(10):
        obs, _ = env.reset(seed=100 + ep)
        states = [np.array(env.unwrapped.state, dtype=float)]
        for _ in range(100):  # 5 s at dt = 0.05
            theta = math.atan2(obs[1], obs[0])
            obs, *_ = env.step(np.array([_swing_up(theta, float(obs[2]))], dtype=np.float32))
            states.append(np.array(env.unwrapped.state, dtype=float))
        truth.append(np.array(states))
    env.create_dataset(dataset_id=DATASET, algorithm_name="scripted swing-up",
                       author="mbi tests", author_email="tests@example.org",
                       code_permalink="https://example.org/mbi",
                       description="test data", eval_env="Pendulum-v1")  # fmt: skip
    env.close()
    yield root, truth
    mp.undo()


def test_episodes_are_the_environment_s_states_and_fit_as_through_csv(datasets, tmp_path):
    root, truth = datasets
    cfg = load_config(CONFIG)
    notes: list[str] = []
    got = import_demos(f"minari:{DATASET}", cfg, notes=notes)
    assert len(got.demos) == 10
    for demo, states in zip(got.demos, truth, strict=True):
        want = states.copy()
        want[:, 0] = (want[:, 0] + np.pi) % (2 * np.pi) - np.pi
        # float32 observations: cos, sin and theta_dot rounded to float32
        np.testing.assert_allclose(demo.state, want, rtol=0, atol=2e-6)
        np.testing.assert_allclose(demo.t, 0.05 * np.arange(101), rtol=0, atol=1e-12)
    assert any("10 episode(s), sample k at k Ts = 0.05 s" in n for n in notes)
    # the dataset's own folder reads the same; through the command line into a file
    folder = root / DATASET
    again = import_demos(folder, cfg)
    for a, b in zip(again.demos, got.demos, strict=True):
        np.testing.assert_array_equal(a.state, b.state)
    out = tmp_path / "minari.h5"
    r = subprocess.run([sys.executable, "-c", "from mbi_cli.launch import main; main()", "import",
                        f"minari:{DATASET}", "-c", str(CONFIG), "-o", str(out)],
                       capture_output=True, text=True, timeout=300,
                       env={**os.environ, "MINARI_DATASETS_PATH": str(root)})  # fmt: skip
    assert r.returncode == 0, r.stderr
    ref = assert_fits_like_csv(out, out, cfg, tmp_path)
    # and imitated: the pendulum swings up from hanging down, learning online
    result = pipeline.imitate_files(cfg, ref, tmp_path / "inv.h5",
                                    tmp_path / "run.h5", episodes=5)  # fmt: skip
    evaluation, _ = pipeline.evaluate(tmp_path / "run.h5")
    rate = evaluation["summary"]["success_rate"]
    assert rate >= 0.8, (rate, result.result.message)
    assert len(read_demos(out).demos) == 10


def test_a_missing_or_unreadable_dataset_is_one_line(datasets, tmp_path):
    cfg = load_config(CONFIG)
    with pytest.raises(DataFormatError, match=r"minari:mbi/nope-v0: no local Minari dataset"):
        import_demos("minari:mbi/nope-v0", cfg)
    broken = tmp_path / "broken"
    (broken / "data").mkdir(parents=True)
    (broken / "data" / "metadata.json").write_text("{not json")
    with pytest.raises(DataFormatError, match=r"broken: cannot read it as a Minari dataset"):
        import_demos(broken, cfg)
    pend = load_config(ROOT / "configs" / "pendulum.yaml")  # 2 states, 3 observation entries
    with pytest.raises(DataFormatError, match=r"observations of 3 entries, the config's states"):
        import_demos(f"minari:{DATASET}", pend)
