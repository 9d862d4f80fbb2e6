"""Files that would harm the reader (issue 22): decompression bombs, deep groups, attribute floods.

Each hostile file is built here, small and fast, from a real file of its kind:

- **gzip bombs**: datasets declared within every shape cap whose chunks are 1 MiB of zeros
  compressed to about 1 KiB (written with ``write_direct_chunk``, so building them costs
  nothing); a demos file of 0.8 MB then inflates to 768 MiB, a run log within the declared
  caps to 520 MiB before ``evaluate --plots`` multiplies it;
- **shared chunks**: every chunk index entry of a dataset pointing at the same bytes;
- **10,000 nested groups** (old-style symbol tables, as HDF5's ``earliest`` format writes
  them): HDF5's recursive link walk overflows the C stack (SIGSEGV);
- **10,000 attributes** on one object: opening attributes by index re-sorts them each time,
  which takes minutes.

Every reader (``read_demos``, ``LLR.load`` of a reference and an inverse, ``read_run``,
``read_table`` of a sweep, ``describe``) reads every hostile file in a child process whose
peak memory is compared with a normal read of the valid files, under a timeout; the commands
that read them (``fit-reference``, ``export``, ``evaluate --plots``, ``inspect``) run on them
in subprocesses. Each must end with a one-line DataFormatError saying what was refused, no
crash, no hang, and at most 100 MiB more memory than a normal read.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np
import pytest

from mbi_cli.core.demo import Demo
from mbi_cli.core.episode import EpisodeLog
from mbi_cli.errors import DataFormatError
from mbi_cli.io.demos import DemoSet, read_demos, write_demos
from mbi_cli.io.inspect import describe
from mbi_cli.io.runs import RunLog, read_run, write_run
from mbi_cli.llr.model import LLR
from mbi_cli.storage.hdf5 import atomic_h5
from mbi_cli.storage.untrusted import INFLATION_SLACK, MAX_INFLATION
from mbi_cli.sweep import _write_group, read_table

from ..paths import ROOT

CONFIG = ROOT / "configs" / "pendulum.yaml"
TS = 0.03
MIB = 1 << 20

#: Bytes of zeros per bomb chunk; zlib at level 9 turns 1 MiB of zeros into about 1 KiB.
CHUNK_BYTES = MIB


# -- valid files of every kind ---------------------------------------------------------------


def _demo(n: int, seed: int) -> Demo:
    rng = np.random.default_rng(seed)
    state = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.normal(0, 5, n)])
    return Demo(t=TS * np.arange(n), state=state, direction="cw", source="test")


def _write_sources(out: Path) -> dict[str, Path]:
    paths = {k: out / f"{k}.h5" for k in ("demos", "reference", "inverse", "run", "sweep")}
    demos = DemoSet(
        [_demo(40, 0), _demo(30, 1)], TS, ("alpha", "alpha_dot"), ("rad", "rad/s"),
        np.array([True, False]), config_yaml=CONFIG.read_text(),
    )  # fmt: skip
    write_demos(paths["demos"], demos)
    rng = np.random.default_rng(0)
    for kind, d, m in (("reference", 2, 2), ("inverse", 4, 1)):
        model = LLR(n_inputs=d, n_outputs=m, k=3, periodic=[True] + [False] * (d - 1))
        for _ in range(30):
            model.learn(np.concatenate([[rng.uniform(-3, 3)], rng.normal(size=d - 1)]),
                        rng.normal(size=m))  # fmt: skip
        model.save(paths[kind], kind=kind, config_yaml=CONFIG.read_text())
    T = 50
    episode = EpisodeLog(
        index=0, t=TS * np.arange(T), state=rng.normal(size=(T + 1, 2)),
        desired=rng.normal(size=(T, 2)), u=rng.uniform(-3, 3, (T, 1)),
        step_time=rng.uniform(1e-5, 1e-4, T), flags=np.zeros(T, np.uint8),
        memory_size=np.arange(1, T + 1, dtype=np.int64),
    )  # fmt: skip
    run = RunLog([episode], TS, ("alpha", "alpha_dot"), ("rad", "rad/s"), np.array([True, False]),
                 ("u",), CONFIG.read_text(), {"seed": 0})  # fmt: skip
    write_run(paths["run"], run)
    with atomic_h5(paths["sweep"], "sweep", config_yaml=CONFIG.read_text()) as f:
        f.attrs["grid"] = json.dumps({"seed": [0, 1]})
        _write_group(f, "runs", {"seed": np.array([0, 1]), "rmse": np.array([0.1, 0.2]),
                                 "status": np.array(["ok", "ok"], dtype=object)})  # fmt: skip
        _write_group(f, "summary", {"n": np.array([2]), "success": np.array([True])})
    return paths


# -- the hostile files -----------------------------------------------------------------------


def _bomb_dataset(g: h5py.Group, name: str, shape: tuple[int, ...], dtype, blob=None) -> None:
    """Replace dataset ``name`` of ``g`` by one of ``shape`` whose every chunk is
    CHUNK_BYTES of zeros, gzip-compressed (about 1 KiB each)."""
    if name in g:
        del g[name]
    dtype = np.dtype(dtype)
    row = math.prod(shape[1:]) * dtype.itemsize
    rows = CHUNK_BYTES // row
    ds = g.create_dataset(name, shape=shape, dtype=dtype, chunks=(rows, *shape[1:]),
                          compression="gzip")  # fmt: skip
    blob = zlib.compress(bytes(rows * row), 9) if blob is None else blob
    for start in range(0, shape[0], rows):
        ds.id.write_direct_chunk((start,) + (0,) * (len(shape) - 1), blob)


def _gzip_bomb(kind: str, f: h5py.File) -> None:
    """Datasets within every declared cap (1 GiB each, 4 GiB a file) that inflate ~1000x."""
    if kind == "demos":
        n = 1 << 25  # 768 MiB in a file of 0.8 MB
        g = f["demos/demo_000"]
        _bomb_dataset(g, "t", (n,), np.float64)
        _bomb_dataset(g, "state", (n, 2), np.float64)
    elif kind == "run":
        T = 1 << 23  # 520 MiB; all zeros is a valid run log
        g = f["episodes/ep_000"]
        for name, shape, dtype in (
            ("t", (T,), np.float64), ("state", (T + 1, 2), np.float64),
            ("desired", (T, 2), np.float64), ("u", (T, 1), np.float64),
            ("step_time", (T,), np.float64), ("flags", (T,), np.uint8),
            ("memory_size", (T,), np.int64),
        ):  # fmt: skip
            _bomb_dataset(g, name, shape, dtype)
    elif kind in ("reference", "inverse"):
        n = 1 << 23  # up to 384 MiB, within the 10M samples mbi reads
        g = f["memory"]
        d, m = g["inputs"].shape[1], g["outputs"].shape[1]
        _bomb_dataset(g, "inputs", (n, d), np.float64)
        _bomb_dataset(g, "outputs", (n, m), np.float64)
        _bomb_dataset(g, "relevance", (n,), np.float64)
        _bomb_dataset(g, "ids", (n,), np.int64)
        g.attrs["next_id"] = n
    elif kind == "sweep":
        _bomb_dataset(f["runs"], "rmse", (1 << 26,), np.float64)  # 512 MiB
    else:  # pragma: no cover
        raise AssertionError(kind)


def _nested_groups(f: h5py.File, depth: int = 10_000) -> None:
    """A chain of ``depth`` nested groups (symbol tables: the file is opened 'earliest')."""
    gid = f.id
    for _ in range(depth):
        gid = h5py.h5g.create(gid, b"g")


def _many_attrs(f: h5py.File, n: int = 10_000) -> None:
    """``n`` small attributes on the root group (stored densely: a heap and a B-tree)."""
    tid, sid, value = h5py.h5t.STD_I64LE, h5py.h5s.create(h5py.h5s.SCALAR), np.zeros((), np.int64)
    for i in range(n):  # the low-level API: three times as fast as ``f.attrs``
        h5py.h5a.create(f.id, b"a%05d" % i, tid, sid).write(value)


_BOMBS = {"gzip": _gzip_bomb, "nested": lambda kind, f: _nested_groups(f),
          "attrs": lambda kind, f: _many_attrs(f)}  # fmt: skip
#: What each bomb's one-line error must say (the refusal, not a failure after allocating).
_SAYS = {"gzip": "decompress", "nested": "nested", "attrs": "attributes"}
#: The hostile files: every kind gets a gzip bomb; demos and run logs (the kinds a command
#: reads first) also the structural ones, which every reader is given.
_CASES = [(kind, "gzip") for kind in ("demos", "reference", "inverse", "run", "sweep")] + [
    (kind, bomb) for kind in ("demos", "run") for bomb in ("nested", "attrs")
]


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """``{kind: valid file}`` and ``{"kind-bomb": hostile file}``."""
    out = tmp_path_factory.mktemp("bombs")
    paths: dict[str, Path] = dict(_write_sources(out))
    for kind, bomb in _CASES:
        path = out / f"{kind}-{bomb}.h5"
        path.write_bytes(paths[kind].read_bytes())
        # 'earliest': new groups are symbol tables, as old HDF5 versions write them
        with h5py.File(path, "r+", libver="earliest") as f:
            _BOMBS[bomb](kind, f)
        paths[f"{kind}-{bomb}"] = path
    return paths


READERS = {
    "demos": read_demos,
    "reference": lambda p: LLR.load(p, kinds=("reference",)),
    "inverse": lambda p: LLR.load(p, kinds=("inverse",)),
    "run": read_run,
    "sweep": read_table,
    "inspect": describe,
}


# -- every reader on every hostile file, in a child process -----------------------------------

# Peak RSS of the child's own image (/proc's VmHWM; ru_maxrss would include the forked
# pytest process before exec).
_PEAK_RSS = """
def peak_rss_mib():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    raise OSError("no VmHWM")
"""

_CHILD = textwrap.dedent(
    """
    import json, resource, sys

    from mbi_cli.errors import MbiError
    from mbi_cli.io.demos import read_demos
    from mbi_cli.io.inspect import describe
    from mbi_cli.io.runs import read_run
    from mbi_cli.llr.model import LLR
    from mbi_cli.sweep import read_table

    PEAK_RSS

    READERS = {
        "demos": read_demos,
        "reference": lambda p: LLR.load(p, kinds=("reference",)),
        "inverse": lambda p: LLR.load(p, kinds=("inverse",)),
        "run": read_run,
        "sweep": read_table,
        "inspect": describe,
    }

    job = json.loads(sys.argv[1])
    for kind, path in job["valid"].items():  # a normal read of every kind: the baseline
        READERS[kind](path)
        READERS["inspect"](path)
    base = peak_rss_mib()
    # a reader that inflated a bomb after all fails here instead of taking the machine
    with open("/proc/self/status") as fh:
        vm = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize:"))
    resource.setrlimit(resource.RLIMIT_AS, (vm + (1 << 30), resource.RLIM_INFINITY))
    out = {}
    for name, path in job["bombs"].items():
        for reader in READERS:
            print(f"{name} / {reader}", file=sys.stderr, flush=True)  # names a crash
            try:
                READERS[reader](path)
                result = "read"
            except MbiError as exc:
                result = str(exc)
            except BaseException as exc:  # what this test looks for
                result = f"{type(exc).__name__}: {exc}"
            out[f"{name}/{reader}"] = (result, peak_rss_mib() - base)
    print(json.dumps(out))
    """
).replace("PEAK_RSS", _PEAK_RSS)


def test_every_reader_refuses_every_bomb_in_one_line_with_no_memory(files):
    bombs = {f"{k}-{b}": str(files[f"{k}-{b}"]) for k, b in _CASES}
    valid = {k: str(files[k]) for k in READERS if k != "inspect"}
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps({"valid": valid, "bombs": bombs})],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    # a crash (SIGSEGV) or a hang fails here; stderr's last line names the case
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    results = json.loads(proc.stdout)
    assert len(results) == len(bombs) * len(READERS)
    for case, (message, extra_mib) in results.items():
        name = case.split("/")[0]
        bomb = name.split("-")[1]
        assert message.startswith(bombs[name] + ":"), (case, message)
        assert "\n" not in message and _SAYS[bomb] in message, (case, message)
        assert extra_mib < 100, (case, extra_mib, message)


def test_a_bomb_message_says_what_was_refused(files):
    with pytest.raises(DataFormatError, match=r"decompress to 768 MiB from 7\d\d KiB") as exc:
        read_demos(files["demos-gzip"])
    assert "/demos/demo_000/state" in str(exc.value)
    with pytest.raises(DataFormatError, match="groups nested more than 32 deep"):
        read_run(files["run-nested"])
    with pytest.raises(DataFormatError, match=r"'/' has 100\d\d attributes, more than the 1024"):
        describe(files["demos-attrs"])


# -- the commands that read them -----------------------------------------------------------

_CLI = textwrap.dedent(
    """
    import atexit, os, sys

    PEAK_RSS

    def report():
        with open(os.environ["MBI_TEST_RSS"], "w") as fh:
            fh.write(str(peak_rss_mib()))

    atexit.register(report)
    from mbi_cli.cli import main

    main(sys.argv[1:])
    """
).replace("PEAK_RSS", _PEAK_RSS)


@pytest.mark.slow
def test_the_commands_refuse_every_bomb_in_one_line_with_no_memory(files, tmp_path):
    outs = tmp_path / "outs"
    outs.mkdir()

    def commands(name: str) -> dict[str, list[str]]:
        path = str(files[name])
        cmds = {"inspect": ["inspect", path]}
        if name.startswith("demos"):
            cmds["fit"] = ["fit-reference", path, "-c", str(CONFIG),
                           "--out", str(outs / f"{name}-ref.h5")]  # fmt: skip
            cmds["export"] = ["export", path, "--out", str(outs / f"{name}.csv")]
        if name.startswith("run"):
            cmds["evaluate"] = ["evaluate", path, "--plots", str(outs / f"{name}-plots")]
        return cmds

    names = ["demos", "run"] + [f"{k}-{b}" for k, b in _CASES]
    cases = {f"{cmd}/{name}": argv for name in names for cmd, argv in commands(name).items()}
    del cases["inspect/run"]
    script = tmp_path / "cli.py"
    script.write_text(_CLI)

    def run(item):
        case, argv = item
        rss = tmp_path / f"{case.replace('/', '-')}.rss"
        env = {**os.environ, "COLUMNS": "1000", "MBI_TEST_RSS": str(rss)}
        proc = subprocess.run([sys.executable, str(script), *argv], capture_output=True,
                              text=True, timeout=120, env=env)  # fmt: skip
        return case, proc, float(rss.read_text()) if rss.exists() else None

    with ThreadPoolExecutor(max_workers=2) as pool:
        results = {case: (proc, rss) for case, proc, rss in pool.map(run, cases.items())}
    for case, (proc, rss) in results.items():
        cmd, name = case.split("/")
        out = proc.stdout + proc.stderr
        if "-" not in name:  # the valid files: a normal read, the baseline
            assert proc.returncode == 0, (case, out[-2000:])
            continue
        assert proc.returncode == 4, (case, proc.returncode, out[-2000:])  # a data error
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and str(files[name]) in lines[0], (case, proc.stderr)
        assert _SAYS[name.split("-")[1]] in lines[0], (case, lines[0])
        normal = results[f"{cmd}/{'demos' if cmd == 'inspect' else name.split('-')[0]}"][1]
        assert rss is not None and normal is not None and rss - normal < 100, (case, rss, normal)
    assert sorted(p.name for p in outs.iterdir()) == ["demos-ref.h5", "demos.csv", "run-plots"]


# -- the decompression cap against honest files ----------------------------------------------


def _long_demos(path: Path, n: int, zeros: bool) -> None:
    rng = np.random.default_rng(2)
    demos = []
    for i in range(2):
        state = np.zeros((n, 2)) if zeros else np.column_stack(
            [rng.uniform(-np.pi, np.pi, n), rng.normal(0, 5, n)]
        )  # fmt: skip
        demos.append(Demo(t=TS * np.arange(n), state=state, direction="cw", source=f"d{i}"))
    write_demos(path, DemoSet(demos, TS, ("alpha", "alpha_dot"), ("rad", "rad/s"),
                              np.array([True, False])))  # fmt: skip


def test_honest_compressed_data_beyond_the_slack_is_read(tmp_path):
    path = tmp_path / "long.h5"
    _long_demos(path, 200_000, zeros=False)  # 9.2 MiB in memory, gzip: about 1.4 times
    with h5py.File(path, "r") as f:
        ds = f["demos/demo_000/state"]
        assert ds.compression == "gzip"
        memory = sum(f[f"demos/{g}/{k}"].nbytes for g in f["demos"] for k in ("t", "state"))
    assert memory > INFLATION_SLACK and memory < MAX_INFLATION * os.path.getsize(path)
    assert read_demos(path).n_samples == 400_000


def test_data_of_zeros_beyond_the_slack_is_refused_like_a_bomb(tmp_path):
    """The cap is on what the file makes the reader allocate, whoever wrote it."""
    path = tmp_path / "zeros.h5"
    _long_demos(path, 400_000, zeros=True)  # 18 MiB in 1.8 MiB (t: 3.5 times, zeros: 500)
    with pytest.raises(DataFormatError, match=r"decompress to 18.3 MiB .*decompression bomb"):
        read_demos(path)
