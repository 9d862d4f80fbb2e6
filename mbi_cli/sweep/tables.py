"""The sweep table (``OUT/sweep.h5``) for any tool: CSV, and Parquet where pyarrow is installed.

``mbi export OUT/sweep.h5 --out runs.csv`` writes the table of runs (``--table summary``: the
summary per grid point), one row per run and one column per column of the table, in its order
(layout: :mod:`mbi_cli.sweep`). Read it back with ``pandas.read_csv("runs.csv")``, R's
``read.csv``, a spreadsheet, ... . In CSV, text is quoted where needed, numbers are Python's
shortest exact repr (the same floats come back), bools are ``True``/``False``, and a missing
number (NaN) is an empty field; integer columns mark a missing value with -1, as in the file.
``.parquet`` keeps the column types (needs pyarrow: ``pip install pyarrow``; the ``view``
extra brings it too).

In Python, without an export, pandas reads the table in one line::

    import pandas as pd
    from mbi_cli.sweep import read_table

    runs = pd.DataFrame(read_table("OUT/sweep.h5")[0])  # [1]: the summary
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

from mbi_cli.errors import DataFormatError, InputError

__all__ = ["TABLES", "export_table", "is_sweep_file"]

#: The tables of a sweep file, in the order :func:`mbi_cli.sweep.read_table` returns them.
TABLES = ("runs", "summary")

_SUFFIXES = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


def is_sweep_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` is an mbi sweep table (False for anything else, or no file)."""
    from mbi_cli.storage.hdf5 import FORMAT_VERSIONS, file_kind, open_mbi
    from mbi_cli.sweep import _register_kind

    _register_kind()
    try:
        with open_mbi(path, tuple(FORMAT_VERSIONS)) as f:
            return file_kind(f, path)[0] == "sweep"
    except DataFormatError:
        return False


def _cell(value) -> str:
    if isinstance(value, float) and math.isnan(value):
        return ""
    return repr(value) if isinstance(value, float) else str(value)


def _csv(columns: dict) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(columns))
    rows = zip(*(c.tolist() for c in columns.values()), strict=True)
    w.writerows([_cell(v) for v in row] for row in rows)
    return buf.getvalue().encode()


def _parquet(columns: dict, path: Path) -> bytes:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise InputError(
            f"{path}: writing Parquet needs pyarrow, which is not installed: pip install "
            "pyarrow (or export .csv)"
        ) from None
    table = pa.table({k: pa.array(c.tolist()) for k, c in columns.items()})
    sink = io.BytesIO()
    pq.write_table(table, sink)
    return sink.getvalue()


def export_table(
    path: str | os.PathLike,
    out: str | os.PathLike,
    *,
    table: str = "runs",
    fmt: str | None = None,
    overwrite: bool = True,
) -> Path:
    """Write one table of a sweep file as CSV or Parquet, atomically.

    Parameters
    ----------
    path : the sweep file (``OUT/sweep.h5``)
    out : the file to write; its format from the suffix (.csv, .parquet) unless ``fmt``
    table : ``"runs"`` (one row per run) or ``"summary"`` (one row per grid point)
    fmt : ``"csv"`` or ``"parquet"``
    overwrite : False refuses an ``out`` that exists

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    InputError
        Another table or format, or Parquet without pyarrow.
    DataFormatError
        ``path`` is not a sweep table, or damaged.
    OutputError
        ``out`` cannot be written (the previous file is unchanged).
    """
    from mbi_cli.storage.outputs import claim_outputs, write_atomic
    from mbi_cli.sweep import read_table

    if table not in TABLES:
        raise InputError(f"--table: expected {' or '.join(TABLES)}, got {table!r}")
    out = Path(out)
    kind = fmt if fmt is not None else _SUFFIXES.get(out.suffix.lower())
    if kind not in ("csv", "parquet"):
        raise InputError(
            f"{out}: a sweep table exports to a .csv or .parquet file; give one of those "
            "suffixes (or --format csv|parquet)"
        )
    with claim_outputs({"exported table": out}, overwrite=overwrite):
        columns = read_table(path)[TABLES.index(table)]
        data = _csv(columns) if kind == "csv" else _parquet(columns, out)
        write_atomic(out, data, "exported table")
    return out
