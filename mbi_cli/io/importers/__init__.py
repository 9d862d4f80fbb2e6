"""Demonstrations from other loggers: CSV, NPZ, ROS 1/2 bags, LeRobot and Minari datasets in,
CSV and NPZ out.

:func:`import_demos` reads one file into a :class:`~mbi_cli.io.demos.DemoSet` with the
config's state layout and ``Ts``, validated like a recorded demos file (finite values, a time
step of ``Ts`` within :data:`~mbi_cli.io.demos.TS_RTOL`, at least 2 samples per demo, periodic
states in [-pi, pi)); :func:`export_demos` writes a set as CSV or NPZ (its inverse).
``mbi import`` and ``mbi export`` call them (through :mod:`mbi_cli.pipeline`). Layouts and an
example: ``docs/formats.md``, "Importing demonstrations".

Each format is one module of this package, registered by name in :data:`IMPORTERS` (as plants
are in :mod:`mbi_cli.core.registry`): an :class:`Importer` says which suffixes or folders are
its own and names its reader as ``"module:function"``, imported only when that format is read.
A new format is one module and one :func:`register_importer` call.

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

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from mbi_cli.errors import InputError
from mbi_cli.io.importers.common import MAX_IMPORT_BYTES, MAX_IMPORT_ROWS
from mbi_cli.io.importers.export import export_demos

if TYPE_CHECKING:
    from mbi_cli.config import Config
    from mbi_cli.io.demos import DemoSet

__all__ = [
    "FORMATS",
    "IMPORTERS",
    "MAX_IMPORT_BYTES",
    "MAX_IMPORT_ROWS",
    "Importer",
    "detect_format",
    "export_demos",
    "import_demos",
    "register_importer",
]


@dataclass(frozen=True)
class Importer:
    """One import format.

    Attributes
    ----------
    name : str
        Its name (``mbi import --format NAME``).
    read : str or callable
        The reader ``(path, config, notes) -> DemoSet``, or its ``"module:function"``
        (imported only when the format is read: how the built-in ones keep optional
        packages such as rosbags out of ``mbi``'s start-up).
    suffixes : tuple of str
        File suffixes (lower case, with the dot) that are this format.
    claims : str or callable, optional
        ``(path) -> bool`` (or its ``"module:function"``), asked before any suffix: whether
        a path (a folder, a ``minari:ID`` name) is this format's.
    folder : bool
        A folder that no importer claims is this format's (ROS 2 bags).
    """

    name: str
    read: str | Callable
    suffixes: tuple[str, ...] = ()
    claims: str | Callable | None = None
    folder: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise InputError(f"Importer: name must be a non-empty string, got {self.name!r}")
        bad = [s for s in self.suffixes
               if not (isinstance(s, str) and s.startswith(".") and s == s.lower())]  # fmt: skip
        if bad or isinstance(self.suffixes, str):
            raise InputError(f"Importer {self.name!r}: suffixes must be like ('.csv',), lower case")


def _function(target: str | Callable) -> Callable:
    if callable(target):
        return target
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


_PKG = "mbi_cli.io.importers"

#: The formats by name, in the order their ``claims`` are asked (a folder both a LeRobot
#: and a Minari dataset is read as LeRobot).
IMPORTERS: dict[str, Importer] = {}


def register_importer(importer: Importer, *, replace: bool = False) -> Importer:
    """Make ``importer`` a format of ``mbi import``; returns it.

    Raises InputError when the name is taken and ``replace`` is False.
    """
    if not isinstance(importer, Importer):
        raise InputError(f"register_importer: expected an Importer, got {type(importer).__name__}")
    if importer.name in IMPORTERS and IMPORTERS[importer.name] is not importer and not replace:
        raise InputError(f"import format {importer.name!r} is already registered")
    IMPORTERS[importer.name] = importer
    return importer


for _imp in (
    Importer("csv", f"{_PKG}.csv_file:read_csv", suffixes=(".csv",)),
    Importer("npz", f"{_PKG}.npz_file:read_npz", suffixes=(".npz",)),
    Importer("ros", f"{_PKG}.ros_bag:read_ros", suffixes=(".bag", ".db3", ".mcap"), folder=True),
    Importer("lerobot", f"{_PKG}.lerobot_dataset:read_lerobot",
             claims=f"{_PKG}.lerobot_dataset:is_lerobot_dataset"),
    Importer("minari", f"{_PKG}.minari_dataset:read_minari",
             claims=f"{_PKG}.minari_dataset:is_minari_source"),
):  # fmt: skip
    register_importer(_imp)

#: Formats by name (as given at import time; :data:`IMPORTERS` holds later registrations).
FORMATS = ("csv", "npz", "ros", "lerobot", "minari")


def detect_format(path: str | os.PathLike, fmt: str | None = None) -> str:
    """The format of ``path``: ``fmt`` if given, else the first importer that claims it,
    else from the suffix (a folder nobody claims: a ROS 2 bag).

    Raises
    ------
    InputError
        ``fmt`` is not a registered format, or the suffix says nothing.
    """
    if fmt is not None:
        if fmt not in IMPORTERS:
            raise InputError(f"format: expected one of {', '.join(IMPORTERS)}, got {fmt!r}")
        return fmt
    for imp in IMPORTERS.values():
        if imp.claims is not None and _function(imp.claims)(path):
            return imp.name
    p = Path(path)
    if p.is_dir():
        for imp in IMPORTERS.values():
            if imp.folder:
                return imp.name
    suffix = p.suffix.lower()
    for imp in IMPORTERS.values():
        if suffix in imp.suffixes:
            return imp.name
    if suffix in (".h5", ".hdf5"):
        raise InputError(
            f"{path}: an HDF5 file; mbi reads its own demonstrations files as they are "
            "(mbi fit-reference), other HDF5 layouts are not imported (export them as CSV or NPZ)"
        )
    suffixes = [s for imp in IMPORTERS.values() for s in imp.suffixes]
    listed = ", ".join(suffixes[:-1]) + f" or {suffixes[-1]}" if len(suffixes) > 1 else suffixes[0]
    by_suffix = "|".join(imp.name for imp in IMPORTERS.values() if imp.suffixes)
    raise InputError(
        f"{path}: cannot tell the format from the name; expected a {listed} file or a ROS 2 "
        f"bag folder, or give the format (--format {by_suffix})"
    )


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
        LeRobot dataset folder (:mod:`~mbi_cli.io.importers.lerobot_dataset`), or a Minari dataset
        (``minari:ID`` or its folder, :mod:`~mbi_cli.io.importers.minari_dataset`)
    config : Config
        Gives the state layout (``system.state_names``, ``periodic``), ``Ts``, and for bags
        the ``importer.ros`` mapping.
    fmt : str, optional
        A registered format (:data:`IMPORTERS`: csv, npz, ros, lerobot, minari); default from
        the suffix.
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
    return _function(IMPORTERS[kind].read)(path, config, notes)
