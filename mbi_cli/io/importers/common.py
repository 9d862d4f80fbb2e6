"""What every importer shares: size limits, opening a file safely, and turning raw
demonstrations into a checked :class:`~mbi_cli.io.demos.DemoSet`."""

from __future__ import annotations

import math
import os
import stat
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

from mbi_cli.core.angles import wrap_angle
from mbi_cli.core.demo import Demo
from mbi_cli.errors import DataFormatError, InputError
from mbi_cli.io.demos import DemoSet
from mbi_cli.storage.untrusted import check_regular_file

if TYPE_CHECKING:
    from mbi_cli.config import Config


__all__ = [
    "MAX_IMPORT_BYTES",
    "MAX_IMPORT_ROWS",
    "RawDemo",
    "finish",
    "fmt_bytes",
    "interp_state",
    "open_input",
    "short",
    "ts_text",
]

#: Largest CSV or NPZ file imported, bytes (NPZ: also the sum of its arrays' sizes).
MAX_IMPORT_BYTES = 512 << 20
#: Most samples (CSV rows, NPZ entries, resampled bag states) or bag messages per file.
MAX_IMPORT_ROWS = 10_000_000
#: Most arrays an NPZ file may hold.

_PI = math.pi


def short(text: str, n: int = 40) -> str:
    """A value as quoted in a message (long ones cut, so the message stays one line)."""
    text = repr(text)
    return text if len(text) <= n else text[: n - 4] + "...'"


def fmt_bytes(n: int) -> str:
    return f"{n / (1 << 20):.3g} MiB" if n >= 1 << 20 else f"{n} bytes"


# -- format detection and opening --------------------------------------------------------------


def open_input(path: Path) -> IO[bytes]:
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
            f"{path}: {fmt_bytes(st.st_size)}, larger than the {fmt_bytes(MAX_IMPORT_BYTES)} "
            "mbi imports from one file; split it into several files"
        )
    return os.fdopen(fd, "rb")


# -- common: raw demos to a checked DemoSet --------------------------------------------------


@dataclass
class RawDemo:
    """One demonstration as read, before the periodic columns are wrapped."""

    t: np.ndarray  # (n,) relative to the first sample
    state: np.ndarray  # (n, d), columns in the config's order
    direction: str
    source: str
    where: Callable[[int], str]  # sample index -> "row 7" / "sample 5", for notes


def finish(raws: list[RawDemo], config: Config, path: Path, notes: list[str] | None) -> DemoSet:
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


def ts_text(config: Config) -> str:
    return f"Ts = {config.system.Ts:.9g} s (system.Ts of {config.source})"


# -- CSV ----------------------------------------------------------------------------------------
