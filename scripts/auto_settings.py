"""Hand-set settings against ``auto``, task by task, side by side: prints a Markdown table.

    python scripts/auto_settings.py [--seeds 10-19] [--only TEXT]   # ~15 min

"hand" is the value a shipped config had before it said ``auto`` (given here explicitly);
"auto" the config as shipped now; with ``--weights`` a third side has the metric weights at
``auto`` too. Per task: the chosen value, and the task's own verdict
over the seeds (each seed: ``run.seed``, ``inverse.bootstrap.seed`` and the teacher's seed):

- pendulum: first episode from hanging rest swung up (seeds), learning episodes up, 200
  random starts (learning on) mean;
- arm paths (the shipped ones and five not shipped, :data:`PATHS`): the last of 10 episodes
  passes the arm's criterion (seeds);
- arm obstacle: the last episode's mean contact force, N (mean over seeds; less is better);
- Gymnasium: success rate of the run's episodes, mean over seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from mbi_cli import steps  # noqa: E402
from mbi_cli.config import load_config  # noqa: E402


def _tilted_plane(u: np.ndarray, v: np.ndarray) -> str:
    """A --set value of end-effector waypoints in the tilted loop's plane (centre
    [0.28, 0, 0.30] m, u sideways, v forward-up at 30 degrees), m."""
    c, tilt = np.array([0.28, 0.0, 0.30]), np.radians(30.0)
    pts = c + np.outer(u, [0.0, 1.0, 0.0]) + np.outer(v, [np.cos(tilt), 0.0, np.sin(tilt)])
    return "[" + ",".join("[" + ",".join(f"{x:.4f}" for x in p) + "]" for p in pts) + "]"


_T24, _T36 = np.linspace(0, 2 * np.pi, 25)[:-1], np.linspace(0, 2 * np.pi, 37)[:-1]
_LIMACON = 0.03 + 0.07 * np.cos(_T24)
#: Closed arm paths with tight bends and self-crossings, not shipped (the issue's check that
#: the shipped edro.yaml works on paths nobody tuned it for).
PATHS = {
    "rose, 3 petals": _tilted_plane(0.09 * np.cos(3 * _T36) * np.cos(_T36),
                                    0.07 * np.cos(3 * _T36) * np.sin(_T36)),
    "Lissajous 3:2": _tilted_plane(0.10 * np.sin(3 * _T36), 0.06 * np.sin(2 * _T36)),
    "limacon, inner loop": _tilted_plane(_LIMACON * np.cos(_T24) - 0.04,
                                         _LIMACON * np.sin(_T24)),
    "figure-eight standing": _tilted_plane(0.05 * np.sin(2 * _T24), 0.09 * np.sin(_T24)),
    "rose, 4 petals": _tilted_plane(0.09 * np.cos(2 * _T36) * np.cos(_T36),
                                    0.08 * np.cos(2 * _T36) * np.sin(_T36)),
}  # fmt: skip

#: The metric weights chosen from the data as well (``--weights``).
WEIGHTS = ["reference.weights=auto", "inverse.weights=auto"]

#: (task, config, extra settings, what "hand" set before auto)
TASKS = [
    ("pendulum", "pendulum", [], ["reference.ridge=1e-12"]),
    ("arm tilted loop", "edro", [], ["reference.ridge=0.1"]),
    ("arm circle", "edro", ["teacher.path.kind=circle"], ["reference.ridge=0.1"]),
    ("arm figure-eight", "edro-figure8", [], ["reference.ridge=0.1"]),
    ("arm obstacle", "edro-obstacle", [], ["reference.ridge=1e-12"]),
    ("Pendulum-v1", "gym-pendulum", [], ["reference.ridge=1e-12"]),
    ("Reacher-v5", "gym-reacher", [], ["reference.ridge=1e-12"]),
] + [
    (f"arm path {name}", "edro",
     ["teacher.path.kind=waypoints", f"teacher.path.waypoints.points={points}"],
     ["reference.ridge=0.1"])
    for name, points in PATHS.items()
]  # fmt: skip


def _seeds(seed: int) -> list[str]:
    return [f"run.seed={seed}", f"inverse.bootstrap.seed={seed}", f"teacher.seed={seed}"]


def pendulum(sets: list[str], seed: int) -> tuple[float, dict]:
    from rig_effects import one

    c = load_config("pendulum", [f"teacher.seed={seed}", *sets])
    ridge = steps.fit_reference(steps.record(c), c)[0].ridge
    up0, ups, rate, _, _ = one(sets, seed)
    return ridge, {"first": float(up0), "learning": ups / 10, "random": rate}


def task_run(config: str, sets: list[str], seed: int) -> tuple[float, dict]:
    cfg = load_config(config, [*sets, *_seeds(seed)])
    demos = steps.record(cfg)
    ref, _ = steps.fit_reference(demos, cfg)
    run, _, _ = steps.imitate(cfg, ref)
    ev = steps.evaluate(run, demos)
    key = cfg.plant_spec.metrics_key
    if cfg.plant.type == "edro":
        last = ev[key]["episodes"][-1]
        return ref.ridge, {"pass": float(bool(last["success"])),
                           "contact": last.get("contact_mean_n")}  # fmt: skip
    return ref.ridge, {"success": ev["summary"]["success_rate"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="10-19", help="A-B or a comma list (default 10-19)")
    ap.add_argument("--only", default=None, help="tasks whose name contains this")
    ap.add_argument("--side", default=None, help="only this side (hand, auto, ...)")
    ap.add_argument(
        "--weights", action="store_true", help="a third side: the metric weights auto too"
    )
    args = ap.parse_args()
    if "-" in args.seeds:
        a, b = (int(x) for x in args.seeds.split("-"))
        seeds = list(range(a, b + 1))
    else:
        seeds = [int(x) for x in args.seeds.split(",")]
    print(f"seeds {seeds[0]}-{seeds[-1]} ({len(seeds)})\n")
    print("| task | side | ridge | verdict |")
    print("|---|---|---|---|")
    for name, config, extra, hand in TASKS:
        if args.only and args.only not in name:
            continue
        sides = [("hand", [*extra, *hand]), ("auto", extra)]
        if args.weights:
            sides.append(("auto + weights", [*extra, *WEIGHTS]))
        for side, sets in sides:
            if args.side and side != args.side:
                continue
            ridges, rows = [], []
            for seed in seeds:
                if name == "pendulum":
                    r, row = pendulum(sets, seed)
                else:
                    r, row = task_run(config, sets, seed)
                ridges.append(r)
                rows.append(row)
            shown = ", ".join(f"{r:g}" for r in sorted(set(ridges)))
            print(f"| {name} | {side} | {shown} | {_verdict(name, rows)} |", flush=True)


def _verdict(name: str, rows: list[dict]) -> str:
    n = len(rows)
    if name == "pendulum":
        first = sum(r["first"] for r in rows)
        learn = np.mean([r["learning"] for r in rows])
        rand = [r["random"] for r in rows]
        return (f"first episode {first:.0f}/{n}, learning {learn:.2f}, 200 random starts "
                f"{np.mean(rand):.3f} [{min(rand):.3f}-{max(rand):.3f}]")  # fmt: skip
    if name == "arm obstacle":
        force = [r["contact"] or 0.0 for r in rows]
        return f"mean contact force {np.mean(force):.1f} N [{min(force):.1f}-{max(force):.1f}]"
    if name.startswith("arm"):
        return f"last episode passes {sum(r['pass'] for r in rows):.0f}/{n}"
    rates = [r["success"] for r in rows]
    return f"success {np.mean(rates):.2f} [{min(rates):.2f}-{max(rates):.2f}]"


if __name__ == "__main__":
    main()
