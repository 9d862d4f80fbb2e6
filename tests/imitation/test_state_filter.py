"""``inverse.state_filter``: heavy velocity noise, the models asked at filtered states."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.errors import ConfigError
from mbi_cli.evaluate.metrics import SuccessBands, success_rate
from mbi_cli.imitation.loop import imitate
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.plants import make_plant, record_demos

CONFIG = "configs/pendulum.yaml"
NOISE = "plant.sensor.noise_std=[0.02,0.5]"


def _random_starts(sets: list[str], seed: int, n: int = 100) -> float:
    base = [f"teacher.seed={seed}", f"inverse.bootstrap.seed={seed}", NOISE, *sets]
    cfg = load_config(CONFIG, base)
    box = load_config(CONFIG, [*base, "episode.initial.kind=box"])
    ref = fit_reference(record_demos(cfg), cfg)
    inv = new_inverse(cfg)
    imitate(make_plant(cfg), ref, inv, cfg, episodes=10, seed=seed)
    res = imitate(make_plant(box), ref, inv, box, episodes=n, seed=1000 + seed)
    crit = SuccessBands.from_config(cfg.success, cfg.system.state_names)
    return success_rate(res.episodes, cfg.system.Ts, crit, cfg.system.periodic_mask)[0]


@pytest.mark.slow
def test_filtering_the_velocity_recovers_random_starts_under_heavy_noise():
    # seed 48 (the gain 0.3 was chosen on seeds 40-42): 200 starts measured 0.959 vs 0.884
    on = _random_starts(["inverse.state_filter=[1.0,0.3]"], 48, 200)
    off = _random_starts([], 48, 200)
    assert on >= 0.95 and on - off >= 0.05, (on, off)


def test_the_filter_needs_one_gain_per_state_in_0_1():
    with pytest.raises(ConfigError, match="inverse.state_filter"):
        load_config(CONFIG, ["inverse.state_filter=[1.0]"])
    with pytest.raises(ConfigError, match="inverse.state_filter"):
        load_config(CONFIG, ["inverse.state_filter=[1.0,0.0]"])


def test_a_filtered_run_learns_smoother_transitions_than_the_measurements():
    base = ["teacher.seed=46", "inverse.bootstrap.seed=46", NOISE]
    spread = {}
    for name, sets in (("off", []), ("on", ["inverse.state_filter=[1.0,0.3]"])):
        cfg = load_config(CONFIG, [*base, *sets])
        ref = fit_reference(record_demos(cfg), cfg)
        inv = new_inverse(cfg)
        imitate(make_plant(cfg), ref, inv, cfg, episodes=2, seed=46)
        # the learned velocity changes: measurement noise of 0.5 rad/s makes them ~0.7 rad/s
        # rougher per step than the plant's own (~0.1 rad/s per step near rest)
        spread[name] = float(np.median(np.abs(np.diff(inv.inputs[:, 3]))))
    assert spread["on"] < 0.8 * spread["off"], spread  # measured 0.80 vs 1.14
