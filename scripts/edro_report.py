"""The EdRo arm figures of the arm issue, measured on the MuJoCo simulator.

Run from the repository root::

    python scripts/edro_report.py [--out runs/edro-report] [--episodes 10]

1. imitation on the tilted loop: end-effector path error and period after learning;
2. no extrapolation keeps it safe: circular demonstration, reference guard on vs off;
3. an unexpected obstacle: imitation (learned inverse model) vs the time-indexed PD tracker;
4. reuse of the inverse model: learned on the tilted loop, first episode on the circle,
   against a fresh inverse model.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mbi_cli import pipeline
from mbi_cli.config import load_config

KEYS = ("ee_path_mean_m", "ee_path_p95_m", "period_ratio", "max_state_distance",
        "ee_extent_ratio")  # fmt: skip
CONTACT = ("contact_peak_n", "contact_mean_n", "contact_time_s", "travel_after_contact_m")


def _fmt(v, spec=".4g"):
    return "-" if v is None else format(v, spec)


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
    args = p.parse_args(argv)
    out = Path(args.out)
    n = args.episodes

    print("1. imitation, tilted loop (configs/edro.yaml), last of", n, "episodes")
    cfg = load_config("configs/edro.yaml")
    demos, ref, inv, run, res = _learn(cfg, out, "loop", n)
    s = res["arm"]["summary"]
    print("   " + "  ".join(f"{k}={_fmt(s[k])}" for k in KEYS))
    print("   tracking RMSE:", {k: round(v, 4) for k, v in res["summary"]["tracking_rmse"].items()})

    print("\n2. circle, reference guard on vs off (last of", n, "episodes)")
    for guard in (True, False):
        c = load_config("configs/edro.yaml", ["teacher.path.kind=circle",
                                              f"reference.guard={str(guard).lower()}"])  # fmt: skip
        *_, r = _learn(c, out, f"circle-guard-{guard}", n)
        s = r["arm"]["summary"]
        worst = max(e["max_state_distance"] for e in r["arm"]["episodes"])
        print(
            f"   guard {'on ' if guard else 'off'}: "
            + "  ".join(f"{k}={_fmt(s[k])}" for k in KEYS)
            + f"  worst max_state_distance={worst:.4g}"
        )

    print("\n3. obstacle (configs/edro-obstacle.yaml), one episode after learning")
    ob = load_config("configs/edro-obstacle.yaml")
    rows = {}
    for ctl in ("mbi", "tracking"):
        r_inv, r_run = out / f"obstacle-{ctl}-inverse.h5", out / f"obstacle-{ctl}-run.h5"
        pipeline.imitate_files(ob, ref, r_inv, r_run, inverse_path=inv, episodes=1,
                               controller=ctl, demos_path=demos)  # fmt: skip
        r, _ = pipeline.evaluate(r_run, out / f"obstacle-{ctl}-plots", demos)
        rows[ctl] = r["arm"]["episodes"][0]
    print(f"   {'controller':<10} " + " ".join(f"{k:>24}" for k in CONTACT))
    for ctl, e in rows.items():
        print(f"   {ctl:<10} " + " ".join(f"{_fmt(e.get(k)):>24}" for k in CONTACT))

    print("\n4. reuse: first episode on the circle, inverse model from the loop vs fresh")
    c = load_config("configs/edro.yaml", ["teacher.path.kind=circle"])
    for label, start in (("reused", inv), ("fresh", None)):
        *_, r = _learn(c, out, f"reuse-{label}", 1, inverse=start, seed=7)
        e = r["episodes"][0]
        a = r["arm"]["episodes"][0]
        print(f"   {label:<7} tracking RMSE "
              + ", ".join(f"{k}={v:.4f}" for k, v in e["tracking_rmse"].items())
              + f"  ee mean={_fmt(a['ee_path_mean_m'])} m")  # fmt: skip


if __name__ == "__main__":
    main()
