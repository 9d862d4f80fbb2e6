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
target, each round's wall times, and the usable CPUs and the load average at start and end;
then per run side the CPU seconds of each stage, as ``mbi run`` itself measures them when
``$MBI_PHASES`` names a file (start-up and imports, record, fit-reference, loading the
kernels, imitate and the control steps' own work in it, evaluate, plots, writing
evaluation.json, the summary on screen), so the share of the work is visible.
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
    phases: dict[str, list[dict[str, float]]] = {}  # per side: each run's CPU s per stage
    with tempfile.TemporaryDirectory() as tmp:
        runs = (f"{tmp}/run{i}" for i in itertools.count())
        first, warm, start = TARGETS_S

        def run(cache: str) -> None:
            out = next(runs)
            env = {"MBI_PHASES": f"{out}.phases.json"}
            alt.fresh_process([*MBI, "run", "-c", a.config, "--out", out], cache, env_extra=env)
            side = warm if cache == filled else first
            phases.setdefault(side, []).append(_phases(out))

        sides, warm_up, filled = alt.cache_sides(run, tmp, (first, warm))
        sides[start] = warm_up[start] = lambda: alt.fresh_process([*MBI, "--version"], filled)
        res = alt.alternate(sides, a.repeats, warm=warm_up)
        for side in phases:  # the untimed warm-up's runs are not rounds
            phases[side] = phases[side][-a.repeats :]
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
    for side, rounds in phases.items():
        _phase_table(f"{side}: CPU s per stage of mbi run (MBI_PHASES)", rounds)


def _phases(out: str) -> dict[str, float]:
    """The CPU s per stage that ``mbi run`` wrote (``$MBI_PHASES``), with the control
    steps' own compute time (the run log's ``step_time``) as a part of the imitation."""
    import json

    import h5py
    import numpy as np

    cpu = json.loads(Path(f"{out}.phases.json").read_text())
    with h5py.File(Path(out) / "run.h5", "r") as f:
        work = sum(float(np.sum(ep["step_time"][()])) for ep in f["episodes"].values())
    keys = list(cpu)
    at = keys.index("imitate") + 1 if "imitate" in keys else len(keys)
    items = [*cpu.items()][:at] + [("  of it: control steps", work)] + [*cpu.items()][at:]
    return dict(items)


def _phase_table(title: str, rounds: list[dict[str, float]]) -> None:
    totals = [sum(v for k, v in r.items() if not k.startswith(" ")) for r in rounds]
    total = alt.spread(totals)
    print(title)
    print(f"{'stage':<28}{'CPU s':>24}{'share':>8}")
    for name in rounds[0]:
        s = alt.spread(r.get(name, float("nan")) for r in rounds)
        print(f"{name:<28}{s.median:>10.3f} [{s.lo:.3f}-{s.hi:.3f}]{s.median / total.median:>8.1%}")
    print(f"{'total':<28}{total.median:>10.3f} [{total.lo:.3f}-{total.hi:.3f}]{1:>8.1%}")


if __name__ == "__main__":
    main()
