"""What the live view (``--view``) costs the control loop, per step.

Run from the repository root (needs ``pip install 'mbi-cli[view]'``)::

    python benchmarks/view_overhead.py              # pendulum, 3 x 2 blocks of 4 episodes
    python benchmarks/view_overhead.py --repeats 5 --episodes 2

The pendulum's imitation (``configs/pendulum.yaml``: its teacher's demonstrations, a fitted
reference model, an empty inverse memory) runs in blocks of ``--episodes`` episodes, taking
turns with a step callback that does nothing (as the progress bar of ``mbi imitate``, for
which the loop computes the tracking error) and with a :class:`mbi_cli.view.RunView` saving
to an .rrd file (order reversed
every block, as in ``benchmarks/_alternate.py``, so a change of load hits both alike). Printed
per side, in microseconds:

- ``callback``: the time the loop spends in the view's step callback (buffering the step and,
  every 0.1 s, handing the buffer to the background thread), median / 99th percentile / max;
- ``background thread``: the time the view's thread spent sending, over the steps;
- ``model step``: the loop's own compute time of each step (``step_time`` of the run log: the
  reference and inverse queries and learning), median / p99 / max -- the view's background
  thread competes with it for the interpreter;
- ``wall per step``: the block's wall time over its steps (the simulated plant runs as fast as
  it can, so this is the whole loop).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from mbi_cli.config import load_config
from mbi_cli.imitation.loop import imitate
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.llr import warm_up
from mbi_cli.plants import make_plant, record_demos
from mbi_cli.view import open_view

ROOT = Path(__file__).resolve().parents[1]


class _Timed:
    """The view's callback, timed."""

    wants_detail = True

    def __init__(self, view):
        self.view, self.times = view, []

    def __call__(self, *args):
        t0 = time.perf_counter()
        self.view(*args)
        self.times.append(time.perf_counter() - t0)


def _block(cfg, ref, episodes: int, seed: int, with_view: bool, folder: Path):
    inverse = new_inverse(cfg, ref)
    view = None
    on_step = _none  # as mbi's progress bar: the loop computes each step's error for it
    if with_view:
        view = open_view(cfg, folder / f"bench-{seed}.rrd")
        on_step = _Timed(view)
    t0 = time.perf_counter()
    res = imitate(make_plant(cfg), ref, inverse, cfg, episodes=episodes, seed=seed,
                  on_step=on_step)  # fmt: skip
    wall = time.perf_counter() - t0
    busy = 0.0
    if view is not None:
        view.close()
        busy = view.busy_s
    steps = np.concatenate([e.step_time for e in res.episodes])
    return wall / len(steps), steps, (np.array(on_step.times) if view else None), busy


def _none(*args) -> None:
    pass


def _us(x: np.ndarray) -> str:
    q = np.percentile(x, [50, 99]) * 1e6
    return f"{q[0]:7.1f} / {q[1]:7.1f} / {x.max() * 1e6:8.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=4)
    args = ap.parse_args()
    cfg = load_config(ROOT / "configs" / "pendulum.yaml", [])
    print(f"CPUs usable: {len(os.sched_getaffinity(0))}, load average {os.getloadavg()[0]:.2f}")
    ref = fit_reference(record_demos(cfg), cfg)
    warm_up()
    result = {False: ([], [], []), True: ([], [], [])}
    busy = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        _block(cfg, ref, 1, 99, True, Path(tmp))  # untimed: Rerun's first recording
        for r in range(args.repeats):
            for with_view in (False, True) if r % 2 == 0 else (True, False):
                wall, steps, cb, b = _block(cfg, ref, args.episodes, r, with_view, Path(tmp))
                busy += b
                result[with_view][0].append(wall)
                result[with_view][1].append(steps)
                if cb is not None:
                    result[with_view][2].append(cb)
    n = sum(len(s) for s in result[True][1])
    print(f"{args.repeats} blocks of {args.episodes} episodes per side, {n} steps with the view")
    print("microseconds             median /     p99 /      max")
    cb = np.concatenate(result[True][2])
    print(f"callback (view)         {_us(cb)}")
    print(f"background thread       {busy / n * 1e6:7.1f} per step (sending to Rerun)")
    for side in (False, True):
        name = "with view" if side else "without"
        print(f"model step, {name:11s} {_us(np.concatenate(result[side][1]))}")
    for side in (False, True):
        name = "with view" if side else "without"
        walls = np.array(result[side][0]) * 1e6
        print(f"wall per step, {name:9s} {np.median(walls):7.1f} "
              f"[{walls.min():.1f}-{walls.max():.1f}] over the blocks")  # fmt: skip
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
