"""How long `mbi run` takes as a user feels it: the first run after install (empty numba
cache: every kernel compiles) and a warm run, against the targets of 20 s and 3 s.

Run from anywhere (about 1.5 minutes with the defaults on 2 free cores)::

    python benchmarks/cli_times.py               # 3 rounds of `mbi run -c pendulum`
    python benchmarks/cli_times.py --repeats 5 --config edro

Three sides alternate over ``--repeats`` rounds (first, warm, start-up; start-up, warm,
first; ...: ``benchmarks/_alternate.py``), so a change of load on a shared machine hits them
alike. "first" is a run with an empty ``NUMBA_CACHE_DIR`` of its own (numba then compiles
every kernel and caches it there, as on a fresh install); "warm" reuses one cache, filled by
an untimed run before the rounds (which also loads the file caches for every side);
"start-up" is the command line alone (``mbi --version``). Each is a fresh process of the
installed ``mbi`` (through ``python -c 'from mbi_cli.launch import main; main()'``, so the
checkout's package when run from it), writing into a temporary folder.

Prints per side the median and range (min-max) over the rounds of the wall time and of the
process's CPU time (steadier on a shared machine), the ratio of the median wall time to the
target, each round's wall times, and the usable CPUs and the load average at start and end.
Measure on an idle machine: the wall times of a shared one are noisy.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _alternate as alt  # noqa: E402

MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]
TARGETS_S = {"first (empty cache)": 20.0, "warm": 3.0, "  start-up alone": None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="pendulum", help="config name or file (default pendulum)")
    ap.add_argument("--repeats", type=int, default=3, help="alternating rounds (default 3)")
    a = ap.parse_args()
    print(alt.machine("start"))
    with tempfile.TemporaryDirectory() as tmp:
        runs = (f"{tmp}/run{i}" for i in itertools.count())

        def run(cache: str) -> None:
            alt.fresh_process([*MBI, "run", "-c", a.config, "--out", next(runs)], cache)

        first, warm, start = TARGETS_S
        sides, warm_up, filled = alt.cache_sides(run, tmp, (first, warm))
        sides[start] = warm_up[start] = lambda: alt.fresh_process([*MBI, "--version"], filled)
        res = alt.alternate(sides, a.repeats, warm=warm_up)
    print(alt.machine("end"))
    print(f"mbi run -c {a.config}: median [min-max] over {a.repeats} alternating rounds")
    print(f"{'run':<22}{'wall s':>22}{'CPU s':>22}{'target s':>10}{'ratio':>8}")
    for label, samples in res.items():
        wall = alt.spread(alt.walls(samples))
        target = TARGETS_S[label]
        ratio = f"{wall.median / target:8.2f}" if target else ""
        tgt = f"{target:10.1f}" if target else f"{'':10}"
        print(f"{label:<22}{f'{wall:.2f}':>22}{f'{alt.spread(alt.cpus(samples)):.2f}':>22}"
              f"{tgt}{ratio}")  # fmt: skip
    for label, samples in res.items():
        print(f"{label.strip()} runs, wall s: " + ", ".join(f"{s.wall:.2f}" for s in samples))


if __name__ == "__main__":
    main()
