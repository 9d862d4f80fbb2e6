"""Demonstrations from other loggers: CSV, NPZ and ROS 1/2 bags in, CSV and NPZ out.

:func:`import_demos` reads one file into a :class:`~mbi_cli.io.demos.DemoSet` with the
config's state layout and ``Ts``, validated like a recorded demos file (finite values, a time
step of ``Ts`` within :data:`~mbi_cli.io.demos.TS_RTOL`, at least 2 samples per demo, periodic
states in [-pi, pi)); :func:`export_demos` writes a set as CSV or NPZ (its inverse).
``mbi import`` and ``mbi export`` call them (through :mod:`mbi_cli.pipeline`). Layouts and an
example: ``docs/formats.md``, "Importing demonstrations".

**CSV**: a header row naming ``t`` and every state of ``system.state_names``; optional ``demo``
(the demonstration's name: rows with the same name, together, form one demo; without it the
file is one demo) and ``direction`` (a label kept with the demo, e.g. cw/ccw). Other columns
(a logged input ``u``, a second clock, ...) are ignored and named in a note: demonstrations
are states only. Comma, semicolon or tab separated (from the header), UTF-8, blank rows
skipped. Every error names the file, the row (1-based as a spreadsheet shows it, the header
is row 1) and the column.

**NPZ** (``numpy.savez``): arrays ``t`` (n,) and ``state`` (n, d); optional ``demo`` (n,)
integers or text, ``direction`` (n,) text, ``state_names`` (d,) text (columns are then taken
by name). Read with ``allow_pickle=False`` after each array's header was checked (shape,
type, size), so an object array or a pickle is refused before anything is loaded.

**ROS bags** (ROS 1 ``.bag``, ROS 2 bag folder or its ``.db3``/``.mcap`` file) through the
optional package ``rosbags`` (``pip install 'mbi-cli[ros]'``): the config's ``importer.ros``
maps message fields to state names (see :func:`check_ros_mapping`); each topic's messages are
put on the time of their header stamp (or the bag's log time) and resampled to ``Ts`` by
linear interpolation (periodic states on the unwrapped angle) over the time all topics cover.
A pause longer than ``gap_s`` in any topic ends a demonstration.

Decisions:

- ``t`` is stored relative to each demo's first sample (``t - t[0]``, computed exactly from
  the CSV text), so a logger's absolute clock (Unix time) works.
- Periodic states given unwrapped (a logger's cumulative encoder angle) are wrapped into
  [-pi, pi) with a note saying how many and where, rather than refused: the angle modulo 2 pi
  is the same physical state. Values already in [-pi, pi) are kept bit for bit.
- Never trust a file: only regular files (a FIFO or device is refused without opening it);
  at most :data:`MAX_IMPORT_BYTES` per CSV/NPZ file (NPZ: also its arrays' declared sizes) and
  :data:`MAX_IMPORT_ROWS` samples or messages per file.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import math
import os
import re
import stat
import zipfile
import zlib
from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from mbi_cli.errors import ConfigError, DataFormatError, InputError
from mbi_cli.io.demos import TS_RTOL, DemoSet
from mbi_cli.io.untrusted import check_regular_file
from mbi_cli.plants.base import wrap_angle
from mbi_cli.teachers.demo import Demo

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = [
    "FORMATS",
    "MAX_IMPORT_BYTES",
    "MAX_IMPORT_ROWS",
    "check_ros_mapping",
    "detect_format",
    "export_demos",
    "import_demos",
    "parse_field_path",
]

#: Largest CSV or NPZ file imported, bytes (NPZ: also the sum of its arrays' sizes).
MAX_IMPORT_BYTES = 512 << 20
#: Most samples (CSV rows, NPZ entries, resampled bag states) or bag messages per file.
MAX_IMPORT_ROWS = 10_000_000
#: Most arrays an NPZ file may hold.
MAX_NPZ_MEMBERS = 64
#: Formats by name; ``detect_format`` picks one from the suffix.
FORMATS = ("csv", "npz", "ros", "lerobot", "minari")

_SUFFIXES = {".csv": "csv", ".npz": "npz", ".bag": "ros", ".db3": "ros", ".mcap": "ros"}
_OPTIONAL_COLUMNS = ("demo", "direction")
_PI = math.pi


def _short(text: str, n: int = 40) -> str:
    """A value as quoted in a message (long ones cut, so the message stays one line)."""
    text = repr(text)
    return text if len(text) <= n else text[: n - 4] + "...'"


def _fmt_bytes(n: int) -> str:
    return f"{n / (1 << 20):.3g} MiB" if n >= 1 << 20 else f"{n} bytes"


# -- format detection and opening --------------------------------------------------------------


def detect_format(path: str | os.PathLike, fmt: str | None = None) -> str:
    """The format of ``path``: ``fmt`` if given, else from the suffix (a folder: a ROS 2 bag).

    Raises
    ------
    InputError
        ``fmt`` is not one of :data:`FORMATS`, or the suffix says nothing.
    """
    if fmt is not None:
        if fmt not in FORMATS:
            raise InputError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
        return fmt
    from mbi_cli.io.minari_import import is_minari_source

    if is_minari_source(path):
        return "minari"
    p = Path(path)
    if p.is_dir():
        from mbi_cli.io.lerobot import is_lerobot_dataset

        return "lerobot" if is_lerobot_dataset(p) else "ros"
    kind = _SUFFIXES.get(p.suffix.lower())
    if p.suffix.lower() in (".h5", ".hdf5"):
        raise InputError(
            f"{path}: an HDF5 file; mbi reads its own demonstrations files as they are "
            "(mbi fit-reference), other HDF5 layouts are not imported (export them as CSV or NPZ)"
        )
    if kind is None:
        raise InputError(
            f"{path}: cannot tell the format from the name; expected a .csv, .npz, .bag, .db3 "
            "or .mcap file or a ROS 2 bag folder, or give the format (--format csv|npz|ros)"
        )
    return kind


def _open_input(path: Path) -> IO[bytes]:
    """A regular file opened for reading (never blocks), refused when too large."""
    check_regular_file(path)  # a FIFO or device is refused from stat, before opening
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise DataFormatError(f"{path}: cannot open ({exc.strerror or exc})") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):  # swapped for something else after the check
        os.close(fd)
        raise DataFormatError(f"{path}: not a regular file; mbi reads only regular files")
    if st.st_size > MAX_IMPORT_BYTES:
        os.close(fd)
        raise DataFormatError(
            f"{path}: {_fmt_bytes(st.st_size)}, larger than the {_fmt_bytes(MAX_IMPORT_BYTES)} "
            "mbi imports from one file; split it into several files"
        )
    return os.fdopen(fd, "rb")


# -- common: raw demos to a checked DemoSet --------------------------------------------------


@dataclass
class _Raw:
    """One demonstration as read, before the periodic columns are wrapped."""

    t: np.ndarray  # (n,) relative to the first sample
    state: np.ndarray  # (n, d), columns in the config's order
    direction: str
    source: str
    where: Callable[[int], str]  # sample index -> "row 7" / "sample 5", for notes


def _finish(raws: list[_Raw], config: Config, path: Path, notes: list[str] | None) -> DemoSet:
    """Wrap periodic states into [-pi, pi) (noting it) and build the checked set."""
    s = config.system
    for j in np.flatnonzero(s.periodic_mask):
        count, first = 0, None
        for raw in raws:
            col = raw.state[:, j]
            out = ~((col >= -_PI) & (col < _PI))
            if out.any():
                i = int(np.argmax(out))
                if first is None:
                    first = (raw.where(i), float(col[i]), float(wrap_angle(float(col[i]))))
                count += int(out.sum())
                raw.state[:, j] = wrap_angle(col)
        if count and notes is not None:
            at, v, w = first
            notes.append(
                f"{path}: wrapped {count} value(s) of periodic state '{s.state_names[j]}' into "
                f"[-pi, pi) (first at {at}: {v:.6g} -> {w:.6g})"
            )
    demos = [Demo(t=r.t, state=r.state, direction=r.direction, source=r.source) for r in raws]
    try:
        return DemoSet.from_config(demos, config, source=str(path))
    except InputError as exc:  # pragma: no cover - every reader checks these first
        raise DataFormatError(f"{path}: {exc}") from None


def interp_state(grid: np.ndarray, times: np.ndarray, col: np.ndarray, periodic: bool):
    """One state's samples ``col`` (n,) at ``times`` (n,), linearly interpolated at ``grid``
    (m,); a periodic state on its unwrapped angle (the short way across +-pi), wrapped back
    into [-pi, pi). For every importer that resamples to ``Ts``."""
    if not periodic:
        return np.interp(grid, times, col)
    return wrap_angle(np.interp(grid, times, np.unwrap(col)))


def _ts_text(config: Config) -> str:
    return f"Ts = {config.system.Ts:.9g} s (system.Ts of {config.source})"


# -- CSV ----------------------------------------------------------------------------------------


class _CsvDemo:
    """Samples of one demonstration while a CSV file is read."""

    def __init__(self, name: str, row: int) -> None:
        self.name = name
        self.first_row = row
        self.t = array("d")
        self.state = array("d")
        self.rows = array("q")
        self.t0: Decimal | None = None
        self.prev: tuple[Decimal, str, int] | None = None
        self.direction: tuple[str, int] | None = None


def _read_csv(path: Path, config: Config, notes: list[str] | None) -> DemoSet:
    s = config.system
    names, d, Ts = s.state_names, s.n_state, s.Ts
    expected = f"a header row naming t, {', '.join(names)} (and optionally demo, direction)"
    with _open_input(path) as raw:
        lines = _utf8_lines(raw)
        try:
            first = next(lines, "")
        except UnicodeDecodeError:
            raise DataFormatError(
                f"{path}: row 1: not UTF-8 text; save the file as UTF-8 CSV"
            ) from None
        if not first.strip():
            raise DataFormatError(
                f"{path}: row 1: no header (the file is empty); expected {expected}"
            )
        if len(first) > 1 << 20:
            raise DataFormatError(f"{path}: row 1: the header is longer than 1 MiB; refused")
        # the separator from the header: comma, else tab, else semicolon
        delim = next((c for c in (",", "\t", ";") if c in first), ",")
        reader = csv.reader(itertools.chain([first], lines), delimiter=delim, strict=True)
        records = _records(path, reader)
        _, header = next(records)
        header = [c.strip() for c in header]
        cols = _csv_header(path, header, names, expected, notes)
        demos = _csv_rows(path, records, cols, header, d, Ts, config)
    raws = []
    for demo in demos:
        rows = np.frombuffer(demo.rows, dtype=np.int64)
        raws.append(
            _Raw(
                t=np.frombuffer(demo.t, dtype=float).copy(),
                state=np.frombuffer(demo.state, dtype=float).reshape(-1, d).copy(),
                direction=demo.direction[0] if demo.direction else "",
                source=f"import:{path.name}" + (f":{demo.name}" if demo.name else ""),
                where=lambda i, rows=rows: f"row {int(rows[i])}",
            )
        )
    return _finish(raws, config, path, notes)


def _utf8_lines(raw: IO[bytes]) -> Any:
    """The file's lines as text; decoded one by one, so a bad byte is found in its row."""
    first = True
    for line in raw:
        if first:
            line, first = line.removeprefix(b"\xef\xbb\xbf"), False  # a spreadsheet's BOM
        yield line.decode("utf-8")


def _records(path: Path, reader: Any) -> Any:
    """(row number, fields) of each record; the header is row 1 (blank rows counted)."""
    row_no = 0
    it = iter(reader)
    while True:
        try:
            row = next(it)
        except StopIteration:
            return
        except csv.Error as exc:
            raise DataFormatError(f"{path}: row {row_no + 1}: not valid CSV ({exc})") from None
        except UnicodeDecodeError:
            raise DataFormatError(
                f"{path}: row {row_no + 1}: not UTF-8 text; save the file as UTF-8 CSV"
            ) from None
        row_no += 1
        yield row_no, row


def _csv_header(
    path: Path, header: list[str], names: Sequence[str], expected: str, notes: list[str] | None
) -> dict[str, int]:
    """Column index of t, each state, demo and direction; the header checked."""
    cols: dict[str, int] = {}
    for i, name in enumerate(header):
        if not name:
            raise DataFormatError(f"{path}: row 1 (header), column {i + 1}: empty name; "
                                  f"expected {expected}")  # fmt: skip
        if name in cols:
            raise DataFormatError(
                f"{path}: row 1 (header), column {i + 1}: {_short(name)} appears twice "
                f"(also column {cols[name] + 1})"
            )
        cols[name] = i
    known = {"t", *names, *_OPTIONAL_COLUMNS}
    extra = [n for n in header if n not in known]
    missing = [n for n in ("t", *names) if n not in cols]
    if missing:
        hint = f"; the header has {', '.join(map(_short, extra))}, not state names" if extra else ""
        raise DataFormatError(
            f"{path}: row 1 (header): missing column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(map(_short, missing))}; expected {expected}{hint}"
        )
    if extra and notes is not None:
        notes.append(
            f"{path}: ignored column{'s' if len(extra) > 1 else ''} "
            f"{', '.join(map(_short, extra))} (not t, demo, direction or a state name)"
        )
    return cols


def _csv_number(path: Path, cell: str, row: int, col: str) -> float:
    text = cell.strip()
    if not text:
        raise DataFormatError(f"{path}: row {row}, column '{col}': empty; expected a number")
    try:
        v = float(text)
    except ValueError:
        raise DataFormatError(
            f"{path}: row {row}, column '{col}': {_short(text)} is not a number"
        ) from None
    if not math.isfinite(v):
        raise DataFormatError(
            f"{path}: row {row}, column '{col}': {_short(text)} is not finite; expected a finite "
            "number"
        )
    return v


def _csv_rows(path, records, cols, header, d, Ts, config) -> list[_CsvDemo]:
    """Read the data rows into demos, checking each value and the time steps as they come."""
    names = config.system.state_names
    i_t, i_state = cols["t"], [cols[n] for n in names]
    i_demo, i_dir = cols.get("demo"), cols.get("direction")
    ncols = len(header)
    demos: list[_CsvDemo] = []
    seen: dict[str, int] = {}
    cur: _CsvDemo | None = None
    n_rows = 0
    for row_no, row in records:
        if not row or all(not c.strip() for c in row):
            continue  # blank rows (a spreadsheet's trailing ones) carry nothing
        if len(row) != ncols:
            raise DataFormatError(
                f"{path}: row {row_no}: {len(row)} fields, expected {ncols} as in the header"
            )
        n_rows += 1
        if n_rows > MAX_IMPORT_ROWS:
            raise DataFormatError(
                f"{path}: row {row_no}: more than {MAX_IMPORT_ROWS:_} samples, the most mbi "
                "imports from one file; split it into several files"
            )
        name = ""
        if i_demo is not None:
            name = row[i_demo].strip()
            if not name:
                raise DataFormatError(
                    f"{path}: row {row_no}, column 'demo': empty; expected the name of the "
                    "demonstration"
                )
        if cur is None or name != cur.name:
            if name in seen:
                raise DataFormatError(
                    f"{path}: row {row_no}, column 'demo': demonstration {_short(name)} appears "
                    f"again after other rows (it started at row {seen[name]}); expected each "
                    "demonstration's rows together"
                )
            if cur is not None:
                _csv_close(path, cur)
            cur = _CsvDemo(name, row_no)
            seen[name] = row_no
            demos.append(cur)
        cell = row[i_t]
        _csv_number(path, cell, row_no, "t")
        try:  # exact: t - t[0] loses nothing to a large clock offset
            t = Decimal(cell.strip())
        except InvalidOperation:
            raise DataFormatError(
                f"{path}: row {row_no}, column 't': {_short(cell.strip())} is not a number"
            ) from None
        if cur.prev is None:
            cur.t0 = t
        else:
            prev_t, prev_text, prev_row = cur.prev
            step = t - prev_t
            of = f" of demonstration {_short(cur.name)}" if cur.name else ""
            if step <= 0:
                raise DataFormatError(
                    f"{path}: row {row_no}, column 't': {_short(cell.strip())} is not greater "
                    f"than {_short(prev_text)} in row {prev_row}; expected t strictly "
                    f"increasing within a demonstration{of} (a 'demo' column separates "
                    "demonstrations)"
                )
            if abs(float(step) - Ts) > TS_RTOL * Ts:
                raise DataFormatError(
                    f"{path}: row {row_no}, column 't': time step {float(step):.9g} s after row "
                    f"{prev_row} differs from {_ts_text(config)}; every demonstration must be "
                    "sampled at Ts (resample it first)"
                )
        cur.prev = (t, cell.strip(), row_no)
        cur.t.append(float(t - cur.t0))
        for name_j, j in zip(names, i_state, strict=True):
            cur.state.append(_csv_number(path, row[j], row_no, name_j))
        cur.rows.append(row_no)
        if i_dir is not None:
            label = row[i_dir].strip()
            if cur.direction is None:
                cur.direction = (label, row_no)
            elif label != cur.direction[0]:
                raise DataFormatError(
                    f"{path}: row {row_no}, column 'direction': {_short(label)} differs from "
                    f"{_short(cur.direction[0])} in row {cur.direction[1]}; expected one "
                    "direction per demonstration"
                )
    if cur is None:
        raise DataFormatError(
            f"{path}: row 2: no data rows after the header; expected at least 2 samples"
        )
    _csv_close(path, cur)
    return demos


def _csv_close(path: Path, demo: _CsvDemo) -> None:
    if len(demo.t) < 2:
        which = f"demonstration {_short(demo.name)}" if demo.name else "the demonstration"
        raise DataFormatError(
            f"{path}: row {demo.first_row}: {which} has 1 sample; expected at least 2"
        )


# -- NPZ ----------------------------------------------------------------------------------------

_NPZ_KNOWN = ("t", "state", "demo", "direction", "state_names")


def _npz_header(path: Path, zf: zipfile.ZipFile, key: str) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype of array ``key`` from its .npy header (no data read)."""
    try:
        with zf.open(key + ".npy") as fp:
            version = np.lib.format.read_magic(fp)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fp)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(fp)
            else:
                raise DataFormatError(
                    f"{path}: array '{key}': .npy format version {version[0]}.{version[1]}, "
                    "expected 1.0 or 2.0"
                )
    except DataFormatError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise DataFormatError(f"{path}: array '{key}': not a readable .npy array ({exc})") from None
    return tuple(int(n) for n in shape), dtype


def _npz_array(path: Path, npz: Any, zf: zipfile.ZipFile, key: str, kinds: str, what: str):
    """Load array ``key`` after checking its header: type kinds, no objects, declared size."""
    shape, dtype = _npz_header(path, zf, key)
    if dtype.hasobject:
        raise DataFormatError(
            f"{path}: array '{key}' holds Python objects (pickled data); refused, expected {what}"
        )
    if dtype.kind not in kinds:
        raise DataFormatError(f"{path}: array '{key}' has dtype {dtype}, expected {what}")
    nbytes = math.prod(shape) * dtype.itemsize
    size = zf.getinfo(key + ".npy").file_size
    if nbytes > size or nbytes > MAX_IMPORT_BYTES:
        raise DataFormatError(
            f"{path}: array '{key}' declares shape {shape} ({_fmt_bytes(nbytes)}), more than "
            "the file holds or mbi imports; refused"
        )
    try:
        return np.asarray(npz[key])
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise DataFormatError(f"{path}: array '{key}': cannot read it ({exc})") from None


def _read_npz(path: Path, config: Config, notes: list[str] | None) -> DemoSet:
    with _open_input(path) as fh:
        if not zipfile.is_zipfile(fh):
            raise DataFormatError(
                f"{path}: not an NPZ file (a zip archive of .npy arrays, as numpy.savez writes)"
            )
        fh.seek(0)
        try:
            npz = np.load(fh, allow_pickle=False)
        except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
            raise DataFormatError(f"{path}: not a readable NPZ file ({exc})") from None
        with npz:
            arrays = _npz_arrays(path, npz, notes)
    return _npz_demos(path, config, arrays, notes)


def _npz_arrays(path: Path, npz: Any, notes: list[str] | None) -> dict[str, np.ndarray]:
    zf = npz.zip
    infos = zf.infolist()
    if len(infos) > MAX_NPZ_MEMBERS:
        raise DataFormatError(
            f"{path}: holds {len(infos)} members, more than the {MAX_NPZ_MEMBERS} mbi reads"
        )
    total = sum(i.file_size for i in infos)
    if total > MAX_IMPORT_BYTES:
        raise DataFormatError(
            f"{path}: its arrays hold {_fmt_bytes(total)} uncompressed, more than the "
            f"{_fmt_bytes(MAX_IMPORT_BYTES)} mbi imports from one file; refused"
        )
    keys = {i.filename[:-4] for i in infos if i.filename.endswith(".npy")}
    for key in ("t", "state"):
        if key not in keys:
            raise DataFormatError(
                f"{path}: missing array '{key}'; expected arrays t (n,) and state (n, d), "
                "optionally demo, direction, state_names"
            )
    extra = sorted(k for k in keys if k not in _NPZ_KNOWN)
    extra += sorted(i.filename for i in infos if not i.filename.endswith(".npy"))
    if extra and notes is not None:
        notes.append(f"{path}: ignored {', '.join(map(_short, extra))} (not an array mbi reads)")
    numbers, text = "fiu", "U"
    out = {
        "t": _npz_array(path, npz, zf, "t", numbers, "numbers"),
        "state": _npz_array(path, npz, zf, "state", numbers, "numbers"),
    }
    if "demo" in keys:
        out["demo"] = _npz_array(path, npz, zf, "demo", "iuU", "integers or text")
    if "direction" in keys:
        out["direction"] = _npz_array(path, npz, zf, "direction", text, "text")
    if "state_names" in keys:
        out["state_names"] = _npz_array(path, npz, zf, "state_names", text, "text")
    return out


def _npz_columns(path: Path, state: np.ndarray, arrays: dict, names: tuple[str, ...]):
    """The state columns in the config's order (by ``state_names`` when the file has it)."""
    d = len(names)
    if "state_names" not in arrays:
        if state.shape[1] != d:
            raise DataFormatError(
                f"{path}: array 'state' has {state.shape[1]} columns, expected {d} "
                f"({', '.join(names)}; or give the array 'state_names')"
            )
        return state
    file_names = arrays["state_names"]
    if file_names.shape != (state.shape[1],):
        raise DataFormatError(
            f"{path}: array 'state_names' has shape {file_names.shape}, expected "
            f"({state.shape[1]},), one name per column of 'state'"
        )
    file_names = [str(n) for n in file_names]
    missing = [n for n in names if n not in file_names]
    if missing:
        raise DataFormatError(
            f"{path}: array 'state_names' lacks {', '.join(map(_short, missing))}; it has "
            f"{', '.join(map(_short, file_names))}"
        )
    if len(set(file_names)) != len(file_names):
        raise DataFormatError(f"{path}: array 'state_names' names a column twice")
    return state[:, [file_names.index(n) for n in names]]


def _npz_demos(path: Path, config: Config, arrays: dict, notes: list[str] | None) -> DemoSet:
    s = config.system
    names, Ts = s.state_names, s.Ts
    t, state = arrays["t"], arrays["state"]
    if t.ndim != 1:
        raise DataFormatError(f"{path}: array 't' has shape {t.shape}, expected (n,)")
    n = t.shape[0]
    if state.ndim != 2 or state.shape[0] != n:
        raise DataFormatError(
            f"{path}: array 'state' has shape {state.shape}, expected ({n}, {len(names)}) to "
            "match 't'"
        )
    if n > MAX_IMPORT_ROWS:
        raise DataFormatError(
            f"{path}: {n:_} samples, more than the {MAX_IMPORT_ROWS:_} mbi imports from one file"
        )
    for key in ("demo", "direction"):
        if key in arrays and arrays[key].shape != (n,):
            raise DataFormatError(
                f"{path}: array '{key}' has shape {arrays[key].shape}, expected ({n},), one "
                "entry per sample"
            )
    state = _npz_columns(path, state, arrays, names)
    if not np.isfinite(t.astype(float)).all():
        i = int(np.argmin(np.isfinite(t)))
        raise DataFormatError(f"{path}: t[{i}] is {t[i]}; expected finite numbers")
    bad = ~np.isfinite(state.astype(float))
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise DataFormatError(
            f"{path}: state[{i}, {j}] (state '{names[j]}') is {state[i, j]}; expected finite "
            "numbers"
        )
    # runs of equal demo labels, in file order; a label that comes back is a mistake
    if "demo" in arrays:
        labels = arrays["demo"]
        cuts = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    else:
        labels, cuts = None, np.array([], dtype=int)
    starts = np.concatenate([[0], cuts]).astype(int)
    ends = np.concatenate([cuts, [n]]).astype(int)
    raws: list[_Raw] = []
    seen: dict[str, int] = {}
    for a, b in zip(starts, ends, strict=True):
        name = "" if labels is None else str(labels[a])
        if labels is not None and name in seen:
            raise DataFormatError(
                f"{path}: demo[{a}]: demonstration {_short(name)} appears again after other "
                f"samples (it started at index {seen[name]}); expected each demonstration's "
                "samples together"
            )
        seen[name] = a
        of = f" (demonstration {_short(name)})" if labels is not None else ""
        if b - a < 2:
            raise DataFormatError(f"{path}: t[{a}]{of}: 1 sample; expected at least 2")
        seg = t[a:b]
        # integer clocks subtract exactly; floats are already what the file holds
        rel = (seg - seg[0]).astype(float)
        step = np.diff(rel)
        nonpos = step <= 0
        if nonpos.any():
            i = a + int(np.argmax(nonpos)) + 1
            raise DataFormatError(
                f"{path}: t[{i}] = {t[i].item()!r} is not greater than t[{i - 1}] = "
                f"{t[i - 1].item()!r}{of}; expected t strictly increasing within a demonstration"
            )
        off = np.abs(step - Ts) > TS_RTOL * Ts
        if off.any():
            i = a + int(np.argmax(off)) + 1
            raise DataFormatError(
                f"{path}: t[{i}]{of}: time step {step[i - a - 1]:.9g} s differs from "
                f"{_ts_text(config)}; every demonstration must be sampled at Ts"
            )
        direction = ""
        if "direction" in arrays:
            dirs = arrays["direction"][a:b]
            if (dirs != dirs[0]).any():
                i = a + int(np.argmax(dirs != dirs[0]))
                raise DataFormatError(
                    f"{path}: direction[{i}] = {_short(str(dirs[i - a]))} differs from "
                    f"direction[{a}] = {_short(str(dirs[0]))}{of}; expected one per demonstration"
                )
            direction = str(dirs[0])
        raws.append(
            _Raw(
                t=rel,
                state=np.array(state[a:b], dtype=float),
                direction=direction,
                source=f"import:{path.name}" + (f":{name}" if labels is not None else ""),
                where=lambda i, a=a: f"sample {a + i}",
            )
        )
    return _finish(raws, config, path, notes)


# -- ROS mapping (the config's importer.ros) -------------------------------------------------

_ROS_KEYS = ("topics", "stamp", "gap_s", "typestore")
_TOPIC_KEYS = ("topic", "fields")
_STAMPS = ("auto", "header", "log")
_TOKEN = re.compile(r"(?P<attr>[A-Za-z][A-Za-z0-9_]*)|\[(?P<index>[^\[\]]*)\]|(?P<dot>\.)")
_MAX_TOPICS = 64
_MAX_FIELDS = 256


def parse_field_path(text: Any) -> tuple[tuple[str, Any], ...]:
    """Parse a message field path such as ``position[0]``, ``pose.position.x`` or
    ``position[elbow]``.

    Returns
    -------
    tuple of (kind, value)
        ``("attr", name)`` a field; ``("index", i)`` item ``i`` of a sequence (negative from
        the end); ``("name", text)`` the item whose position the text has in the sibling
        field ``name`` (as in sensor_msgs/JointState: ``position[elbow]``).

    Raises
    ------
    InputError
        Not a path of that form (fields start with a letter; no ``_`` first: no internals).
    """
    if not isinstance(text, str) or not text.strip():
        raise InputError(f"expected a field path such as 'position[0]', got {text!r}")
    steps: list[tuple[str, Any]] = []
    pos, prev = 0, "dot"  # a path starts like after a dot: with a field name
    text = text.strip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        kind = m.lastgroup if m else None
        ok = (kind == "attr" and prev == "dot") or (kind in ("index", "dot") and prev != "dot")
        if m is None or not ok or (kind == "index" and prev == "index_name"):
            raise InputError(
                f"{text!r} is not a field path at character {pos + 1}; expected fields joined "
                "by '.', each optionally indexed: position[0], pose.position.x, position[elbow]"
            )
        if kind == "attr":
            steps.append(("attr", m.group("attr")))
        elif kind == "index":
            raw = m.group("index").strip().strip("'\"")
            if re.fullmatch(r"-?\d{1,9}", raw):
                steps.append(("index", int(raw)))
            elif raw and steps[-1][0] == "attr":
                steps.append(("name", raw))
                kind = "index_name"
            else:
                raise InputError(
                    f"{text!r}: index [{m.group('index')}] is not an integer or a name (a name "
                    "indexes a field right after it: position[elbow])"
                )
        prev = kind
        pos = m.end()
    if prev == "dot":
        raise InputError(f"{text!r} ends with '.'; expected a field name after it")
    return tuple(steps)


def check_ros_mapping(value: Any) -> dict[str, Any]:
    """Validate the config's ``importer.ros`` mapping; return a plain copy of it.

    The mapping::

        topics:                     # one entry per topic; each state from exactly one field
          - topic: /joint_states
            fields: {alpha: "position[0]", alpha_dot: "velocity[0]"}
        stamp: auto                 # header stamp when every message has one, else log time;
                                    # header | log to force one
        gap_s: 0.3                  # a longer pause in a topic ends a demo (default 10 Ts)
        typestore: latest           # message types for ROS 2 bags without definitions

    Whether the states are exactly ``system.state_names`` is checked when importing.

    Raises
    ------
    InputError
        The message tail for the config's error (``expected ..., got ...``).
    """
    if not isinstance(value, dict):
        raise InputError(f"expected a mapping with keys {', '.join(_ROS_KEYS)}, got {value!r}")
    for key in value:
        if key not in _ROS_KEYS:
            raise InputError(f"unknown key {key!r} (expected one of: {', '.join(_ROS_KEYS)})")
    out: dict[str, Any] = {}
    topics = value.get("topics")
    if not isinstance(topics, list) or not 1 <= len(topics) <= _MAX_TOPICS:
        raise InputError(
            f"topics: expected a list of 1 to {_MAX_TOPICS} mappings {{topic: NAME, fields: "
            f"{{STATE: FIELD_PATH, ...}}}}, got "
            + (f"{len(topics)} items" if isinstance(topics, list) else type(topics).__name__)
        )
    seen: dict[str, int] = {}
    out["topics"] = []
    for i, item in enumerate(topics):
        where = f"topics: item {i}"
        if not isinstance(item, dict):
            raise InputError(f"{where}: expected a mapping with keys topic, fields")
        for key in item:
            if key not in _TOPIC_KEYS:
                raise InputError(f"{where}: unknown key {key!r} (expected one of: topic, fields)")
        topic, fields = item.get("topic"), item.get("fields")
        if not isinstance(topic, str) or not topic.strip():
            raise InputError(f"{where}: topic: expected a topic name such as /joint_states")
        if not isinstance(fields, dict) or not 1 <= len(fields) <= _MAX_FIELDS:
            raise InputError(
                f"{where}: fields: expected a mapping of state names to field paths, e.g. "
                "{alpha: 'position[0]'}"
            )
        for state, path in fields.items():
            if not isinstance(state, str):
                raise InputError(f"{where}: fields: expected state names as keys, got {state!r}")
            if state in seen:
                raise InputError(
                    f"{where}: fields: {state!r} is already mapped in item {seen[state]}; "
                    "expected each state from one field"
                )
            seen[state] = i
            try:
                parse_field_path(path)
            except InputError as exc:
                raise InputError(f"{where}: fields: {state}: {exc}") from None
        out["topics"].append({"topic": topic, "fields": dict(fields)})
    if "stamp" in value:
        if value["stamp"] not in _STAMPS:
            raise InputError(f"stamp: expected one of {', '.join(_STAMPS)}, got {value['stamp']!r}")
        out["stamp"] = value["stamp"]
    if "gap_s" in value:
        gap = value["gap_s"]
        if gap is not None and (
            isinstance(gap, bool)
            or not isinstance(gap, int | float)
            or not 0 < gap <= 1e6
            or not math.isfinite(gap)
        ):
            raise InputError(f"gap_s: expected a number in (0, 1e6] s or null, got {gap!r}")
        out["gap_s"] = None if gap is None else float(gap)
    if "typestore" in value:
        store = value["typestore"]
        if not isinstance(store, str) or not re.fullmatch(r"[a-z0-9_]{1,40}", store):
            raise InputError(
                f"typestore: expected a rosbags store name such as latest or ros2_humble, "
                f"got {store!r}"
            )
        out["typestore"] = store
    return out


@dataclass(frozen=True)
class _RosTopic:
    topic: str
    states: tuple[str, ...]
    paths: tuple[str, ...]
    steps: tuple[tuple[tuple[str, Any], ...], ...]


def _ros_spec(config: Config) -> tuple[list[_RosTopic], str, float, str]:
    """The config's ROS mapping, checked against ``system.state_names``."""
    ros = config.importer.ros
    names = config.system.state_names
    if ros is None:
        raise ConfigError(
            f"{config.source}: importer.ros: not set; to import a ROS bag, map each state to a "
            "topic and message field, e.g. importer: {ros: {topics: [{topic: /joint_states, "
            f"fields: {{{names[0]}: 'position[0]', ...}}}}]}} (see docs/formats.md)"
        )
    ros = check_ros_mapping(ros)  # a Config built in code may hold an unchecked dict
    topics, mapped = [], []
    for i, item in enumerate(ros["topics"]):
        for state in item["fields"]:
            if state not in names:
                raise ConfigError(
                    f"{config.source}: importer.ros.topics: item {i}: fields: {state!r} is not "
                    f"a state name (system.state_names: {', '.join(names)})"
                )
            mapped.append(state)
        states = tuple(item["fields"])
        paths = tuple(item["fields"][s] for s in states)
        steps = tuple(parse_field_path(p) for p in paths)
        topics.append(_RosTopic(item["topic"], states, paths, steps))
    missing = [n for n in names if n not in mapped]
    if missing:
        raise ConfigError(
            f"{config.source}: importer.ros.topics: no field for state "
            f"{', '.join(map(repr, missing))}; expected every name of system.state_names mapped"
        )
    gap = ros.get("gap_s")
    return (
        topics,
        ros.get("stamp", "auto"),
        10 * config.system.Ts if gap is None else gap,
        ros.get("typestore", "latest"),
    )


def _resolve(msg: Any, steps: tuple[tuple[str, Any], ...]) -> float:
    """The number a field path leads to in a message (a rosbags dataclass)."""
    obj, parent = msg, None
    for kind, val in steps:
        if kind == "attr":
            if not dataclasses.is_dataclass(obj) or val not in {
                f.name for f in dataclasses.fields(obj)
            }:
                have = (
                    ", ".join(f.name for f in dataclasses.fields(obj))
                    if dataclasses.is_dataclass(obj)
                    else f"a {type(obj).__name__}"
                )
                raise _FieldError(f"no field {val!r} (there: {have})")
            parent, obj = obj, getattr(obj, val)
        else:
            if not isinstance(obj, list | tuple | np.ndarray) or getattr(obj, "ndim", 1) != 1:
                raise _FieldError(f"[{val}] indexes a {type(obj).__name__}, not a sequence")
            if kind == "name":
                names = getattr(parent, "name", None)
                if not isinstance(names, list | tuple) or val not in names:
                    raise _FieldError(f"no name {val!r} in the message's field 'name' ({names!r})")
                val = list(names).index(val)
            if not -len(obj) <= val < len(obj):
                raise _FieldError(f"index {val} out of range (the sequence has {len(obj)} items)")
            obj = obj[val]
    if isinstance(obj, bool | int | float | np.integer | np.floating | np.bool_):
        return float(obj)
    raise _FieldError(f"leads to a {type(obj).__name__}, expected a number")


class _FieldError(Exception):
    pass


def _stamp_ns(msg: Any) -> int | None:
    """The header stamp of a message in ns, or None without one (or an unset, zero one)."""
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    sec, nsec = getattr(stamp, "sec", None), getattr(stamp, "nanosec", None)
    if not isinstance(sec, int | np.integer) or not isinstance(nsec, int | np.integer):
        return None
    ns = int(sec) * 1_000_000_000 + int(nsec)
    return ns if ns > 0 else None


def _bag_errors() -> tuple[type[BaseException], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    # rosbags raises its own errors, and builtins (struct, asserts) on a damaged file
    return (AnyReaderError, Reader1Error, Reader2Error, SerdeError, TypesysError, OSError,
            ValueError, KeyError, IndexError, TypeError, AssertionError, EOFError,
            OverflowError, MemoryError, UnicodeDecodeError, zlib.error)  # fmt: skip


def _read_ros(path: Path, config: Config, notes: list[str] | None) -> DemoSet:
    topics, stamp_mode, gap_s, store_name = _ros_spec(config)
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise DataFormatError(
            f"{path}: reading ROS bags needs the optional package rosbags: "
            "pip install 'mbi-cli[ros]'"
        ) from None
    if path.is_dir():
        check_regular_file(path / "metadata.yaml")  # a ROS 2 bag folder
    else:
        check_regular_file(path)
        if path.suffix.lower() not in (".bag", ".db3", ".mcap"):
            raise DataFormatError(
                f"{path}: a ROS bag is a .bag file (ROS 1), or a folder or .db3/.mcap file (ROS 2)"
            )
    try:
        store = get_typestore(Stores(store_name))
    except ValueError:
        raise ConfigError(
            f"{config.source}: importer.ros.typestore: unknown store {store_name!r}; expected "
            f"one of {', '.join(s.value for s in Stores)}"
        ) from None
    errors = _bag_errors()
    try:
        with AnyReader([path], default_typestore=store) as reader:
            series = _ros_messages(path, reader, topics, stamp_mode, notes)
    except (DataFormatError, ConfigError):
        raise
    except errors as exc:
        msg = str(exc).strip().splitlines()[0][:300] if str(exc).strip() else type(exc).__name__
        raise DataFormatError(f"{path}: not a readable ROS bag ({msg})") from None
    return _ros_resample(path, config, topics, series, gap_s, notes)


def _ros_messages(path, reader, topics, stamp_mode, notes) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per topic: message times (ns, sorted, distinct) and the mapped values (m, k)."""
    available = reader.topics
    for spec in topics:
        if spec.topic not in available:
            have = ", ".join(sorted(available)[:20]) or "none"
            raise DataFormatError(f"{path}: no topic {spec.topic!r} in the bag (it has: {have})")
    count = sum(available[s.topic].msgcount for s in topics)
    if count > MAX_IMPORT_ROWS:
        raise DataFormatError(
            f"{path}: {count:_} messages on the mapped topics, more than the "
            f"{MAX_IMPORT_ROWS:_} mbi imports from one bag"
        )
    by_topic = {s.topic: k for k, s in enumerate(topics)}
    log_ns = [array("q") for _ in topics]
    hdr_ns: list[array | None] = [array("q") for _ in topics]
    values = [array("d") for _ in topics]
    seen = [0] * len(topics)
    conns = [c for c in reader.connections if c.topic in by_topic]
    for conn, t_log, raw in reader.messages(connections=conns):
        k = by_topic[conn.topic]
        spec = topics[k]
        seen[k] += 1
        if sum(seen) > MAX_IMPORT_ROWS:
            raise DataFormatError(f"{path}: more than {MAX_IMPORT_ROWS:_} messages; refused")
        msg = reader.deserialize(raw, conn.msgtype)
        log_ns[k].append(int(t_log))
        if hdr_ns[k] is not None:
            ns = _stamp_ns(msg)
            if ns is None:
                if stamp_mode == "header":
                    raise DataFormatError(
                        f"{path}: topic {spec.topic!r} ({conn.msgtype}), message {seen[k] - 1}: "
                        "no header stamp (or a zero one); set importer.ros.stamp: log to use "
                        "the bag's log times"
                    )
                hdr_ns[k] = None  # auto: the log time for this whole topic
            else:
                hdr_ns[k].append(ns)
        for state, path_text, steps in zip(spec.states, spec.paths, spec.steps, strict=True):
            try:
                v = _resolve(msg, steps)
            except _FieldError as exc:
                raise DataFormatError(
                    f"{path}: topic {spec.topic!r} ({conn.msgtype}), message {seen[k] - 1}: "
                    f"field {path_text!r} (state {state!r}): {exc}"
                ) from None
            if not math.isfinite(v):
                raise DataFormatError(
                    f"{path}: topic {spec.topic!r}, message {seen[k] - 1}: field "
                    f"{path_text!r} (state {state!r}) is {v}; expected finite numbers"
                )
            values[k].append(v)
    series = []
    for k, spec in enumerate(topics):
        if stamp_mode == "log" or hdr_ns[k] is None:
            times = np.frombuffer(log_ns[k], dtype=np.int64)
            if stamp_mode == "auto" and notes is not None and seen[k]:
                notes.append(
                    f"{path}: topic {spec.topic!r}: no (or unset) header stamps; used log times"
                )
        else:
            times = np.frombuffer(hdr_ns[k], dtype=np.int64)
        vals = np.frombuffer(values[k], dtype=float).reshape(-1, len(spec.states))
        order = np.argsort(times, kind="stable")
        times, vals = times[order], vals[order]
        keep = np.concatenate([[True], np.diff(times) > 0]) if times.size else times.astype(bool)
        if not keep.all() and notes is not None:
            notes.append(
                f"{path}: topic {spec.topic!r}: {int((~keep).sum())} message(s) with the time "
                "stamp of an earlier one ignored"
            )
        times, vals = times[keep], vals[keep]
        if times.size < 2:
            raise DataFormatError(
                f"{path}: topic {spec.topic!r} has {times.size} message(s) with distinct times; "
                "expected at least 2"
            )
        series.append((times, vals))
    return series


def _covered(times: np.ndarray, gap_ns: float) -> list[tuple[int, int]]:
    """The intervals (ns) a topic covers without a pause longer than ``gap_ns``."""
    cuts = np.flatnonzero(np.diff(times) > gap_ns)
    starts = np.concatenate([[0], cuts + 1])
    ends = np.concatenate([cuts, [times.size - 1]])
    return [(int(times[a]), int(times[b])) for a, b in zip(starts, ends, strict=True) if b > a]


def _intersect(a: list[tuple[int, int]], b: list[tuple[int, int]]) -> list[tuple[int, int]]:
    out, i, j = [], 0, 0
    while i < len(a) and j < len(b):
        lo, hi = max(a[i][0], b[j][0]), min(a[i][1], b[j][1])
        if lo < hi:
            out.append((lo, hi))
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return out


def _ros_resample(path, config, topics, series, gap_s, notes) -> DemoSet:
    s = config.system
    Ts, names, periodic = s.Ts, s.state_names, s.periodic_mask
    spans = _covered(*series[0][:1], gap_s * 1e9)
    for times, _ in series[1:]:
        spans = _intersect(spans, _covered(times, gap_s * 1e9))
    lengths = [int(math.floor((b - a) / 1e9 / Ts + 1e-9)) + 1 for a, b in spans]
    short = sum(1 for n in lengths if n < 2)
    spans = [sp for sp, n in zip(spans, lengths, strict=True) if n >= 2]
    lengths = [n for n in lengths if n >= 2]
    if not spans:
        raise DataFormatError(
            f"{path}: the mapped topics never cover {Ts:g} s together without a pause longer "
            f"than gap_s = {gap_s:g} s; no demonstration to import"
        )
    if sum(lengths) > MAX_IMPORT_ROWS:
        raise DataFormatError(
            f"{path}: resampled at Ts = {Ts:g} s it makes {sum(lengths):_} samples, more than "
            f"the {MAX_IMPORT_ROWS:_} mbi imports from one file"
        )
    col_of = {}
    for k, spec in enumerate(topics):
        times, vals = series[k]
        for c, state in enumerate(spec.states):
            col_of[names.index(state)] = (times, vals[:, c])
    raws = []
    for (a, _), n in zip(spans, lengths, strict=True):
        t = Ts * np.arange(n)
        state = np.empty((n, len(names)))
        for j in range(len(names)):
            times, col = col_of[j]
            state[:, j] = interp_state(t, (times - a) / 1e9, col, periodic[j])
        raws.append(
            _Raw(
                t=t,
                state=state,
                direction="",
                source=f"import:{path.name}",
                where=lambda i: f"sample {i}",
            )  # fmt: skip
        )
    if notes is not None:
        topic_list = ", ".join(spec.topic for spec in topics)
        split = f", split at pauses longer than gap_s = {gap_s:g} s" if len(spans) > 1 else ""
        dropped = f"; {short} stretch(es) shorter than Ts dropped" if short else ""
        notes.append(
            f"{path}: {len(raws)} demonstration(s) from {topic_list}, resampled to "
            f"Ts = {Ts:g} s{split}{dropped}"
        )
    return _finish(raws, config, path, notes)


# -- public API -------------------------------------------------------------------------------


def import_demos(
    path: str | os.PathLike,
    config: Config,
    *,
    fmt: str | None = None,
    notes: list[str] | None = None,
) -> DemoSet:
    """Read demonstrations logged by another program (see the module docstring).

    Parameters
    ----------
    path : a .csv or .npz file, a ROS 1 .bag file, a ROS 2 bag (folder, .db3 or .mcap), a
        LeRobot dataset folder (:mod:`mbi_cli.io.lerobot`), or a Minari dataset
        (``minari:ID`` or its folder, :mod:`mbi_cli.io.minari_import`)
    config : Config
        Gives the state layout (``system.state_names``, ``periodic``), ``Ts``, and for bags
        the ``importer.ros`` mapping.
    fmt : {"csv", "npz", "ros", "lerobot", "minari"}, optional
        The format; default from the suffix.
    notes : list of str, optional
        Receives one sentence per thing done that the user should know (ignored columns,
        wrapped angles, how a bag was resampled).

    Returns
    -------
    DemoSet
        With the config's layout, ``Ts`` and YAML; each demo's ``t`` (n,) starts at 0 and
        ``state`` (n, d) has its periodic columns in [-pi, pi).

    Raises
    ------
    DataFormatError
        The file is missing, not a regular file, too large, or malformed; one line naming
        the file and the row (CSV; the header is row 1), array index (NPZ) or topic and
        message (bags), the column or field, and what was expected.
    ConfigError
        A bag without a usable ``importer.ros`` mapping in the config.
    InputError
        An unknown ``fmt``, or a name whose suffix gives no format.
    """
    kind = detect_format(path, fmt)
    if kind == "minari":
        from mbi_cli.io.minari_import import read_minari

        return read_minari(path, config, notes)
    p = Path(path)
    if kind == "csv":
        return _read_csv(p, config, notes)
    if kind == "npz":
        return _read_npz(p, config, notes)
    if kind == "lerobot":
        from mbi_cli.io.lerobot import read_lerobot

        if not p.is_dir():
            raise DataFormatError(f"{p}: a LeRobot dataset is a folder (meta/info.json, data/)")
        return read_lerobot(p, config, notes)
    return _read_ros(p, config, notes)


def export_demos(demo_set: DemoSet, path: str | os.PathLike, *, fmt: str | None = None) -> Path:
    """Write a demo set as CSV or NPZ (the layouts :func:`import_demos` reads), atomically.

    CSV: header ``demo,direction,t,<state names>``, one row per sample, numbers as Python's
    shortest exact repr (importing it gives the same floats). NPZ: ``t`` (n,), ``state``
    (n, d), ``demo`` (n,) and ``direction`` (n,) text, ``state_names`` (d,). ``demo`` is the
    group name of the demos file (``demo_000``, ...).

    Parameters
    ----------
    demo_set : DemoSet with at least one demo
    path : target; the format from its suffix (.csv or .npz) unless ``fmt`` is given

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    InputError
        An empty set, or a format other than csv and npz.
    OutputError
        The file cannot be written (the previous one is unchanged).
    """
    from mbi_cli.io.demos import demo_group_name
    from mbi_cli.io.outputs import write_atomic

    if not isinstance(demo_set, DemoSet) or not demo_set.demos:
        raise InputError(f"{path}: expected a DemoSet with at least one demonstration")
    kind = fmt if fmt is not None else _SUFFIXES.get(Path(path).suffix.lower())
    if kind not in ("csv", "npz"):
        raise InputError(
            f"{path}: exports are .csv or .npz files; give one of those suffixes (or "
            "--format csv|npz)"
        )
    if kind == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["demo", "direction", "t", *demo_set.state_names])
        for i, demo in enumerate(demo_set.demos):
            name = demo_group_name(i)
            for t, row in zip(demo.t.tolist(), demo.state.tolist(), strict=True):
                w.writerow([name, demo.direction, repr(t), *map(repr, row)])
        data = buf.getvalue().encode("utf-8")
    else:
        names = np.concatenate(
            [np.full(d.t.size, demo_group_name(i)) for i, d in enumerate(demo_set.demos)]
        )
        dirs = np.concatenate([np.full(d.t.size, d.direction) for d in demo_set.demos])
        out = io.BytesIO()
        np.savez_compressed(
            out,
            t=np.concatenate([d.t for d in demo_set.demos]),
            state=np.concatenate([d.state for d in demo_set.demos]),
            demo=names,
            direction=dirs,
            state_names=np.array(demo_set.state_names, dtype=str),
        )
        data = out.getvalue()
    return write_atomic(path, data, "exported demonstrations")
