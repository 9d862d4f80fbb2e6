"""Untrusted input files: every mutated file is a one-line error, never a traceback, a hang,
a big allocation or a damaged output (issue 8, items 4-7).

The mutations start from real files the project writes (demos, reference, inverse, run) and
cover byte flips (data and signature), truncations, wrong types and shapes, text where
numbers belong, huge declared sizes (datasets declared with a large shape and no data),
external storage (``/etc/passwd``, ``/dev/zero``), external and soft links, virtual
datasets, unknown filters, broken invariants, and paths that are not regular files (FIFO,
folder, device, symlink loop). Each goes through the library reader in this process; all of
them together through the readers in a child process whose peak memory is measured; and a
representative subset through the real ``mbi`` commands in subprocesses.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.core.episode import EpisodeLog
from mbi_cli.errors import DataFormatError
from mbi_cli.imitation.models import new_inverse
from mbi_cli.io.demos import read_demos, write_demos
from mbi_cli.io.inspect import describe
from mbi_cli.io.runs import RunLog, read_run, write_run
from mbi_cli.llr.model import LLR

from ..paths import ROOT

CONFIG = ROOT / "configs" / "pendulum.yaml"
# the example data/pendulum/demos.h5 as it shipped until 2026-12, written before checksums
# existed: an old file that must still be read
EXAMPLE_DEMOS = ROOT / "tests" / "data" / "old-format-demos.h5"

READERS = {
    "demos": read_demos,
    "reference": lambda p: LLR.load(p, kinds=("reference",)),
    "inverse": lambda p: LLR.load(p, kinds=("inverse",)),
    "run": read_run,
    "inspect": describe,
}


# -- the real files --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict[str, Path]:
    """Real files of every kind, as the project writes them (with checksums)."""
    out = tmp_path_factory.mktemp("sources")
    cfg = load_config(CONFIG)
    demos = out / "demos.h5"
    write_demos(demos, read_demos(EXAMPLE_DEMOS))
    reference = out / "reference.h5"
    pipeline.fit_reference(demos, cfg, reference)
    inverse = out / "inverse.h5"
    model = new_inverse(cfg)
    rng = np.random.default_rng(0)
    for _ in range(40):
        x = np.concatenate([[rng.uniform(-np.pi, np.pi)], rng.normal(size=3)])
        model.learn(x, [rng.uniform(-3, 3)])
    model.save(inverse, kind="inverse", config_yaml=cfg.to_yaml())
    run = out / "run.h5"
    episodes = []
    for i in range(2):
        T = 30
        state = np.column_stack([rng.uniform(-np.pi, np.pi, T + 1), rng.normal(size=T + 1)])
        desired = np.column_stack([rng.uniform(-np.pi, np.pi, T), rng.normal(size=T)])
        episodes.append(
            EpisodeLog(
                index=i,
                t=cfg.system.Ts * np.arange(T),
                state=state,
                desired=desired,
                u=rng.uniform(-3, 3, (T, 1)),
                step_time=rng.uniform(1e-5, 1e-4, T),
                flags=rng.integers(0, 32, T).astype(np.uint8),
                memory_size=np.arange(1, T + 1, dtype=np.int64),
                info={"initial": [3.1, 0.0]},
            )
        )
    meta = {"reference": str(reference), "demos": str(demos), "seed": 0, "interrupted": False}
    write_run(run, RunLog.from_config(cfg, episodes, meta))
    return {
        "demos": demos, "reference": reference, "inverse": inverse, "run": run,
        "demos_old": EXAMPLE_DEMOS,
    }  # fmt: skip


# -- mutations -------------------------------------------------------------------------------


def _edit(path: Path, change) -> None:
    with h5py.File(path, "r+") as f:
        change(f)


def _replace(f: h5py.File, name: str, **kwargs) -> None:
    """Replace dataset ``name`` by a new one (kwargs of create_dataset), keeping its attrs."""
    attrs = dict(f[name].attrs)
    del f[name]
    ds = f.create_dataset(name, **kwargs)
    ds.attrs.update(attrs)


def _raw_offset(path: Path, name: str) -> int:
    """File offset of the first byte of dataset ``name``'s data."""
    with h5py.File(path, "r") as f:
        ds = f[name]
        return ds.id.get_chunk_info(0).byte_offset if ds.chunks else ds.id.get_offset()


def _flip(path: Path, offset: int, mask: int = 0xFF) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= mask
    path.write_bytes(bytes(data))


def flip_data(name: str, at: int = 3, mask: int = 0xFF):
    def mutate(path: Path) -> None:
        _flip(path, _raw_offset(path, name) + at, mask)

    return mutate


def flip_byte(offset: int):
    return lambda path: _flip(path, offset)


def truncate(fraction: float | None = None, size: int | None = None):
    def mutate(path: Path) -> None:
        data = path.read_bytes()
        path.write_bytes(data[: size if size is not None else int(len(data) * fraction)])

    return mutate


def set_attr(obj: str, name: str, value):
    return lambda path: _edit(path, lambda f: f[obj].attrs.__setitem__(name, value))


def edit(change):
    return lambda path: _edit(path, change)


def replace(name: str, **kwargs):
    return edit(lambda f: _replace(f, name, **kwargs))


def with_data(name: str, change):
    """Rewrite dataset ``name`` with ``change(values)`` (same dtype, checksummed)."""

    def do(f: h5py.File) -> None:
        values = change(f[name][()].copy())
        _replace(f, name, data=values, fletcher32=True)

    return edit(do)


def external(name: str, target: str):
    def do(f: h5py.File) -> None:
        shape, dtype = f[name].shape, f[name].dtype
        _replace(f, name, shape=shape, dtype=dtype, external=[(target, 0, h5py.h5f.UNLIMITED)])

    return edit(do)


def declared(name: str, shape: tuple[int, ...], chunks: tuple[int, ...]):
    """A dataset declared with ``shape`` whose data was never written (chunked, unallocated)."""

    def do(f: h5py.File) -> None:
        _replace(f, name, shape=shape, dtype=f[name].dtype, chunks=chunks, maxshape=shape)

    return edit(do)


def link(name: str, new):
    def do(f: h5py.File) -> None:
        if name in f or isinstance(f.get(name, getlink=True), h5py.SoftLink):
            del f[name]
        f[name] = new

    return edit(do)


def virtual(name: str):
    def do(f: h5py.File) -> None:
        shape, dtype = f[name].shape, f[name].dtype
        source = Path(f.filename).with_suffix(".vsrc.h5")
        with h5py.File(source, "w") as s:
            s["x"] = np.zeros(shape, dtype)
        layout = h5py.VirtualLayout(shape=shape, dtype=dtype)
        layout[...] = h5py.VirtualSource(str(source), "x", shape=shape)
        attrs = dict(f[name].attrs)
        del f[name]
        f.create_virtual_dataset(name, layout).attrs.update(attrs)

    return edit(do)


def unknown_filter(name: str):
    def do(f: h5py.File) -> None:
        values = f[name][()]
        attrs = dict(f[name].attrs)
        del f[name]
        ds = f.create_dataset(
            name, shape=values.shape, dtype=values.dtype, chunks=values.shape,
            compression=307, allow_unknown_filter=True,
        )  # fmt: skip
        ds.id.write_direct_chunk((0,) * values.ndim, values.tobytes(), filter_mask=0)
        ds.attrs.update(attrs)

    return edit(do)


def json_meta(change):
    def do(f: h5py.File) -> None:
        f.attrs["meta"] = json.dumps(change(json.loads(f.attrs["meta"])))

    return edit(do)


@dataclass(frozen=True)
class Case:
    """One mutated input: its source kind, the mutation, the reader, the expected words."""

    name: str
    source: str
    mutate: object
    reader: str
    expect: str


def _strs(values):
    return np.array(values, dtype=h5py.string_dtype())


D0, D3 = "demos/demo_000", "demos/demo_003"
EP0 = "episodes/ep_000"
CASES = [
    # demonstrations
    Case("d_flip_t", "demos", flip_data(f"{D0}/t"), "demos", "checksum mismatch"),
    Case("d_flip_state", "demos", flip_data(f"{D3}/state", 40), "demos", "checksum mismatch"),
    Case("d_flip_signature", "demos", flip_byte(1), "demos", "not a readable HDF5"),
    Case("d_truncated_half", "demos", truncate(0.5), "demos", "truncated"),
    Case("d_truncated_100", "demos", truncate(size=100), "demos", "truncated"),
    Case("d_empty", "demos", truncate(size=0), "demos", "not a readable HDF5"),
    Case(
        "d_state_text",
        "demos",
        replace(f"{D0}/state", data=_strs(["a", "b"])),
        "demos",
        "string values, expected numbers",
    ),
    Case(
        "d_state_3_columns",
        "demos",
        with_data(f"{D0}/state", lambda v: np.zeros((len(v), 3))),
        "demos",
        "3 columns, expected 2",
    ),
    Case("d_Ts_text", "demos", set_attr("/", "Ts", "x"), "demos", "attribute 'Ts'"),
    Case(
        "d_state_names_numbers",
        "demos",
        set_attr("/", "state_names", [1, 2]),
        "demos",
        "attribute 'state_names'",
    ),
    Case(
        "d_alpha_100",
        "demos",
        with_data(f"{D0}/state", lambda s: s.__setitem__((5, 0), 100.0) or s),
        "demos",
        "periodic but holds 100",
    ),
    Case(
        "d_declared_1e10_rows",
        "demos",
        declared(f"{D0}/state", (10**10, 2), (1024, 2)),
        "demos",
        "more than the 1 GiB",
    ),
    Case(
        "d_never_written",
        "demos",
        declared(f"{D0}/state", (66, 2), (8, 2)),
        "demos",
        "chunks were written",
    ),
    Case(
        "d_external_passwd",
        "demos",
        external(f"{D0}/state", "/etc/passwd"),
        "demos",
        "external storage",
    ),
    Case(
        "d_external_dev_zero",
        "demos",
        external(f"{D0}/t", "/dev/zero"),
        "demos",
        "external storage",
    ),
    Case(
        "d_external_link",
        "demos",
        link(D0, h5py.ExternalLink("/etc/passwd", "/x")),
        "demos",
        "external link",
    ),
    Case(
        "d_soft_link_loop",
        "demos",
        link("demos/demo_010", h5py.SoftLink("/demos/demo_010")),
        "demos",
        "soft link",
    ),
    Case(
        "d_soft_link_dangling",
        "demos",
        link(f"{D0}/t", h5py.SoftLink("/nowhere")),
        "demos",
        "soft link",
    ),
    Case("d_virtual", "demos", virtual(f"{D0}/state"), "demos", "virtual dataset"),
    Case("d_unknown_filter", "demos", unknown_filter(f"{D0}/state"), "demos", "filter 307"),
    Case(  # no checksum in a file written before them; t[5] = 0.15 becomes 2e307
        "d_old_flip_t",
        "demos_old",
        flip_data(f"{D0}/t", 5 * 8 + 7, 0x40),
        "demos",
        "differs from Ts",
    ),
    Case("d_n_demos_wrong", "demos", set_attr("/", "n_demos", 99), "demos", "'n_demos'"),
    Case(
        "d_attr_reference",
        "demos",
        edit(lambda f: f.attrs.__setitem__("x", f["demos"].ref)),
        "demos",
        "reference values",
    ),
    # reference model
    Case("r_flip_inputs", "reference", flip_data("memory/inputs"), "reference", "checksum"),
    Case("r_flip_outputs", "reference", flip_data("memory/outputs"), "reference", "checksum"),
    Case("r_k_text", "reference", set_attr("memory", "k", "abc"), "reference", "'k'"),
    Case("r_gamma_text", "reference", set_attr("memory", "gamma", "x"), "reference", "'gamma'"),
    Case(
        "r_adjust_list",
        "reference",
        set_attr("memory", "adjust", [1, 0]),
        "reference",
        "attribute 'adjust'",
    ),
    Case(
        "r_inputs_text",
        "reference",
        replace("memory/inputs", data=_strs(["1", "2"])),
        "reference",
        "expected numbers",
    ),
    Case(
        "r_ids_duplicate",
        "reference",
        with_data("memory/ids", lambda v: np.zeros_like(v)),
        "reference",
        "distinct",
    ),
    Case(
        "r_ids_float",
        "reference",
        with_data("memory/ids", lambda v: v.astype(np.float64)),
        "reference",
        "expected integers",
    ),
    Case(
        "r_declared_47M",
        "reference",
        declared("memory/inputs", (47_000_000, 2), (4096, 2)),
        "reference",
        "chunks were written",
    ),
    Case(
        "r_declared_1e10",
        "reference",
        declared("memory/outputs", (10**10, 2), (4096, 2)),
        "reference",
        "more than the 1 GiB",
    ),
    Case(
        "r_kind_demos",
        "reference",
        set_attr("/", "mbi_format", "demos/1"),
        "reference",
        "is a 'demos' file",
    ),
    Case(
        "r_version_9",
        "reference",
        set_attr("/", "mbi_format", "reference/9"),
        "reference",
        "version 9",
    ),
    Case(
        "r_format_number",
        "reference",
        set_attr("/", "mbi_format", 5),
        "reference",
        "not an mbi file",
    ),
    Case(
        "r_relevance_negative",
        "reference",
        with_data("memory/relevance", lambda v: v - 1.0),
        "reference",
        "negative",
    ),
    Case(
        "r_alpha_100",
        "reference",
        with_data("memory/inputs", lambda v: v.__setitem__((3, 0), 100.0) or v),
        "reference",
        "periodic values outside",
    ),
    Case("r_next_id_1", "reference", set_attr("memory", "next_id", 1), "reference", "next_id"),
    Case(
        "r_weights_3",
        "reference",
        set_attr("memory", "weights", [1.0, 1.0, 1.0]),
        "reference",
        "attribute 'weights'",
    ),
    # inverse model
    Case("i_flip_inputs", "inverse", flip_data("memory/inputs"), "inverse", "checksum"),
    Case(
        "i_declared_47M_x_4",
        "inverse",
        declared("memory/inputs", (47_000_000, 4), (4096, 4)),
        "inverse",
        "more than the 1 GiB",
    ),
    Case(
        "i_declared_2M_rows",
        "inverse",
        edit(
            lambda f: [
                _replace(
                    f,
                    n,
                    shape=(2_000_000,) + f[n].shape[1:],
                    dtype=f[n].dtype,
                    chunks=(4096,) + f[n].shape[1:],
                )
                for n in ("memory/inputs", "memory/outputs", "memory/relevance", "memory/ids")
            ]
        ),
        "inverse",
        "chunks were written",
    ),
    Case("i_n_max_1e12", "inverse", set_attr("memory", "n_max", 10**12), "inverse", "'n_max'"),
    Case("i_k_1e12", "inverse", set_attr("memory", "k", 10**12), "inverse", "attribute 'k'"),
    Case("i_truncated", "inverse", truncate(0.8), "inverse", "truncated"),
    Case(
        "i_external_passwd",
        "inverse",
        external("memory/relevance", "/etc/passwd"),
        "inverse",
        "external storage",
    ),
    # run log
    Case("u_flip_desired", "run", flip_data(f"{EP0}/desired", 7), "run", "checksum mismatch"),
    Case("u_flip_flags", "run", flip_data(f"{EP0}/flags"), "run", "checksum mismatch"),
    Case("u_index_text", "run", set_attr(EP0, "index", "x"), "run", "attribute 'index'"),
    Case("u_meta_list", "run", set_attr("/", "meta", "[1,2]"), "run", "not a JSON object"),
    Case("u_meta_not_json", "run", set_attr("/", "meta", "{oops"), "run", "not valid JSON"),
    Case("u_meta_deep", "run", set_attr("/", "meta", "[" * 100_000), "run", "nested too"),
    Case(
        "u_meta_demos_number",
        "run",
        json_meta(lambda m: {**m, "demos": 5}),
        "run",
        "key 'demos'",
    ),
    Case(
        "u_flags_float",
        "run",
        with_data(f"{EP0}/flags", lambda v: v.astype(float) + 0.5),
        "run",
        "expected integers",
    ),
    Case(
        "u_memory_negative",
        "run",
        with_data(f"{EP0}/memory_size", lambda v: -v),
        "run",
        "must not be negative",
    ),
    Case(
        "u_declared_1e10",
        "run",
        declared(f"{EP0}/t", (10**10,), (4096,)),
        "run",
        "more than the 1 GiB",
    ),
    Case(
        "u_soft_link_loop",
        "run",
        link("episodes/ep_002", h5py.SoftLink("ep_002")),
        "run",
        "soft link",
    ),
    Case("u_virtual", "run", virtual(f"{EP0}/state"), "run", "virtual dataset"),
    Case("u_n_episodes", "run", set_attr("/", "n_episodes", 7), "run", "'n_episodes'"),
    Case("u_truncated", "run", truncate(0.9), "run", "truncated"),
    Case("u_ts_inf", "run", set_attr("/", "Ts", np.inf), "run", "attribute 'Ts'"),
    # the same damage seen by inspect
    Case(
        "x_external_link",
        "run",
        link("episodes/ep_000", h5py.ExternalLink("o.h5", "/")),
        "inspect",
        "external link",
    ),
    Case(
        "x_external_storage",
        "inverse",
        external("memory/ids", "/dev/zero"),
        "inspect",
        "external storage",
    ),
]

#: Paths that are not regular files (made by :func:`special_paths`): reader -> expected.
SPECIAL = {
    "fifo": "FIFO",
    "folder": "a folder",
    "device": "a device",
    "symlink_loop": "symbolic links",
    "dangling_symlink": "no such file",
}


@pytest.fixture(scope="module")
def mutated(sources, tmp_path_factory) -> dict[str, Path]:
    """Every case of CASES written as a file."""
    out = tmp_path_factory.mktemp("mutated")
    files = {}
    for case in CASES:
        path = out / f"{case.name}.h5"
        shutil.copyfile(sources[case.source], path)
        case.mutate(path)
        files[case.name] = path
    return files


@pytest.fixture(scope="module")
def special(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("special")
    os.mkfifo(out / "fifo.h5")
    (out / "folder.h5").mkdir()
    os.symlink("loop_b.h5", out / "loop_a.h5")
    os.symlink("loop_a.h5", out / "loop_b.h5")
    os.symlink("gone.h5", out / "dangling.h5")
    return {
        "fifo": out / "fifo.h5",
        "folder": out / "folder.h5",
        "device": Path("/dev/zero"),
        "symlink_loop": out / "loop_a.h5",
        "dangling_symlink": out / "dangling.h5",
    }


def test_there_are_at_least_50_mutations():
    assert len(CASES) + len(SPECIAL) * len(READERS) >= 50
    assert len({c.name for c in CASES}) == len(CASES)


def _one_line_error(exc: DataFormatError, path: Path) -> str:
    msg = str(exc)
    assert "\n" not in msg and len(msg) < 400, msg
    assert str(path) in msg, msg
    return msg


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_every_mutated_file_is_a_one_line_error(case, mutated):
    path = mutated[case.name]
    with pytest.raises(DataFormatError) as exc:
        READERS[case.reader](path)
    assert case.expect in _one_line_error(exc.value, path)


@pytest.mark.parametrize("reader", sorted(READERS))
@pytest.mark.parametrize("what", sorted(SPECIAL))
def test_only_regular_files_are_opened(what, reader, special):
    path = special[what]
    with pytest.raises(DataFormatError) as exc:
        READERS[reader](path)  # a FIFO would block here if it were opened
    assert SPECIAL[what] in _one_line_error(exc.value, path)


def test_the_real_files_and_the_old_example_load(sources):
    assert read_demos(EXAMPLE_DEMOS).n_transitions == 660  # no checksums: still read
    for kind, path in sources.items():
        READERS[kind.removesuffix("_old")](path)
        READERS["inspect"](path)


def _datasets(f: h5py.File) -> list[h5py.Dataset]:
    found: list[h5py.Dataset] = []
    f.visititems(lambda _, obj: found.append(obj) if isinstance(obj, h5py.Dataset) else None)
    return found


def test_every_dataset_written_has_a_checksum(sources):
    for kind, path in sources.items():
        if kind.endswith("_old"):
            continue
        with h5py.File(path, "r") as f:
            datasets = _datasets(f)
            assert datasets
            assert all(ds.fletcher32 for ds in datasets), path


# -- memory and robustness of the readers, in a child process --------------------------------

# Peak RSS of the child's own image: /proc's VmHWM (ru_maxrss would include the RSS of the
# forked pytest process before exec, hiding any growth).
_PEAK_RSS = """
def peak_rss_mib():
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
"""

_CHILD = textwrap.dedent(
    """
    import json, sys
    from pathlib import Path

    import numpy as np

    from mbi_cli.errors import MbiError
    from mbi_cli.io.demos import read_demos
    from mbi_cli.io.inspect import describe
    from mbi_cli.io.runs import read_run
    from mbi_cli.llr.model import LLR

    PEAK_RSS

    readers = {
        "demos": read_demos,
        "reference": lambda p: LLR.load(p, kinds=("reference",)),
        "inverse": lambda p: LLR.load(p, kinds=("inverse",)),
        "run": read_run,
        "inspect": describe,
    }
    job = json.loads(Path(sys.argv[1]).read_text())

    def rss():  # peak resident memory of this process image, MiB
        return peak_rss_mib()

    def attempt(reader, path):
        try:
            readers[reader](path)
            return "ok"
        except MbiError:
            return "error"
        except BaseException as exc:  # the failure this test looks for
            return f"{type(exc).__name__}: {exc}"

    for kind, path in job["sources"].items():  # the baseline: import and read valid files
        kind = kind.removesuffix("_old")
        assert attempt(kind, path) == "ok" and attempt("inspect", path) == "ok"
    base = rss()
    cases = {name: attempt(reader, path) for name, (reader, path) in job["cases"].items()}
    sweep = {}
    scratch = Path(job["scratch"])
    for kind, path in job["sources"].items():
        data = Path(path).read_bytes()
        for off in np.linspace(0, len(data) - 1, job["flips"]).astype(int):
            flipped = bytearray(data)
            flipped[off] ^= 0xFF
            target = scratch / f"{kind}-{off}.h5"
            target.write_bytes(bytes(flipped))
            for reader in (kind.removesuffix("_old"), "inspect"):
                sweep[f"{kind}@{off}/{reader}"] = attempt(reader, str(target))
            target.unlink()
    print(json.dumps({"base_mib": base, "peak_mib": rss(), "cases": cases, "sweep": sweep}))
    """
).replace("PEAK_RSS", _PEAK_RSS)


def test_the_readers_allocate_nothing_and_never_crash(sources, mutated, special, tmp_path):
    job = {
        "sources": {k: str(p) for k, p in sources.items()},
        "cases": {c.name: (c.reader, str(mutated[c.name])) for c in CASES}
        | {f"{w}/{r}": (r, str(special[w])) for w in SPECIAL for r in READERS},
        "scratch": str(tmp_path),
        "flips": 40,
    }
    (tmp_path / "job.json").write_text(json.dumps(job))
    (tmp_path / "child.py").write_text(_CHILD)
    proc = subprocess.run(
        [sys.executable, str(tmp_path / "child.py"), str(tmp_path / "job.json")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert all(v == "error" for v in report["cases"].values()), report["cases"]
    crashed = {k: v for k, v in report["sweep"].items() if v not in ("ok", "error")}
    assert not crashed, crashed  # a flipped byte anywhere: an mbi error or a valid read
    # no allocation beyond a few MB above the baseline of importing and reading valid files
    assert report["peak_mib"] - report["base_mib"] < 16, report


# -- the real commands -----------------------------------------------------------------------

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


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_commands_refuse_mutated_files_in_one_line(sources, mutated, special, tmp_path):
    previous: dict[Path, str] = {}  # output file -> digest: each case has its own outputs

    def output(case: str, kind: str) -> Path:
        path = tmp_path / "outs" / case / f"{kind}.h5"
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(sources[kind], path)
        previous[path] = _digest(path)
        return path

    missing = tmp_path / "missing.h5"

    def fit(demos):
        out = output(demos.stem, "reference")
        # --force: the outputs exist on purpose (they must come through unchanged)
        return ["fit-reference", str(demos), "-c", str(CONFIG), "--out", str(out), "--force"]

    def imitate(reference, inverse=None):
        case = (inverse or reference).stem
        extra = ["--inverse", str(inverse)] if inverse else []
        return [
            "imitate", "-c", str(CONFIG), "--reference", str(reference), *extra,
            "--inverse-out", str(output(case, "inverse")), "--run-out", str(output(case, "run")),
            "-n", "1", "--force",
        ]  # fmt: skip

    def on(command: str, path: Path) -> tuple[list[str], Path]:
        return [command, str(path)], path

    cases = {
        # per command: a missing input gives the baseline memory of its imports
        "fit/missing": (fit(missing), missing),
        "fit/flip": (fit(mutated["d_flip_state"]), mutated["d_flip_state"]),
        "fit/passwd": (fit(mutated["d_external_passwd"]), mutated["d_external_passwd"]),
        "fit/alpha": (fit(mutated["d_alpha_100"]), mutated["d_alpha_100"]),
        "fit/1e10": (fit(mutated["d_declared_1e10_rows"]), mutated["d_declared_1e10_rows"]),
        "fit/fifo": (fit(special["fifo"]), special["fifo"]),
        "imitate/missing": (imitate(missing), missing),
        "imitate/flip": (imitate(mutated["r_flip_inputs"]), mutated["r_flip_inputs"]),
        "imitate/k": (imitate(mutated["r_k_text"]), mutated["r_k_text"]),
        "imitate/47M": (
            imitate(sources["reference"], mutated["i_declared_47M_x_4"]),
            mutated["i_declared_47M_x_4"],
        ),
        "evaluate/missing": on("evaluate", missing),
        "evaluate/flip": on("evaluate", mutated["u_flip_desired"]),
        "evaluate/meta": on("evaluate", mutated["u_meta_list"]),
        "evaluate/index": on("evaluate", mutated["u_index_text"]),
        "evaluate/fifo": on("evaluate", special["fifo"]),
        "inspect/missing": on("inspect", missing),
        "inspect/fifo": on("inspect", special["fifo"]),
        "inspect/link": on("inspect", mutated["x_external_link"]),
        "inspect/loop": on("inspect", mutated["u_soft_link_loop"]),
        "inspect/cut": on("inspect", mutated["d_truncated_half"]),
        "inspect/folder": on("inspect", special["folder"]),
        "inspect/symlinks": on("inspect", special["symlink_loop"]),
    }
    script = tmp_path / "cli.py"
    script.write_text(_CLI)

    def run(item):
        name, (args, _) = item
        rss = tmp_path / f"{name.replace('/', '-')}.rss"
        env = {**os.environ, "COLUMNS": "1000", "MBI_TEST_RSS": str(rss)}
        proc = subprocess.run(
            [sys.executable, str(script), *args],
            capture_output=True, text=True, timeout=60, env=env,
        )  # fmt: skip
        return name, proc, float(rss.read_text()) if rss.exists() else None

    with ThreadPoolExecutor(max_workers=2) as pool:
        results = {name: (proc, rss) for name, proc, rss in pool.map(run, cases.items())}
    for name, (proc, rss) in results.items():
        path = cases[name][1]
        out = proc.stdout + proc.stderr
        assert proc.returncode in (2, 4), (name, proc.returncode, out[-2000:])  # usage, data
        assert "Traceback" not in out, (name, out[-2000:])
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and str(path) in lines[0], (name, proc.stderr)
        baseline = results[name.split("/")[0] + "/missing"][1]
        assert rss is not None and rss - baseline < 16, (name, rss, baseline)
    assert {p: _digest(p) for p in previous} == previous  # the previous outputs are untouched


# -- paths named inside a run file -----------------------------------------------------------


def test_evaluate_opens_the_files_a_run_names_only_when_asked(sources, special, tmp_path):
    run = tmp_path / "run.h5"
    shutil.copyfile(sources["run"], run)
    fifo = special["fifo"]
    json_meta(lambda m: {**m, "demos": str(fifo)})(run)
    result, _ = pipeline.evaluate(run)  # the FIFO named in the file is not touched: no hang
    assert len(result["episodes"]) == 2
    with pytest.raises(DataFormatError, match="meta.demos.*FIFO"):
        pipeline.evaluate(run, follow_meta=True)
    # given explicitly, a regular file is read whatever the run names
    pipeline.evaluate(run, demos_path=sources["demos"])


def test_an_arm_run_says_the_same_whether_or_not_the_named_files_exist(sources, tmp_path):
    from mbi_cli.config import config_from_yaml_text

    arm = load_config(ROOT / "configs" / "edro.yaml")
    messages = []
    for i, reference in enumerate((sources["reference"], tmp_path / "absent.h5")):
        run = tmp_path / f"arm{i}.h5"
        log = RunLog(
            episodes=[], Ts=arm.system.Ts, state_names=arm.system.state_names,
            units=arm.system.units, periodic=arm.system.periodic_mask,
            input_names=arm.system.input_names, input_units=arm.system.input_units,
            config_yaml=arm.to_yaml(), meta={"reference": str(reference)},
        )  # fmt: skip
        write_run(run, log)
        assert config_from_yaml_text(read_run(run).config_yaml).plant.type == "edro"
        with pytest.raises(DataFormatError) as exc:
            pipeline.evaluate(run)
        messages.append(str(exc.value).replace(str(run), "RUN"))
    assert messages[0] == messages[1] and "--use-run-paths" in messages[0]
