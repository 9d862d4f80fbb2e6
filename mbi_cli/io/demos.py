"""Demonstration files (kind ``demos``): state-only trajectories, one group per demo.

Layout (HDF5)::

    /                      root attributes of every mbi file (see mbi_cli.storage.hdf5):
                             mbi_format = "demos/1", mbi_version, created, config (YAML text)
                           and of a demos file:
                             state_names (str, d), units (str, d), periodic (bool, d),
                             Ts (float, s), n_demos (int)
    /demos/demo_000/t      (n,) float64, sample times, s (t[i+1] - t[i] = Ts)
    /demos/demo_000/state  (n, d) float64, states at t (angles wrapped to [-pi, pi))
                           attributes: direction (str, e.g. "cw"/"ccw"), source (str)
    /demos/demo_001/...

There are no actions: the paper's demonstrations are states only. Demos of 1024 samples
or more are stored chunked and gzip-compressed. Groups are named ``demo_%03d`` by position
(``demo_1000`` follows ``demo_999``); readers order them by the number, not the name.

Reading validates what ``fit-reference`` relies on: the kind, matching shapes of ``t`` and
``state`` (from metadata, before any data is read), the state dimension against
``state_names``, finite values (states within +-1e30), periodic columns within [-pi, pi], a
time step equal to ``Ts`` (within 1e-6 relative) in every demo, at least 2 samples per demo
and at least one demo, and ``n_demos``. Each failure is a :class:`DataFormatError` naming the
file, the demo and the field. Datasets are written with Fletcher-32 checksums; the file is
opened through :mod:`mbi_cli.storage.untrusted` like every input.

Reading one demo without mbi::

    import h5py
    with h5py.File("demos.h5") as f:
        names = list(f.attrs["state_names"])
        t = f["demos/demo_000/t"][()]          # (n,)
        state = f["demos/demo_000/state"][()]  # (n, d)
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from mbi_cli.core.demo import Demo
from mbi_cli.errors import DataFormatError, InputError, MbiError
from mbi_cli.storage.hdf5 import (
    annotate,
    atomic_h5,
    dataset_options,
    open_mbi,
    read_dataset,
    read_str_list,
    str_list,
)
from mbi_cli.storage.untrusted import attr_bool_list, attr_float, attr_int, attr_str, dataset_shape

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = [
    "TS_RTOL",
    "DemoSet",
    "append_demo",
    "demo_group_name",
    "packaged_demos",
    "read_demos",
    "resolve_demos_path",
    "write_demos",
]

#: Example demonstrations that ship with mbi (``data/<name>/demos.h5`` in the source tree).
PACKAGED_DATA = Path(__file__).resolve().parent.parent / "data"


def packaged_demos() -> dict[str, Path]:
    """The example demonstration files that ship with mbi: name -> path (``pendulum`` ->
    .../data/pendulum/demos.h5, made by ``mbi record -c pendulum``)."""
    if not PACKAGED_DATA.is_dir():
        return {}
    return {p.parent.name: p for p in sorted(PACKAGED_DATA.glob("*/demos.h5"))}


def resolve_demos_path(name: str | os.PathLike) -> Path:
    """A demonstrations file by path, or by the name of a packaged example (``pendulum``)
    when no file of that name exists; otherwise the path as given (its reader says what is
    wrong with it)."""
    p = Path(name)
    if p.exists() or p.is_symlink():
        return p
    return packaged_demos().get(str(name), p)


#: Relative tolerance of each demo's time step against ``Ts``.
TS_RTOL = 1e-6
#: Demos with at least this many samples are written chunked and gzip-compressed.
COMPRESS_FROM = 1024
#: How far a periodic state may lie beyond [-pi, pi] (rounding at the wrap point).
PERIODIC_TOL = 1e-9
#: Most state dimensions a demos file may declare.
MAX_STATE_DIM = 256
#: Largest magnitude of a state value: no measurement is near it, and fit-reference's
#: arithmetic (squares and products of differences) stays finite below it (1e308 overflowed).
MAX_MAGNITUDE = 1e30

_GROUP_RE = re.compile(r"^demo_(\d+)$")


def demo_group_name(i: int) -> str:
    """Name of the group of the ``i``-th demo (``demo_000``, ..., ``demo_1000``)."""
    return f"demo_{i:03d}"


def _check_demo_shapes(
    where: str, t_shape: tuple[int, ...], state_shape: tuple[int, ...], d: int, err: type[MbiError]
) -> None:
    """Check the shapes of one demo's ``t`` and ``state`` (before any data is read)."""
    if len(t_shape) != 1:
        raise err(f"{where}: 't' has shape {t_shape}, expected (n,)")
    if len(state_shape) != 2 or state_shape[0] != t_shape[0]:
        raise err(
            f"{where}: 'state' has shape {state_shape}, expected ({t_shape[0]}, {d}) to match 't'"
        )
    if state_shape[1] != d:
        raise err(
            f"{where}: 'state' has {state_shape[1]} columns, expected {d} (one per state name)"
        )
    if t_shape[0] < 2:
        raise err(f"{where}: has {t_shape[0]} sample(s), expected at least 2")


def _check_demo_arrays(
    where: str,
    t: np.ndarray,
    state: np.ndarray,
    Ts: float,
    d: int,
    err: type[MbiError],
    periodic: np.ndarray | None = None,
    names: Sequence[str] | None = None,
) -> None:
    """Check one demo's arrays; raise ``err`` with a message starting with ``where``.

    With ``periodic`` (bool, d), those state columns must lie within [-pi, pi] (angles are
    stored wrapped; an unwrapped angle would be a different state to the models). Values
    must be finite, states within +-``MAX_MAGNITUDE``. ``names``: the state names, for
    messages.
    """
    _check_demo_shapes(where, t.shape, state.shape, d, err)
    for name, arr in (("t", t), ("state", state)):
        bad = ~np.isfinite(arr)
        if bad.any():
            idx = np.argwhere(bad)[0]
            at = f"sample {idx[0]}" if arr.ndim == 1 else f"sample {idx[0]}, column {idx[1]}"
            raise err(f"{where}: '{name}' contains NaN or inf (first at {at}); expected finite")
    huge = np.abs(state) > MAX_MAGNITUDE  # (times that large fail the Ts check below)
    if huge.any():
        i, j = (int(v) for v in np.argwhere(huge)[0])
        label = f"state '{names[j]}'" if names is not None and j < len(names) else f"column {j}"
        raise err(
            f"{where}: 'state' holds {float(state[i, j]):.6g} at sample {i}, {label}, beyond "
            f"the +-{MAX_MAGNITUDE:g} mbi accepts (no measurement is that large; a logging or "
            "unit error?)"
        )
    dt = np.diff(t)
    off = np.abs(dt - Ts) > TS_RTOL * Ts
    if off.any():
        i = int(np.argmax(off))
        raise err(
            f"{where}: time step {dt[i]:.9g} s (between samples {i} and {i + 1}) differs from "
            f"Ts = {Ts:.9g} s; every demo must be sampled at Ts"
        )
    if periodic is not None and periodic.any():
        angles = state[:, periodic]
        bad = np.abs(angles) > math.pi + PERIODIC_TOL
        if bad.any():
            i, j = (int(v) for v in np.argwhere(bad)[0])
            col = int(np.flatnonzero(periodic)[j])
            raise err(
                f"{where}: 'state' column {col} is periodic but holds {angles[i, j]:.6g} at "
                f"sample {i}; expected angles wrapped to [-pi, pi]"
            )


@dataclass(frozen=True, eq=False)
class DemoSet:
    """A set of state-only demonstrations with the layout of their state.

    Attributes
    ----------
    demos : list of Demo
        The demonstrations; each ``state`` has shape (n_i, d) and ``t`` steps of ``Ts``.
        May be empty in memory (a header for :func:`append_demo`); files hold at least one.
    Ts : float
        Sampling period, s.
    state_names, units : tuple of str, length d
    periodic : ndarray of bool, shape (d,)
        Which state dimensions are angles in [-pi, pi).
    config_yaml : str
        YAML text of the config that produced the demos ("" when unknown).
    source : str
        File the set was read from (for messages; "<memory>" when built in memory).

    Raises
    ------
    InputError
        Inconsistent lengths, a non-positive Ts, or a demo whose dimension or time step does
        not match (the message names the demo by its index).
    """

    demos: list[Demo]
    Ts: float
    state_names: tuple[str, ...]
    units: tuple[str, ...]
    periodic: np.ndarray
    config_yaml: str = ""
    source: str = field(default="<memory>")

    def __post_init__(self) -> None:
        Ts = float(self.Ts)
        if not (math.isfinite(Ts) and Ts > 0):
            raise InputError(f"DemoSet.Ts: expected a number > 0 (s), got {self.Ts!r}")
        names = tuple(str(s) for s in self.state_names)
        units = tuple(str(s) for s in self.units)
        periodic = np.array(self.periodic, dtype=bool).reshape(-1)
        d = len(names)
        if d == 0:
            raise InputError("DemoSet.state_names: expected at least one name")
        if len(units) != d:
            raise InputError(f"DemoSet.units: expected {d} units (one per state), got {len(units)}")
        if periodic.shape != (d,):
            raise InputError(
                f"DemoSet.periodic: expected {d} values (one per state), got {periodic.size}"
            )
        periodic.setflags(write=False)
        demos = list(self.demos)
        for i, demo in enumerate(demos):
            if not isinstance(demo, Demo):
                raise InputError(f"DemoSet.demos[{i}]: expected a Demo, got {type(demo).__name__}")
            _check_demo_arrays(
                f"DemoSet.demos[{i}]", demo.t, demo.state, Ts, d, InputError, periodic, names
            )
        object.__setattr__(self, "Ts", Ts)
        object.__setattr__(self, "state_names", names)
        object.__setattr__(self, "units", units)
        object.__setattr__(self, "periodic", periodic)
        object.__setattr__(self, "demos", demos)

    @classmethod
    def from_config(
        cls, demos: Sequence[Demo], config: Config, source: str = "<memory>"
    ) -> DemoSet:
        """Build a set with the state layout and ``Ts`` of ``config.system`` and its YAML."""
        s = config.system
        return cls(
            demos=list(demos),
            Ts=s.Ts,
            state_names=s.state_names,
            units=s.units,
            periodic=s.periodic_mask,
            config_yaml=config.to_yaml(),
            source=source,
        )

    @property
    def n_state(self) -> int:
        """State dimension d."""
        return len(self.state_names)

    @property
    def n_samples(self) -> int:
        """Total number of samples over all demos."""
        return sum(demo.t.size for demo in self.demos)

    @property
    def n_transitions(self) -> int:
        """Total number of consecutive state pairs (the reference memory's size)."""
        return sum(demo.n_transitions for demo in self.demos)

    def with_demo(self, demo: Demo) -> DemoSet:
        """A new set holding this set's demos and then ``demo``."""
        return DemoSet(
            demos=[*self.demos, demo],
            Ts=self.Ts,
            state_names=self.state_names,
            units=self.units,
            periodic=self.periodic,
            config_yaml=self.config_yaml,
            source=self.source,
        )


def write_demos(path: str | os.PathLike, demo_set: DemoSet) -> None:
    """Write a demo set to ``path`` atomically (the old file survives any failure).

    Parameters
    ----------
    path : target file; replaced only once the new file is complete
    demo_set : DemoSet with at least one demo

    Raises
    ------
    InputError
        The set is empty, or a demo fails validation (names the demo); nothing is written.
    DataFormatError
        The target folder does not exist.
    """
    if not isinstance(demo_set, DemoSet):
        raise InputError(f"demo_set: expected a DemoSet, got {type(demo_set).__name__}")
    if len(demo_set.demos) == 0:
        raise InputError(f"{path}: refusing to write a demos file with no demonstrations")
    d = demo_set.n_state
    with atomic_h5(path, "demos", demo_set.config_yaml) as f:
        f.attrs["state_names"] = str_list(demo_set.state_names)
        f.attrs["units"] = str_list(demo_set.units)
        f.attrs["periodic"] = np.asarray(demo_set.periodic, dtype=bool)
        f.attrs["Ts"] = float(demo_set.Ts)
        f.attrs["n_demos"] = len(demo_set.demos)
        root = f.create_group("demos")
        for i, demo in enumerate(demo_set.demos):
            # Checked again here: the list is mutable and may have changed since the set
            # was built; a bad demo aborts the write and leaves the old file in place.
            if not isinstance(demo, Demo):
                raise InputError(f"{path}: demo {i}: expected a Demo, got {type(demo).__name__}")
            _check_demo_arrays(
                f"{path}: {demo_group_name(i)}",
                demo.t,
                demo.state,
                demo_set.Ts,
                d,
                InputError,
                demo_set.periodic,
                demo_set.state_names,
            )
            g = root.create_group(demo_group_name(i))
            comp = dataset_options(compress=demo.t.size >= COMPRESS_FROM)
            ds = g.create_dataset("t", data=np.asarray(demo.t, dtype=np.float64), **comp)
            annotate(ds, "time of each sample from the demonstration's start", "s")
            ds = g.create_dataset("state", data=np.asarray(demo.state, dtype=np.float64), **comp)
            annotate(ds, "demonstrated states, one column per state_names", demo_set.units)
            g.attrs["direction"] = demo.direction
            g.attrs["source"] = demo.source


def _sorted_groups(root: h5py.Group, pattern: re.Pattern, path: Path, what: str) -> list[str]:
    names = []
    for name in root:
        m = pattern.match(name)
        if m is None or not isinstance(root[name], h5py.Group):
            raise DataFormatError(
                f"{path}: unexpected entry '{root.name}/{name}', expected groups named {what}"
            )
        names.append((int(m.group(1)), name))
    return [name for _, name in sorted(names)]


def read_demos(path: str | os.PathLike) -> DemoSet:
    """Read and validate a demos file written by :func:`write_demos`.

    Parameters
    ----------
    path : the file

    Returns
    -------
    DemoSet
        ``source`` is ``str(path)``; demos in file order.

    Raises
    ------
    DataFormatError
        Missing or truncated file, another kind (a reference, inverse or run file: the
        message names both kinds), a newer version, or invalid content; the message names
        the file, the demo and the field.
    """
    path = Path(path)
    with open_mbi(path, ("demos",)) as f:
        config_yaml = attr_str(f, "config", path)
        state_names = read_str_list(f, "state_names", path)
        units = read_str_list(f, "units", path)
        periodic = attr_bool_list(f, "periodic", path)
        Ts = attr_float(f, "Ts", path, 0.0, lo_open=True)
        d = len(state_names)
        if d == 0 or d > MAX_STATE_DIM or len(units) != d or periodic.shape != (d,):
            raise DataFormatError(
                f"{path}: root attributes 'state_names' ({d}), 'units' ({len(units)}) and "
                f"'periodic' ({periodic.size}) must have the same length, 1 to {MAX_STATE_DIM}"
            )
        if "demos" not in f or not isinstance(f["demos"], h5py.Group):
            raise DataFormatError(f"{path}: missing group '/demos'")
        root = f["demos"]
        names = _sorted_groups(root, _GROUP_RE, path, "demo_000, demo_001, ...")
        if not names:
            raise DataFormatError(f"{path}: holds no demonstrations, expected at least one")
        n_demos = attr_int(f, "n_demos", path, 0, default=None)
        if n_demos is not None and n_demos != len(names):
            raise DataFormatError(
                f"{path}: root attribute 'n_demos' is {n_demos}, but the file holds "
                f"{len(names)} demonstrations"
            )
        demos = []
        for name in names:
            g = root[name]
            where = f"{path}: {name}"
            # shapes from metadata first: nothing is read from a demo that cannot be right
            t_shape, state_shape = dataset_shape(g, "t", where), dataset_shape(g, "state", where)
            _check_demo_shapes(where, t_shape, state_shape, d, DataFormatError)
            t = read_dataset(g, "t", where, t_shape)
            state = read_dataset(g, "state", where, state_shape)
            _check_demo_arrays(where, t, state, Ts, d, DataFormatError, periodic, state_names)
            direction = attr_str(g, "direction", path)
            source = attr_str(g, "source", path)
            try:
                demos.append(Demo(t=t, state=state, direction=direction, source=source))
            except InputError as exc:
                raise DataFormatError(f"{where}: {exc}") from None
    try:
        return DemoSet(
            demos=demos,
            Ts=Ts,
            state_names=tuple(state_names),
            units=tuple(units),
            periodic=periodic,
            config_yaml=config_yaml,
            source=str(path),
        )
    except InputError as exc:  # pragma: no cover - the checks above catch these first
        raise DataFormatError(f"{path}: {exc}") from None


def append_demo(path: str | os.PathLike, demo: Demo, header: DemoSet | None = None) -> DemoSet:
    """Add one demo to a demos file, rewriting it atomically (a crash loses no demo).

    Used while recording: save after each demo. The first call creates the file.

    Parameters
    ----------
    path : the demos file (created when missing)
    demo : the new demonstration, shape (n, d) with d = the file's state dimension
    header : DemoSet, optional
        State layout, ``Ts`` and config of a new file (its demos are written first).
        Required when ``path`` does not exist; when it does, its ``Ts`` and
        ``state_names`` must agree with the file's.

    Returns
    -------
    DemoSet
        What the file now holds.

    Raises
    ------
    InputError
        No header for a new file, a header that disagrees with the file, or a demo that
        does not fit (dimension, time step); the file is left as it was.
    DataFormatError
        The existing file is unreadable or invalid.
    """
    path = Path(path)
    if path.exists():
        current = read_demos(path)
        if header is not None and (
            header.state_names != current.state_names
            or abs(header.Ts - current.Ts) > TS_RTOL * current.Ts
        ):
            raise InputError(
                f"{path}: holds state {list(current.state_names)} at Ts = {current.Ts:g} s, "
                f"but the new demos have state {list(header.state_names)} at Ts = {header.Ts:g} s"
            )
    elif header is None:
        raise InputError(f"{path}: does not exist yet; pass header= (a DemoSet) to create it")
    else:
        current = header
    try:
        new = current.with_demo(demo)
    except InputError as exc:
        raise InputError(f"{path}: cannot append the demo: {exc}") from None
    write_demos(path, new)
    return DemoSet(
        demos=new.demos,
        Ts=new.Ts,
        state_names=new.state_names,
        units=new.units,
        periodic=new.periodic,
        config_yaml=new.config_yaml,
        source=str(path),
    )
