"""Frozen-model random starts: one by one through the loop vs in lockstep, same process.

Learns the pendulum's inverse model over 10 episodes from hanging rest (as ``mbi reproduce
pendulum`` does), freezes it, then evaluates the same random starts (``episode.initial.kind:
box``) twice: with :func:`mbi_cli.imitation.lockstep.frozen_one_by_one` (the loop's
``run_episode``, learning off) and with :func:`mbi_cli.imitation.lockstep.imitate_frozen`
(all episodes in lockstep, one compiled model call per step). It prints both success rates
(they must be equal: the episodes are identical) and the speed-up, the best of
``--repeats`` alternating runs each::

    PYTHONPATH=. python benchmarks/lockstep.py               # 200 starts, 3 repeats
    PYTHONPATH=. python benchmarks/lockstep.py --episodes 50 --repeats 1

Exits 1 when the episodes or the success rates differ.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from mbi_cli.config import load_config
from mbi_cli.evaluate.metrics import SuccessBands, band_analysis
from mbi_cli.imitation.lockstep import frozen_one_by_one, imitate_frozen
from mbi_cli.imitation.loop import imitate, initial_states
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.plants import make_plant
from mbi_cli.teachers import record_demos


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200, help="random starts (default 200)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each (best kept)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    cfg = load_config("pendulum", [f"teacher.seed={args.seed}"])
    box = load_config("pendulum", [f"teacher.seed={args.seed}", "episode.initial.kind=box"])
    ref = fit_reference(record_demos(cfg), cfg)
    inv = new_inverse(cfg)
    imitate(make_plant(cfg), ref, inv, cfg, episodes=10, seed=args.seed)
    starts = initial_states(box, args.episodes, 1000 + args.seed)
    crit = SuccessBands.from_config(box.success, box.system.state_names)

    def plant():
        return make_plant(box)

    def rate(logs) -> float:
        return float(np.mean([band_analysis(e, box.system.Ts, crit, box.system.periodic_mask)[0]
                              for e in logs]))  # fmt: skip

    runs = {"one by one (loop, frozen)": frozen_one_by_one, "lockstep": imitate_frozen}
    best = dict.fromkeys(runs, np.inf)
    logs = {}
    for fn in runs.values():  # untimed: compiles the kernels
        fn(plant, ref, inv, box, starts[:2], seed=args.seed)
    for _ in range(args.repeats):
        for name, fn in runs.items():  # alternating, so load drifts hit both alike
            t0 = time.perf_counter()
            logs[name] = fn(plant, ref, inv, box, starts, seed=args.seed)
            best[name] = min(best[name], time.perf_counter() - t0)
    a, b = logs.values()
    same = all(
        np.array_equal(x.state, y.state) and np.array_equal(x.u, y.u)
        and np.array_equal(x.desired, y.desired) for x, y in zip(a, b, strict=True)
    )  # fmt: skip
    rates = {name: rate(v) for name, v in logs.items()}
    base = best["one by one (loop, frozen)"]
    steps = sum(e.n_steps for e in a)
    print(f"{args.episodes} frozen-model random starts ({steps} steps), pendulum, "
          f"model after 10 learning episodes, best of {args.repeats}")  # fmt: skip
    print(f"{'run':28s} {'success':>8s} {'time [s]':>9s} {'us/step':>8s} {'speed-up':>9s}")
    for name in runs:
        print(f"{name:28s} {rates[name]:8.3f} {best[name]:9.3f} "
              f"{1e6 * best[name] / steps:8.1f} {base / best[name]:8.2f}x")  # fmt: skip
    print(f"identical episodes: {'yes' if same else 'NO'}")
    return 0 if same and len(set(rates.values())) == 1 else 1


if __name__ == "__main__":
    sys.exit(main())
