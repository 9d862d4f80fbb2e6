"""What memory management buys when the plant changes: relevance vs oldest-first replacement,
sample adjustment on and off, on a pendulum whose motor loses torque mid-run.

The paper motivates relevance-based memory management (Section III-A) with time-varying
plants. This experiment makes the change one that forces relearning: after ``--nominal``
learning episodes from hanging rest on the nominal pendulum, the motor constant K drops to
``--factor`` x its value (default 0.35: torque per volt and back-EMF both fall; the teacher
still swings that plant up, in 1.5 s instead of 0.9 s). Milder changes were measured to test
nothing: mass x 1.3, K x 0.8 or friction b x 10 after 10 nominal episodes never made an
episode fail. The reference model stays the nominal demonstrations' (the demonstrations do
not change with the plant); the inverse model carries over and must relearn. Then
``--after`` episodes from hanging rest on the changed plant.

For each of the six settings (``inverse.replace`` relevance | oldest | adaptive,
``inverse.adjust`` on | off), over ``--seeds`` teacher seeds (seed s: ``teacher.seed = s``,
``inverse.bootstrap.seed = s``, the same demonstrations and plants for every setting), the
table gives:

- ``nominal``: success rate over the last 5 nominal episodes (the starting point);
- ``hit``: fraction of seeds whose first episode after the change fails (did the change
  force relearning at all?);
- ``first ok``: episodes after the change until the first success (mean; a seed that never
  succeeds counts as ``after + 1``), and how many seeds never did;
- ``success``: success rate over all episodes after the change;
- ``last 10``: success rate over the last 10 episodes after the change (after relearning);

each mean with a 95% percentile bootstrap interval over seeds (10 000 resamples; seeds are
the independent units, episodes within a seed are not). Below it, the paired differences
(same seeds) relevance - oldest, adaptive - oldest and adaptive - relevance with their
intervals. Success is the config's criterion
(``success.bands`` held for ``success.hold_s``).

Run from the repository root (about 20 s for 20 seeds on one core)::

    python scripts/memory_experiment.py [--seeds 20] [--factor 0.35] [--param K]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mbi_cli.config import load_config
from mbi_cli.evaluate.metrics import SuccessBands, band_analysis
from mbi_cli.imitation.loop import imitate
from mbi_cli.imitation.models import fit_reference, new_inverse
from mbi_cli.plants import make_plant, record_demos

SETTINGS = [
    ("relevance", True),
    ("relevance", False),
    ("oldest", True),
    ("oldest", False),
    ("adaptive", True),
    ("adaptive", False),
]


def bootstrap_ci(
    values: np.ndarray, rng: np.random.Generator, n: int = 10_000
) -> tuple[float, float, float]:
    """Mean of ``values`` (n_seeds,) and its 95% percentile bootstrap interval."""
    values = np.asarray(values, dtype=float)
    idx = rng.integers(0, len(values), size=(n, len(values)))
    means = values[idx].mean(axis=1)
    return float(values.mean()), float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def successes(result, config) -> np.ndarray:
    """Success of each episode of an imitation result, bool (n_episodes,)."""
    crit = SuccessBands.from_config(config.success, config.system.state_names)
    periodic = config.system.periodic_mask
    return np.array(
        [band_analysis(e, config.system.Ts, crit, periodic)[0] for e in result.episodes]
    )


def run_seed(seed: int, args) -> dict[tuple[str, bool], np.ndarray]:
    """Per setting: success per episode, nominal then changed, bool (nominal + after,)."""
    base = [f"teacher.seed={seed}", f"inverse.bootstrap.seed={seed}", *args.set]
    nominal = load_config(args.config, base)
    value = getattr(nominal.plant.params, args.param) * args.factor
    reference = fit_reference(record_demos(nominal), nominal)
    out = {}
    for replace, adjust in SETTINGS:
        sets = [f"inverse.replace={replace}", f"inverse.adjust={str(adjust).lower()}"]
        cfg = load_config(args.config, [*base, *sets])
        cfg_changed = load_config(
            args.config, [*base, *sets, f"plant.params.{args.param}={value!r}"]
        )
        inverse = new_inverse(cfg, reference)
        before = imitate(make_plant(cfg), reference, inverse, cfg, episodes=args.nominal, seed=seed)
        after = imitate(
            make_plant(cfg_changed), reference, inverse, cfg_changed, episodes=args.after,
            seed=10_000 + seed,
        )  # fmt: skip
        out[(replace, adjust)] = np.concatenate([successes(before, cfg), successes(after, cfg)])
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="configs/pendulum.yaml")
    p.add_argument("--seeds", type=int, default=20, help="teacher seeds 0..N-1 (>= 20)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--nominal", type=int, default=10, help="episodes before the change")
    p.add_argument("--after", type=int, default=30, help="episodes after the change")
    p.add_argument("--param", default="K", help="plant.params key that changes")
    p.add_argument("--factor", type=float, default=0.35, help="its new value / nominal")
    p.add_argument("--set", action="append", default=[], help="extra dotted.key=value")
    args = p.parse_args(argv)
    if args.after < 10:
        p.error("--after must be at least 10 (the 'last 10' column)")

    t0 = time.perf_counter()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    runs = {s: run_seed(s, args) for s in seeds}
    rng = np.random.default_rng(0)
    n, a = args.nominal, args.after
    print(
        f"{args.param} x {args.factor:g} after {n} nominal episodes, then {a} episodes; "
        f"{args.seeds} seeds ({seeds.start}-{seeds.stop - 1}); mean [95% bootstrap CI]"
    )
    header = f"{'replace':<10} {'adjust':<6} {'nominal':>20} {'hit':>20} {'first ok':>22} "
    header += f"{'never':>5} {'success':>20} {'last 10':>20}"
    print(header)
    per = {}
    for key in SETTINGS:
        ok = np.array([runs[s][key] for s in seeds])  # (seeds, n + a)
        post = ok[:, n:]
        first = np.array([np.argmax(r) + 1 if r.any() else a + 1 for r in post], dtype=float)
        cols = {
            "nominal": ok[:, n - 5 : n].mean(axis=1),
            "hit": (~post[:, 0]).astype(float),
            "first ok": first,
            "success": post.mean(axis=1),
            "last 10": post[:, -10:].mean(axis=1),
        }
        per[key] = cols
        cells = []
        for vals in cols.values():
            m, lo, hi = bootstrap_ci(vals, rng)
            cells.append(f"{m:6.2f} [{lo:5.2f}, {hi:5.2f}]")
        never = int(np.sum(~post.any(axis=1)))
        print(
            f"{key[0]:<10} {'on' if key[1] else 'off':<6} {cells[0]:>20} {cells[1]:>20} "
            f"{cells[2]:>22} {never:>5} {cells[3]:>20} {cells[4]:>20}"
        )
    print("\npaired differences (same seeds), mean [95% bootstrap CI]:")
    for a, b in (("relevance", "oldest"), ("adaptive", "oldest"), ("adaptive", "relevance")):
        for adjust in sorted({adj for _, adj in SETTINGS}, reverse=True):
            if (a, adjust) not in per or (b, adjust) not in per:
                continue
            rel, old = per[(a, adjust)], per[(b, adjust)]
            cells = []
            for name in ("first ok", "success", "last 10"):
                m, lo, hi = bootstrap_ci(rel[name] - old[name], rng)
                cells.append(f"{name} {m:+.2f} [{lo:+.2f}, {hi:+.2f}]")
            print(f"  {a} - {b}, adjust {'on ' if adjust else 'off'}: " + "; ".join(cells))
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
