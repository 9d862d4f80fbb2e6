"""The EdRo arm figures of the arm issues, measured on the MuJoCo simulator.

Run from the repository root::

    python scripts/edro_report.py [--out runs/edro-report] [--episodes 10] [--seed 0]
                                  [--set dotted.key=value ...] [--only 1,5]

1. imitation on the tilted loop: end-effector path both ways (distance to the demonstration,
   coverage of it), period and the arm's success after learning;
2. no extrapolation keeps it safe: circular demonstration, reference guard on vs off;
3. an unexpected obstacle: imitation (learned inverse model) vs the time-indexed PD tracker;
4. reuse of the inverse model: learned on the tilted loop, first episode on the circle,
   against a fresh inverse model;
5. a self-crossing path: the figure-eight of ``configs/edro-figure8.yaml`` (waypoints).

``--seed`` seeds the imitation runs (initial states, bootstrap inputs; section 4 uses
seed + 7); ``--set`` applies to every config (e.g. ``--set reference.ridge=1e-12`` for the
LLR fit without regularisation).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mbi_cli import pipeline
from mbi_cli.config import load_config

KEYS = ("ee_path_mean_m", "ee_path_p95_m", "ee_coverage", "ee_coverage_p95_m", "period_ratio",
        "max_state_distance", "ee_extent_ratio")  # fmt: skip
CONTACT = ("contact_peak_n", "contact_mean_n", "contact_time_s", "travel_after_contact_m")


def _fmt(v, spec=".4g"):
    return "-" if v is None else format(v, spec)


def _line(summary: dict, arm: dict) -> str:
    ok = "".join("Y" if e["success"] else "." for e in arm["episodes"])
    return "   " + "  ".join(f"{k}={_fmt(summary.get(k))}" for k in KEYS) + f"\n   success {ok}"


def _learn(cfg, out: Path, name: str, episodes: int, inverse=None, seed=0):
    out.mkdir(parents=True, exist_ok=True)
    demos, ref = out / f"{name}-demos.h5", out / f"{name}-reference.h5"
    pipeline.record(cfg, demos)
    pipeline.fit_reference(demos, cfg, ref)
    inv, run = out / f"{name}-inverse.h5", out / f"{name}-run.h5"
    pipeline.imitate_files(cfg, ref, inv, run, inverse_path=inverse, episodes=episodes,
                           seed=seed, demos_path=demos)  # fmt: skip
    res, _ = pipeline.evaluate(run, out / f"{name}-plots", demos)
    return demos, ref, inv, run, res


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/edro-report")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--only", default="1,2,3,4,5", help="sections to run, e.g. 1,5")
    args = p.parse_args(argv)
    out = Path(args.out)
    n, seed, ov = args.episodes, args.seed, list(args.overrides)
    only = {int(s) for s in args.only.split(",")}
    if only & {3, 4}:
        only.add(1)  # they reuse section 1's models

    if 1 in only:
        print("1. imitation, tilted loop (configs/edro.yaml), last of", n, "episodes")
        cfg = load_config("configs/edro.yaml", ov)
        demos, ref, inv, run, res = _learn(cfg, out, "loop", n, seed=seed)
        print(_line(res["arm"]["summary"], res["arm"]))
        print("   tracking RMSE:",
              {k: round(v, 4) for k, v in res["summary"]["tracking_rmse"].items()})  # fmt: skip

    if 2 in only:
        print("\n2. circle, reference guard on vs off (last of", n, "episodes)")
        for guard in (True, False):
            on = f"reference.guard={str(guard).lower()}"
            c = load_config("configs/edro.yaml", [*ov, "teacher.path.kind=circle", on])
            *_, r = _learn(c, out, f"circle-guard-{guard}", n, seed=seed)
            worst = max(e["max_state_distance"] for e in r["arm"]["episodes"])
            print(f"   guard {'on ' if guard else 'off'}:  worst max_state_distance={worst:.4g}")
            print(_line(r["arm"]["summary"], r["arm"]))

    if 3 in only:
        print("\n3. obstacle (configs/edro-obstacle.yaml), one episode after learning")
        ob = load_config("configs/edro-obstacle.yaml", ov)
        rows = {}
        for ctl in ("mbi", "tracking"):
            r_inv, r_run = out / f"obstacle-{ctl}-inverse.h5", out / f"obstacle-{ctl}-run.h5"
            pipeline.imitate_files(ob, ref, r_inv, r_run, inverse_path=inv, episodes=1,
                                   controller=ctl, demos_path=demos, seed=seed)  # fmt: skip
            r, _ = pipeline.evaluate(r_run, out / f"obstacle-{ctl}-plots", demos)
            rows[ctl] = r["arm"]["episodes"][0]
        print(f"   {'controller':<10} " + " ".join(f"{k:>24}" for k in CONTACT))
        for ctl, e in rows.items():
            print(f"   {ctl:<10} " + " ".join(f"{_fmt(e.get(k)):>24}" for k in CONTACT))

    if 4 in only:
        print("\n4. reuse: first episode on the circle, inverse model from the loop vs fresh")
        c = load_config("configs/edro.yaml", [*ov, "teacher.path.kind=circle"])
        for label, start in (("reused", inv), ("fresh", None)):
            *_, r = _learn(c, out, f"reuse-{label}", 1, inverse=start, seed=seed + 7)
            e = r["episodes"][0]
            a = r["arm"]["episodes"][0]
            print(f"   {label:<7} tracking RMSE "
                  + ", ".join(f"{k}={v:.4f}" for k, v in e["tracking_rmse"].items())
                  + f"  ee mean={_fmt(a['ee_path_mean_m'])} m"
                  + f"  coverage={_fmt(a.get('ee_coverage'))}")  # fmt: skip

    if 5 in only:
        print("\n5. figure-eight through waypoints (configs/edro-figure8.yaml), last of", n,
              "episodes")  # fmt: skip
        c = load_config("configs/edro-figure8.yaml", ov)
        *_, r = _learn(c, out, "figure8", n, seed=seed)
        print(_line(r["arm"]["summary"], r["arm"]))


if __name__ == "__main__":
    main()
