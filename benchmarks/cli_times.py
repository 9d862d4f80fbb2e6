"""How long `mbi run` takes as a user feels it: the first run after install (empty numba
cache: every kernel compiles) and a warm run, against the targets of 20 s and 3 s.

Run from anywhere::

    python benchmarks/cli_times.py            # 1 cold + 3 warm runs of `mbi run -c pendulum`
    python benchmarks/cli_times.py --warm 5 --config edro

The first run is simulated with an empty ``NUMBA_CACHE_DIR`` (numba then compiles and caches
there, as on a fresh install); the warm runs reuse it. Each run is a fresh process of the
installed ``mbi`` (through ``python -c 'from mbi_cli.launch import main; main()'``, so the
checkout's package when run from it), writing into a temporary folder. Prints each run's wall
time and the import time of the command line alone (``mbi --version``), and the ratio of the
median warm run to the target. Measure on an idle machine: timings of a shared one are noisy.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]
TARGET_FIRST_S, TARGET_WARM_S = 20.0, 3.0


def _timed(cmd: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    took = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[3:])} failed:\n{r.stderr[-2000:]}")
    return took


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="pendulum", help="config name or file (default pendulum)")
    ap.add_argument("--warm", type=int, default=3, help="warm runs (default 3)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba-cache"))
        runs = []
        for i in range(1 + a.warm):
            out = os.path.join(tmp, f"run{i}")
            runs.append(_timed([*MBI, "run", "-c", a.config, "--out", out], env))
        imports = statistics.median(_timed([*MBI, "--version"], env) for _ in range(3))
    first, warm = runs[0], statistics.median(runs[1:]) if a.warm else float("nan")
    print(f"mbi run -c {a.config}   (this machine: {os.cpu_count()} cores)")
    print(f"{'run':<24}{'wall s':>9}{'target s':>10}{'ratio':>8}")
    for label, t, target in (
        ("first (empty cache)", first, TARGET_FIRST_S),
        (f"warm (median of {a.warm})", warm, TARGET_WARM_S),
    ):
        print(f"{label:<24}{t:9.2f}{target:10.1f}{t / target:8.2f}")
    print(f"{'  of which start-up':<24}{imports:9.2f}")
    print("warm runs: " + ", ".join(f"{t:.2f}" for t in runs[1:]))


if __name__ == "__main__":
    main()
