"""Demonstrations out as CSV or NPZ, the layouts the importers read back."""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mbi_cli.errors import InputError
from mbi_cli.io.demos import DemoSet

if TYPE_CHECKING:
    pass


_EXPORTS = {".csv": "csv", ".npz": "npz"}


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
    from mbi_cli.storage.outputs import write_atomic

    if not isinstance(demo_set, DemoSet) or not demo_set.demos:
        raise InputError(f"{path}: expected a DemoSet with at least one demonstration")
    kind = fmt if fmt is not None else _EXPORTS.get(Path(path).suffix.lower())
    if kind not in ("csv", "npz"):
        raise InputError(
            f"{path}: exports are .csv or .npz files, a folder for a LeRobot dataset or "
            "minari:ID for a Minari dataset; give one of those (or --format "
            "csv|npz|lerobot|minari)"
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
