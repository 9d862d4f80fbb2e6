"""Speed-up of ``mbi sweep`` with 2 workers over 1, on 8 independent runs (same process).

Usage::

    python benchmarks/sweep_speedup.py                # 8 pendulum runs of 300 episodes each
    python benchmarks/sweep_speedup.py --episodes 60  # shorter runs (start-up weighs more)

Both sweeps run the same 8 runs (the pendulum config, seeds 0-7, ``run.episodes`` set by
``--episodes``) into fresh folders, first with ``workers=1``, then ``workers=2``, in this one
process, so the ratio compares like with like. The wall time is the whole :func:`sweep` call:
planning, starting the worker processes (spawn, imports, loading the numba cache), the runs,
and writing the table. With ``r`` seconds per run and ``S`` seconds of start-up, the ratio is
``(S + 8r) / (S + 4r)``, so 1.8 needs runs at least as long as the start-up: measured here,
S ~ 2 s (spawning a worker, imports, loading the numba cache) and r ~ 0.15 s + 9 ms per
episode of CPU, hence 300 episodes (r ~ 3 s) by default; 60 episodes give about 1.5x.

The script also checks that both sweeps produced the same table (the runs are deterministic
per seed) and prints the load average and the cores the sweep really got (its CPU time,
workers included, over its wall time), since a machine shared with other work gives the
second worker less than a core.

Requirement of issue 12 (a benchmark, not a timed test): ratio >= 1.8 on 2 free cores.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from mbi_cli.sweep import sweep


def _cpu() -> float:
    t = os.times()  # the pool's workers are reaped when the sweep ends: children count then
    return t.user + t.system + t.children_user + t.children_system


def _run(out: Path, workers: int, episodes: int) -> tuple[float, float, dict]:
    t0, c0 = time.perf_counter(), _cpu()
    res = sweep("pendulum", None, "0-7", out, overrides=[f"run.episodes={episodes}"],
                workers=workers)  # fmt: skip
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    if res.n_run != 8 or res.n_failed:
        raise SystemExit(f"workers={workers}: {res.n_run} runs, {res.n_failed} failed")
    return wall, cpu, res.table


def _same(a: dict, b: dict) -> bool:
    for key in a:
        if key == "wall_s":
            continue
        x, y = np.asarray(a[key]), np.asarray(b[key])
        equal = np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f" else (x == y).all()
        if not equal:
            return False
    return True


def main() -> None:
    """Run the benchmark and print the results table, the timings and the ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=300, help="run.episodes of each run")
    args = ap.parse_args()
    console = Console(width=80)
    cores = len(os.sched_getaffinity(0))
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="mbi-sweep-bench-") as tmp:
        wall1, cpu1, table1 = _run(Path(tmp) / "w1", 1, args.episodes)
        wall2, cpu2, table2 = _run(Path(tmp) / "w2", 2, args.episodes)
    load1 = os.getloadavg()

    t = Table(title=f"8 runs (pendulum, seeds 0-7, {args.episodes} episodes each), 2 workers",
              title_justify="left")  # fmt: skip
    for col in ("run", "success", "rmse alpha", "memory", "steps", "run s"):
        t.add_column(col, justify="left" if col == "run" else "right")
    for i in range(len(table2["run"])):
        t.add_row(
            table2["run"][i][:28], f"{table2['success_rate'][i]:.2f}",
            f"{table2['tracking_rmse.alpha'][i]:.4f}", str(table2["final_memory_size"][i]),
            str(table2["n_steps"][i]), f"{table2['wall_s'][i]:.2f}",
        )  # fmt: skip
    console.print(t)

    timing = Table(title="sweep wall time (whole call)", title_justify="left")
    for col in ("workers", "wall s", "sum of run s", "CPU s", "cores used"):
        timing.add_column(col, justify="right")
    for w, wall, cpu, table in ((1, wall1, cpu1, table1), (2, wall2, cpu2, table2)):
        timing.add_row(str(w), f"{wall:.2f}", f"{np.sum(table['wall_s']):.2f}", f"{cpu:.2f}",
                       f"{cpu / wall:.2f}")  # fmt: skip
    console.print(timing)
    ratio = wall1 / wall2
    console.print(f"speed-up 2 workers / 1 worker: [bold]{ratio:.2f}x[/] (requirement >= 1.8x)")
    console.print(f"same table with 1 and 2 workers: {_same(table1, table2)}")
    console.print(
        f"CPUs available: {cores}; load average before {load0[0]:.2f}, after {load1[0]:.2f} "
        "(above 0 = other work shares the cores)"
    )


if __name__ == "__main__":  # spawned workers import this module: run only as a script
    main()
