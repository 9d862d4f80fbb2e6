"""The HDF5 conventions every mbi file follows: root attributes, kinds, atomic writes.

Every file carries the root attributes

- ``mbi_format``: ``"<kind>/<version>"``, e.g. ``"llr/1"``, ``"reference/1"``, ``"demos/1"``;
- ``mbi_version``: the mbi version that wrote it;
- ``created``: ISO 8601 UTC time of writing;
- ``config``: the YAML text of the config that produced it (empty when none);
- ``config_sha256``: the SHA-256 of that text (UTF-8), hex: the text is a variable-length
  string, kept where HDF5 checksums nothing, so a flipped bit in it is found only by this
  digest (files written before it existed have none and are still read).

Files are written in the HDF5 1.10 format (``libver=("v110", "v110")``): superblock, object
headers and chunk indexes all carry checksums, and every dataset has Fletcher-32 on its
data, so a flipped bit in a dataset's metadata or data is an error, never other data.

Files are written to a temporary file in the target's folder and moved over the target with
``os.replace`` only once complete, so a crash or an error never leaves half a file and never
damages the file that was there before.

Reading goes through :mod:`mbi_cli.storage.untrusted` (:func:`open_mbi`): only regular files,
audited from their metadata before any data is read, every h5py error a DataFormatError.
Writers pass :func:`dataset_options` to every ``create_dataset`` (Fletcher-32 checksums).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import itertools
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import h5py
import numpy as np

from mbi_cli import __version__
from mbi_cli.errors import DataFormatError
from mbi_cli.storage.untrusted import (
    attr_str,
    attr_str_list,
    converted_errors,
    open_h5,
    read_array,
    read_attr,
)
from mbi_cli.storage.untrusted import dataset_options as dataset_options

#: Newest version of each file kind this mbi reads and writes.
FORMAT_VERSIONS: dict[str, int] = {
    "llr": 1,
    "reference": 1,
    "inverse": 1,
    "demos": 1,
    "run": 1,
    "sweep": 1,
}


_MEMORY_FILES = itertools.count()

#: The HDF5 format mbi writes: 1.10's (checksummed superblock, object headers and chunk
#: indexes), readable by any HDF5 from 1.10 on; 1.8's version-1 B-tree
#: chunk indexes have no checksum (a flipped bit there read a dataset back as zeros).
LIBVER = ("v110", "v110")


def config_digest(config_yaml: str) -> str:
    """SHA-256 (hex) of a stored config text, as the ``config_sha256`` root attribute holds."""
    # surrogateescape: the bytes as stored, also when they are not valid UTF-8 (inspect shows them)
    return hashlib.sha256(config_yaml.encode("utf-8", "surrogateescape")).hexdigest()


@contextlib.contextmanager
def atomic_h5(path: str | os.PathLike, kind: str, config_yaml: str = "") -> Iterator[h5py.File]:
    """Open a new HDF5 file for writing that replaces ``path`` only when the block succeeds.

    The file is built in memory (HDF5's core driver) and its bytes are then written with
    :func:`mbi_cli.storage.outputs.write_atomic`: HDF5 itself never writes to disk, so a full disk
    is a clean error (never a crash inside HDF5), and the previous file is replaced only by a
    complete, flushed new one (mode, owner and symlinks kept; the output locked meanwhile).

    Parameters
    ----------
    path : path of the file to (re)place
    kind : file kind, a key of ``FORMAT_VERSIONS``
    config_yaml : YAML text of the config that produced the file

    Yields
    ------
    h5py.File
        The in-memory file, with the root attributes already set.

    Raises
    ------
    OutputError
        The file cannot be written (see ``write_atomic``); nothing on disk changed.
    """
    from mbi_cli.storage.outputs import check_output, write_atomic

    target = check_output(path, f"'{kind}' file")  # before the caller builds anything
    name = f"mbi-memory-{next(_MEMORY_FILES)}-{target.name}"  # unique among open files
    config_yaml = config_yaml or ""
    with h5py.File(name, "w", driver="core", backing_store=False, libver=LIBVER) as f:
        f.attrs["mbi_format"] = f"{kind}/{FORMAT_VERSIONS[kind]}"
        f.attrs["mbi_version"] = __version__
        f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        f.attrs["config"] = config_yaml
        # fixed-length ASCII: kept in the (checksummed) root object header itself
        f.attrs["config_sha256"] = np.bytes_(config_digest(config_yaml))
        yield f
        f.flush()
        image = f.id.get_file_image()
    write_atomic(path, image, f"'{kind}' file")


def _an(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def file_kind(f: h5py.File, path: str | os.PathLike) -> tuple[str, int]:
    """Return ``(kind, version)`` of an open mbi file, or raise DataFormatError."""
    fmt = read_attr(f, "mbi_format", path, default=None)
    if isinstance(fmt, np.str_):
        fmt = str(fmt)
    if not isinstance(fmt, str) or "/" not in fmt:
        raise DataFormatError(f"{path}: not an mbi file (no 'mbi_format' root attribute)")
    kind, _, ver = fmt.partition("/")
    if not ver.isdigit() or len(ver) > 6:
        raise DataFormatError(f"{path}: malformed mbi_format attribute {fmt[:40]!r}")
    return kind, int(ver)


@contextlib.contextmanager
def open_mbi(path: str | os.PathLike, kinds: Iterable[str]) -> Iterator[h5py.File]:
    """Open an existing mbi file for reading, safely, checking its kind and version.

    The file goes through :func:`mbi_cli.storage.untrusted.open_h5` (only a regular file; external
    links and storage, virtual datasets, dangling or looping soft links, unwritten or
    oversized datasets refused from metadata), and any h5py error raised while the block
    reads it becomes a DataFormatError naming the file.

    Parameters
    ----------
    path : the file
    kinds : kinds accepted here (e.g. ``{"llr", "reference", "inverse"}``)

    Raises
    ------
    DataFormatError
        The file is missing, not a regular file, not HDF5 (or truncated), refused by the
        audit, not an mbi file, of another kind, of a newer version than this mbi reads, or
        damaged. The message names the file (and both kinds).
    """
    path = Path(path)
    kinds = tuple(kinds)
    f = open_h5(path)
    with converted_errors(path), f:
        kind, version = file_kind(f, path)
        if kind not in kinds:
            raise DataFormatError(
                f"{path}: is {_an(kind)} '{kind}' file, expected "
                f"{' or '.join(repr(k) for k in kinds)}"
            )
        newest = FORMAT_VERSIONS.get(kind, 0)
        if version > newest:
            raise DataFormatError(
                f"{path}: is '{kind}' version {version}; this mbi reads up to version "
                f"{newest} (the file was written by a newer mbi)"
            )
        check_config_digest(f, path)
        yield f


def check_config_digest(f: h5py.File, path: str | os.PathLike) -> None:
    """Check the stored config text against its ``config_sha256`` root attribute.

    A file without the attribute (written before it existed) passes.

    Raises
    ------
    DataFormatError
        The digest is malformed, or the text does not match it (a flipped bit in the
        config would otherwise change what the file's run is judged by, unseen).
    """
    want = read_attr(f, "config_sha256", path, default=None)
    if want is None:
        return
    if isinstance(want, np.str_):
        want = str(want)
    if not isinstance(want, str) or len(want) != 64 or not all(c in _HEX for c in want):
        raise DataFormatError(
            f"{path}: root attribute 'config_sha256' is not a SHA-256 digest (64 hex digits)"
        )
    if config_digest(attr_str(f, "config", path)) != want:
        raise DataFormatError(
            f"{path}: the file is damaged (its stored config does not match the SHA-256 "
            "digest written beside it)"
        )


_HEX = frozenset("0123456789abcdef")


def read_dataset(
    f: h5py.File | h5py.Group,
    name: str,
    path: str | os.PathLike,
    shape: tuple[int | None, ...],
    dtype: type | np.dtype = np.float64,
    *,
    integral: bool = False,
    max_rows: int | None = None,
) -> np.ndarray:
    """Read dataset ``name`` as ``dtype`` after checking its shape (None = any size) and type
    from metadata (see :func:`mbi_cli.storage.untrusted.read_array`).

    Raises DataFormatError naming the file, the dataset and the expected shape or type, or
    saying the file is damaged (checksum mismatch).
    """
    return read_array(f, name, str(path), shape, dtype, integral=integral, max_rows=max_rows)


def str_list(values: Iterable[str]) -> np.ndarray:
    """A list of str as an HDF5-friendly variable-length string array."""
    return np.array(list(values), dtype=h5py.string_dtype())


def read_str_list(
    f: h5py.File | h5py.Group, name: str, path: str | os.PathLike, n: int | None = None
) -> list[str]:
    """Read a string-list attribute written by :func:`str_list` (``n`` items when given)."""
    return attr_str_list(f, name, path, n)


def annotate(dataset: h5py.Dataset, description: str, unit: str | Sequence[str] = "") -> None:
    """Give a dataset its one-line ``description`` and its ``unit`` (one per column, or one
    for all), so that HDFView, h5py users and ``mbi inspect`` see what it holds."""
    dataset.attrs["description"] = description
    if isinstance(unit, str):
        dataset.attrs["unit"] = unit
    else:
        dataset.attrs["unit"] = ", ".join(unit)
