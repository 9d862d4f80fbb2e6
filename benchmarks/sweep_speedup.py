"""Speed-up of ``mbi sweep`` with 2 workers over 1, on 8 independent runs (same process).

Usage (about 3 minutes on 2 free cores; longer on a loaded machine)::

    python benchmarks/sweep_speedup.py                 # 8 pendulum runs of 300 episodes, 4 rounds
    python benchmarks/sweep_speedup.py --repeats 2 --episodes 60   # a quick look

Both sides run the same 8 runs (the pendulum config, seeds 0-7, ``run.episodes`` set by
``--episodes``) into fresh folders, in this one process. First each side runs once untimed
(a 2-episode sweep with its number of workers, which fills the numba cache and loads the
imports and the file caches), then the two sides alternate over ``--repeats`` rounds
(1 2, 2 1, 1 2, ...; see ``benchmarks/_alternate.py``). The wall time is the whole
:func:`sweep` call: planning, starting the worker processes (forked from Python's fork server,
which loaded the imports and kernels once: :mod:`mbi_cli.sweep.preload`), the runs, and
writing the table. With ``r`` seconds per run and ``S`` seconds of
start-up, the ratio is ``(S + 8r) / (S + 4r)``, so 1.8 needs runs long against the start-up
and two cores that each run a worker at full speed: a worker forked from the fork server
starts in milliseconds (S was ~2 s with 'spawn': a fresh interpreter, imports, numba's cache),
but on a 2-vCPU machine runs side by side are slower than alone (the 'sum of run s' column
shows it); 300 episodes by default.

Prints the results table of one 2-worker sweep, then per side the median and range (min-max
over the rounds) of the wall time and of the CPU time (workers included: the pool's workers
are reaped when the sweep ends), the cores each side really got (CPU / wall), and the
speed-up computed round by round (1 worker / 2 workers of the same round) with its median and
range. A speed-up above what 2 workers on the usable cores can give (2, or fewer cores) is
a measurement problem (a cold cache on one side, a change of load), and is printed as such,
not as a result. Also checks that every sweep produced the same table (the runs are
deterministic per seed) and prints the usable CPUs and the load average at start and end: on
a machine shared with other work the second worker gets less than a core.

Requirement of issue 12 (a benchmark, not a timed test): ratio >= 1.8 on 2 free cores.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _alternate as alt  # noqa: E402

from mbi_cli.sweep import sweep  # noqa: E402

WORKERS = (1, 2)


def _run(out: Path, workers: int, episodes: int) -> dict:
    res = sweep("pendulum", None, "0-7", out, overrides=[f"run.episodes={episodes}"],
                workers=workers)  # fmt: skip
    if res.n_run != 8 or res.n_failed:
        raise SystemExit(f"workers={workers}: {res.n_run} runs, {res.n_failed} failed")
    return res.table


def _same(a: dict, b: dict) -> bool:
    for key in a:
        if key == "wall_s":
            continue
        x, y = np.asarray(a[key]), np.asarray(b[key])
        equal = np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f" else (x == y).all()
        if not equal:
            return False
    return True


def verdict(per_round: list[float], bound: float, cores: int) -> str:
    """The speed-up line (rich markup): its median [min-max], or, where a round gave more than
    ``bound`` (what the workers can give on ``cores`` CPUs), that it is a measurement problem."""
    rounds = ", ".join(f"{r:.2f}" for r in per_round)
    sp = alt.spread(per_round)
    if not sp.hi <= bound:  # NaN too
        return (
            f"speed-up 2 workers / 1 worker: [bold red]IMPOSSIBLE[/] -- a round gave more than "
            f"the {bound:g}x that 2 workers on {cores} usable CPUs can give: a measurement "
            f"problem (cold cache, load change), not a result (per round: {rounds})"
        )
    return (
        f"speed-up 2 workers / 1 worker, per round: [bold]{escape(f'{sp:.2f}x')}[/] median "
        f"{escape('[min-max]')} (requirement >= 1.8x; rounds: {rounds})"
    )


def main() -> None:
    """Run the benchmark and print the results table, the timings and the ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=300, help="run.episodes of each run")
    ap.add_argument("--repeats", type=int, default=4, help="alternating rounds (default 4)")
    args = ap.parse_args()
    console = Console(width=100)
    cores = alt.usable_cpus()
    bound = min(max(WORKERS) / min(WORKERS), cores)  # what 2 workers over 1 can give at most
    console.print(alt.machine("start"))
    with tempfile.TemporaryDirectory(prefix="mbi-sweep-bench-") as tmp:
        n = itertools.count()

        def side(workers: int, episodes: int):
            return lambda: _run(Path(tmp) / f"s{next(n)}", workers, episodes)

        res = alt.alternate(
            {w: side(w, args.episodes) for w in WORKERS},
            args.repeats,
            warm={w: side(w, 2) for w in WORKERS},
        )
    console.print(alt.machine("end"))

    table2 = res[2][0].value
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

    timing = Table(
        title=escape(f"sweep time (whole call), median [min-max] over {args.repeats} rounds"),
        title_justify="left",
    )
    for col in ("workers", "wall s", "sum of run s"):
        timing.add_column(col, justify="right")
    for w, samples in res.items():
        cells = (alt.walls(samples), [np.sum(s.value["wall_s"]) for s in samples])
        timing.add_row(str(w), *(escape(f"{alt.spread(c):.2f}") for c in cells))
    console.print(timing)
    # the workers are forked by Python's fork server (mbi_cli.sweep.preload), not by this
    # process: their CPU time is not in this process's rusage, so only wall times are shown
    console.print("workers forked by the fork server: CPU time not counted here (wall only)")
    console.print(verdict(alt.ratios(alt.walls(res[1]), alt.walls(res[2])), bound, cores))
    tables = [s.value for s in itertools.chain(*res.values())]
    console.print(f"same table in every sweep: {all(_same(tables[0], x) for x in tables[1:])}")


if __name__ == "__main__":  # spawned workers import this module: run only as a script
    main()
