"""Imitation from real-looking demonstrations: sensor noise and encoder quantisation in the
demonstrations and the plant, and sample periods from 0.01 to 0.05 s (issue 10, pendulum).

The claims of the issue at full size on teacher seeds 20-24, which the defaults were not
tuned on (they were chosen on seeds 0-14; ``python scripts/pendulum_report.py --seeds 5
--first-seed 20 --set ...`` prints the same figures): 10 learning episodes from hanging rest,
then 200 random starts (``episode.initial.kind: box``) with learning on.
"""

from __future__ import annotations

import pytest

from mbi_cli.config import load_config
from mbi_cli.evaluate.metrics import SuccessBands, success_rate, upright_analysis
from mbi_cli.imitation.loop import imitate
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.plants import make_plant, record_demos

from ..paths import ROOT

CONFIG = str(ROOT / "configs" / "pendulum.yaml")
SEEDS = range(20, 25)
NOISE = ["plant.sensor.noise_std=[0.01, 0.2]"]
ENCODER = ["plant.sensor.encoder_counts=1024", "plant.sensor.velocity=difference"]


def learn(seed: int, sets: list[str], n_random: int = 200, n_learn: int = 10):
    """(success and time to upright of each learning episode, random-start success rate)."""
    over = [f"teacher.seed={seed}", f"inverse.bootstrap.seed={seed}", *sets]
    cfg = load_config(CONFIG, over)
    ts = cfg.system.Ts
    ref = fit_reference(record_demos(cfg), cfg)
    inv, plant = new_inverse(cfg), make_plant(cfg)
    hanging = imitate(plant, ref, inv, cfg, episodes=n_learn, seed=seed)
    learned = [upright_analysis(e, ts, 0) for e in hanging.episodes]
    if not n_random:
        return learned, None
    box = load_config(CONFIG, [*over, "episode.initial.kind=box"])
    starts = imitate(plant, ref, inv, box, episodes=n_random, seed=1000 + seed)
    # as mbi evaluate counts: a start already upright that stays there is not judged
    upright = SuccessBands(((0, -0.1, 0.1),), 1.0, ("alpha",))
    return learned, success_rate(starts.episodes, ts, upright, cfg.system.periodic_mask)[0]


@pytest.mark.slow
def test_noisy_demonstrations_and_plant_succeed_from_random_starts():
    firsts, rates = [], []
    for seed in SEEDS:
        learned, rate = learn(seed, NOISE)
        firsts.append(learned[0][0])
        rates.append(rate)
    assert min(rates) >= 0.95, rates  # measured: 1.000 for each
    assert sum(firsts) >= 4, firsts  # measured: 5 of 5


def test_noisy_demonstrations_fail_without_conditioning():
    # the same runs with reference.preprocess.mode: off (what the issue measured)
    rates = [learn(seed, [*NOISE, "reference.preprocess.mode=off"], 100)[1] for seed in SEEDS[:2]]
    assert max(rates) < 0.9, rates  # measured (200 starts): 0.630, 0.695


@pytest.mark.slow
def test_encoder_with_differenced_velocity_succeeds_from_random_starts():
    rates = [learn(seed, ENCODER)[1] for seed in SEEDS]
    assert min(rates) >= 0.95, rates  # measured: 1.000, 1.000, 0.980, 0.985, 0.990


@pytest.mark.slow
def test_noise_free_results_are_as_before():
    for seed in SEEDS[:3]:
        auto, rate = learn(seed, [])
        off, _ = learn(seed, ["reference.preprocess.mode=off"], 0)
        assert rate >= 0.98
        assert auto == off  # conditioning leaves exact demonstrations alone


@pytest.mark.parametrize(
    "sets",
    [
        ["system.Ts=0.01"],
        ["system.Ts=0.02"],
        ["system.Ts=0.03"],
        # at 0.05 s the defaults swing up in the first episode for 2-6 of 10 seeds: the catch
        # must be learned on the first passes near upright, from ~30 samples; fewer
        # neighbours and as many steps as 4 s at 0.03 s make it 15 of 15 (seeds 0-14)
        ["system.Ts=0.05", "inverse.k=10", "episode.duration_s=6.67"],
    ],
)
def test_the_first_episode_swings_up_at_every_sample_period(sets):
    firsts = [learn(seed, sets, 0, 1)[0][0][0] for seed in SEEDS]
    assert all(firsts), firsts
