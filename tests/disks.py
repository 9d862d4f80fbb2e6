"""Small file systems for the full-disk and read-only tests: a tmpfs mounted for a test (root
on Linux; elsewhere the test is skipped, saying what goes untested) and a filler."""

from __future__ import annotations

import contextlib
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest


@contextlib.contextmanager
def tmpfs(path: Path, size: str, *options: str, untested: str = "") -> Iterator[Path]:
    """A tmpfs of ``size`` (e.g. ``"1m"``, mount ``options`` such as ``"ro"``) at ``path``;
    skips the test where mounting is not allowed, naming what is then ``untested``."""
    path.mkdir(parents=True, exist_ok=True)
    opts = ",".join((f"size={size}", *options))
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)],
                       capture_output=True, text=True)  # fmt: skip
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()})" + (
            f": {untested}" if untested else ""))  # fmt: skip
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def fill(folder: Path, leave: int) -> None:
    """Fill the file system of ``folder`` up to ``leave`` bytes."""
    with open(folder / "filler", "wb") as fh:
        with contextlib.suppress(OSError):
            while True:
                vfs = os.statvfs(folder)
                free = vfs.f_bavail * vfs.f_frsize
                if free <= leave:
                    break
                fh.write(b"\0" * min(free - leave, 1 << 16))
                fh.flush()
