"""Latency of the LLR kernels in the control loop's operations, against the numpy oracle.

Run from the repository root::

    python benchmarks/llr_latency.py            # full run (~1-2 min on 2 cores)
    python benchmarks/llr_latency.py --quick    # fewer repetitions

A "full step" is what one control step of Algorithm 3 does: the reference query plus the
inverse query and learning step, as the control loop runs them (``mbi_cli.llr.ControlStepper``:
one compiled call, one pass over the inverse memory for both of its searches; without a
reference model, ``LLR.query_and_learn``).
Prints, per scenario and operation, the median and 99th percentile latency of the numba
path, the oracle's median (the literal numpy implementation in ``tests/llr_oracle.py``, run in
the same process on the same data) and the oracle-to-kernel ratio; then the JIT warm-up time
of a fresh process without and with the on-disk cache.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mbi_cli.llr import LLR, ControlStepper  # noqa: E402
from tests.llr_oracle import OracleLLR  # noqa: E402

TARGETS = {  # scenario -> (median us, p99 us) for one full step, from the issue
    "pendulum": (15.0, 40.0),
    "arm": (30.0, 80.0),
    "n_max=1e5": (1000.0, None),
}


def _smooth(X: np.ndarray, d_out: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(X.shape[1], d_out))
    return np.sin(X @ A) + 0.1 * (X @ A)


def _oracle_like(model: LLR) -> OracleLLR:
    o = OracleLLR(
        model.n_inputs, model.n_outputs, model.k, model.weights, model.periodic, model.n_max,
        model.gamma, model.adjust, model.guard, model.ridge,
    )  # fmt: skip
    for i, x, y, e in zip(model.ids, model.inputs, model.outputs, model.relevance, strict=True):
        o.samples.append({"id": int(i), "x": x, "y": y, "eps": float(e)})
    o.next_id = model.n_inserted
    return o


def _stats(ns: list[int]) -> tuple[float, float]:
    a = np.asarray(ns) / 1e3
    return float(np.median(a)), float(np.percentile(a, 99))


def _scenario(name, ref_spec, inv_spec, steps, oracle_steps, seed=0):
    """Time reference query + inverse query + inverse learning, as one control step does."""
    rng = np.random.default_rng(seed)
    rows = []
    ref = None
    if ref_spec is not None:
        d, m, k, n = ref_spec
        ref = LLR(d, m, k=k).add(Xr := rng.uniform(-1, 1, (n, d)), _smooth(Xr, m, 1))
    d, m, k, n_max, gamma = inv_spec
    inv = LLR(d, m, k=k, n_max=n_max, gamma=gamma)
    fill = rng.uniform(-1, 1, (n_max + n_max // 2, d))
    Yf = _smooth(fill, m, 2)
    for x, y in zip(fill, Yf, strict=True):  # to capacity, with evictions
        inv.learn(x, y)
    Xs = rng.uniform(-1, 1, (steps + 1, d))
    Ys = _smooth(Xs, m, 2)
    Qr = rng.uniform(-1, 1, (steps + 1, ref_spec[0])) if ref is not None else None

    # warm every kernel once
    if ref is not None:
        ref.predict(Qr[0])
    inv.predict(Xs[0])
    t_ref, t_inv, t_learn, t_step = [], [], [], []
    pc = time.perf_counter_ns
    for t in range(1, steps + 1):  # the three operations one by one
        t0 = pc()
        if ref is not None:
            ref.predict(Qr[t])
        t1 = pc()
        inv.predict(Xs[t])
        t2 = pc()
        inv.learn(Xs[t - 1], Ys[t - 1])
        t3 = pc()
        t_ref.append(t1 - t0)
        t_inv.append(t2 - t1)
        t_learn.append(t3 - t2)
    stepper = ControlStepper(ref, inv) if ref is not None else None
    for t in range(1, steps + 1):  # one control step as the loop runs it
        if stepper is not None:
            s, prev = Qr[t], Qr[t - 1]
            t0 = pc()
            stepper(s, prev, Ys[t - 1])
        else:
            t0 = pc()
            inv.query_and_learn(Xs[t], Xs[t - 1], Ys[t - 1])
        t_step.append(pc() - t0)

    # the oracle, on the same memory contents
    o_inv = _oracle_like(inv)
    o_ref = _oracle_like(ref) if ref is not None else None
    o_ref_t, o_inv_t, o_learn_t = [], [], []
    for t in range(1, oracle_steps + 1):
        t0 = pc()
        if o_ref is not None:
            o_ref.predict(Qr[t])
        t1 = pc()
        o_inv.predict(Xs[t])
        t2 = pc()
        o_inv.learn(Xs[t - 1], Ys[t - 1])
        t3 = pc()
        o_ref_t.append(t1 - t0)
        o_inv_t.append(t2 - t1)
        o_learn_t.append(t3 - t2)
    o_step_t = [a + b + c for a, b, c in zip(o_ref_t, o_inv_t, o_learn_t, strict=True)]

    ops = [("reference query", t_ref, o_ref_t)] if ref is not None else []
    ops += [
        ("inverse query", t_inv, o_inv_t),
        ("inverse learn", t_learn, o_learn_t),
        ("full step", t_step, o_step_t),  # reference query + fused inverse query & learn
    ]
    for op, ts, os_ in ops:
        med, p99 = _stats(ts)
        omed, _ = _stats(os_)
        rows.append((name, op, med, p99, omed, omed / med))
    return rows


WARMUP_SNIPPET = """
import time, numpy as np
t0 = time.perf_counter()
from mbi_cli.llr import LLR
m = LLR(4, 1, k=15, n_max=100)
for i in range(20):
    m.learn(np.random.rand(4), np.random.rand(1))
m.predict(np.random.rand(4)); m.predict(np.random.rand(3, 4))
print(time.perf_counter() - t0)
"""


def _warmup_times() -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        runs = []
        for _ in range(2):
            out = subprocess.run(
                [sys.executable, "-c", WARMUP_SNIPPET], env=env, capture_output=True,
                text=True, check=True, cwd=ROOT,
            )  # fmt: skip
            runs.append(float(out.stdout.strip().splitlines()[-1]))
    return runs[0], runs[1]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = p.parse_args(argv)
    reps = 2000 if args.quick else 10000
    orep = 50 if args.quick else 200
    rows = []
    rows += _scenario("pendulum", (2, 2, 10, 660), (4, 1, 15, 1000, 0.9), reps, orep)
    rows += _scenario("arm", (6, 6, 15, 200), (12, 3, 40, 1000, 0.95), reps, orep)
    big = 500 if args.quick else 2000
    rows += _scenario("n_max=1e4", None, (12, 3, 40, 10_000, 0.95), big, 10)
    rows += _scenario("n_max=1e5", None, (12, 3, 40, 100_000, 0.95), big // 4, 3)

    print(f"{'scenario':<11} {'operation':<16} {'median us':>10} {'p99 us':>10} "
          f"{'oracle us':>11} {'oracle/kernel':>14}  target")  # fmt: skip
    for name, op, med, p99, omed, ratio in rows:
        tgt = ""
        if op == "full step" and name in TARGETS:
            tm, tp = TARGETS[name]
            ok = med <= tm and (tp is None or p99 <= tp)
            tgt = f"median<={tm:g}" + (f", p99<={tp:g}" if tp else "") + (" ok" if ok else " MISS")
        print(f"{name:<11} {op:<16} {med:>10.1f} {p99:>10.1f} {omed:>11.1f} {ratio:>13.1f}x  {tgt}")
    cold, warm = _warmup_times()
    print(f"\nJIT warm-up in a fresh process: {cold:.2f} s with an empty cache, "
          f"{warm:.2f} s with the cache it left (import + first calls)")  # fmt: skip


if __name__ == "__main__":
    main()
