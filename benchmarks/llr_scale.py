"""Control steps on large LLR memories: the scan against the exact index, up to n_max = 1e6.

Run from the repository root::

    python benchmarks/llr_scale.py            # full run: 1e4, 1e5, 1e6 (~5 min on 2 cores)
    python benchmarks/llr_scale.py --quick    # 1e4 and 1e5, fewer steps (~1 min)
    python benchmarks/llr_scale.py --quick --repeats 2   # fewer, longer alternating blocks

The first run also generates 1e6 plant transitions per config (~2 min for the arm) and caches
them in ``$TMPDIR/mbi-llr-scale`` (``--data DIR`` to choose, ``--fresh`` to regenerate).

Every scenario runs a config's real settings (``configs/pendulum.yaml``: d = 4 inputs, k = 15,
one periodic angle; ``configs/edro.yaml``: d = 12, k = 40, guards on) with ``inverse.n_max``
set to the size, on data from real trajectories, as ``benchmarks/llr_latency.py`` does:

* the inverse memory is filled (``LLR.add``, relevance 0) with ``n_max`` transitions of the
  simulated plant driven by random held inputs, so the timed steps run on a full memory and
  every learning step evicts;
* the timed steps replay a recorded imitation run (the reference fitted to the config's
  demonstrations): one ``ControlStepper`` call per step -- reference query, inverse query and
  learning of the previous transition -- exactly as the loop runs it;
* "scan" is ``LLR(index="scan")``, "index" ``LLR(index="kdtree")`` (what ``"auto"``, the
  default, uses at these sizes), on the same memory and the same stream. Both are warmed
  (``warm_up()`` and untimed steps) before timing, then they take turns: the steps both run
  are cut into ``--repeats`` contiguous blocks, and block ``r`` runs on one, then on the other,
  the order reversed every block (``benchmarks/_alternate.py``), so a change of load on a
  shared machine hits both alike. "ratio" is the scan's median over the index's median,
  computed block by block: its median [min-max] over the blocks. The index is then timed
  alone over more steps (so that its rebuilds, every ~10 sqrt(n) steps, are in its p99 and
  max); "identical" compares every output of the steps both ran, and then the two memories
  slot by slot.

Tables:

1. **Full step vs memory size**: median, p99 and maximum of one control step (us), scan and
   index, the ratio of the medians block by block, the index's build time from scratch, and the
   issue's targets (arm at 1e6: median <= 3 ms and >= 10x the scan, p99 < 50 ms; arm at 1e5:
   median <= 0.5 ms).
2. **Where the index starts to pay** (the ``"auto"`` threshold): medians of both at small
   sizes, and what ``"auto"`` picks (``mbi_cli.llr.index.auto_threshold``).
3. **Paper sizes**: the configs' own n_max = 1000 memories left by imitation, where
   ``"auto"`` keeps the scan: ``ControlStepper`` against today's fused kernel called
   directly with the same arguments (no index dispatch), interleaved step by step on two
   copies (who goes first alternates step by step); the ratio kernel / stepper of the
   medians, over ``--repeats`` blocks of steps, must stay >= 0.95 (its median).
4. **Queries off the control stream** (arm): ``LLR.query_and_learn`` at held-out random
   plant transitions instead of the loop's states -- a harder case for the tree (the k-NN
   ball of a random 12-d point covers more of the memory). Scan and index alternate in blocks
   as in table 1.
5. **Memory at n_max = 1e6** (arm, d = 12): the model's arrays (samples and index) and the
   resident set of a fresh process that makes, fills and indexes it (``/proc/self/status``,
   VmRSS at each stage and the peak VmHWM; the sample arrays are touched only when filled,
   the index arrays when the model is made).

Tables 1, 2 and 4 give the ratio as median [min-max] over the blocks; the usable CPUs and the
load average are printed at start and end.
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import _alternate as alt  # noqa: E402
import llr_latency as lat  # noqa: E402  (recorded runs and plant data, as that benchmark has them)

from mbi_cli.config import load_config  # noqa: E402
from mbi_cli.imitation.models import new_inverse  # noqa: E402
from mbi_cli.llr import LLR, ControlStepper, kernels, warm_up  # noqa: E402
from mbi_cli.llr import index as kdindex  # noqa: E402

CONFIGS = {"pendulum": "configs/pendulum.yaml", "arm": "configs/edro.yaml"}
WARM = lat.WARM_STEPS


def _data(name: str, n: int, where: Path, fresh: bool) -> tuple[np.ndarray, np.ndarray, Path]:
    """``n`` plant transitions of a config and the file that caches them (its key: the
    config's plant and system settings and the excitation amplitude)."""
    cfg = load_config(CONFIGS[name])
    what = repr((cfg.plant, cfg.system, cfg.inverse.bootstrap.amplitude))
    path = where / f"{name}-{n}-{hashlib.sha1(what.encode()).hexdigest()[:10]}.npz"
    if path.exists() and not fresh:
        with np.load(path) as f:
            return f["X"], f["Y"], path
    t0 = time.perf_counter()
    X, Y = lat._excited_transitions(cfg, n, seed=2)
    where.mkdir(parents=True, exist_ok=True)
    np.savez(path, X=X, Y=Y)
    print(f"  (generated {n} {name} transitions in {time.perf_counter() - t0:.0f} s: {path})")
    return X, Y, path


def _stats(ns) -> tuple[float, float, float]:
    a = np.asarray(ns, dtype=float) / 1e3
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


def _inverse(name: str, n_max: int, index: str) -> LLR:
    cfg = load_config(CONFIGS[name], [f"inverse.n_max={n_max}"])
    return LLR(**{**new_inverse(cfg).hyperparameters(), "index": index})


def _run(stepper: ControlStepper, stream, outs: list | None):
    pc = time.perf_counter_ns
    ts = []
    for st in stream:
        t0 = pc()
        r = stepper(st.s, st.prev_s, st.prev_u)
        ts.append(pc() - t0)
        if outs is not None:
            outs.append(r)
    return ts


def _same(a: LLR, b: LLR) -> bool:
    return all(
        np.array_equal(getattr(a, f), getattr(b, f))
        for f in ("ids", "inputs", "outputs", "relevance")
    )


def _race(run_a, run_b, steps, repeats):
    """Steps ``steps`` run on two sides in turns, block by block (:func:`alt.alternate`);
    ``run_x(part)`` runs one block on a side and returns its per-step ns. Returns both sides'
    per-step ns, in step order, and the ratio of their medians (a / b) block by block."""
    parts = [steps[b] for b in alt.blocks(len(steps), repeats)]
    res = alt.alternate(
        {"a": alt.stepper(parts, run_a), "b": alt.stepper(parts, run_b)}, len(parts), warm=False
    )
    ts_a, ts_b = ([t for smp in res[k] for t in smp.value] for k in "ab")
    meds = {k: [np.median(smp.value) for smp in res[k]] for k in "ab"}
    return ts_a, ts_b, alt.ratios(meds["a"], meds["b"])


def scale_row(name, n_max, data, ref, stream, scan_steps, index_steps, repeats):
    """One row of table 1: (name, n_max, scan stats, index stats, ratios, build s, identical,
    builds, scan steps, index steps)."""
    X, Y = data
    scan = _inverse(name, n_max, "scan").add(X[:n_max], Y[:n_max])
    tree = _inverse(name, n_max, "kdtree").add(X[:n_max], Y[:n_max])
    t0 = time.perf_counter()
    tree._ix()
    build = time.perf_counter() - t0
    s_scan, s_tree = ControlStepper(ref, scan), ControlStepper(ref, tree)
    _run(s_scan, stream[:WARM], None)
    _run(s_tree, stream[:WARM], None)
    timed = stream[WARM:]
    out_scan, out_tree = [], []
    builds0 = int(tree._index[0][kdindex.ST_BUILDS])
    t_scan, t_tree, ratio = _race(
        lambda part, s=s_scan: _run(s, part, out_scan),  # bound: freed after the race
        lambda part: _run(s_tree, part, out_tree),
        timed[:scan_steps],
        repeats,
    )
    same = _same(scan, tree) and all(
        all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
        for a, b in zip(out_scan, out_tree, strict=True)
    )
    del scan, s_scan
    t_tree += _run(s_tree, timed[scan_steps:index_steps], None)
    builds = int(tree._index[0][kdindex.ST_BUILDS]) - builds0
    return (
        name,
        n_max,
        _stats(t_scan),
        _stats(t_tree),
        alt.spread(ratio),
        build,
        same,
        builds,
        len(t_scan),
        len(t_tree),
    )


def crossover_row(name, n_max, data, ref, stream, steps, repeats):
    X, Y = data
    steppers = []
    for index in ("scan", "kdtree"):
        s = ControlStepper(ref, _inverse(name, n_max, index).add(X[:n_max], Y[:n_max]))
        _run(s, stream[:WARM], None)
        steppers.append(s)
    t_scan, t_tree, ratio = _race(
        *(lambda part, s=s: _run(s, part, None) for s in steppers),
        stream[WARM : WARM + steps],
        repeats,
    )
    d = 4 if name == "pendulum" else 12
    auto = "index" if n_max >= kdindex.auto_threshold(d) else "scan"
    return name, n_max, _stats(t_scan), _stats(t_tree), alt.spread(ratio), auto


def _today(stepper: ControlStepper, s, prev_s, prev_u):
    """ControlStepper's call as it was before the index: checks, then the fused kernel."""
    ref, inv = stepper.reference, stepper.inverse
    if ref._n == 0 or inv._n == 0:
        raise RuntimeError("empty")
    if s.shape != stepper._shape or (prev_s is not None and prev_s.shape != stepper._shape):
        raise ValueError("shape")
    learn = prev_s is not None
    if learn:
        ua = np.asarray(prev_u, dtype=float)
        if ua.shape != (stepper._m,):
            raise ValueError("shape")
    else:
        prev_s, ua = s, stepper._zero_u
    desired = np.empty(stepper._d)
    u = np.empty(stepper._m)
    info = inv._info
    n = kernels.control_step(
        ref._X, ref._Y, ref._ids, ref._n, ref._wp, ref._hp, ref._buf2, inv._X, inv._Y,
        inv._eps, inv._ids, inv._n, inv._wp, inv._hp, inv._buf2, s, prev_s, ua, learn,
        inv._next_id, info, stepper._ds, desired, u,
    )  # fmt: skip
    if learn:
        inv._n = n
        inv._next_id += 1
    return desired, u, info[5] == 1.0, info[4] == 1.0


def paper_row(name, learned, steps, repeats):
    ref, inv, stream = learned
    a, b = lat._copy(inv), lat._copy(inv)
    new, old = ControlStepper(ref, a), ControlStepper(ref, b)
    pc = time.perf_counter_ns
    t_new, t_old = [], []
    same = True
    for i, st in enumerate(stream[: steps + WARM]):
        # alternate who goes first: the second call finds the shared reference memory hot
        if i % 2:
            t0 = pc()
            r1 = new(st.s, st.prev_s, st.prev_u)
            t1 = pc()
            r2 = _today(old, st.s, st.prev_s, st.prev_u)
            t2 = pc()
            dn, do = t1 - t0, t2 - t1
        else:
            t0 = pc()
            r2 = _today(old, st.s, st.prev_s, st.prev_u)
            t1 = pc()
            r1 = new(st.s, st.prev_s, st.prev_u)
            t2 = pc()
            dn, do = t2 - t1, t1 - t0
        if i >= WARM:
            t_new.append(dn)
            t_old.append(do)
        same = same and all(np.array_equal(x, y) for x, y in zip(r1, r2, strict=True))
    ratio = alt.ratios(*([np.median(t[b]) for b in alt.blocks(len(t), repeats)]
                         for t in (np.asarray(t_old), np.asarray(t_new))))  # fmt: skip
    return (name, len(inv), _stats(t_old), _stats(t_new), alt.spread(ratio),
            same and _same(a, b), a._index is None)  # fmt: skip


def random_row(n_max, data, held, scan_steps, index_steps, repeats):
    X, Y = data
    Xh, Yh = held
    models = []
    for index in ("scan", "kdtree"):
        m = _inverse("arm", n_max, index).add(X[:n_max], Y[:n_max])
        m._ix()
        for i in range(WARM):
            m.query_and_learn(Xh[i + 1], Xh[i], Yh[i])
        models.append(m)

    def run(m: LLR, steps) -> list[int]:
        pc = time.perf_counter_ns
        ts = []
        for i in steps:
            t0 = pc()
            m.query_and_learn(Xh[i + 1], Xh[i], Yh[i])
            ts.append(pc() - t0)
        return ts

    t_scan, t_tree, ratio = _race(
        *(lambda part, m=m: run(m, part) for m in models),
        range(WARM, WARM + scan_steps),
        repeats,
    )
    t_tree += run(models[1], range(WARM + scan_steps, WARM + index_steps))
    return n_max, _stats(t_scan), _stats(t_tree), alt.spread(ratio)


MEMORY_SNIPPET = """
import sys, numpy as np
sys.path.insert(0, {root!r})
sys.path.insert(0, {bench!r})
import llr_scale as S
from mbi_cli.llr import index as kdindex
def rss():
    f = dict(l.split(':', 1) for l in open('/proc/self/status') if ':' in l)
    return int(f['VmRSS'].split()[0]) / 1024, int(f['VmHWM'].split()[0]) / 1024
with np.load({path!r}) as f:
    X, Y = f['X'], f['Y']
r0 = rss()[0]
m = S._inverse('arm', {n}, 'kdtree')
r1 = rss()[0]
m.add(X, Y)
r2 = rss()[0]
m._ix()
r3, hwm = rss()
arrays = sum(a.nbytes for a in (m._X, m._Y, m._eps, m._ids, m._buf2)) / 2**20
print(arrays, kdindex.nbytes(m._index) / 2**20, r0, r1, r2, r3, hwm)
"""


def memory_row(n, path: Path) -> tuple[float, ...]:
    code = MEMORY_SNIPPET.format(root=str(ROOT), bench=str(ROOT / "benchmarks"), path=str(path),
                                 n=n)  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)  # fmt: skip
    return tuple(float(v) for v in out.stdout.split())


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="1e4 and 1e5 only, fewer steps")
    p.add_argument("--data", type=Path, default=Path(tempfile.gettempdir()) / "mbi-llr-scale",
                   help="cache of generated plant transitions")  # fmt: skip
    p.add_argument("--fresh", action="store_true", help="regenerate the plant transitions")
    p.add_argument("--repeats", type=int, default=4,
                   help="alternating blocks of steps per comparison (default 4)")  # fmt: skip
    args = p.parse_args(argv)
    print(alt.machine("start"))
    sizes = [10_000, 100_000] if args.quick else [10_000, 100_000, 1_000_000]
    index_steps = 4000 if args.quick else 20000
    scan_steps = {10_000: 2000, 100_000: 500, 1_000_000: 200}
    if args.quick:
        scan_steps = {10_000: 1000, 100_000: 200}
    small = [1000, 2000, 5000, 10_000, 20_000]
    paper_steps = 2000 if args.quick else 10_000
    warm_up()

    print("Data: per config, the largest memory's plant transitions (smaller memories are its "
          "first n_max) and one recorded imitation run:")  # fmt: skip
    data, refs, streams, learned, paths = {}, {}, {}, {}, {}
    for name in CONFIGS:
        *data[name], paths[name] = _data(name, sizes[-1], args.data, args.fresh)
        learned[name] = lat._learned(CONFIGS[name], index_steps + WARM)
        ref, _, stream = learned[name]
        refs[name], streams[name] = ref, stream
        print(f"  {name}: {len(data[name][0])} transitions, reference of {len(ref)} "
              f"demonstrated transitions, {len(stream)} recorded steps")  # fmt: skip

    rows = []
    for n in sizes:
        for name in CONFIGS:
            rows.append(scale_row(name, n, data[name], refs[name], streams[name],
                                  scan_steps[n], index_steps, args.repeats))  # fmt: skip
    print("\n1. Full control step (ControlStepper) vs memory size, us; ratio = scan median / "
          f"index median per block, median [min-max] over {args.repeats} alternating "
          "blocks")  # fmt: skip
    print(f"{'scenario':<9} {'n_max':>9} {'scan med':>9} {'p99':>8} {'max':>8}  {'index med':>9} "
          f"{'p99':>8} {'max':>8} {'ratio':>18} {'build s':>8} {'rebuilds':>8} "
          f"{'steps s/i':>11} {'identical':>9}  target")  # fmt: skip
    for name, n, (sm, sp, sx), (im, ip, ix), ratio, build, same, builds, ns, ni in rows:
        tgt = ""
        if name == "arm" and n == 1_000_000:
            ok = im <= 3000 and ratio.median >= 10 and ip < 50_000
            tgt = "median<=3ms, >=10x, p99<50ms " + ("ok" if ok else "MISS")
        elif name == "arm" and n == 100_000:
            tgt = "median<=0.5ms " + ("ok" if im <= 500 else "MISS")
        print(f"{name:<9} {n:>9.0e} {sm:>9.1f} {sp:>8.1f} {sx:>8.1f}  {im:>9.1f} {ip:>8.1f} "
              f"{ix:>8.1f} {f'{ratio:.1f}x':>18} {build:>8.2f} {builds:>8} {f'{ns}/{ni}':>11} "
              f"{'yes' if same else 'NO':>9}  {tgt}")  # fmt: skip

    print("\n2. Where the index starts to pay: full step medians (us), 2000 steps each, in "
          f"{args.repeats} alternating blocks; ratio per block, median [min-max]")  # fmt: skip
    print(f"{'scenario':<9} {'n_max':>7} {'scan':>8} {'index':>8} {'ratio':>20}  auto picks")
    for n in small:
        for name in CONFIGS:
            nm, n_, sc, ix, ratio, auto = crossover_row(
                name, n, data[name], refs[name], streams[name], 2000, args.repeats
            )
            print(f"{nm:<9} {n_:>7} {sc[0]:>8.1f} {ix[0]:>8.1f} {f'{ratio:.2f}x':>20}  {auto}")
    print(f"  auto_threshold(d): d=4 -> {kdindex.auto_threshold(4)}, d=12 -> "
          f"{kdindex.auto_threshold(12)} samples")  # fmt: skip

    print("\n3. Paper sizes (the configs' n_max = 1000, memories left by imitation): today's "
          "fused kernel called directly vs ControlStepper, interleaved step by step, us; "
          f"kernel/stepper per block of steps, median [min-max] over {args.repeats}")  # fmt: skip
    print(f"{'scenario':<9} {'n':>5} {'kernel med':>10} {'p99':>7}  {'stepper med':>11} "
          f"{'p99':>7} {'kernel/stepper':>20} {'identical':>9} {'scan':>5}")  # fmt: skip
    for name in CONFIGS:
        nm, n, (om, op, _), (nmed, np99, _), ratio, same, scan = paper_row(
            name, learned[name], paper_steps, args.repeats
        )
        ok = "ok" if ratio.median >= 0.95 else "MISS"
        print(f"{nm:<9} {n:>5} {om:>10.1f} {op:>7.1f}  {nmed:>11.1f} {np99:>7.1f} "
              f"{f'{ratio:.2f}x':>20} {'yes' if same else 'NO':>9} {str(scan):>5}  "
              f">=0.95 {ok}")  # fmt: skip

    print("\n4. Queries off the control stream (arm, LLR.query_and_learn at held-out random "
          f"plant transitions), us; ratio per block, median [min-max] over "
          f"{args.repeats}")  # fmt: skip
    held = lat._excited_transitions(load_config(CONFIGS["arm"]), 3000, seed=5)
    print(f"{'n_max':>9} {'scan med':>9} {'p99':>8}  {'index med':>9} {'p99':>8} {'ratio':>18}")
    for n in sizes[1:]:
        n_, (sm, sp, _), (im, ip, _), ratio = random_row(
            n, data["arm"], held, 100 if n < 1e6 else 30, 2000, args.repeats
        )
        print(f"{n_:>9.0e} {sm:>9.1f} {sp:>8.1f}  {im:>9.1f} {ip:>8.1f} {f'{ratio:.1f}x':>18}")

    n = sizes[-1]
    arrays, ix_mb, r0, r1, r2, r3, hwm = memory_row(n, paths["arm"])
    print(f"\n5. Memory at n_max = {n:.0e} (arm, d = 12, a fresh process): sample arrays "
          f"{arrays:.0f} MiB, index {ix_mb:.0f} MiB; RSS {r0:.0f} MiB with the data loaded, "
          f"{r1:.0f} MiB with the model made (index arrays allocated and touched), {r2:.0f} "
          f"MiB with the memory filled, {r3:.0f} MiB with the index built (peak {hwm:.0f} "
          "MiB)")  # fmt: skip
    print(alt.machine("end"))


if __name__ == "__main__":
    main()
