"""Checksums (issue 22, "data silently wrong"): a flipped bit is an error, never other data.

Files are written in the HDF5 1.10 format, whose superblock, object headers and chunk
indexes carry checksums, with Fletcher-32 on every dataset's data; the stored config text
(a variable-length string, which HDF5 does not checksum) has a SHA-256 digest beside it.

The flip tests find one dataset's metadata in the file by its structure (its object header
and every continuation, the layout message's chunk index: a fixed array's header and data
block), flip every bit of every byte of it, one at a time, and read each flipped file with
mbi's reader: each read must give the original data or a one-line DataFormatError, never
other data. A control shows the same flips through the old format (1.8's version-1 B-tree
chunk index, no checksum) do read other data: the test sees what it looks for.
"""

from __future__ import annotations

import collections
import os
import shutil
import struct
import subprocess
import sys
import tarfile
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from mbi_cli.config import load_config
from mbi_cli.core.demo import Demo
from mbi_cli.core.episode import EpisodeLog
from mbi_cli.errors import ConfigError, DataFormatError
from mbi_cli.io.demos import DemoSet, read_demos, write_demos
from mbi_cli.io.runs import RunLog, read_run, write_run
from mbi_cli.storage import hdf5
from mbi_cli.storage.hdf5 import atomic_h5, config_digest, str_list

from ..paths import ROOT

MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]
CONFIG = ROOT / "configs" / "pendulum.yaml"
TS = 0.03
#: The dataset whose metadata is flipped: 1100 rows, so gzip-compressed in 2 chunks.
TARGET = "demos/demo_000/state"


def _demos(n: int = 1100) -> DemoSet:
    rng = np.random.default_rng(0)
    state = np.column_stack([rng.uniform(-3, 3, n), rng.normal(0, 5, n)])
    demo = Demo(t=TS * np.arange(n), state=state, direction="cw", source="test")
    return DemoSet([demo], TS, ("alpha", "alpha_dot"), ("rad", "rad/s"), np.array([True, False]),
                   config_yaml="system:\n  Ts: 0.03\n")  # fmt: skip


# -- where one dataset's metadata lies -------------------------------------------------------


def _header_chunk0(data: bytes, addr: int) -> tuple[int, int, int, int]:
    """``(start, end, messages_start, messages_end)`` of the first chunk of the version-2
    object header at ``addr`` (signature, version, flags, ..., messages, checksum)."""
    assert data[addr : addr + 4] == b"OHDR", "not a version-2 object header"
    flags = data[addr + 5]
    pos = addr + 6 + (16 if flags & 0x20 else 0) + (4 if flags & 0x10 else 0)
    width = 1 << (flags & 0x03)
    size = int.from_bytes(data[pos : pos + width], "little")
    return addr, pos + width + size + 4, pos + width, pos + width + size


def _messages(data: bytes, flags: int, chunks: list) -> list[tuple[int, bytes]]:
    """Every message of the header, following (and appending to ``chunks``) continuations."""
    out, i = [], 0
    while i < len(chunks):
        _, _, pos, end = chunks[i]
        head = 4 + (2 if flags & 0x04 else 0)  # type, size, flags (+ creation order)
        while pos + head <= end:
            mtype, size = data[pos], int.from_bytes(data[pos + 1 : pos + 3], "little")
            body = data[pos + head : pos + head + size]
            out.append((mtype, body))
            if mtype == 0x10:  # continuation: a chunk "OCHK" ... checksum
                at, length = struct.unpack_from("<QQ", body)
                assert data[at : at + 4] == b"OCHK"
                chunks.append((at, at + length, at + 4, at + length - 4))
            pos += head + size
        i += 1
    return out


def metadata_ranges(path: Path, name: str) -> dict[str, tuple[int, int]]:
    """Byte ranges ``[start, end)`` of dataset ``name``'s metadata in the file at ``path``:
    its object header (every chunk) and its chunk index (HDF5 1.10 layout, version 4)."""
    data = path.read_bytes()
    with h5py.File(path, "r") as f:
        addr = h5py.h5o.get_info(f[name].id).addr
    chunks = [_header_chunk0(data, addr)]  # _messages adds the continuation chunks
    layout = next(body for mtype, body in _messages(data, data[addr + 5], chunks) if mtype == 8)
    ranges = {f"object header chunk {i}": (a, b) for i, (a, b, _, _) in enumerate(chunks)}
    assert layout[0] == 4 and layout[1] == 2, "expected a chunked layout, version 4"
    ndims, width = layout[3], layout[4]
    at = 5 + ndims * width
    index = layout[at]
    if index == 1:  # a single chunk: its address is in the layout message, in the header
        return ranges
    assert index == 3, f"chunk index type {index}, expected 3 (fixed array)"
    (fahd,) = struct.unpack_from("<Q", layout, at + 2)
    assert data[fahd : fahd + 4] == b"FAHD"
    element, n = data[fahd + 6], struct.unpack_from("<Q", data, fahd + 8)[0]
    (fadb,) = struct.unpack_from("<Q", data, fahd + 16)
    assert data[fadb : fadb + 4] == b"FADB" and n <= 1 << data[fahd + 7]  # one page
    ranges["chunk index header"] = (fahd, fahd + 28)
    ranges["chunk index data block"] = (fadb, fadb + 14 + n * element + 4)
    return ranges


# -- flipping --------------------------------------------------------------------------------


def _same(a: DemoSet, b: DemoSet) -> bool:
    return (
        a.Ts == b.Ts and a.state_names == b.state_names and a.units == b.units
        and np.array_equal(a.periodic, b.periodic) and a.config_yaml == b.config_yaml
        and len(a.demos) == len(b.demos)
        and all(np.array_equal(x.t, y.t) and np.array_equal(x.state, y.state)
                and x.direction == y.direction and x.source == y.source
                for x, y in zip(a.demos, b.demos, strict=True))
    )  # fmt: skip


def flip_outcomes(path: Path, flips, scratch: Path) -> collections.Counter:
    """Read ``path`` with each ``(offset, bit)`` of ``flips`` flipped, one at a time (a
    copy in ``scratch``): a count of "identical", "refused" (a clear DataFormatError) and,
    for what must not happen, "silent" (other data), "unclear: ..." and any exception."""
    data = path.read_bytes()
    original = read_demos(path)
    target = scratch / "flipped.h5"
    target.write_bytes(data)
    out: collections.Counter = collections.Counter()
    fd = os.open(target, os.O_RDWR)  # one byte changed in place and back: no file rewritten
    try:
        for offset, bit in flips:
            os.pwrite(fd, bytes([data[offset] ^ (1 << bit)]), offset)
            out[_outcome(target, original)] += 1
            os.pwrite(fd, data[offset : offset + 1], offset)
    finally:
        os.close(fd)
    return out


def _outcome(target: Path, original: DemoSet) -> str:
    try:
        got = read_demos(target)
    except DataFormatError as exc:
        text = str(exc)
        clear = text.startswith(f"{target}: ") and "\n" not in text and len(text) < 400
        return "refused" if clear else f"unclear: {text[:200]}"
    except BaseException as exc:  # a crash: what this test looks for
        return f"{type(exc).__name__}: {exc}"
    return "identical" if _same(got, original) else "silent"


def _every_bit(ranges: dict[str, tuple[int, int]]) -> list[tuple[int, int]]:
    return [(o, b) for a, z in ranges.values() for o in range(a, z) for b in range(8)]


@pytest.fixture(scope="module")
def demos_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("flips") / "demos.h5"
    write_demos(path, _demos())
    return path


def test_files_are_written_in_the_checksummed_format(demos_file):
    with h5py.File(demos_file, "r") as f:
        assert f.id.get_create_plist().get_version()[0] == 3  # superblock 3: checksummed
        for name in ("demos/demo_000/t", TARGET):
            ds = f[name]
            assert h5py.h5o.get_info(ds.id).hdr.version == 2  # object header 2: checksummed
            assert ds.fletcher32 and ds.compression == "gzip"
        assert f[TARGET].id.get_num_chunks() == 2
    ranges = metadata_ranges(demos_file, TARGET)
    # the attributes added after creation went to a continuation chunk (OCHK)
    assert set(ranges) == {"object header chunk 0", "object header chunk 1",
                           "chunk index header", "chunk index data block"}  # fmt: skip
    assert 250 < sum(b - a for a, b in ranges.values()) < 1000


def test_a_small_dataset_keeps_its_chunk_in_the_checksummed_header(tmp_path):
    path = tmp_path / "small.h5"
    write_demos(path, _demos(40))
    assert list(metadata_ranges(path, TARGET)) == ["object header chunk 0"]  # single chunk


@pytest.mark.slow
def test_every_bit_of_one_datasets_metadata_is_refused_or_harmless(demos_file, tmp_path):
    """Exhaustive: every bit of the object header and the chunk index (~2,800 reads)."""
    flips = _every_bit(metadata_ranges(demos_file, TARGET))
    outcomes = flip_outcomes(demos_file, flips, tmp_path)
    assert sum(outcomes.values()) == len(flips) > 2000
    assert set(outcomes) <= {"identical", "refused"}, outcomes  # 0 silent changes, 0 crashes


def test_a_flipped_bit_in_every_metadata_byte_is_refused_or_harmless(demos_file, tmp_path):
    """The fast subset: one bit of every byte (bit = offset mod 8, so all 8 positions)."""
    flips = [(o, o % 8) for a, z in metadata_ranges(demos_file, TARGET).values()
             for o in range(a, z)]  # fmt: skip
    outcomes = flip_outcomes(demos_file, flips, tmp_path)
    assert sum(outcomes.values()) == len(flips) > 250
    assert set(outcomes) <= {"identical", "refused"}, outcomes


def test_flipped_data_bits_are_refused_by_fletcher32(demos_file, tmp_path):
    with h5py.File(demos_file, "r") as f:
        dsid = f[TARGET].id
        chunks = [dsid.get_chunk_info(i) for i in range(dsid.get_num_chunks())]
    flips = [(c.byte_offset + k * c.size // 40, k % 8) for c in chunks for k in range(40)]
    assert flip_outcomes(demos_file, flips, tmp_path) == {"refused": len(flips)}


def _v1_btree_node(path: Path, name: str) -> int:
    """Address of the version-1 B-tree (chunk index) of a dataset in the 1.8 format."""
    data = path.read_bytes()
    with h5py.File(path, "r") as f:
        addr = h5py.h5o.get_info(f[name].id).addr
    chunks = [_header_chunk0(data, addr)]
    layout = next(b for t, b in _messages(data, data[addr + 5], chunks) if t == 8)
    assert layout[:2] == b"\x03\x02", "expected a chunked layout, version 3"
    (node,) = struct.unpack_from("<Q", layout, 3)
    assert data[node : node + 4] == b"TREE"
    return node


def test_control_the_old_format_reads_flipped_index_bits_as_other_data(tmp_path, monkeypatch):
    """What the flip tests look for is there to see: the 1.8 format (version-1 B-tree chunk
    index, no checksum) gives other data, silently, for bits of the node's entry count and
    of a key's chunk offset (exhaustively: 252 of 23,600 flips of this dataset's header and
    index)."""
    monkeypatch.setattr(hdf5, "LIBVER", ("v108", "v110"))
    path = tmp_path / "old.h5"
    write_demos(path, _demos())
    node = _v1_btree_node(path, TARGET)
    # byte 6: the node's entry count (fewer: a chunk missing, read as zeros); bytes 40-47:
    # the first key's column offset (the first chunk is looked for elsewhere: zeros)
    flips = [(node + 6, b) for b in range(2, 6)] + [(node + 40, b) for b in range(1, 8)]
    outcomes = flip_outcomes(path, flips, tmp_path)
    assert outcomes["silent"] >= 8, outcomes


def test_a_chunk_never_written_is_refused(tmp_path):
    path = tmp_path / "demos.h5"
    write_demos(path, _demos())
    with h5py.File(path, "r+") as f:
        g = f["demos/demo_000"]
        data = g["state"][()]
        del g["state"]
        ds = g.create_dataset("state", shape=data.shape, dtype=data.dtype, chunks=(550, 2),
                              fletcher32=True)  # fmt: skip
        ds[:550] = data[:550]  # the second chunk never written: it would read as zeros
    with pytest.raises(DataFormatError, match=r"only 1 of its 2 chunks were written; refused"):
        read_demos(path)


# -- the stored config -----------------------------------------------------------------------


def _run_file(path: Path, config_yaml: str) -> None:
    T = 40
    rng = np.random.default_rng(1)
    episode = EpisodeLog(
        index=0, t=TS * np.arange(T), state=np.zeros((T + 1, 2)), desired=np.zeros((T, 2)),
        u=rng.uniform(-1, 1, (T, 1)), step_time=np.full(T, 1e-4),
        flags=np.zeros(T, np.uint8), memory_size=np.arange(1, T + 1, dtype=np.int64),
    )  # fmt: skip
    run = RunLog([episode], TS, ("alpha", "alpha_dot"), ("rad", "rad/s"), np.array([True, False]),
                 ("u",), config_yaml, {"seed": 0})  # fmt: skip
    write_run(path, run)


def _flip_text(path: Path, text: bytes, at: int, mask: int) -> None:
    data = bytearray(path.read_bytes())
    assert data.count(text) == 1
    data[data.index(text) + at] ^= mask
    path.write_bytes(bytes(data))


def _drop_digest(path: Path) -> None:
    with h5py.File(path, "r+") as f:
        del f.attrs["config_sha256"]


def _mbi(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*MBI, *args], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "COLUMNS": "1000"})  # fmt: skip


def test_a_flipped_bit_in_the_stored_config_is_refused(tmp_path):
    yaml_text = load_config(CONFIG, ["success.hold_s=2.5"]).to_yaml()
    assert yaml_text.count("hold_s: 2.5") == 1
    path = tmp_path / "run.h5"
    _run_file(path, yaml_text)
    assert read_run(path).stored_config().success.hold_s == 2.5
    _flip_text(path, b"hold_s: 2.5", len("hold_s: 2."), 0x01)  # "5" -> "4"
    with pytest.raises(DataFormatError, match="stored config does not match the SHA-256") as e:
        read_run(path)
    assert str(e.value).startswith(f"{path}: the file is damaged")
    proc = _mbi("evaluate", str(path))
    assert proc.returncode == 4, proc.stdout + proc.stderr  # a data error
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not match the SHA-256" in lines[0], proc.stderr
    # the control: without the digest (a file from before it) the flip is read as 2.4
    _drop_digest(path)
    assert read_run(path).stored_config().success.hold_s == 2.4


def test_broken_stored_yaml_is_an_error_never_the_defaults(tmp_path):
    path = tmp_path / "run.h5"
    good = load_config(CONFIG, ["success.hold_s=2.5"]).to_yaml()
    _run_file(path, good.replace("hold_s: 2.5", "hold_s: [2.5"))  # broken YAML, digest matches
    run = read_run(path)  # the file is intact: only its config does not parse
    with pytest.raises(ConfigError, match=r"run.h5 \(its config\)"):
        run.stored_config()
    proc = _mbi("evaluate", str(path))
    assert proc.returncode == 3, proc.stdout + proc.stderr  # a config error
    assert "its config" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert "succe" not in proc.stdout  # no table judged by a default criterion


def test_files_without_a_digest_are_read_and_a_malformed_one_is_refused(tmp_path):
    path = tmp_path / "demos.h5"
    write_demos(path, _demos(40))
    with h5py.File(path, "r") as f:
        assert f.attrs["config_sha256"] == config_digest("system:\n  Ts: 0.03\n").encode()
    _drop_digest(path)
    assert read_demos(path).config_yaml == "system:\n  Ts: 0.03\n"
    with h5py.File(path, "r+") as f:
        f.attrs["config_sha256"] = np.bytes_("0" * 63)
    with pytest.raises(DataFormatError, match="'config_sha256' is not a SHA-256 digest"):
        read_demos(path)


def test_an_empty_config_has_a_digest_too(tmp_path):
    path = tmp_path / "demos.h5"
    with atomic_h5(path, "demos") as f:
        f.attrs["state_names"] = str_list(["x"])
    with h5py.File(path, "r") as f:
        assert f.attrs["config"] == "" and f.attrs["config_sha256"] == config_digest("").encode()


# -- the previous version reads these files --------------------------------------------------

#: The last version that landed before this format change (1.8 format, no config digest).
PREVIOUS = "b44ee317b7825eca00b0e8b880258b6cbb2ef75d"

_READ_ALL = textwrap.dedent(
    """
    import sys
    import mbi_cli
    from mbi_cli.io.demos import read_demos
    from mbi_cli.io.inspect import describe
    from mbi_cli.io.runs import read_run
    from mbi_cli.llr.model import LLR

    assert mbi_cli.__file__.startswith(sys.argv[1]), mbi_cli.__file__
    demos, run, inverse = sys.argv[2:5]
    print(len(read_demos(demos).demos), len(read_run(run).episodes), len(LLR.load(inverse)))
    # the stored config's text (validating it is the schema's business: this version's
    # config may hold keys the previous one does not know)
    print(read_run(run).config_yaml.count("hold_s: 2.5"))
    for p in (demos, run, inverse):
        describe(p)
    """
)


def test_the_previous_version_reads_the_files_this_one_writes(tmp_path):
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    archive = tmp_path / "previous.tar"
    made = subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), PREVIOUS,
                           "mbi_cli"], capture_output=True, text=True)  # fmt: skip
    if made.returncode != 0:
        pytest.skip(f"the previous version is not in this checkout: {made.stderr.strip()}")
    previous = tmp_path / "previous"
    with tarfile.open(archive) as tar:
        tar.extractall(previous, filter="data")
    from mbi_cli.imitation.models import new_inverse

    cfg = load_config(CONFIG, ["success.hold_s=2.5"])
    demos, run, inverse = tmp_path / "demos.h5", tmp_path / "run.h5", tmp_path / "inverse.h5"
    write_demos(demos, _demos())
    _run_file(run, cfg.to_yaml())
    model = new_inverse(cfg)
    for i in range(5):
        model.learn([0.1 * i, 0.0, 0.0, 0.0], [0.5])
    model.save(inverse, kind="inverse", config_yaml=cfg.to_yaml())
    proc = subprocess.run(
        [sys.executable, "-c", _READ_ALL, str(previous), str(demos), str(run), str(inverse)],
        capture_output=True, text=True, timeout=120,
        env={**os.environ, "PYTHONPATH": str(previous), "PYTHONSAFEPATH": "1"},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["1", "1", "5", "1"]
