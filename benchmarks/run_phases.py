"""Where a warm `mbi run` spends its CPU: imports, kernel cache, each step, the control work.

Run from anywhere (about a minute with the defaults on 2 free cores)::

    python benchmarks/run_phases.py              # 3 warm runs of the pendulum config
    python benchmarks/run_phases.py --repeats 5 --config edro
    python benchmarks/run_phases.py --baseline ../old   # alternated with another checkout

Each round is a fresh process with a numba cache filled by an untimed run first (as a user's
second run), which does what ``mbi run -c CONFIG`` does through the library, timing the CPU
seconds (``time.process_time``) of each phase: importing the command line and the pipeline,
loading the compiled kernels (``warm_up``), record, fit-reference, imitate (and inside it the
control steps' own compute time, the sum of the run log's ``step_time``: the work), evaluate
without plots, the plots, and writing evaluation.json. Prints per phase the median and range
over the rounds and its share of the median total, with the usable CPUs and the load.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _alternate as alt  # noqa: E402

# The phases, timed in a fresh process (printed as JSON on its last line).
_CHILD = r"""
import json, sys, time
from pathlib import Path
c = time.process_time
t = {}
t0 = c(); import mbi_cli.cli, mbi_cli.pipeline as p; t["imports"] = c() - t0
from mbi_cli.config import load_config
from mbi_cli.io.runs import read_run
from mbi_cli.llr import warm_up
t0 = c(); warm_up(); t["kernel cache (warm_up)"] = c() - t0
cfg, out = load_config(sys.argv[1]), Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
f = {k: out / f"{k}.h5" for k in ("demos", "reference", "inverse", "run")}
t0 = c(); p.record(cfg, f["demos"]); t["record"] = c() - t0
t0 = c(); p.fit_reference(f["demos"], cfg, f["reference"]); t["fit-reference"] = c() - t0
t0 = c(); p.imitate_files(cfg, f["reference"], f["inverse"], f["run"], demos_path=f["demos"])
t["imitate"] = c() - t0
t["  of it: control steps"] = float(sum(e.step_time.sum() for e in read_run(f["run"]).episodes))
t0 = c(); ev, _ = p.evaluate(f["run"], demos_path=f["demos"]); t["evaluate (no plots)"] = c() - t0
t0 = c()
p.evaluate(f["run"], out / "plots", demos_path=f["demos"], reference_path=f["reference"])
t["plots (evaluate with)"] = c() - t0 - t["evaluate (no plots)"]
t0 = c(); p.write_evaluation(out / "evaluation.json", ev); t["write evaluation.json"] = c() - t0
print(json.dumps(t))
"""


def _table(title: str, rounds: list[dict[str, float]]) -> alt.Spread:
    totals = [sum(v for k, v in r.items() if not k.startswith(" ")) for r in rounds]
    total = alt.spread(totals)
    print(title)
    print(f"{'phase':<28}{'CPU s':>24}{'share':>8}")
    for name in rounds[0]:
        s = alt.spread(r[name] for r in rounds)
        print(f"{name:<28}{s.median:>10.3f} [{s.lo:.3f}-{s.hi:.3f}]{s.median / total.median:>8.1%}")
    print(f"{'total':<28}{total.median:>10.3f} [{total.lo:.3f}-{total.hi:.3f}]{1:>8.1%}")
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--config", default="pendulum",
        help="config name (each tree's own) or file (default pendulum)",
    )  # fmt: skip
    ap.add_argument("--repeats", type=int, default=3, help="rounds (default 3)")
    ap.add_argument(
        "--baseline",
        help="a checkout of another version (e.g. a git worktree): its rounds alternate with "
        "this tree's (A B, B A, ...), each with its own numba cache, and every phase gets its "
        "ratio this / baseline, round by round",
    )
    a = ap.parse_args()
    from mbi_cli.config import packaged_configs, resolve_config_path

    # a packaged name is each tree's own config (its defaults may differ); a file is shared
    given = Path(a.config)
    packaged = a.config in packaged_configs() and not given.exists()
    config = a.config if packaged else str(resolve_config_path(a.config))
    here = str(Path(__file__).resolve().parents[1])
    trees = {"this tree": here} if a.baseline is None else {
        "baseline": str(Path(a.baseline).resolve()), "this tree": here}  # fmt: skip
    print(alt.machine("start"))
    rounds: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
    with tempfile.TemporaryDirectory() as tmp:

        def one(name: str, i: int) -> dict[str, float]:
            cmd = [sys.executable, "-c", _CHILD, config, f"{tmp}/{len(rounds[name])}-{i}"]
            env = {"PYTHONPATH": trees[name], "PYTHONSAFEPATH": "1"}
            cache = f"{tmp}/numba-cache-{list(trees).index(name)}"
            return json.loads(alt.fresh_process(cmd, cache, env_extra=env).strip().splitlines()[-1])

        for name in trees:
            one(name, -1)  # untimed: fills its numba cache and the file caches
        for r, names in enumerate(alt.order(list(trees), a.repeats)):
            for name in names:
                rounds[name].append(one(name, r))
    print(alt.machine("end"))
    totals = {}
    for name, rs in rounds.items():
        where = "" if len(trees) == 1 else f" ({name}: {trees[name]})"
        totals[name] = _table(
            f"warm run of {a.config} through the library{where}, CPU s: median [min-max] "
            f"over {a.repeats} rounds", rs
        )  # fmt: skip
    if len(trees) == 2:
        print("this tree / baseline, round by round: median [min-max]")
        new, old = rounds["this tree"], rounds["baseline"]
        for phase in [*new[0], "total"]:

            def pick(r: dict[str, float], phase: str = phase) -> float:
                if phase == "total":
                    return sum(v for k, v in r.items() if not k.startswith(" "))
                return r[phase]

            q = alt.spread(alt.ratios([pick(r) for r in new], [pick(r) for r in old]))
            print(f"{phase:<28}{q.median:>10.2f} [{q.lo:.2f}-{q.hi:.2f}]")


if __name__ == "__main__":
    main()
