"""The pendulum figures of the end-to-end issue, measured on the simulator.

Run from the repository root::

    python scripts/pendulum_report.py [--seeds 3] [--first-seed 0] [--random 200]
        [--set plant.sensor.noise_std=[0.01,0.2] ...]

Prints: first-episode success from hanging-down rest, success over ``--random`` (200) random
initial states after 10 hanging-down episodes (learning on), and three swing-up times from
hanging-down rest: imitation (median over the 10 learning episodes and over 10 episodes with
the learned model), the simulated teacher's, and the time-optimal bang-bang figure for
|u| <= 3 V. Seed s (``--first-seed`` on) sets ``teacher.seed`` and
``inverse.bootstrap.seed``; ``--set`` overrides any config key (e.g. the sensor model or
``system.Ts``) for every run, the teacher's demonstrations included.
"""

from __future__ import annotations

import argparse

import numpy as np

from mbi_cli.config import load_config
from mbi_cli.evaluate.metrics import upright_analysis
from mbi_cli.imitation.loop import imitate
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.plants import make_plant, record_demos
from mbi_cli.plants.pendulum.sim import Pendulum
from mbi_cli.plants.pendulum.teacher import (
    PendulumTeacher,
    _rollout,
    bang_bang_min_time,
    swing_up_time,
)


def _upright(ep, Ts):
    return upright_analysis(ep, Ts, 0)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="configs/pendulum.yaml")
    p.add_argument("--seeds", type=int, default=3, help="independent repetitions")
    p.add_argument("--first-seed", type=int, default=0, help="seed of the first repetition")
    p.add_argument("--random", type=int, default=200, help="random initial states per seed")
    p.add_argument("--set", action="append", default=[], help="dotted.key=value override")
    args = p.parse_args(argv)
    cfg = load_config(args.config, args.set)
    uni = load_config(args.config, ["episode.initial.kind=box", *args.set])
    Ts = cfg.system.Ts
    first, rates, t_learn, t_after = [], [], [], []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        c = load_config(
            args.config, [f"teacher.seed={seed}", f"inverse.bootstrap.seed={seed}", *args.set]
        )
        ref = fit_reference(record_demos(c), c)
        inv = new_inverse(c, ref)
        plant = make_plant(c)
        r1 = imitate(plant, ref, inv, c, episodes=10, seed=seed)
        ok = [_upright(e, Ts) for e in r1.episodes]
        first.append(ok[0][0])
        t_learn += [t for s, t in ok if s]
        r2 = imitate(plant, ref, inv, uni, episodes=args.random, seed=1000 + seed)
        rates.append(np.mean([_upright(e, Ts)[0] for e in r2.episodes]))
        r3 = imitate(plant, ref, inv, c, episodes=10, seed=2000 + seed)
        t_after += [t for s, t in (_upright(e, Ts) for e in r3.episodes) if s]
        print(f"seed {seed}: first episode {'up' if ok[0][0] else 'FAILED'}, "
              f"{sum(s for s, _ in ok)}/10 hanging episodes up, "
              f"{args.random} random starts: {rates[-1]:.3f}")  # fmt: skip

    params = cfg.plant.params
    plant = Pendulum(params, Ts=Ts)
    teacher = PendulumTeacher(params, Ts)
    n = int(round(3.0 / Ts))
    teacher_t = min(
        swing_up_time(_rollout(plant, teacher, np.array([-np.pi, 0.0]), push, n, 0)[0], Ts)
        for push in (-1, 1)
    )
    bb = bang_bang_min_time(params, Ts)
    print()
    print(f"first episode from hanging rest swings up: {sum(first)}/{len(first)} seeds")
    print(
        f"success over {args.random} random initial states: {', '.join(f'{r:.3f}' for r in rates)}"
    )
    print("time to upright from hanging-down rest:")
    print(f"  imitation, 10 learning episodes:  median {np.median(t_learn):.2f} s")
    print(f"  imitation, learned model:         median {np.median(t_after):.2f} s")
    print(f"  simulated teacher:                {teacher_t:.2f} s")
    print(f"  time-optimal bang-bang, |u|<=3 V: {bb.time:.3f} s")


if __name__ == "__main__":
    main()
