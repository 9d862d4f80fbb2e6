"""Reading HDF5 files that may be damaged or hostile: one safe path for every input file.

Every mbi reader opens its file through :func:`open_h5` and reads through the helpers here,
so that a malformed file is a one-line :class:`~mbi_cli.errors.DataFormatError` naming the
file and the dataset or attribute, never a traceback, a hang or a huge allocation:

- **Only regular files** are opened: a FIFO, a device or a folder is refused from ``stat``,
  before anything is opened (opening a FIFO would block), and the file is opened through the
  descriptor that was checked, so it cannot be swapped for a FIFO in between.
- **The whole file is audited from its metadata** before any data is read
  (:func:`audit_file`): external links, soft links that do not resolve to an object inside
  the file (dangling, loops, chains), datasets with external storage (raw bytes taken from
  another file, e.g. ``/etc/passwd`` or ``/dev/zero``), virtual datasets, filters other than
  gzip, shuffle, Fletcher-32 and LZF (any other would make HDF5 load a plugin), datasets
  that are not numbers, datasets declared larger than :data:`MAX_DATASET_BYTES` or whose data
  was never (fully) written, and attributes of unexpected types or sizes are all refused.
- **Files that would harm the reader are refused from their metadata**: data that would
  decompress to more than :data:`MAX_INFLATION` times the bytes its chunks occupy plus
  :data:`INFLATION_SLACK` (a gzip bomb), chunk indexes claiming more bytes than the file,
  groups nested deeper than :data:`MAX_DEPTH` (the audit walks groups itself, one level at
  a time, never with HDF5's recursive visit, which overflows the C stack), objects with
  more than :data:`MAX_ATTRS` attributes (counted before any is opened).
- **Shapes and types are checked from metadata** (:func:`read_array`) against what the
  reader expects, then the data is read; a Fletcher-32 checksum mismatch is reported as a
  damaged file.
- **Attributes are typed** (:func:`attr_int`, :func:`attr_float`, :func:`attr_bool`,
  :func:`attr_str`, :func:`attr_str_list`, ...): ``k = 'abc'`` or ``adjust = [1, 0]`` is an
  error naming the attribute and what was expected.

Writers give every dataset Fletcher-32 checksums with :func:`dataset_options`. Files without
checksums (written before) are still read.
"""

from __future__ import annotations

import contextlib
import math
import os
import posixpath
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from mbi_cli.errors import DataFormatError, MbiError

__all__ = [
    "H5_ERRORS",
    "INFLATION_SLACK",
    "MAX_ATTRS",
    "MAX_ATTR_BYTES",
    "MAX_DATASET_BYTES",
    "MAX_DEPTH",
    "MAX_FILE_DATA_BYTES",
    "MAX_INFLATION",
    "MAX_OBJECTS",
    "attr_bool",
    "attr_bool_list",
    "attr_float",
    "attr_float_list",
    "attr_int",
    "attr_str",
    "attr_str_list",
    "audit_file",
    "check_regular_file",
    "converted_errors",
    "dataset_options",
    "dataset_shape",
    "h5_message",
    "open_h5",
    "read_array",
    "read_attr",
]

#: Largest dataset a reader loads, bytes in memory (1 GiB).
MAX_DATASET_BYTES = 1 << 30
#: Largest sum of all datasets' declared sizes in one file, bytes (4 GiB).
MAX_FILE_DATA_BYTES = 4 << 30
#: Largest attribute, bytes (the config YAML and JSON texts are the big ones).
MAX_ATTR_BYTES = 16 << 20
#: Most links (groups, datasets) one file may hold.
MAX_OBJECTS = 1_000_000
#: Deepest nesting of groups (mbi writes 3 levels: /episodes/ep_000/extras).
MAX_DEPTH = 32
#: Most attributes one group or dataset may carry (mbi writes at most about 20).
MAX_ATTRS = 1024
#: Decompressed data may be this many times the bytes it occupies in the file, plus
#: INFLATION_SLACK (mbi's own files: about 1.5 times; a gzip bomb: about 1000 times).
MAX_INFLATION = 4
#: Decompressed bytes a file may hold beyond MAX_INFLATION times its stored data.
INFLATION_SLACK = 8 << 20

#: Exceptions h5py and HDF5 raise on a damaged file (RecursionError is a RuntimeError).
H5_ERRORS: tuple[type[BaseException], ...] = (
    OSError,
    RuntimeError,
    KeyError,
    ValueError,
    TypeError,
    IndexError,
    OverflowError,
    MemoryError,
)

# Filters built into HDF5/h5py that mbi writes or may meet; any other filter id would make
# HDF5 search its plugin path and load a shared library named by the file.
_FILTERS = {1: "gzip", 2: "shuffle", 3: "fletcher32", 32000: "lzf"}
_FLETCHER32 = 3
# Attribute types mbi writes: numbers, strings, and bools (h5py stores them as enums).
_ATTR_CLASSES = {h5py.h5t.INTEGER, h5py.h5t.FLOAT, h5py.h5t.STRING, h5py.h5t.ENUM}
_DATA_CLASSES = {h5py.h5t.INTEGER: "integers", h5py.h5t.FLOAT: "floats"}
_TYPE_NAMES = {
    h5py.h5t.INTEGER: "integer",
    h5py.h5t.FLOAT: "float",
    h5py.h5t.TIME: "time",
    h5py.h5t.STRING: "string",
    h5py.h5t.BITFIELD: "bitfield",
    h5py.h5t.OPAQUE: "opaque",
    h5py.h5t.COMPOUND: "compound",
    h5py.h5t.REFERENCE: "reference",
    h5py.h5t.ENUM: "enum",
    h5py.h5t.VLEN: "variable-length sequence",
    h5py.h5t.ARRAY: "array",
}


def h5_message(exc: BaseException) -> str:
    """The text of an h5py/HDF5 exception, without KeyError's quotes or 'synchronously'."""
    if isinstance(exc, MemoryError):
        return "out of memory"
    text = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
    text = text.replace("synchronously ", "")
    first = text.strip().splitlines()[0] if text.strip() else type(exc).__name__
    return first[:300]


def _fmt_bytes(n: int) -> str:
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n} bytes"


def _file_type(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


# -- opening ---------------------------------------------------------------------------------


def check_regular_file(path: str | os.PathLike) -> os.stat_result:
    """``os.stat`` of ``path`` (symlinks followed), or DataFormatError when it is not a file.

    Raises
    ------
    DataFormatError
        The path does not exist, cannot be examined (permissions, a symlink loop), or is a
        folder, FIFO, device or socket; nothing is opened.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise DataFormatError(f"{path}: no such file") from None
    except OSError as exc:
        raise DataFormatError(f"{path}: cannot open ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise DataFormatError(f"{path}: is {_file_type(st.st_mode)}; mbi reads only regular files")
    return st


def _open_checked_fd(path: Path) -> int:
    """A read-only descriptor of ``path``, checked to be a regular file (never blocks)."""
    check_regular_file(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)  # O_NONBLOCK: a FIFO swapped in after the stat cannot hang
    except OSError as exc:
        raise DataFormatError(f"{path}: cannot open ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
    except OSError as exc:  # pragma: no cover - fstat of an open descriptor
        os.close(fd)
        raise DataFormatError(f"{path}: cannot open ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise DataFormatError(f"{path}: is {_file_type(st.st_mode)}; mbi reads only regular files")
    return fd


def open_h5(path: str | os.PathLike) -> h5py.File:
    """Open an input HDF5 file read-only, safely: a regular file, audited (see the module).

    Parameters
    ----------
    path : the file

    Returns
    -------
    h5py.File
        Open for reading; the caller closes it.

    Raises
    ------
    DataFormatError
        Not a regular file, not HDF5 (or truncated), or refused by :func:`audit_file`.
    """
    path = Path(path)
    fd = _open_checked_fd(path)
    # On Linux, HDF5 opens the checked descriptor itself through /proc, so the file cannot be
    # replaced between the check and the open; elsewhere the path (checked just before).
    proc = f"/proc/self/fd/{fd}"
    name = proc if os.path.exists(proc) else os.fspath(path)
    try:
        f = h5py.File(name, "r")
    except H5_ERRORS as exc:
        raise DataFormatError(
            f"{path}: not a readable HDF5 file (truncated or another format): {h5_message(exc)}"
        ) from None
    finally:
        os.close(fd)
    try:
        audit_file(f, path)
    except MbiError:
        f.close()
        raise
    except H5_ERRORS as exc:
        f.close()
        raise DataFormatError(f"{path}: damaged HDF5 file ({h5_message(exc)})") from None
    return f


@contextlib.contextmanager
def converted_errors(path: str | os.PathLike) -> Iterator[None]:
    """Turn an h5py/HDF5 exception raised in the block into DataFormatError naming ``path``."""
    try:
        yield
    except MbiError:
        raise
    except H5_ERRORS as exc:
        raise DataFormatError(f"{path}: damaged HDF5 file ({h5_message(exc)})") from None


# -- the audit ------------------------------------------------------------------------------


def audit_file(f: h5py.File, path: str | os.PathLike) -> None:
    """Refuse a file whose metadata could make reading it unsafe (see the module docstring).

    Reads only metadata: link tables, object headers, dataspaces, types, property lists and
    chunk indexes. The groups are walked here, one group's links at a time, with a depth and
    a count cap (HDF5's own recursive walk overflows the C stack on deeply nested groups),
    and every object's attribute count is checked before any attribute is opened. Raises
    DataFormatError naming the file and the object.
    """
    root = f.id
    hard = {b"/"}  # every hard link's path: where a soft link may lead
    soft: list[tuple[bytes, bytes]] = []
    seen = {h5py.h5o.get_info(root).addr}  # objects audited (and groups walked) once
    todo: list[tuple[bytes, int]] = [(b"/", 0)]
    n_links = 0
    budget = _Budget(f.id.get_filesize())
    _audit_attrs(root, "/", path)
    while todo:
        group, depth = todo.pop()
        gid = root if group == b"/" else h5py.h5g.open(root, group)
        entries: list[tuple[bytes, int, int]] = []

        def collect(name: bytes, info, entries=entries, room=MAX_OBJECTS - n_links) -> Any:
            entries.append((name, info.type, info.u))  # copied: h5py reuses ``info``
            return True if len(entries) > room else None  # not None: stop

        gid.links.iterate(collect, info=True)  # this group's own links only: no recursion
        n_links += len(entries)
        if n_links > MAX_OBJECTS:
            raise DataFormatError(f"{path}: holds more than {MAX_OBJECTS} objects; refused")
        for name, kind, addr in entries:
            full = (group if group != b"/" else b"") + b"/" + name
            where = full.decode("utf-8", "replace")
            if kind == h5py.h5l.TYPE_HARD:
                hard.add(full)
                oid = h5py.h5o.open(gid, name)
                if isinstance(oid, h5py.h5d.DatasetID):
                    # charged for every link: a reader may read it through each of them
                    budget.add(where, *_audit_dataset(oid, where, path), first=addr not in seen)
                if addr in seen:  # a second link to an object (or a loop back to a group)
                    continue
                seen.add(addr)
                _audit_attrs(oid, where, path)
                if isinstance(oid, h5py.h5g.GroupID):
                    if depth + 1 > MAX_DEPTH:
                        raise DataFormatError(
                            f"{path}: groups nested more than {MAX_DEPTH} deep "
                            f"('{_short(where)}'); refused"
                        )
                    todo.append((full, depth + 1))
            elif kind == h5py.h5l.TYPE_SOFT:
                soft.append((full, gid.links.get_val(name)))
            elif kind == h5py.h5l.TYPE_EXTERNAL:
                raise DataFormatError(
                    f"{path}: '{_short(where)}' is an external link (to another file); mbi reads "
                    "no data from outside the file it was given"
                )
            else:
                raise DataFormatError(f"{path}: '{_short(where)}' is a user-defined link; refused")
    for full, value in soft:
        parent = posixpath.dirname(full)
        target = posixpath.normpath(value if value.startswith(b"/") else parent + b"/" + value)
        if target not in hard:
            raise DataFormatError(
                f"{path}: soft link '{_short(full.decode('utf-8', 'replace'))}' -> "
                f"'{_short(value.decode('utf-8', 'replace'))}' does not lead to an object in "
                "the file (dangling, a loop or a chain of links); refused"
            )
    budget.check(path)


def _short(text: str, n: int = 120) -> str:
    """A path for a one-line message (a hostile file may have names of any length)."""
    return text if len(text) <= n else text[: n // 2] + "..." + text[-n // 2 :]


class _Budget:
    """What a file's datasets hold in memory against what they store: the decompression cap.

    Shapes are capped one by one, but a compressed chunk of 1 KiB inflates to 1 MiB, so a
    file of 1 MB can declare 1 GiB within every shape cap. Data is accepted when all of it,
    decompressed, is at most :data:`MAX_INFLATION` times the bytes its chunks occupy in the
    file plus :data:`INFLATION_SLACK`, and when the chunks do not occupy more than the whole
    file (entries of a chunk index sharing bytes, or forged chunk sizes).
    """

    def __init__(self, file_size: int) -> None:
        self.file_size = file_size
        self.memory = 0  # bytes all datasets decompress to, every link counted
        self.declared = 0  # bytes of all datasets' declared shapes
        self.stored = 0  # bytes their chunks occupy in the file, each dataset once
        self.worst = ("", 0, 0, -math.inf)  # the dataset of the highest excess

    def add(self, where: str, declared: int, memory: int, stored: int, *, first: bool) -> None:
        self.declared += declared
        self.memory += memory
        if first:
            self.stored += stored
        excess = memory - MAX_INFLATION * stored
        if excess > self.worst[3]:
            self.worst = (where, memory, stored, excess)

    def check(self, path: str | os.PathLike) -> None:
        if self.declared > MAX_FILE_DATA_BYTES:
            raise DataFormatError(
                f"{path}: its datasets declare {_fmt_bytes(self.declared)} in all, more than "
                f"the {_fmt_bytes(MAX_FILE_DATA_BYTES)} mbi reads; refused"
            )
        if self.stored > self.file_size:
            raise DataFormatError(
                f"{path}: its datasets' chunks occupy {_fmt_bytes(self.stored)} by their "
                f"indexes, more than the whole file ({_fmt_bytes(self.file_size)}): chunks "
                "shared or sizes forged; refused"
            )
        if self.memory > INFLATION_SLACK + MAX_INFLATION * self.stored:
            where, memory, stored, _ = self.worst
            raise DataFormatError(
                f"{path}: its datasets would decompress to {_fmt_bytes(self.memory)} from "
                f"{_fmt_bytes(self.stored)} stored (e.g. '{_short(where)}': "
                f"{_fmt_bytes(memory)} from {_fmt_bytes(stored)}), more than the "
                f"{MAX_INFLATION}x (+{_fmt_bytes(INFLATION_SLACK)}) mbi decompresses: a "
                "decompression bomb; refused"
            )


def _audit_dataset(
    dsid: h5py.h5d.DatasetID, where: str, path: str | os.PathLike
) -> tuple[int, int, int]:
    """Check one dataset from its metadata.

    Returns ``(declared, memory, stored)``: its size in memory by its shape; the bytes its
    chunks decompress to (at least the declared size: a chunk may be larger than the
    dataset); the bytes it occupies in the file.
    """
    dcpl = dsid.get_create_plist()
    layout = dcpl.get_layout()
    if layout == h5py.h5d.VIRTUAL:
        raise DataFormatError(
            f"{path}: dataset '{_short(where)}' is a virtual dataset (data mapped from other "
            "files); refused"
        )
    if dcpl.get_external_count() > 0:
        raise DataFormatError(
            f"{path}: dataset '{_short(where)}' keeps its data in external storage (another "
            "file); mbi reads no data from outside the file it was given"
        )
    for i in range(dcpl.get_nfilters()):
        code = dcpl.get_filter(i)[0]
        if code not in _FILTERS:
            raise DataFormatError(
                f"{path}: dataset '{_short(where)}' uses HDF5 filter {code}, expected only "
                f"{', '.join(_FILTERS.values())}; refused"
            )
    tid = dsid.get_type()
    cls = tid.get_class()
    if cls not in _DATA_CLASSES:
        raise DataFormatError(
            f"{path}: dataset '{_short(where)}' holds {_TYPE_NAMES.get(cls, 'unknown')} values, "
            "expected numbers"
        )
    itemsize = tid.get_size()
    space = dsid.get_space()
    if space.get_simple_extent_type() == h5py.h5s.NULL:
        return 0, 0, 0
    shape = tuple(int(s) for s in space.shape)
    nbytes = math.prod(shape) * itemsize
    if itemsize > 16 or nbytes > MAX_DATASET_BYTES:
        raise DataFormatError(
            f"{path}: dataset '{_short(where)}' declares shape {shape} of {itemsize}-byte "
            f"values ({_fmt_bytes(nbytes)}), more than the {_fmt_bytes(MAX_DATASET_BYTES)} mbi "
            "reads; refused"
        )
    if nbytes == 0:
        return 0, 0, 0
    stored = dsid.get_storage_size()
    if layout == h5py.h5d.CONTIGUOUS and stored < nbytes:
        raise DataFormatError(
            f"{path}: dataset '{_short(where)}' declares {_fmt_bytes(nbytes)} but stores "
            f"{_fmt_bytes(stored)} (never written or cut short); refused"
        )
    memory = nbytes
    if layout == h5py.h5d.CHUNKED:
        chunk = dcpl.get_chunk()
        want = math.prod(-(-s // c) for s, c in zip(shape, chunk, strict=True))
        got = dsid.get_num_chunks()
        if got < want:
            raise DataFormatError(
                f"{path}: dataset '{_short(where)}' declares shape {shape} but only {got} of "
                f"its {want} chunks were written; refused"
            )
        # every chunk is decompressed whole, edge chunks too
        memory = max(nbytes, want * math.prod(chunk) * itemsize)
    return nbytes, memory, stored


def _audit_attrs(oid, where: str, path: str | os.PathLike) -> None:
    # the count first (from the object header): opening thousands of attributes by index
    # re-sorts them at each open, which takes minutes
    n = h5py.h5a.get_num_attrs(oid)
    if n > MAX_ATTRS:
        raise DataFormatError(
            f"{path}: '{_short(where)}' has {n} attributes, more than the {MAX_ATTRS} mbi reads; "
            "refused"
        )
    names: list[bytes] = []

    def collect(name: bytes) -> Any:
        names.append(name)
        return True if len(names) > MAX_ATTRS else None  # not None: stop

    # native order: no sorting; each attribute then opened by its name (an index lookup)
    h5py.h5a.iterate(oid, collect, index_type=h5py.h5.INDEX_NAME, order=h5py.h5.ITER_NATIVE)
    if len(names) > MAX_ATTRS:
        raise DataFormatError(
            f"{path}: '{_short(where)}' has more than {MAX_ATTRS} attributes; refused"
        )
    for raw in names:
        aid = h5py.h5a.open(oid, raw)
        name = _short(raw.decode("utf-8", "replace"), 60)
        cls = aid.get_type().get_class()
        if cls not in _ATTR_CLASSES:
            raise DataFormatError(
                f"{path}: attribute '{name}' of '{_short(where)}' holds "
                f"{_TYPE_NAMES.get(cls, 'unknown')} values, expected numbers or text"
            )
        space = aid.get_space()
        n = 0 if space.get_simple_extent_type() == h5py.h5s.NULL else math.prod(space.shape)
        if n * aid.get_type().get_size() > MAX_ATTR_BYTES:
            raise DataFormatError(
                f"{path}: attribute '{name}' of '{_short(where)}' is larger than "
                f"{_fmt_bytes(MAX_ATTR_BYTES)}; refused"
            )


# -- datasets -------------------------------------------------------------------------------


def dataset_options(compress: bool = False) -> dict[str, Any]:
    """Keyword arguments of ``create_dataset`` for every dataset mbi writes.

    Fletcher-32 checksums (a flipped byte is found on reading); with ``compress``, chunked
    and gzip-compressed as well.
    """
    opts: dict[str, Any] = {"fletcher32": True}
    if compress:
        opts.update(chunks=True, compression="gzip", compression_opts=4)
    return opts


def _want(shape: tuple[int | None, ...]) -> str:
    items = ["*" if s is None else str(s) for s in shape]
    return "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"


def _dataset(g: h5py.Group, name: str, where: str) -> h5py.Dataset:
    try:
        obj = g.get(name)
    except H5_ERRORS as exc:
        msg = h5_message(exc)
        raise DataFormatError(f"{where}: cannot open dataset '{name}' ({msg})") from None
    if not isinstance(obj, h5py.Dataset):
        raise DataFormatError(f"{where}: missing dataset '{name}'")
    return obj


def dataset_shape(g: h5py.Group, name: str, where: str) -> tuple[int, ...]:
    """Declared shape of dataset ``name`` of ``g`` (no data read), or DataFormatError."""
    obj = _dataset(g, name, where)
    return tuple(int(s) for s in obj.shape) if obj.shape is not None else ()


def read_array(
    g: h5py.Group,
    name: str,
    where: str,
    shape: tuple[int | None, ...],
    dtype: type | np.dtype = np.float64,
    *,
    integral: bool = False,
    max_rows: int | None = None,
) -> np.ndarray:
    """Read dataset ``name`` of ``g`` after checking its shape and type from metadata.

    Parameters
    ----------
    g : the group
    name : dataset name within ``g`` (as shown in messages)
    where : message prefix, e.g. ``"run.h5: episode ep_000"``
    shape : expected shape, None = any size along that axis
    dtype : type the values are returned as
    integral : the stored type must be an integer type (flags, counts, ids)
    max_rows : largest first dimension accepted (checked before reading)

    Raises
    ------
    DataFormatError
        Missing, not a dataset, of another shape or type, too large, or damaged (checksum
        mismatch or unreadable); the message starts with ``where`` and names the dataset.
    """
    obj = _dataset(g, name, where)
    kind = obj.dtype.kind
    if kind not in ("iu" if integral else "biuf"):
        expected = "integers" if integral else "numbers"
        raise DataFormatError(
            f"{where}: dataset '{name}' has type {obj.dtype}, expected {expected}"
        )
    got = tuple(int(s) for s in obj.shape) if obj.shape is not None else ()
    ok = len(got) == len(shape) and all(
        want is None or g_ == want for g_, want in zip(got, shape, strict=True)
    )
    if not ok:
        raise DataFormatError(f"{where}: dataset '{name}' has shape {got}, expected {_want(shape)}")
    if max_rows is not None and got and got[0] > max_rows:
        raise DataFormatError(
            f"{where}: dataset '{name}' declares {got[0]} rows, more than the {max_rows} "
            "accepted here"
        )
    if math.prod(got) * np.dtype(dtype).itemsize > MAX_DATASET_BYTES:
        raise DataFormatError(
            f"{where}: dataset '{name}' has shape {got}, larger than the "
            f"{_fmt_bytes(MAX_DATASET_BYTES)} mbi reads"
        )
    try:
        raw = obj[()]
    except H5_ERRORS as exc:
        if _has_checksum(obj):
            raise DataFormatError(
                f"{where}: the file is damaged (checksum mismatch in dataset '{obj.name}')"
            ) from None
        raise DataFormatError(
            f"{where}: the file is damaged (cannot read dataset '{obj.name}': {h5_message(exc)})"
        ) from None
    arr = np.asarray(raw)
    if integral:
        info = np.iinfo(np.dtype(dtype)) if np.dtype(dtype).kind in "iu" else None
        if info is not None and arr.size and (arr.min() < info.min or arr.max() > info.max):
            raise DataFormatError(
                f"{where}: dataset '{name}' holds values outside [{info.min}, {info.max}]"
            )
    return arr.astype(dtype, copy=False)


def _has_checksum(ds: h5py.Dataset) -> bool:
    try:
        dcpl = ds.id.get_create_plist()
        return any(dcpl.get_filter(i)[0] == _FLETCHER32 for i in range(dcpl.get_nfilters()))
    except H5_ERRORS:
        return False


# -- attributes ------------------------------------------------------------------------------


_MISSING = object()


def read_attr(
    obj: h5py.File | h5py.Group, name: str, path: str | os.PathLike, default: Any = _MISSING
) -> Any:
    """Attribute ``name`` of ``obj`` (bytes decoded to str), or DataFormatError.

    ``default`` is returned when the attribute is absent (when given); otherwise a missing
    attribute is an error naming the file, the attribute and the object.
    """
    try:
        if name not in obj.attrs:
            if default is not _MISSING:
                return default
            raise DataFormatError(f"{path}: missing attribute '{name}' on '{obj.name}'")
        v = obj.attrs[name]
    except MbiError:
        raise
    except H5_ERRORS as exc:
        raise DataFormatError(
            f"{path}: the file is damaged (cannot read attribute '{name}' of '{obj.name}': "
            f"{h5_message(exc)})"
        ) from None
    if isinstance(v, bytes):
        try:
            v = v.decode()
        except UnicodeDecodeError:
            raise DataFormatError(
                f"{path}: attribute '{name}' of '{obj.name}' is not UTF-8 text"
            ) from None
    return v


def _got(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} ({value.dtype})"
    text = repr(value.item() if isinstance(value, np.generic) else value)
    return text if len(text) <= 40 else text[:37] + "..."


def _bad(obj, name: str, path, value: Any, expected: str) -> DataFormatError:
    return DataFormatError(
        f"{path}: attribute '{name}' of '{obj.name}' is {_got(value)}, expected {expected}"
    )


def _is_int(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def _is_num(v: Any) -> bool:
    return _is_int(v) or isinstance(v, float | np.floating)


def attr_int(
    obj, name: str, path, lo: int | None = None, hi: int | None = None, default: Any = _MISSING
) -> int:
    """An integer attribute within [lo, hi] (bounds None = open)."""
    v = read_attr(obj, name, path, default)
    if v is default and default is not _MISSING:
        return default
    if lo is not None and hi is not None:
        desc = f"an integer in [{lo}, {hi}]"
    elif lo is not None:
        desc = f"an integer >= {lo}"
    else:
        desc = "an integer"
    if not _is_int(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
        raise _bad(obj, name, path, v, desc)
    return int(v)


def attr_float(
    obj,
    name: str,
    path,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    default: Any = _MISSING,
) -> float:
    """A finite number attribute within [lo, hi] (``(lo, hi]`` with ``lo_open``)."""
    v = read_attr(obj, name, path, default)
    if v is default and default is not _MISSING:
        return default
    if lo is not None and hi is not None:
        desc = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
    elif lo is not None:
        desc = f"a number {'>' if lo_open else '>='} {lo:g}"
    else:
        desc = "a finite number"
    if not _is_num(v) or not math.isfinite(float(v)):
        raise _bad(obj, name, path, v, desc)
    x = float(v)
    if (lo is not None and (x < lo or (lo_open and x == lo))) or (hi is not None and x > hi):
        raise _bad(obj, name, path, v, desc)
    return x


def attr_bool(obj, name: str, path, default: Any = _MISSING) -> bool:
    """A true/false attribute (also stored as the integer 0 or 1)."""
    v = read_attr(obj, name, path, default)
    if v is default and default is not _MISSING:
        return default
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if _is_int(v) and v in (0, 1):
        return bool(v)
    raise _bad(obj, name, path, v, "true or false")


def attr_str(obj, name: str, path, default: Any = _MISSING) -> str:
    """A text attribute."""
    v = read_attr(obj, name, path, default)
    if v is default and default is not _MISSING:
        return default
    if isinstance(v, np.str_):
        v = str(v)
    if not isinstance(v, str):
        raise _bad(obj, name, path, v, "text")
    return v


def _vector(obj, name: str, path, n: int | None) -> np.ndarray:
    v = read_attr(obj, name, path)
    arr = np.atleast_1d(np.asarray(v))
    if arr.ndim != 1 or (n is not None and arr.shape != (n,)):
        raise _bad(obj, name, path, v, f"{n if n is not None else 'a list of'} values")
    return arr


def attr_str_list(obj, name: str, path, n: int | None = None) -> list[str]:
    """A list-of-text attribute (written by :func:`mbi_cli.storage.hdf5.str_list`), ``n`` long."""
    arr = _vector(obj, name, path, n)
    out = []
    for s in arr.tolist():
        if isinstance(s, bytes):
            try:
                s = s.decode()
            except UnicodeDecodeError:
                raise DataFormatError(
                    f"{path}: attribute '{name}' of '{obj.name}' is not UTF-8 text"
                ) from None
        if not isinstance(s, str):
            raise _bad(obj, name, path, arr, "a list of text")
        out.append(s)
    return out


def attr_bool_list(obj, name: str, path, n: int | None = None) -> np.ndarray:
    """A list-of-booleans attribute, ``n`` long, as a bool array."""
    arr = _vector(obj, name, path, n)
    if arr.dtype.kind == "b":
        return arr.astype(bool)
    if arr.dtype.kind in "iu" and np.isin(arr, (0, 1)).all():
        return arr.astype(bool)
    raise _bad(obj, name, path, arr, "a list of true/false")


def attr_float_list(obj, name: str, path, n: int | None = None) -> np.ndarray:
    """A list-of-finite-numbers attribute, ``n`` long, as a float64 array."""
    arr = _vector(obj, name, path, n)
    if arr.dtype.kind not in "iuf" or not np.all(np.isfinite(arr.astype(np.float64))):
        raise _bad(obj, name, path, arr, "a list of finite numbers")
    return arr.astype(np.float64)
