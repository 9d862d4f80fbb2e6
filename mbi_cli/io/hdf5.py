"""The HDF5 conventions every mbi file follows: root attributes, kinds, atomic writes.

Every file carries the root attributes

- ``mbi_format``: ``"<kind>/<version>"``, e.g. ``"llr/1"``, ``"reference/1"``, ``"demos/1"``;
- ``mbi_version``: the mbi version that wrote it;
- ``created``: ISO 8601 UTC time of writing;
- ``config``: the YAML text of the config that produced it (empty when none).

Files are written to a temporary file in the target's folder and moved over the target with
``os.replace`` only once complete, so a crash or an error never leaves half a file and never
damages the file that was there before.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

import h5py
import numpy as np

from mbi_cli import __version__
from mbi_cli.errors import DataFormatError

#: Newest version of each file kind this mbi reads and writes.
FORMAT_VERSIONS: dict[str, int] = {
    "llr": 1,
    "reference": 1,
    "inverse": 1,
    "demos": 1,
    "run": 1,
}


@contextlib.contextmanager
def atomic_h5(path: str | os.PathLike, kind: str, config_yaml: str = "") -> Iterator[h5py.File]:
    """Open a new HDF5 file for writing that replaces ``path`` only when the block succeeds.

    Parameters
    ----------
    path : path of the file to (re)place
    kind : file kind, a key of ``FORMAT_VERSIONS``
    config_yaml : YAML text of the config that produced the file

    Yields
    ------
    h5py.File
        The temporary file, with the root attributes already set.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise DataFormatError(f"{path}: cannot write, folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file normal permissions
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["mbi_format"] = f"{kind}/{FORMAT_VERSIONS[kind]}"
            f.attrs["mbi_version"] = __version__
            f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            f.attrs["config"] = config_yaml or ""
            yield f
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def file_kind(f: h5py.File, path: str | os.PathLike) -> tuple[str, int]:
    """Return ``(kind, version)`` of an open mbi file, or raise DataFormatError."""
    fmt = f.attrs.get("mbi_format")
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if not isinstance(fmt, str) or "/" not in fmt:
        raise DataFormatError(f"{path}: not an mbi file (no 'mbi_format' root attribute)")
    kind, _, ver = fmt.partition("/")
    try:
        version = int(ver)
    except ValueError:
        raise DataFormatError(f"{path}: malformed mbi_format attribute {fmt!r}") from None
    return kind, version


@contextlib.contextmanager
def open_mbi(path: str | os.PathLike, kinds: Iterable[str]) -> Iterator[h5py.File]:
    """Open an existing mbi file for reading, checking its kind and version.

    Parameters
    ----------
    path : the file
    kinds : kinds accepted here (e.g. ``{"llr", "reference", "inverse"}``)

    Raises
    ------
    DataFormatError
        The file is missing, not HDF5 (or truncated), not an mbi file, of another kind, or
        of a newer version than this mbi reads. The message names the file and both kinds.
    """
    path = Path(path)
    kinds = tuple(kinds)
    if not path.exists():
        raise DataFormatError(f"{path}: no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise DataFormatError(
            f"{path}: not a readable HDF5 file (truncated or another format): {exc}"
        ) from None
    with f:
        kind, version = file_kind(f, path)
        if kind not in kinds:
            raise DataFormatError(
                f"{path}: is a '{kind}' file, expected {' or '.join(repr(k) for k in kinds)}"
            )
        newest = FORMAT_VERSIONS.get(kind, 0)
        if version > newest:
            raise DataFormatError(
                f"{path}: is '{kind}' version {version}; this mbi reads up to version {newest}"
            )
        yield f


def read_dataset(
    f: h5py.File, name: str, path: str | os.PathLike, shape: tuple[int | None, ...]
) -> np.ndarray:
    """Read dataset ``name`` as float64/int array and check its shape (None = any size).

    Raises DataFormatError naming the file, the dataset and the expected shape.
    """
    if name not in f or not isinstance(f[name], h5py.Dataset):
        raise DataFormatError(f"{path}: missing dataset '{name}'")
    arr = f[name][()]
    arr = np.asarray(arr)
    ok = arr.ndim == len(shape) and all(
        want is None or got == want for got, want in zip(arr.shape, shape, strict=True)
    )
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise DataFormatError(f"{path}: dataset '{name}' has shape {arr.shape}, expected {want}")
    return arr


def read_attr(f: h5py.File | h5py.Group, name: str, path: str | os.PathLike):
    """Read attribute ``name`` (bytes decoded to str), or raise DataFormatError."""
    if name not in f.attrs:
        raise DataFormatError(f"{path}: missing attribute '{name}' on '{f.name}'")
    v = f.attrs[name]
    if isinstance(v, bytes):
        v = v.decode()
    return v


def str_list(values: Iterable[str]) -> np.ndarray:
    """A list of str as an HDF5-friendly variable-length string array."""
    return np.array(list(values), dtype=h5py.string_dtype())


def read_str_list(f: h5py.File | h5py.Group, name: str, path: str | os.PathLike) -> list[str]:
    """Read a string-list attribute written by :func:`str_list`."""
    v = read_attr(f, name, path)
    return [s.decode() if isinstance(s, bytes) else str(s) for s in np.atleast_1d(v)]
