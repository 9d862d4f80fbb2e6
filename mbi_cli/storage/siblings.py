"""The files a run log was made from, found beside it and checked by their checksum.

A run log records the SHA-256 of the reference model and the demonstrations it was made
from (``meta.sha256``, next to their paths in ``meta.reference`` and ``meta.demos``). ``mbi
evaluate RUN`` then finds them without ``--demos`` / ``--use-run-paths`` -- so ``mbi run -c
edro`` followed by ``mbi evaluate runs/latest/run.h5`` judges the arm's path -- under three
conditions that keep a run log from steering mbi to files the user did not point at:

- only the run log's own folder is looked in, under the *base name* the log gives (e.g.
  ``demos.h5``): a path in the log never leads anywhere else (``/etc/...``, ``../x``);
- the file must be a regular file, not a symlink (which could lead elsewhere), and is
  opened without following one;
- its SHA-256 must equal the one recorded: it is the very file the run used (the one ``mbi
  run`` wrote into its folder), not whatever now has that name.

A file that fails any of them counts as absent, with no word on which condition failed (a
crafted log learns nothing about the folder). The file is then read as every input is
(:mod:`mbi_cli.storage.untrusted`). ``--use-run-paths`` still follows the paths themselves.
"""

from __future__ import annotations

import hashlib
import os
import re
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["file_checksums", "own_file", "sha256_of"]

_HEX64 = re.compile(r"[0-9a-f]{64}")
#: Largest file hashed when looking for a run's own file (a model of 1e6 samples is ~100 MB).
MAX_BYTES = 4 << 30


def sha256_of(path: str | os.PathLike, *, follow: bool = True) -> str | None:
    """SHA-256 (hex) of a regular file's bytes; None when it is not one (``follow=False``:
    nor when it is a symlink), cannot be read, or exceeds :data:`MAX_BYTES`."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_BYTES:
            return None
        h = hashlib.sha256()
        with os.fdopen(fd, "rb", closefd=False) as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        return h.hexdigest()
    except OSError:
        return None
    finally:
        os.close(fd)


def file_checksums(**paths: str | os.PathLike | None) -> dict[str, str]:
    """``{name: sha256}`` of the given files (None and unreadable ones left out), for a run
    log's ``meta.sha256``."""
    out = {}
    for name, path in paths.items():
        if path is not None:
            digest = sha256_of(path)
            if digest is not None:
                out[name] = digest
    return out


def own_file(run: Any, run_path: str | os.PathLike, key: str, read: Callable[[Path], Any]):
    """The file ``meta[key]`` of a run log names, read with ``read(path)``, when it lies in
    the run log's own folder and is the very file the run used (see the module docstring);
    else None.

    Parameters
    ----------
    run : RunLog (its ``meta``)
    run_path : the run log's path, as the user gave it
    key : ``"demos"`` or ``"reference"``
    read : how to read the file (e.g. :func:`mbi_cli.io.demos.read_demos`)
    """
    meta = run.meta
    named, sums = meta.get(key), meta.get("sha256")
    if not isinstance(named, str) or not isinstance(sums, dict):
        return None
    want = sums.get(key)
    name = named.replace("\\", "/").rsplit("/", 1)[-1]
    if not isinstance(want, str) or not _HEX64.fullmatch(want) or name in ("", ".", ".."):
        return None
    candidate = Path(run_path).parent / name
    try:
        if not stat.S_ISREG(os.lstat(candidate).st_mode):  # a symlink could lead elsewhere
            return None
    except OSError:
        return None
    if sha256_of(candidate, follow=False) != want:
        return None
    return read(candidate)
