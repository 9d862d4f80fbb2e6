"""Every rig effect on and off on the pendulum: first-episode swing-ups, 200 random starts,
tracking RMSE, the delay the run used. Prints a Markdown table.

    python scripts/rig_effects.py [SEED ...] [--only TEXT] [--set KEY=VALUE ...]
    # seeds 40-44, ~10 min; each --set is added to every row (e.g. inverse.stuck_s=null)
"""

from __future__ import annotations

import sys

import numpy as np

from mbi_cli.config import load_config
from mbi_cli.evaluate.metrics import SuccessBands, band_analysis, success_rate
from mbi_cli.imitation.loop import imitate
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.plants import make_plant, record_demos

DELAY = "plant.sensor.delay_samples"
NOISE = "plant.sensor.noise_std=[0.02,0.5]"
ENCODER = "plant.sensor.encoder_counts=1024"
EFFECTS = [
    ("clean", []),
    ("delay 1 (auto)", [f"{DELAY}=1"]),
    ("delay 1, paper step (inverse.delay=0)", [f"{DELAY}=1", "inverse.delay=0"]),
    ("delay 2 (auto)", [f"{DELAY}=2"]),
    ("delay 2, paper step", [f"{DELAY}=2", "inverse.delay=0"]),
    ("noise (0.02 rad, 0.5 rad/s), demos and plant", [NOISE]),
    ("the same noise, inverse.state_filter: null (off)", [NOISE, "inverse.state_filter=null"]),
    ("the same noise, inverse.state_filter [1.0, 0.3]", [NOISE, "inverse.state_filter=[1.0,0.3]"]),
    ("noise (0.01 rad, 0.2 rad/s)", ["plant.sensor.noise_std=[0.01,0.2]"]),
    (
        "noise (0.01 rad, 0.2 rad/s), state filter off",
        ["plant.sensor.noise_std=[0.01,0.2]", "inverse.state_filter=null"],
    ),
    ("differenced velocity (exact angle)", ["plant.sensor.velocity=difference"]),
    ("encoder 1024 + differenced velocity", [ENCODER, "plant.sensor.velocity=difference"]),
    (
        "encoder 1024 + differenced velocity, state filter off",
        [ENCODER, "plant.sensor.velocity=difference", "inverse.state_filter=null"],
    ),
    (
        "dry friction 2e-4 / 3e-4 N m",
        ["plant.rig.coulomb_friction=[2e-4]", "plant.rig.static_friction=[3e-4]"],
    ),
    ("dead zone 0.1 V", ["plant.rig.dead_zone=[0.1]"]),
    ("8-bit PWM", ["plant.rig.input_bits=8"]),
    ("period jitter 5 %", ["plant.rig.jitter_std=0.05"]),
    ("rig: typical (all four above)", ["plant.rig=typical"]),
    (
        "rig: typical + delay 1 + encoder 4096",
        ["plant.rig=typical", f"{DELAY}=1", "plant.sensor.encoder_counts=4096"],
    ),
]


def one(sets: list[str], seed: int) -> tuple:
    """(first episode up, learning episodes up, random-start rate, RMSE alpha, delay)."""
    seeds = [f"teacher.seed={seed}", f"inverse.bootstrap.seed={seed}"]
    c = load_config("pendulum", [*seeds, *sets])
    box = load_config("pendulum", [*seeds, "episode.initial.kind=box", *sets])
    crit = SuccessBands.from_config(c.success, c.system.state_names)
    Ts, periodic = c.system.Ts, c.system.periodic_mask
    ref = fit_reference(record_demos(c), c)
    inv = new_inverse(c, ref)
    learn = imitate(make_plant(c), ref, inv, c, episodes=10, seed=seed)
    up = [band_analysis(e, Ts, crit, periodic)[0] for e in learn.episodes]
    rand = imitate(make_plant(box), ref, inv, box, episodes=200, seed=1000 + seed)
    rate, _ = success_rate(rand.episodes, Ts, crit, periodic)
    err = np.concatenate(
        [(e.state[1:, 0] - e.desired[:, 0] + np.pi) % (2 * np.pi) - np.pi for e in rand.episodes]
    )
    return up[0], sum(up), rate, float(np.sqrt(np.mean(err**2))), learn.delay


def main(seeds: list[int], only: str | None = None, extra: tuple[str, ...] = ()) -> None:
    print(
        f"Pendulum, seeds {seeds[0]}-{seeds[-1]}: 10 learning episodes from hanging rest, "
        "then 200 random starts (learning on)"
        + (f"; every row with {' '.join(extra)}" if extra else "")
        + "\n"
    )
    print(
        "| effect | first episode up | learning episodes up | 200 random starts, mean "
        "[min-max] | tracking RMSE alpha, rad | delay used |"
    )
    print("|---|---|---|---|---|---|")
    for name, sets in EFFECTS:
        if only is not None and only not in name:
            continue
        rows = [one([*sets, *extra], s) for s in seeds]
        rates = [r[2] for r in rows]
        n = len(rows)
        cells = [
            name,
            f"{sum(r[0] for r in rows)}/{n}",
            f"{sum(r[1] for r in rows)}/{10 * n}",
            f"{np.mean(rates):.3f} [{min(rates):.3f}-{max(rates):.3f}]",
            f"{np.mean([r[3] for r in rows]):.3f}",
            str(sorted({r[4] for r in rows}, key=str)),
        ]
        print("| " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    only = args[args.index("--only") + 1] if "--only" in args else None
    extra = tuple(args[i + 1] for i, a in enumerate(args) if a == "--set")
    main([int(a) for a in args if a.isdigit()] or [40, 41, 42, 43, 44], only, extra)
