"""Frozen-model random starts: one by one through the loop vs in lockstep, same process.

Learns the pendulum's inverse model over 10 episodes from hanging rest (as ``mbi reproduce
pendulum`` does), freezes it, then evaluates the same random starts (``episode.initial.kind:
box``) twice: with :func:`mbi_cli.imitation.lockstep.frozen_one_by_one` (the loop's
``run_episode``, learning off) and with :func:`mbi_cli.imitation.lockstep.imitate_frozen`
(all episodes in lockstep, one compiled model call per step). It prints both success rates
(they must be equal: the episodes are identical), and per side the wall and CPU time of a
run, median [min-max] over ``--repeats`` alternating rounds (one by one, lockstep; lockstep,
one by one; ...: ``benchmarks/_alternate.py``) after an untimed warm-up of each on two
starts, and the speed-up computed round by round (of the wall and of the CPU time), with the
usable CPUs and the load at start and end. Under a minute with the defaults on 2 cores::

    PYTHONPATH=. python benchmarks/lockstep.py               # 200 starts, 4 rounds
    PYTHONPATH=. python benchmarks/lockstep.py --episodes 50 --repeats 2

Exits 1 when the episodes or the success rates differ.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _alternate as alt  # noqa: E402

from mbi_cli.config import load_config  # noqa: E402
from mbi_cli.evaluate.metrics import SuccessBands, success_rate  # noqa: E402
from mbi_cli.imitation.lockstep import frozen_one_by_one, imitate_frozen  # noqa: E402
from mbi_cli.imitation.loop import imitate, initial_states  # noqa: E402
from mbi_cli.imitation.models import fit_reference, new_inverse  # noqa: E402
from mbi_cli.plants import (
    make_plant,  # noqa: E402
    record_demos,  # noqa: E402
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200, help="random starts (default 200)")
    ap.add_argument("--repeats", type=int, default=4, help="alternating rounds (default 4)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    cfg = load_config("pendulum", [f"teacher.seed={args.seed}"])
    box = load_config("pendulum", [f"teacher.seed={args.seed}", "episode.initial.kind=box"])
    ref = fit_reference(record_demos(cfg), cfg)
    inv = new_inverse(cfg, ref)
    imitate(make_plant(cfg), ref, inv, cfg, episodes=10, seed=args.seed)
    starts = initial_states(box, args.episodes, 1000 + args.seed)
    crit = SuccessBands.from_config(box.success, box.system.state_names)

    def plant():
        return make_plant(box)

    def rate(logs) -> float:
        return success_rate(logs, box.system.Ts, crit, box.system.periodic_mask)[0]

    runs = {"one by one (loop, frozen)": frozen_one_by_one, "lockstep": imitate_frozen}
    print(alt.machine("start"))
    res = alt.alternate(
        {name: lambda fn=fn: fn(plant, ref, inv, box, starts, seed=args.seed)
         for name, fn in runs.items()},
        args.repeats,
        warm={name: lambda fn=fn: fn(plant, ref, inv, box, starts[:2], seed=args.seed)
              for name, fn in runs.items()},  # untimed: compiles the kernels
    )  # fmt: skip
    print(alt.machine("end"))
    logs = {name: samples[0].value for name, samples in res.items()}
    a, b = logs.values()
    same = all(
        np.array_equal(x.state, y.state) and np.array_equal(x.u, y.u)
        and np.array_equal(x.desired, y.desired) for x, y in zip(a, b, strict=True)
    )  # fmt: skip
    rates = {name: rate(v) for name, v in logs.items()}
    base = res["one by one (loop, frozen)"]
    steps = sum(e.n_steps for e in a)
    print(f"{args.episodes} frozen-model random starts ({steps} steps), pendulum, model "
          f"after 10 learning episodes; median [min-max] over {args.repeats} alternating "
          "rounds; speed-up per round, of the wall and of the CPU time")  # fmt: skip
    print(f"{'run':28s} {'success':>8s} {'wall s':>20s} {'CPU s':>20s} {'us/step':>8s} "
          f"{'speed-up wall':>18s} {'speed-up CPU':>18s}")  # fmt: skip
    for name, samples in res.items():
        wall = alt.spread(alt.walls(samples))
        ups = [
            f"{alt.spread(alt.ratios(of(base), of(samples))):.2f}x" for of in (alt.walls, alt.cpus)
        ]
        if samples is base:
            ups = ["(base)"] * 2
        print(f"{name:28s} {rates[name]:8.3f} {f'{wall:.3f}':>20s} "
              f"{f'{alt.spread(alt.cpus(samples)):.3f}':>20s} {1e6 * wall.median / steps:8.1f} "
              f"{ups[0]:>18s} {ups[1]:>18s}")  # fmt: skip
    print(f"identical episodes: {'yes' if same else 'NO'}")
    return 0 if same and len(set(rates.values())) == 1 else 1


if __name__ == "__main__":
    sys.exit(main())
