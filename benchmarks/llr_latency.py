"""Latency of the LLR kernels in the control loop's operations, against the numpy oracle.

Run from the repository root::

    python benchmarks/llr_latency.py            # full run (a few minutes on 2 cores)
    python benchmarks/llr_latency.py --quick    # fewer steps, the 1e5 memory left out
    python benchmarks/llr_latency.py --quick --repeats 2   # fewer, longer alternating blocks

Every scenario runs a config's real settings (``configs/pendulum.yaml``, ``configs/edro.yaml``:
k, metric weights, periodic dimensions, gamma, sample adjustment, guards) on data from real
trajectories of the simulated plants:

* the reference model is fitted to the config's demonstrations (its simulated teacher);
* the inverse model's memory is the one ``run.episodes`` episodes of imitation left (full,
  with its relevances); for the ``n_max=1e4``/``1e5`` scenarios it is instead filled, with
  ``LLR.add`` (relevance 0), by transitions of the plant driven by random held inputs;
* the timed steps replay a recorded imitation run (its own later episodes): each step
  queries at the logged state and learns the logged previous transition and input, exactly
  as the loop does (no learning at the first step of an episode).

A "full step" is one control step of Algorithm 3 as the loop runs it: one
``mbi_cli.llr.ControlStepper`` call (reference query, inverse query and learning, one pass
over the inverse memory for both of its searches). The separate operations are
``reference_step`` (the reference query with its guard), ``LLR.predict`` and ``LLR.learn``.
Every path is run before timing (``warm_up()``, which the loop calls, then untimed steps of
each operation on the scenario's own models, and two untimed steps of the oracle), so no
timed step pays for compilation.

Kernel and oracle take turns (``benchmarks/_alternate.py``): the timed steps of each are cut
into ``--repeats`` contiguous blocks, and block ``r`` runs on one, then on the other, the order
reversed every block, so a change of load on a shared machine hits both alike.

Prints the usable CPUs and the load average at start and end, and per scenario and operation
the median, 99th percentile and maximum latency of the numba path, the median of the oracle
(the literal numpy implementation in ``tests/llr_oracle.py``, run in the same process on the
same memory and queries) and the oracle-to-kernel ratio of the medians computed block by
block, as median [min-max] over the blocks; then the start-up time of a fresh process
(``import mbi_cli.llr`` and ``warm_up()``) with an empty and with a filled on-disk numba
cache, median [min-max] over ``--startup-repeats`` alternating rounds (each with an empty
cache compiles every kernel: about half a minute on a loaded 2-core machine).
"""

from __future__ import annotations

import argparse
import functools
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import _alternate as alt  # noqa: E402

from mbi_cli.config import Config, load_config  # noqa: E402
from mbi_cli.imitation.loop import episode_steps, imitate  # noqa: E402
from mbi_cli.imitation.models import fit_reference, new_inverse  # noqa: E402
from mbi_cli.llr import LLR, ControlStepper, reference_step, warm_up  # noqa: E402
from mbi_cli.plants import make_plant, record_demos  # noqa: E402
from tests.llr_oracle import OracleLLR  # noqa: E402

TARGETS = {  # scenario -> (median us, p99 us) for one full step, from the issue
    "pendulum": (15.0, 40.0),
    "arm": (30.0, 80.0),
    "arm n_max=1e5": (1000.0, None),
}
WARM_STEPS = 50  # untimed steps of each operation before timing


@dataclass
class Step:
    """One replayed control step: the measured state, and the previous transition."""

    s: np.ndarray
    prev_s: np.ndarray | None
    prev_u: np.ndarray | None


def _copy(model: LLR) -> LLR:
    return LLR(**model.hyperparameters()).adopt_memory(model)


def _oracle_like(model: LLR) -> OracleLLR:
    o = OracleLLR(
        model.n_inputs, model.n_outputs, model.k, model.weights, model.periodic, model.n_max,
        model.gamma, model.adjust, model.guard, model.ridge, model.replace, model.rcond,
    )  # fmt: skip
    for i, x, y, e in zip(model.ids, model.inputs, model.outputs, model.relevance, strict=True):
        o.samples.append({"id": int(i), "x": x, "y": y, "eps": float(e)})
    o.next_id = model.n_inserted
    return o


def _stats(ns: list[int]) -> tuple[float, float, float]:
    a = np.asarray(ns) / 1e3
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


def _wrapped(v: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    return np.where(periodic, (v + np.pi) % (2 * np.pi) - np.pi, v)


def _replay(config: str, ref: LLR, inv: LLR, steps: int, seed: int) -> list[Step]:
    """``steps`` control steps of a recorded imitation run that continues from ``inv`` (on a
    copy; pendulum: uniform initial states, so the run covers the state space)."""
    cfg = load_config(config)
    if cfg.plant.type == "pendulum":
        cfg = load_config(config, ["episode.initial.kind=box"])
    n_ep = -(-steps // episode_steps(cfg))
    res = imitate(make_plant(cfg), ref, _copy(inv), cfg, episodes=n_ep, seed=seed)
    out: list[Step] = []
    for ep in res.episodes:
        for t in range(ep.n_steps):
            prev = (ep.state[t - 1], ep.u[t - 1]) if t > 0 else (None, None)
            out.append(Step(ep.state[t].copy(), *prev))
    return out[:steps]


def _excited_transitions(cfg: Config, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` inverse-model samples ``[s, wrap(s' - s)] -> u`` from the simulated plant driven
    by random inputs (bootstrap amplitude, each held 1-5 steps) in 100-step episodes."""
    rng = np.random.default_rng(seed)
    plant = make_plant(cfg)
    per = cfg.system.periodic_mask
    lo, hi = np.asarray(cfg.system.u_low, float), np.asarray(cfg.system.u_high, float)
    mid, half = (hi + lo) / 2, cfg.inverse.bootstrap.amplitude * (hi - lo) / 2
    X, Y = [], []
    plant.reset(seed=seed)
    while len(X) < n:
        if cfg.plant.type == "pendulum":
            s, _ = plant.reset(state=[rng.uniform(-np.pi, np.pi), rng.uniform(-10, 10)])
        else:
            s, _ = plant.reset()
        hold, u = 0, mid
        for _ in range(100):
            if hold == 0:
                u, hold = rng.uniform(mid - half, mid + half), int(rng.integers(1, 6))
            hold -= 1
            s_next, info = plant.step(u)
            X.append(np.concatenate([s, _wrapped(s_next - s, per)]))
            Y.append(np.asarray(info.get("u", u), dtype=float).reshape(-1))
            s = s_next
    return np.array(X[:n]), np.array(Y[:n])


class _Kernel:
    """The numba path on copies of the models: ``run(steps)`` times the three operations one
    by one, then the same steps as one ``ControlStepper`` call each, on a second copy."""

    def __init__(self, ref: LLR, inv: LLR, periodic: np.ndarray) -> None:
        self.ref, self.periodic = ref, periodic
        self.a, b = _copy(inv), _copy(inv)  # the same memory and stream for both ways of running
        self.stepper = ControlStepper(ref, b)
        self.spare = _copy(inv)  # LLR.query_and_learn, the path without a reference model

    def warm(self, stream: list[Step]) -> None:
        """Untimed: every path on these very models."""
        for st in stream:
            ds = reference_step(self.ref, st.s)[0]
            self.a.predict(np.concatenate([st.s, ds]))
            self.stepper(st.s, st.prev_s, st.prev_u)
            if st.prev_s is not None:
                x = np.concatenate([st.prev_s, _wrapped(st.s - st.prev_s, self.periodic)])
                self.a.learn(x, st.prev_u)
                self.spare.query_and_learn(np.concatenate([st.s, ds]), x, st.prev_u)

    def run(self, stream: list[Step]) -> tuple[list[int], ...]:
        """Per step (ns): reference query, inverse query, inverse learn, full step."""
        pc = time.perf_counter_ns
        t_ref, t_inv, t_learn, t_step = [], [], [], []
        for st in stream:  # the three operations one by one
            t0 = pc()
            ds = reference_step(self.ref, st.s)[0]
            t1 = pc()
            self.a.predict(np.concatenate([st.s, ds]))
            t2 = pc()
            t_ref.append(t1 - t0)
            t_inv.append(t2 - t1)
            if st.prev_s is not None:
                x = np.concatenate([st.prev_s, _wrapped(st.s - st.prev_s, self.periodic)])
                t2 = pc()
                self.a.learn(x, st.prev_u)
                t_learn.append(pc() - t2)
        for st in stream:  # one control step as the loop runs it
            t0 = pc()
            self.stepper(st.s, st.prev_s, st.prev_u)
            t_step.append(pc() - t0)
        return t_ref, t_inv, t_learn, t_step


class _Oracle:
    """The oracle on copies of the same memories: ``run(steps)`` gives the same times."""

    def __init__(self, ref: LLR, inv: LLR, periodic: np.ndarray) -> None:
        self.ref, self.inv, self.periodic = _oracle_like(ref), _oracle_like(inv), periodic

    def run(self, stream: list[Step]) -> tuple[list[int], ...]:
        pc = time.perf_counter_ns
        t_ref, t_inv, t_learn, t_step = [], [], [], []
        for st in stream:
            t0 = pc()
            ds = self.ref.predict(st.s)
            t1 = pc()
            self.inv.predict(np.concatenate([st.s, ds]))
            t2 = pc()
            if st.prev_s is not None:
                x = np.concatenate([st.prev_s, _wrapped(st.s - st.prev_s, self.periodic)])
                self.inv.learn(x, st.prev_u)
                t_learn.append(pc() - t2)
            t_ref.append(t1 - t0)
            t_inv.append(t2 - t1)
            t_step.append(pc() - t0)
        return t_ref, t_inv, t_learn, t_step


def _describe(config: str, cfg: Config, inv: LLR, how: str) -> str:
    r, i = cfg.reference, cfg.inverse
    per = [n for n, p in zip(cfg.system.state_names, cfg.system.periodic_mask, strict=True) if p]
    return (
        f"{config}: reference k={r.k}, guard={r.guard}; inverse k={i.k}, n_max={inv.n_max},"
        f" gamma={i.gamma}, adjust={i.adjust}, guard={i.guard}; periodic: "
        f"{', '.join(per) or 'none'}; inverse memory: {len(inv)} samples, {how}"
    )


@functools.cache
def _learned(config: str, steps: int) -> tuple[LLR, LLR, list[Step]]:
    """The reference model, the inverse model after ``run.episodes`` episodes of imitation
    and ``steps`` replayed steps of a recorded run that continued from it."""
    cfg = load_config(config)
    ref = fit_reference(record_demos(cfg), cfg)
    inv = new_inverse(cfg, ref)
    imitate(make_plant(cfg), ref, inv, cfg, seed=0)
    return ref, inv, _replay(config, ref, inv, steps, seed=1)


def scenario(
    name: str,
    config: str,
    steps: int,
    oracle_steps: int,
    n_max: int | None,
    longest: int,
    repeats: int,
):
    """Rows ``(scenario, operation, median, p99, max, oracle median, ratio spread)`` and a
    note; kernel and oracle alternate over ``repeats`` blocks of their steps."""
    overrides = [] if n_max is None else [f"inverse.n_max={n_max}"]
    cfg = load_config(config, overrides)
    ref, inv, stream = _learned(config, longest + WARM_STEPS)  # one recorded run per config
    stream = stream[: steps + WARM_STEPS]
    if n_max is None:
        how = f"left by {cfg.run.episodes} imitation episodes"
    else:  # a big memory of real plant transitions, with the config's other settings
        X, Y = _excited_transitions(cfg, n_max, seed=2)
        inv = new_inverse(cfg, ref).add(X, Y)
        how = "plant transitions under random held inputs (LLR.add)"
    per = cfg.system.periodic_mask
    note = (
        f"{name}: " + _describe(config, cfg, inv, how) + f"; reference: {len(ref)} demonstrated "
        f"transitions; timed: {steps} steps replaying a recorded imitation run"
    )
    kernel, oracle = _Kernel(ref, inv, per), _Oracle(ref, inv, per)
    kernel.warm(stream[:WARM_STEPS])
    _Oracle(ref, inv, per).run(stream[:2])  # untimed, on copies of its own
    timed = stream[WARM_STEPS:]
    cuts = zip(alt.blocks(len(timed), min(repeats, oracle_steps)),
               alt.blocks(oracle_steps, repeats), strict=True)  # fmt: skip
    k_parts, o_parts = zip(*((timed[k], timed[:oracle_steps][o]) for k, o in cuts), strict=True)
    res = alt.alternate(
        {"kernel": alt.stepper(k_parts, kernel.run), "oracle": alt.stepper(o_parts, oracle.run)},
        len(k_parts),
        warm=False,
    )
    rows = []
    ops = ("reference query", "inverse query", "inverse learn", "full step")
    for i, op in enumerate(ops):  # full step: reference query + fused inverse query & learn
        ts, os_ = ([t for smp in res[k] for t in smp.value[i]] for k in ("kernel", "oracle"))
        k_med, o_med = ([np.median(smp.value[i]) if smp.value[i] else np.nan for smp in res[k]]
                        for k in ("kernel", "oracle"))  # fmt: skip
        med, p99, mx = _stats(ts)
        rows.append((name, op, med, p99, mx, float(np.median(os_)) / 1e3,
                     alt.spread(alt.ratios(o_med, k_med))))  # fmt: skip
    return rows, note


STARTUP_SNIPPET = """
import time
t0 = time.perf_counter()
from mbi_cli.llr import warm_up
t1 = time.perf_counter()
warm_up()
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def _startup_times(repeats: int) -> dict[str, list[alt.Sample]]:
    """Fresh processes (import s, warm_up() s in each sample's value): with an empty numba
    cache and with a filled one, alternating."""

    def run(cache: str) -> tuple[float, float]:
        out = alt.fresh_process([sys.executable, "-c", STARTUP_SNIPPET], cache, cwd=ROOT)
        imp, wu = out.strip().splitlines()[-1].split()
        return float(imp), float(wu)

    with tempfile.TemporaryDirectory() as tmp:
        sides, warm, _ = alt.cache_sides(run, tmp)
        return alt.alternate(sides, repeats, warm=warm)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer steps, no 1e5 memory")
    p.add_argument("--repeats", type=int, default=4,
                   help="alternating blocks of steps per comparison (default 4)")  # fmt: skip
    p.add_argument("--startup-repeats", type=int, default=2,
                   help="alternating rounds of the start-up times (default 2; each round with "
                   "an empty cache compiles every kernel)")  # fmt: skip
    args = p.parse_args(argv)
    print(alt.machine("start"))
    reps = 2000 if args.quick else 10000
    orep = 50 if args.quick else 200
    big = 500 if args.quick else 2000
    warm_up()  # as the loop does before its first step
    plan = [
        ("pendulum", "configs/pendulum.yaml", reps, orep, None),
        ("arm", "configs/edro.yaml", reps, orep, None),
        ("pendulum n_max=1e4", "configs/pendulum.yaml", big, 10, 10_000),
        ("arm n_max=1e4", "configs/edro.yaml", big, 10, 10_000),
    ]
    if not args.quick:
        plan.append(("arm n_max=1e5", "configs/edro.yaml", big // 4, 3, 100_000))
    rows, notes = [], []
    for name, cfg, steps, osteps, n_max in plan:
        r, note = scenario(name, cfg, steps, osteps, n_max, longest=reps, repeats=args.repeats)
        rows += r
        notes.append(note)

    print("Scenarios (the configs' settings, on data from real trajectories):")
    for n in notes:
        print(f"  {n}")
    print(f"\n{'scenario':<19} {'operation':<16} {'median us':>10} {'p99 us':>9} {'max us':>9} "
          f"{'oracle us':>10} {'oracle/kernel [min-max]':>24}  target")  # fmt: skip
    for name, op, med, p99, mx, omed, ratio in rows:
        tgt = ""
        if op == "full step" and name in TARGETS:
            tm, tp = TARGETS[name]
            ok = med <= tm and (tp is None or p99 <= tp)
            tgt = f"median<={tm:g}" + (f", p99<={tp:g}" if tp else "") + (" ok" if ok else " MISS")
        print(f"{name:<19} {op:<16} {med:>10.1f} {p99:>9.1f} {mx:>9.1f} {omed:>10.1f} "
              f"{f'{ratio:.1f}x':>24}  {tgt}")  # fmt: skip
    print("(oracle/kernel: the ratio of the medians block by block, median [min-max] over "
          f"{args.repeats} alternating blocks, fewer where the oracle ran fewer "
          "steps)")  # fmt: skip
    startup = _startup_times(args.startup_repeats)
    print("\nStart-up of a fresh process (import mbi_cli.llr + warm_up(), which the loop calls), "
          f"s, median [min-max] over {args.startup_repeats} alternating rounds:")  # fmt: skip
    for label, samples in startup.items():
        imp, wu = (alt.spread(smp.value[i] for smp in samples) for i in (0, 1))
        print(f"  {label + ':':<14} import {imp:.2f}, warm_up() {wu:.2f}")
    print(alt.machine("end"))


if __name__ == "__main__":
    main()
