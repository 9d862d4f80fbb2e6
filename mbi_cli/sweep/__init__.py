"""Parameter sweeps: independent runs over a grid of config values x seeds, in parallel.

``mbi sweep CONFIG --grid inverse.k=10,15,20 --seeds 0-9`` is :func:`sweep`. Each run is the
whole product (record -> fit-reference -> imitate -> evaluate, as ``mbi run`` without plots)
with the config of its grid point and seed:

- **Grid.** ``--grid key=v1,v2,...`` (repeatable): a cartesian product over the keys, in the
  order given; values are read like ``--set`` values (YAML scalars, or lists in brackets:
  ``--grid reference.weights=[1,0.1],[1,0.2]``; commas inside brackets or quotes do not split).
- **Seeds.** ``--seeds A-B`` (inclusive; also ``3`` or ``0-4,7``): a run's seed sets
  ``teacher.seed`` (the demonstrations) and ``run.seed`` (initial states and bootstrap inputs),
  so seeds repeat the whole experiment, demonstrations included; other seeds in the config
  (``inverse.bootstrap.seed``, ...) stay as configured. A run is deterministic given its seed.
- **Files.** ``OUT/runs/<name>/`` per run (``demos.h5``, ``reference.h5``, ``inverse.h5``,
  ``run.h5`` and ``evaluation.json``, the last written last); ``<name>`` is the grid values and
  seed (readable) plus a hash of them (unique). ``OUT/sweep.h5``: the results table and summary.
- **Resuming.** A run whose ``evaluation.json`` exists, says ``status: ok`` and holds the same
  config (YAML text) as the run would now have is skipped; any other is run again from the
  start (a partial one, a failed one, or one whose config changed, e.g. after editing CONFIG).
- **Engines.** ``local`` (default): a process pool on this machine, each worker forked from
  Python's fork server, which has loaded the imports and the kernels once
  (:mod:`mbi_cli.sweep.preload`; 'spawn' where there is no fork server: each worker then loads
  them itself, from numba's on-disk cache); every worker runs numba and BLAS single-threaded
  with the sweep's environment and folder. ``dask``: the same runs as tasks on a Dask
  cluster (the optional extra ``pip install 'mbi-cli[cluster]'``); ``scheduler=ADDRESS`` uses
  a running one, whose workers must see ``OUT`` at the same path (a shared file system), else
  a ``LocalCluster`` of ``workers`` processes is started for the sweep. Both give the same
  table.
- **Interruption.** SIGINT/SIGTERM cancel the runs not started, terminate the running ones
  (their folders are redone on resume), write the table of the finished runs and return with
  ``interrupted`` set (``mbi sweep`` exits 130). On a remote Dask cluster, runs already started
  are let finish there (Dask cannot stop a running task); they are found on resume.
- **Workers die with the sweep.** A local worker whose sweep process is gone (SIGKILL, the OOM
  killer) stops its run as SIGTERM does (at the next step: zero sent to a rig, its files
  saved, no record: the run is redone on resume) and takes no other: on Linux the kernel
  tells it at once (``prctl(PR_SET_PDEATHSIG)``); everywhere a thread in each worker watches
  its parent's pid (every 0.2 s) and ends the worker once its run has saved (at most 600 s).

The table (``sweep.h5``, kind ``sweep``): group ``runs``, one row per finished run (ok or
failed), in grid order, columns ``run`` (folder name), one column per grid key,
``seed``, ``status``, ``success_rate``, ``n_success``, ``n_judged`` (episodes with a verdict:
not those that started in their success band), ``median_time_to_success_s``,
``tracking_rmse.<state>`` per state, ``final_memory_size``, ``n_steps``, ``episodes``,
``wall_s``, ``error``. Missing numbers are NaN (floats) or -1 (integer columns). Group
``summary``: one row per grid point, the grid values, ``n_ok``, ``n_failed``, and for each of
``success_rate``, ``median_time_to_success_s``, ``tracking_rmse.<state>``,
``final_memory_size`` and ``wall_s``: ``<metric>.mean``, ``.ci_low``, ``.ci_high`` (95 %
confidence interval of the mean over seeds, Student's t; NaN with fewer than 2 values; for
``success_rate`` the pooled rate, successes over judged episodes of all the point's runs, with
Wilson's score interval, which stays within [0, 1]) and ``.n`` (runs with a value: a run
without success has no time to success). Each group's
attribute ``columns`` (JSON) maps the column names, in order, to their types: numbers are
datasets (``<f8``, ``<i8``; ``bool`` grid values stored as 0/1 int8, all with Fletcher-32
checksums), text columns (``str``: run, status, error, text grid values) are h5py string
arrays in the group's attribute of that name (HDF5 filters, checksums included, do not apply
to variable-length strings, and mbi's reader accepts only numbers in datasets).

With pandas, in one line (:func:`read_table`: numpy columns, text as str, bools as bool)::

    import pandas as pd
    from mbi_cli.sweep import read_table

    runs = pd.DataFrame(read_table("OUT/sweep.h5")[0])  # [1]: the summary

For any other tool, ``mbi export OUT/sweep.h5 --out runs.csv`` (or ``.parquet``; ``--table
summary``) writes it as CSV (see :mod:`mbi_cli.sweep.tables`). Without mbi, with h5py::

    import json, h5py, pandas as pd
    with h5py.File("OUT/sweep.h5") as f:
        g = f["runs"]  # or f["summary"]
        df = pd.DataFrame({k: g.attrs[k] if kind == "str" else g[k][()]
                           for k, kind in json.loads(g.attrs["columns"]).items()})
"""

from __future__ import annotations

# Only the standard library (and light mbi modules) at module level: a worker process imports
# this module before its initializer limits numba's and BLAS's threads, which they read once,
# on their own import.
import contextlib
import hashlib
import itertools
import json
import math
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mbi_cli import signals
from mbi_cli.errors import ConfigError, DataFormatError, InputError, MbiError

__all__ = [
    "ENGINES",
    "check_engine",
    "GridAxis",
    "SweepProgress",
    "SweepResult",
    "parse_grid",
    "parse_seeds",
    "plan_runs",
    "read_table",
    "summary_table",
    "sweep",
]

#: Engines :func:`sweep` runs on.
ENGINES = ("local", "dask")

#: Most runs one sweep may plan (grid points x seeds).
MAX_RUNS = 10_000

#: The record a finished run leaves in its folder, written last.
RECORD_NAME = "evaluation.json"

#: Version of the ``evaluation.json`` layout.
RECORD_VERSION = 1

#: Thread limits of a worker: runs are parallel across processes, not within one.
_THREAD_ENV = {
    "NUMBA_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
_SEED_KEYS = ("run.seed", "teacher.seed")
_RUN_FILES = ("demos", "reference", "inverse", "run")


# -- options -------------------------------------------------------------------------------


@dataclass(frozen=True)
class GridAxis:
    """One ``--grid`` key and its values.

    Attributes
    ----------
    key : str
        Dotted config key, e.g. ``"inverse.k"``.
    raw : tuple of str
        The values as written (what a ``--set key=raw`` override gets).
    values : tuple
        The values as parsed (YAML scalars or lists).
    """

    key: str
    raw: tuple[str, ...]
    values: tuple[Any, ...]


def _split_values(text: str, spec: str) -> list[str]:
    """Split on commas outside brackets and quotes."""
    parts, depth, quote, start = [], 0, None, 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
            if depth < 0:
                break
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    if quote or depth != 0:
        raise InputError(f"--grid {spec}: unbalanced brackets or quotes in the values")
    parts.append(text[start:])
    return [p.strip() for p in parts]


def _parse_axis(spec: str) -> GridAxis:
    from mbi_cli.config import parse_override

    example = "e.g. --grid inverse.k=10,15,20"
    if not isinstance(spec, str):
        raise InputError(f"--grid: expected key=v1,v2,... as a string, got {spec!r}")
    key, sep, text = spec.partition("=")
    key = key.strip()
    if not sep or not key:
        raise InputError(f"--grid {spec}: expected key=v1,v2,..., {example}")
    if not _KEY.fullmatch(key):
        raise InputError(f"--grid {spec}: {key!r} is not a dotted config key, {example}")
    if key in _SEED_KEYS:
        raise InputError(f"--grid {spec}: {key} is set by --seeds (each run's seed)")
    if not text.strip():
        raise InputError(f"--grid {spec}: no values after '=', {example}")
    raw = _split_values(text, spec)
    values: list[Any] = []
    for i, r in enumerate(raw, 1):
        if not r:
            raise InputError(f"--grid {spec}: value {i} is empty (expected key=v1,v2,...)")
        try:
            values.append(parse_override(f"{key}={r}")[1])
        except ConfigError as exc:
            msg = str(exc).replace(f"--set {key}={r}", f"--grid {key}: value {r!r}", 1)
            raise InputError(msg) from None
    for i, v in enumerate(values):
        if any(_canonical(v) == _canonical(w) for w in values[:i]):
            raise InputError(f"--grid {spec}: value {raw[i]!r} is given twice")
    return GridAxis(key, tuple(raw), tuple(values))


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def parse_grid(specs: Sequence[str] | Mapping[str, Sequence[Any]] | None) -> list[GridAxis]:
    """The grid of a sweep from ``--grid`` options, or from a mapping key -> values.

    Parameters
    ----------
    specs : sequence of str, or mapping
        ``["inverse.k=10,15,20", "reference.k=5,10"]``; or ``{"inverse.k": [10, 15, 20]}``
        (values as Python objects, written as JSON, which YAML reads back). None or empty:
        a single grid point (only the seeds vary).

    Returns
    -------
    list of GridAxis
        In the order given; the runs are their cartesian product.

    Raises
    ------
    InputError
        A malformed option (no ``=``, no or empty values, unbalanced brackets, a value given
        twice), a key given twice, or a seed key (``run.seed``, ``teacher.seed``: ``--seeds``
        sets them). The message names the ``--grid`` option and what was expected.
    """
    if specs is None:
        return []
    if isinstance(specs, str):
        specs = [specs]
    if isinstance(specs, Mapping):
        items = []
        for key, vals in specs.items():
            if isinstance(vals, str) or not isinstance(vals, Iterable):
                raise InputError(f"grid[{key!r}]: expected a list of values, got {vals!r}")
            items.append(f"{key}=" + ",".join(json.dumps(v) for v in vals))
        specs = items
    axes: list[GridAxis] = []
    for spec in specs:
        axis = _parse_axis(spec)
        if any(a.key == axis.key for a in axes):
            raise InputError(
                f"--grid {axis.key}: given twice; put all its values in one "
                f"--grid {axis.key}=v1,v2,..."
            )
        axes.append(axis)
    return axes


def parse_seeds(seeds: str | int | Iterable[int]) -> list[int]:
    """The seeds of a sweep: ``"0-9"`` (inclusive), ``"3"``, ``"0-4,7"``, or integers.

    Raises
    ------
    InputError
        Not of that form, a range that ends before it starts, a seed given twice, or no seed.
    """
    shown = seeds if isinstance(seeds, str) else repr(seeds)
    expected = "expected A-B (inclusive, e.g. 0-9), one seed, or a comma list of those"
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        seeds = [seeds]
    if isinstance(seeds, str):
        out: list[int] = []
        for part in seeds.split(","):
            part = part.strip()
            m = re.fullmatch(r"(\d{1,18})(?:\s*-\s*(\d{1,18}))?", part)
            if not m:
                raise InputError(f"--seeds {shown}: {expected}; got {part!r}")
            a = int(m.group(1))
            b = a if m.group(2) is None else int(m.group(2))
            if b < a:
                raise InputError(f"--seeds {shown}: {part} ends before it starts ({b} < {a})")
            if b - a >= MAX_RUNS:
                raise InputError(f"--seeds {shown}: {part}: more than {MAX_RUNS} seeds")
            out += range(a, b + 1)
    else:
        try:
            given = list(seeds)
            out = [int(s) for s in given if not isinstance(s, bool) and int(s) == s]
            if len(out) != len(given) or any(s < 0 for s in out):
                raise ValueError
        except (TypeError, ValueError):
            raise InputError(f"seeds: {expected}, or integers >= 0; got {shown}") from None
    if not out:
        raise InputError(f"--seeds {shown}: no seed; {expected}")
    dup = next((s for i, s in enumerate(out) if s in out[:i]), None)
    if dup is not None:
        raise InputError(f"--seeds {shown}: seed {dup} is given twice")
    return out


def check_engine(engine: str, workers: int | None, scheduler: str | None) -> None:
    """Check ``--engine``, ``--workers`` and ``--scheduler``; raise InputError naming the option."""
    if engine == "ray":
        raise InputError(
            "--engine ray: not available; for a cluster use --engine dask "
            "(pip install 'mbi-cli[cluster]'), on one machine --engine local"
        )
    if engine not in ENGINES:
        raise InputError(f"--engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise InputError(f"--workers: expected an integer >= 1, got {workers!r}")
    if scheduler is not None and engine != "dask":
        raise InputError(f"--scheduler {scheduler}: only with --engine dask")


def _default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


# -- the plan ------------------------------------------------------------------------------


def _slug(params: list[tuple[str, str]], seed: int) -> str:
    text = "_".join(f"{k}={v}" for k, v in params) + ("_" if params else "") + f"seed={seed}"
    text = re.sub(r"[^A-Za-z0-9._=+-]+", "-", text)
    return text[:100]


def plan_runs(
    config_path: str | os.PathLike,
    grid: Sequence[GridAxis],
    seeds: Sequence[int],
    overrides: Sequence[str] = (),
    runs_dir: str | os.PathLike = "runs",
) -> tuple[list[dict], str]:
    """The runs of a sweep, each with its config resolved and validated (none is started).

    Returns
    -------
    (runs, base_yaml)
        ``runs``: one dict per run in grid order (the last key fastest, then the seeds):
        ``name``, ``folder``, ``params`` (key -> value), ``raw`` (key -> text), ``seed``,
        ``overrides`` (all ``--set`` texts of the run), ``config_yaml``, ``source``.
        ``base_yaml``: the config without grid values and seeds.

    Raises
    ------
    ConfigError
        The config, a ``--set``, a grid value or a combination is invalid; the message names
        the ``--grid`` value or the run.
    InputError
        More than ``MAX_RUNS`` runs, or ``--set`` of a key that ``--seeds`` or ``--grid`` sets.
    """
    from mbi_cli.config import load_config, parse_override

    overrides = list(overrides)
    keys = {a.key for a in grid}
    for item in overrides:
        key = ".".join(parse_override(item)[0])
        if key in _SEED_KEYS:
            raise InputError(f"--set {item}: {key} is set by --seeds (each run's seed)")
        if key in keys:
            raise InputError(f"--set {item}: {key} is also swept by --grid; give it once")
    n_runs = math.prod(len(a.raw) for a in grid) * len(seeds)
    if n_runs > MAX_RUNS:
        raise InputError(f"--grid x --seeds: {n_runs} runs, expected at most {MAX_RUNS}")
    base = load_config(config_path, overrides)
    seed_keys = ["run.seed"] + (["teacher.seed"] if hasattr(base.teacher, "seed") else [])
    for axis in grid:  # one value at a time: its error names it
        for raw in axis.raw:
            try:
                load_config(config_path, [*overrides, f"{axis.key}={raw}"])
            except ConfigError as exc:
                msg = str(exc).replace(f"--set {axis.key}={raw}", f"--grid {axis.key}={raw}")
                raise ConfigError(msg) from None
    runs = []
    folder = Path(runs_dir)
    for point in itertools.product(*[range(len(a.raw)) for a in grid]):
        raw = [(a.key, a.raw[i]) for a, i in zip(grid, point, strict=True)]
        params = {a.key: a.values[i] for a, i in zip(grid, point, strict=True)}
        for seed in seeds:
            sets = [*overrides, *(f"{k}={v}" for k, v in raw)]
            sets += [f"{k}={seed}" for k in seed_keys]
            label = ", ".join([*(f"{k}={v}" for k, v in raw), f"seed {seed}"])
            try:
                cfg = load_config(config_path, sets)
            except ConfigError as exc:
                raise ConfigError(f"sweep run {label}: {exc}") from None
            ident = _canonical([[k, _canonical(params[k])] for k, _ in raw] + [seed])
            digest = hashlib.sha256(ident.encode()).hexdigest()[:10]
            name = f"{_slug(raw, seed)}-{digest}"
            runs.append(
                {
                    "name": name,
                    "folder": str(folder / name),
                    "params": params,
                    "raw": dict(raw),
                    "seed": int(seed),
                    "overrides": sets,
                    "config_yaml": cfg.to_yaml(),
                    "source": f"{config_path} (sweep run {label})",
                }
            )
    return runs, base.to_yaml()


# -- one run (in a worker) -----------------------------------------------------------------


def _limit_threads() -> None:
    """One thread each for numba and BLAS (read when they are imported, after this)."""
    os.environ.update(_THREAD_ENV)


def _init_worker(
    parent: int | None = None, env: dict[str, str] | None = None, cwd: str | None = None
) -> None:
    """Initializer of a local worker process; ``parent``: the sweep's pid (the worker dies
    with it); ``env``, ``cwd``: the sweep's environment and folder now (a worker forked from
    the fork server has the server's, from its start)."""
    import signal

    if env is not None:
        os.environ.clear()
        os.environ.update(env)
    if cwd is not None:
        os.chdir(cwd)
    _limit_threads()
    # a terminal's Ctrl-C reaches the whole process group: the sweep (the parent) decides,
    # and stops its workers itself
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent is not None:
        # forked by the fork server, the worker's parent is the server, which lives on
        # while its workers do (they hold its pipe): the sweep's own pid is watched
        die_with_parent(parent)


#: How often a worker looks whether its sweep is still there, and how long an orphaned
#: worker's run may take to stop and save before the worker ends regardless, seconds.
_WATCH_S = 0.2
_ORPHAN_GRACE_S = 600.0  # a log of thousands of episodes takes tens of s to save under load

_parent_pid: list = []  # the sweep's pid, and whether it is this worker's parent (or empty)
_in_run: list[str] = []  # the run this worker is executing (empty: waiting for one)


def die_with_parent(parent: int, *, pdeathsig: bool = True) -> None:
    """End this process when the process ``parent`` is gone (call it first in a worker).

    The run in progress is stopped as SIGTERM stops it (the imitation loop at its next step,
    files saved), then the process ends (:func:`os._exit`) within ``_ORPHAN_GRACE_S``; a
    run that starts afterwards ends the process at once (:func:`_execute`). When ``parent``
    is this process's parent, Linux delivers SIGTERM as it dies (``prctl(PR_SET_PDEATHSIG)``,
    ``pdeathsig``); a daemon thread watching it does the same everywhere (also when it died
    before this call): :func:`os.getppid` for the parent, the pid itself (``os.kill(pid, 0)``)
    for another process, such as the sweep of a worker that the fork server forked.
    """
    import signal
    import sys
    import threading

    was_parent = os.getppid() == int(parent)
    _parent_pid[:] = [int(parent), was_parent]
    if pdeathsig and was_parent and sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            pr_set_pdeathsig = 1
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)
    threading.Thread(
        target=_watch_parent, args=(int(parent), was_parent), daemon=True, name="mbi-watch-sweep"
    ).start()


def _gone(pid: int, was_parent: bool) -> bool:
    """Whether the process ``pid`` (this one's parent when ``was_parent``) has ended."""
    if was_parent:
        return os.getppid() != pid
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # exists, but not ours to signal
        return False
    try:  # a killed sweep its own parent has not reaped yet is a zombie: gone all the same
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except (OSError, IndexError):  # no /proc (macOS): the pid alone says
        return False


def _orphaned() -> bool:
    return bool(_parent_pid) and _gone(*_parent_pid)


def _watch_parent(parent: int, was_parent: bool) -> None:
    import signal

    while not _gone(parent, was_parent):
        time.sleep(_WATCH_S)
    # the sweep is gone: nobody takes this worker's results. Stop the run as SIGTERM does
    # (a rig gets zero volts), then end, whatever the run does
    with contextlib.suppress(OSError):
        os.kill(os.getpid(), signal.SIGTERM)
    # once the run in progress has saved (or at once when there is none) the worker ends:
    # its pool would wait for a next task forever
    deadline = time.monotonic() + _ORPHAN_GRACE_S
    while _in_run and time.monotonic() < deadline:
        time.sleep(_WATCH_S)
    os._exit(1)


def _write_record(path: Path, record: dict) -> None:
    from mbi_cli.storage.outputs import write_atomic

    data = json.dumps(record, indent=1, default=str).encode()
    write_atomic(path, data, "sweep run record")


def _execute(task: dict) -> dict:
    """Run one sweep run into its folder and write its record; return the record.

    Runs in a worker process (or a Dask worker). A failure is a record with
    ``status: failed`` and the message; an interrupted imitation leaves no record (redone).
    """
    if _orphaned():  # the sweep died: a queued run must not start (nobody would take it)
        os._exit(1)
    _in_run[:] = [task["name"]]
    try:
        return _execute_run(task)
    finally:
        _in_run.clear()


def _execute_run(task: dict) -> dict:
    _limit_threads()
    from mbi_cli import pipeline
    from mbi_cli.config import config_from_yaml_text
    from mbi_cli.storage.outputs import check_folder, claim_outputs

    t0 = time.perf_counter()
    folder = Path(task["folder"])
    record_path = folder / RECORD_NAME
    record = {
        "mbi_sweep_run": RECORD_VERSION,
        "name": task["name"],
        "params": task["params"],
        "seed": task["seed"],
        "config_yaml": task["config_yaml"],
        "status": "ok",
        "error": "",
        "evaluation": None,
        "host": os.uname().nodename,
    }
    paths = {k: folder / f"{k}.h5" for k in _RUN_FILES}
    try:
        check_folder(folder, "sweep run folder")
        outputs = {f"{k} file": p for k, p in paths.items()}
        with claim_outputs({**outputs, "sweep run record": record_path}):
            with contextlib.suppress(FileNotFoundError):  # an old record never stands for this run
                record_path.unlink()
            cfg = config_from_yaml_text(task["config_yaml"], source=task["source"])
            pipeline.record(cfg, paths["demos"])
            pipeline.fit_reference(paths["demos"], cfg, paths["reference"])
            imi = pipeline.imitate_files(cfg, paths["reference"], paths["inverse"], paths["run"],
                                         demos_path=paths["demos"])  # fmt: skip
            if imi.result.interrupted:
                return {**record, "status": "interrupted", "wall_s": time.perf_counter() - t0}
            evaluation, _ = pipeline.evaluate(paths["run"], demos_path=paths["demos"])
            record["evaluation"] = evaluation
            record["wall_s"] = time.perf_counter() - t0
            _write_record(record_path, record)
            return record
    except MbiError as exc:
        record.update(status="failed", error=str(exc))
    except Exception as exc:  # noqa: BLE001 - one broken run must not end the sweep
        record.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    record["wall_s"] = time.perf_counter() - t0
    with contextlib.suppress(MbiError):  # the folder itself may be what failed
        _write_record(record_path, record)
    return record


def _load_record(run: dict) -> dict | None:
    """The record in a run's folder if it is a finished run of this very config, else None."""
    path = Path(run["folder"]) / RECORD_NAME
    try:
        if path.stat().st_size > 64 * 2**20:
            return None
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    ok = (
        isinstance(rec, dict)
        and rec.get("mbi_sweep_run") == RECORD_VERSION
        and rec.get("config_yaml") == run["config_yaml"]
        and rec.get("status") in ("ok", "failed")
    )
    return rec if ok else None


# -- engines -------------------------------------------------------------------------------


@contextlib.contextmanager
def _children_ignore_sigint() -> Iterator[None]:
    """Processes started in the block ignore SIGINT: a terminal's Ctrl-C goes to the whole
    process group, and the sweep stops its workers itself (workers that got it too would
    print tracebacks while dying). SIGINT is ignored here meanwhile (the disposition is what
    a child inherits) and blocked in this thread, so that one arriving now is held, not lost,
    where no other thread takes it; the blocks are short (the workers' start)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def _run_local(tasks: list[dict], workers: int, on_done: Callable[[dict, dict], None]) -> None:
    """Run ``tasks`` on a process pool; ``on_done(task, record)`` as each ends."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    # never a fork of this process: a child would inherit numba's and our threads half-way.
    # The fork server (where there is one) is a clean process that has loaded the imports
    # and kernels (mbi_cli.sweep.preload) and forks each worker; it ends when this process
    # does, and its workers with it (parent 0: the worker's own parent). Else 'spawn'.
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["mbi_cli.sweep.preload"])
        initargs = (os.getpid(), dict(os.environ), os.getcwd())
    else:
        ctx = multiprocessing.get_context("spawn")
        initargs = (os.getpid(), None, None)
    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=initargs
    )
    try:
        with _children_ignore_sigint():  # the pool starts its workers here
            futures = {pool.submit(_execute, t): t for t in tasks}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                on_done(futures[fut], _outcome(fut, futures[fut]))
    except BaseException:
        # running runs are stopped now (prompt), not waited for; their folders are redone
        for proc in list(getattr(pool, "_processes", {}).values()):
            with contextlib.suppress(OSError, AttributeError):
                proc.terminate()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _outcome(fut: Any, task: dict) -> dict:
    """The record a finished future gave, or a failed one when the worker itself failed."""
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - e.g. a worker killed by the OS
        record = {
            "mbi_sweep_run": RECORD_VERSION,
            "name": task["name"],
            "params": task["params"],
            "seed": task["seed"],
            "config_yaml": task["config_yaml"],
            "status": "failed",
            "error": f"the worker failed: {type(exc).__name__}: {exc}",
            "evaluation": None,
            "wall_s": float("nan"),
        }
        with contextlib.suppress(MbiError):
            _write_record(Path(task["folder"]) / RECORD_NAME, record)
        return record


def _run_dask(
    tasks: list[dict],
    workers: int,
    scheduler: str | None,
    on_done: Callable[[dict, dict], None],
) -> None:
    """Run ``tasks`` as Dask tasks; a ``LocalCluster`` of ``workers`` when no scheduler."""
    try:
        import logging

        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InputError(
            "--engine dask needs dask.distributed: pip install 'mbi-cli[cluster]'"
        ) from None
    with contextlib.ExitStack() as stack:
        if scheduler is None:
            with _children_ignore_sigint():  # the cluster starts its workers here
                cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    env=dict(_THREAD_ENV),
                    silence_logs=logging.ERROR,
                )
                stack.enter_context(cluster)  # before a held signal can interrupt
            client = stack.enter_context(Client(cluster))
        else:
            try:
                client = stack.enter_context(Client(scheduler, timeout=30))
            except OSError as exc:
                raise InputError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        futures = {}
        for t in tasks:
            fut = client.submit(_execute, t, key=f"mbi-sweep-{t['name']}", pure=False)
            futures[fut.key] = (fut, t)
        try:
            for fut in as_completed([f for f, _ in futures.values()]):
                task = futures[fut.key][1]
                on_done(task, _outcome(fut, task))
        except BaseException:
            client.cancel([f for f, _ in futures.values()])
            raise


# -- the sweep -----------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepProgress:
    """What ``on_progress`` is told, after planning and as each run ends.

    Attributes
    ----------
    done, total : int
        Runs finished (skipped ones included) and planned.
    skipped : int
        Runs found finished in ``OUT`` (not run again).
    failed : int
        Runs that failed so far.
    name, status : str or None
        The run that just ended and its status (None in the first call).
    """

    done: int
    total: int
    skipped: int
    failed: int
    name: str | None = None
    status: str | None = None


@dataclass
class SweepResult:
    """What :func:`sweep` did.

    Attributes
    ----------
    table : dict of str -> numpy array
        The results table (see the module docstring), one row per finished run, in grid order.
    summary : dict of str -> numpy array
        One row per grid point: means and 95 % confidence intervals over seeds.
    path : Path
        The HDF5 file both were written to (``OUT/sweep.h5``).
    grid_keys : list of str
    metrics : list of str
        The metrics summarised (``<metric>.mean`` etc. in ``summary``).
    shown_states : list of str
        States whose tracking RMSE :func:`summary_table` shows (those the success bands name).
    n_planned, n_skipped, n_run, n_failed : int
        Runs planned; found finished; run now; failed (in the table).
    interrupted : bool
        A signal stopped the sweep; the table holds the runs finished until then.
    """

    table: dict[str, Any]
    summary: dict[str, Any]
    path: Path
    grid_keys: list[str]
    metrics: list[str]
    shown_states: list[str] = field(default_factory=list)
    n_planned: int = 0
    n_skipped: int = 0
    n_run: int = 0
    n_failed: int = 0
    interrupted: bool = False


def sweep(
    config_path: str | os.PathLike,
    grid: Sequence[str] | Mapping[str, Sequence[Any]] | Sequence[GridAxis] | None,
    seeds: str | int | Iterable[int],
    out: str | os.PathLike,
    *,
    overrides: Sequence[str] = (),
    workers: int | None = None,
    engine: str = "local",
    scheduler: str | None = None,
    on_progress: Callable[[SweepProgress], None] | None = None,
) -> SweepResult:
    """Independent runs over ``grid`` x ``seeds``, in parallel; one results table.

    Parameters
    ----------
    config_path : path or packaged config name
    grid : ``--grid`` texts, a mapping key -> values, or :func:`parse_grid`'s axes
    seeds : ``"A-B"`` etc. or integers (see :func:`parse_seeds`)
    out : folder of the sweep (``runs/`` and ``sweep.h5`` inside)
    overrides : ``--set`` texts applied to every run
    workers : processes (``local``) or LocalCluster workers (``dask``); default the CPUs
        this process may use, at most the runs to do
    engine : ``"local"`` or ``"dask"``
    scheduler : ``dask`` only: a running scheduler's address (default: a LocalCluster)
    on_progress : called with a :class:`SweepProgress` after planning and after each run

    Returns
    -------
    SweepResult
        Also when interrupted (``interrupted=True``): the table holds the finished runs.

    Raises
    ------
    InputError, ConfigError
        Bad options or config, before any run starts (see :func:`parse_grid`,
        :func:`parse_seeds`, :func:`plan_runs`).
    OutputError
        ``out`` cannot be written, or another sweep is writing it.
    """
    from mbi_cli.storage.outputs import check_folder, claim_outputs

    check_engine(engine, workers, scheduler)
    if grid and all(isinstance(a, GridAxis) for a in grid):
        axes = list(grid)
    else:
        axes = parse_grid(grid)  # type: ignore[arg-type]
    seed_list = parse_seeds(seeds)
    out = check_folder(out, "sweep folder")
    runs_dir = check_folder(out / "runs", "sweep runs folder")
    table_path = out / "sweep.h5"
    runs, base_yaml = plan_runs(config_path, axes, seed_list, overrides, runs_dir)
    with claim_outputs({"sweep table": table_path}):  # one sweep per folder at a time
        return _sweep(runs, axes, base_yaml, table_path, workers, engine, scheduler, on_progress)


def _sweep(runs, axes, base_yaml, table_path, workers, engine, scheduler, on_progress):
    from mbi_cli.config import config_from_yaml_text

    report = on_progress or (lambda p: None)
    finished = {r["name"]: _load_record(r) for r in runs}
    todo = [r for r in runs if not (finished[r["name"]] or {}).get("status") == "ok"]
    n_skipped = len(runs) - len(todo)
    counts = {"done": n_skipped, "failed": 0, "run": 0}
    report(SweepProgress(n_skipped, len(runs), n_skipped, 0))

    def on_done(task: dict, record: dict) -> None:
        counts["done"] += 1
        counts["run"] += 1
        counts["failed"] += record.get("status") == "failed"
        report(SweepProgress(counts["done"], len(runs), n_skipped, counts["failed"],
                             task["name"], record.get("status")))  # fmt: skip

    interrupted = False
    n_workers = min(workers or _default_workers(), max(1, len(todo)))
    try:
        with signals.interruptible():
            if todo and engine == "local":
                _run_local(todo, n_workers, on_done)
            elif todo:
                _run_dask(todo, n_workers, scheduler, on_done)
    except KeyboardInterrupt:
        interrupted = True
    # a second signal must not cut the table short; the table is quick to write
    with signals.held(redeliver=False) as pending:
        records = [(r, _load_record(r)) for r in runs]
        records = [(r, rec) for r, rec in records if rec is not None]
        base = config_from_yaml_text(base_yaml, source="the sweep's config")
        result = _tables(records, runs, axes, base)
        result.path = table_path
        result.n_planned, result.n_skipped, result.n_run = len(runs), n_skipped, counts["run"]
        result.interrupted = interrupted or bool(pending)
        _write_table(table_path, result, axes, base_yaml, engine)
    return result


# -- tables --------------------------------------------------------------------------------


def _column(values: list[Any], like: Sequence[Any]) -> Any:
    """A grid column, typed by all values of its axis (``like``): bool, int64, float64
    (None -> NaN) or str (lists as JSON), so a partial table has the types of a whole one."""
    import numpy as np

    def is_int(v):
        return isinstance(v, int) and not isinstance(v, bool)

    if all(isinstance(v, bool) for v in like):
        return np.array(values, dtype=bool)
    if all(is_int(v) for v in like):
        return np.array(values, dtype=np.int64)
    if all(v is None or is_int(v) or isinstance(v, float) for v in like):
        return np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    return np.array([v if isinstance(v, str) else _canonical(v) for v in values], dtype=object)


def _rmse_column(state: str) -> str:
    return "tracking_rmse." + state.replace("/", "_")  # an HDF5 name holds no '/'


def _num(value: Any) -> float:
    is_number = isinstance(value, int | float) and not isinstance(value, bool)
    return float(value) if is_number else float("nan")


def _count(value: Any) -> int:
    return int(value) if isinstance(value, int) and not isinstance(value, bool) else -1


#: Columns of the sweep's table that a registered metric cannot be named.
_RESERVED = ("run", "seed", "status", "success_rate", "n_success", "n_judged",
             "median_time_to_success_s", "final_memory_size", "n_steps", "episodes", "wall_s",
             "error")  # fmt: skip


def _sweep_metrics() -> list[str]:
    """Names of the registered metrics with ``sweep=True`` (columns after the RMSEs)."""
    from mbi_cli.evaluate.registry import metrics

    names = [m.name for m in metrics() if m.sweep]
    taken = [n for n in names if n in _RESERVED]
    if taken:
        raise InputError(f"metric {taken[0]!r}: the name of a column of the sweep's table")
    return names


def _tables(records, runs, axes, base) -> SweepResult:
    import numpy as np

    states = list(base.system.state_names)
    for _, rec in records:  # states of every run (a grid could change them)
        rmse = ((rec.get("evaluation") or {}).get("summary") or {}).get("tracking_rmse") or {}
        states += [s for s in rmse if s not in states]
    keys = [a.key for a in axes]
    extra = _sweep_metrics()
    rows = []
    for run, rec in records:
        s = (rec.get("evaluation") or {}).get("summary") or {}
        rmse = s.get("tracking_rmse") or {}
        rows.append(
            {
                "run": run["name"],
                **{k: run["params"][k] for k in keys},
                "seed": run["seed"],
                "status": str(rec.get("status")),
                "success_rate": _num(s.get("success_rate")),
                "n_success": _count(s.get("n_success")),
                "n_judged": _count(s.get("n_judged")),
                "median_time_to_success_s": _num(s.get("median_time_to_success_s")),
                **{_rmse_column(st): _num(rmse.get(st)) for st in states},
                **{name: _num(s.get(name)) for name in extra},
                "final_memory_size": _count(s.get("final_memory_size")),
                "n_steps": _count(s.get("n_steps")),
                "episodes": _count(s.get("episodes")),
                "wall_s": _num(rec.get("wall_s")),
                "error": str(rec.get("error") or ""),
            }
        )
    names = ["run", *keys, "seed", "status", "success_rate", "n_success", "n_judged",
             "median_time_to_success_s", *(_rmse_column(st) for st in states), *extra,
             "final_memory_size", "n_steps", "episodes", "wall_s", "error"]  # fmt: skip
    table = {}
    for name in names:
        col = [r[name] for r in rows]
        if name in keys:
            axis = next(a for a in axes if a.key == name)
            table[name] = _column(col, axis.values)
        elif name in ("run", "status", "error"):
            table[name] = np.array(col, dtype=object)
        elif name in ("seed", "n_success", "n_judged", "final_memory_size", "n_steps", "episodes"):
            table[name] = np.array(col, dtype=np.int64)
        else:
            table[name] = np.array(col, dtype=float)
    rmse_names = [_rmse_column(st) for st in states]
    metrics = ["success_rate", "median_time_to_success_s", *rmse_names, *extra,
               "final_memory_size", "wall_s"]  # fmt: skip
    summary = _summary(table, runs, axes, metrics)
    bands = [name for name, _ in (base.success.bands or ())]
    shown = [st for st in states if st in bands] or states[:2]
    n_failed = int(np.count_nonzero(table["status"] == "failed")) if rows else 0
    return SweepResult(table, summary, Path(), keys, metrics, shown, n_failed=n_failed)


def _ci(values: Any) -> tuple[float, float, float, int]:
    """Mean and 95 % confidence interval (Student's t) of the finite values."""
    import numpy as np
    from scipy import stats

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = len(v)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mean = float(np.mean(v))
    if n < 2:
        return mean, math.nan, math.nan, n
    half = float(stats.t.ppf(0.975, n - 1) * np.std(v, ddof=1) / math.sqrt(n))
    return mean, mean - half, mean + half, n


def _wilson(n_success: Any, episodes: Any) -> tuple[float, float, float, int]:
    """Pooled success rate of the runs and its 95 % Wilson score interval.

    ``n_success`` and ``episodes`` (the judged ones, ``n_judged``) per run; a run without a
    verdict (-1 in either) is left out. The rate is successes / judged episodes over all the
    runs (the mean of the runs' rates when they judged as many episodes); the interval
    treats the episodes as Bernoulli trials, so it stays within [0, 1] (Student's t on rates
    went above 1). Returns (rate, low, high, runs with a verdict); NaN without any episode.
    """
    import numpy as np

    k_runs = np.asarray(n_success, dtype=float)
    n_runs = np.asarray(episodes, dtype=float)
    judged = (k_runs >= 0) & (n_runs > 0)
    k, n = float(k_runs[judged].sum()), float(n_runs[judged].sum())
    runs = int(np.count_nonzero(judged))
    if n == 0:
        return math.nan, math.nan, math.nan, runs
    z = 1.959963984540054  # the normal's 97.5 % quantile
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return p, max(0.0, centre - half), min(1.0, centre + half), runs


def _summary(table, runs, axes, metrics) -> dict:
    import numpy as np

    keys = [a.key for a in axes]
    points = list(dict.fromkeys(tuple(_canonical(r["params"][k]) for k in keys) for r in runs))
    cols: dict[str, list] = {k: [] for k in keys}
    cols.update(n_ok=[], n_failed=[])
    for m in metrics:
        for part in ("mean", "ci_low", "ci_high", "n"):
            cols[f"{m}.{part}"] = []

    def point_of(run: dict) -> tuple:
        return tuple(_canonical(run["params"][k]) for k in keys)

    by_name = {r["name"]: r for r in runs}
    n_rows = len(table["run"])
    row_points = [point_of(by_name[name]) for name in table["run"]]
    for point in points:
        run = next(r for r in runs if point_of(r) == point)
        for k in keys:
            cols[k].append(run["params"][k])
        mine = np.array([p == point for p in row_points], dtype=bool)
        ok = mine & (table["status"] == "ok") if n_rows else mine
        cols["n_ok"].append(int(np.count_nonzero(ok)))
        cols["n_failed"].append(int(np.count_nonzero(mine & ~ok)))
        for m in metrics:
            values = np.asarray(table[m], dtype=float)[ok]
            values = values[values >= 0] if m == "final_memory_size" else values  # -1: none
            if m == "success_rate":  # a proportion: Wilson's interval, never outside [0, 1]
                stat = _wilson(table["n_success"][ok], table["n_judged"][ok])
            else:
                stat = _ci(values)
            for part, x in zip(("mean", "ci_low", "ci_high", "n"), stat, strict=True):
                cols[f"{m}.{part}"].append(x)
    out = {}
    for name, col in cols.items():
        if name in keys:
            out[name] = _column(col, next(a for a in axes if a.key == name).values)
        elif name in ("n_ok", "n_failed") or name.endswith(".n"):
            out[name] = np.array(col, dtype=np.int64)
        else:
            out[name] = np.array(col, dtype=float)
    return out


def _item(x: Any) -> Any:
    """A table cell as the plain Python value it was made from."""
    return x.item() if hasattr(x, "item") else x


def _register_kind() -> None:
    from mbi_cli.storage import hdf5

    hdf5.FORMAT_VERSIONS.setdefault("sweep", 1)  # a kind of its own, for mbi inspect too


def _write_group(f: Any, name: str, columns: Mapping[str, Any]) -> None:
    """Numbers as datasets, text (and bools, as 0/1 int8) in the types mbi's reader audits
    as safe: HDF5 string datasets take no checksum filter, string attributes do not need one."""
    import numpy as np

    from mbi_cli.storage.hdf5 import dataset_options, str_list

    g = f.create_group(name)
    kinds = {}
    for key, col in columns.items():
        data = np.asarray(col)
        if data.dtype == object:
            kinds[key] = "str"
            g.attrs[key] = str_list(str(v) for v in data)
            continue
        kinds[key] = "bool" if data.dtype == bool else data.dtype.str
        if data.dtype == bool:
            data = data.astype(np.int8)
        g.create_dataset(key, data=data, **dataset_options())
    g.attrs["columns"] = json.dumps(kinds)


def _write_table(path: Path, result: SweepResult, axes, base_yaml: str, engine: str) -> None:
    from mbi_cli.storage.hdf5 import atomic_h5

    _register_kind()
    with atomic_h5(path, "sweep", config_yaml=base_yaml) as f:
        f.attrs["grid"] = json.dumps({a.key: list(a.raw) for a in axes})
        f.attrs["n_planned"] = result.n_planned
        f.attrs["interrupted"] = int(result.interrupted)
        f.attrs["engine"] = engine
        f.attrs["shown_states"] = json.dumps(result.shown_states)
        _write_group(f, "runs", result.table)
        _write_group(f, "summary", result.summary)


def read_table(path: str | os.PathLike) -> tuple[dict, dict]:
    """Read ``sweep.h5``: ``(runs, summary)``, each column name -> numpy array (text as an
    object array of str, bools as bool), in the order written.

    Raises
    ------
    DataFormatError
        Not a sweep file, or damaged.
    """
    import numpy as np

    from mbi_cli.storage.hdf5 import open_mbi, read_dataset, read_str_list

    _register_kind()
    groups = []
    with open_mbi(path, ("sweep",)) as f:
        for name in ("runs", "summary"):
            g = f.get(name)
            try:
                kinds = json.loads(g.attrs["columns"]) if g is not None else None
            except (KeyError, TypeError, ValueError):
                kinds = None
            if not isinstance(kinds, dict):
                raise DataFormatError(f"{path}: not a complete sweep table (group {name!r})")
            cols = {}
            for key, kind in kinds.items():
                if kind not in ("str", "bool", "<f8", "<i8"):
                    raise DataFormatError(f"{path}: column {key!r} of unknown type {kind!r}")
                if kind == "str":
                    cols[key] = np.array(read_str_list(g, key, path), dtype=object)
                    continue
                dtype = bool if kind == "bool" else np.dtype(kind)
                raw = read_dataset(g, key, path, (None,), np.int8 if kind == "bool" else dtype)
                cols[key] = raw.astype(dtype)
            groups.append(cols)
    return groups[0], groups[1]


# -- the printed summary -------------------------------------------------------------------


def _cell(mean: float, lo: float, hi: float) -> str:
    if not math.isfinite(mean):
        return "-"
    if not math.isfinite(lo):
        return f"{mean:.3g}"
    return f"{mean:.3g} ±{(hi - lo) / 2:.2g}"


def summary_table(result: SweepResult) -> Any:
    """The summary for a terminal (rich): a line of counts, then per grid point the runs and
    the success rate [its 95 % Wilson interval], the mean ±95 % CI half-width of the time to
    success and tracking RMSE of
    the states the success bands name (all metrics are in the file). Fits 80 columns for a
    grid of two keys; ``n`` reads ``ok+failed!`` where runs failed."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    s = result.summary
    t = Table(pad_edge=False, box=None)
    for k in result.grid_keys:
        t.add_column(k, justify="right")
    t.add_column("n", justify="right")
    t.add_column("success", justify="right")
    t.add_column("t_success s", justify="right")
    for st in result.shown_states:
        t.add_column(f"rmse {st}", justify="right")
    built_in = ("success_rate", "median_time_to_success_s", "final_memory_size", "wall_s")
    extra = [m for m in result.metrics
             if m not in built_in and not m.startswith("tracking_rmse.")]  # fmt: skip
    for m in extra:  # registered metrics with sweep=True
        t.add_column(m, justify="right")
    n_points = len(s["n_ok"])
    for i in range(n_points):
        cells = [str(_item(s[k][i])) for k in result.grid_keys]
        n = str(int(s["n_ok"][i])) + (f"+{int(s['n_failed'][i])}!" if s["n_failed"][i] else "")
        cells.append(n)
        for m in ["success_rate", "median_time_to_success_s",
                  *(_rmse_column(st) for st in result.shown_states), *extra]:  # fmt: skip
            lo, hi = s[f"{m}.ci_low"][i], s[f"{m}.ci_high"][i]
            if m == "success_rate" and math.isfinite(lo):  # Wilson's is not symmetric
                cells.append(f"{s[f'{m}.mean'][i]:.2f} [{lo:.2f}, {hi:.2f}]")
            else:
                cells.append(_cell(s[f"{m}.mean"][i], lo, hi))
        t.add_row(*cells)
    head = (
        f"{result.n_planned} runs: {result.n_skipped} done before, {result.n_run} now, "
        f"{result.n_failed} failed; mean ±95% CI over seeds (success: pooled rate [Wilson "
        "95% interval])"
    )
    return Group(Text(head), t)
