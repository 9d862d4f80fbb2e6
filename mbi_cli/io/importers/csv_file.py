"""CSV files in (``mbi import demos.csv``): see :mod:`mbi_cli.io.importers`, "CSV"."""

from __future__ import annotations

import csv
import itertools
import math
import os
from array import array
from collections.abc import Sequence
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from mbi_cli.errors import DataFormatError
from mbi_cli.io.demos import TS_RTOL, DemoSet
from mbi_cli.io.importers import common
from mbi_cli.io.importers.common import (
    RawDemo,
    finish,
    open_input,
    short,
    ts_text,
)

if TYPE_CHECKING:
    from mbi_cli.config import Config


_OPTIONAL_COLUMNS = ("demo", "direction")


class _CsvDemo:
    """Samples of one demonstration while a CSV file is read."""

    def __init__(self, name: str, row: int) -> None:
        self.name = name
        self.first_row = row
        self.t = array("d")
        self.state = array("d")
        self.rows = array("q")
        self.t0: Decimal | None = None
        self.prev: tuple[Decimal, str, int] | None = None
        self.direction: tuple[str, int] | None = None


def read_csv(path: str | os.PathLike, config: Config, notes: list[str] | None) -> DemoSet:
    """The demonstrations of a CSV file (see :mod:`mbi_cli.io.importers`)."""
    path = Path(path)
    s = config.system
    names, d, Ts = s.state_names, s.n_state, s.Ts
    expected = f"a header row naming t, {', '.join(names)} (and optionally demo, direction)"
    with open_input(path) as raw:
        lines = _utf8_lines(raw)
        try:
            first = next(lines, "")
        except UnicodeDecodeError:
            raise DataFormatError(
                f"{path}: row 1: not UTF-8 text; save the file as UTF-8 CSV"
            ) from None
        if not first.strip():
            raise DataFormatError(
                f"{path}: row 1: no header (the file is empty); expected {expected}"
            )
        if len(first) > 1 << 20:
            raise DataFormatError(f"{path}: row 1: the header is longer than 1 MiB; refused")
        # the separator from the header: comma, else tab, else semicolon
        delim = next((c for c in (",", "\t", ";") if c in first), ",")
        reader = csv.reader(itertools.chain([first], lines), delimiter=delim, strict=True)
        records = _records(path, reader)
        _, header = next(records)
        header = [c.strip() for c in header]
        cols = _csv_header(path, header, names, expected, notes)
        demos = _csv_rows(path, records, cols, header, d, Ts, config)
    raws = []
    for demo in demos:
        rows = np.frombuffer(demo.rows, dtype=np.int64)
        raws.append(
            RawDemo(
                t=np.frombuffer(demo.t, dtype=float).copy(),
                state=np.frombuffer(demo.state, dtype=float).reshape(-1, d).copy(),
                direction=demo.direction[0] if demo.direction else "",
                source=f"import:{path.name}" + (f":{demo.name}" if demo.name else ""),
                where=lambda i, rows=rows: f"row {int(rows[i])}",
            )
        )
    return finish(raws, config, path, notes)


def _utf8_lines(raw: IO[bytes]) -> Any:
    """The file's lines as text; decoded one by one, so a bad byte is found in its row."""
    first = True
    for line in raw:
        if first:
            line, first = line.removeprefix(b"\xef\xbb\xbf"), False  # a spreadsheet's BOM
        yield line.decode("utf-8")


def _records(path: Path, reader: Any) -> Any:
    """(row number, fields) of each record; the header is row 1 (blank rows counted)."""
    row_no = 0
    it = iter(reader)
    while True:
        try:
            row = next(it)
        except StopIteration:
            return
        except csv.Error as exc:
            raise DataFormatError(f"{path}: row {row_no + 1}: not valid CSV ({exc})") from None
        except UnicodeDecodeError:
            raise DataFormatError(
                f"{path}: row {row_no + 1}: not UTF-8 text; save the file as UTF-8 CSV"
            ) from None
        row_no += 1
        yield row_no, row


def _csv_header(
    path: Path, header: list[str], names: Sequence[str], expected: str, notes: list[str] | None
) -> dict[str, int]:
    """Column index of t, each state, demo and direction; the header checked."""
    cols: dict[str, int] = {}
    for i, name in enumerate(header):
        if not name:
            raise DataFormatError(f"{path}: row 1 (header), column {i + 1}: empty name; "
                                  f"expected {expected}")  # fmt: skip
        if name in cols:
            raise DataFormatError(
                f"{path}: row 1 (header), column {i + 1}: {short(name)} appears twice "
                f"(also column {cols[name] + 1})"
            )
        cols[name] = i
    known = {"t", *names, *_OPTIONAL_COLUMNS}
    extra = [n for n in header if n not in known]
    missing = [n for n in ("t", *names) if n not in cols]
    if missing:
        hint = f"; the header has {', '.join(map(short, extra))}, not state names" if extra else ""
        raise DataFormatError(
            f"{path}: row 1 (header): missing column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(map(short, missing))}; expected {expected}{hint}"
        )
    if extra and notes is not None:
        notes.append(
            f"{path}: ignored column{'s' if len(extra) > 1 else ''} "
            f"{', '.join(map(short, extra))} (not t, demo, direction or a state name)"
        )
    return cols


def _csv_number(path: Path, cell: str, row: int, col: str) -> float:
    text = cell.strip()
    if not text:
        raise DataFormatError(f"{path}: row {row}, column '{col}': empty; expected a number")
    try:
        v = float(text)
    except ValueError:
        raise DataFormatError(
            f"{path}: row {row}, column '{col}': {short(text)} is not a number"
        ) from None
    if not math.isfinite(v):
        raise DataFormatError(
            f"{path}: row {row}, column '{col}': {short(text)} is not finite; expected a finite "
            "number"
        )
    return v


def _csv_rows(path, records, cols, header, d, Ts, config) -> list[_CsvDemo]:
    """Read the data rows into demos, checking each value and the time steps as they come."""
    names = config.system.state_names
    i_t, i_state = cols["t"], [cols[n] for n in names]
    i_demo, i_dir = cols.get("demo"), cols.get("direction")
    ncols = len(header)
    demos: list[_CsvDemo] = []
    seen: dict[str, int] = {}
    cur: _CsvDemo | None = None
    n_rows = 0
    for row_no, row in records:
        if not row or all(not c.strip() for c in row):
            continue  # blank rows (a spreadsheet's trailing ones) carry nothing
        if len(row) != ncols:
            raise DataFormatError(
                f"{path}: row {row_no}: {len(row)} fields, expected {ncols} as in the header"
            )
        n_rows += 1
        if n_rows > common.MAX_IMPORT_ROWS:
            raise DataFormatError(
                f"{path}: row {row_no}: more than {common.MAX_IMPORT_ROWS:_} samples, the most mbi "
                "imports from one file; split it into several files"
            )
        name = ""
        if i_demo is not None:
            name = row[i_demo].strip()
            if not name:
                raise DataFormatError(
                    f"{path}: row {row_no}, column 'demo': empty; expected the name of the "
                    "demonstration"
                )
        if cur is None or name != cur.name:
            if name in seen:
                raise DataFormatError(
                    f"{path}: row {row_no}, column 'demo': demonstration {short(name)} appears "
                    f"again after other rows (it started at row {seen[name]}); expected each "
                    "demonstration's rows together"
                )
            if cur is not None:
                _csv_close(path, cur)
            cur = _CsvDemo(name, row_no)
            seen[name] = row_no
            demos.append(cur)
        cell = row[i_t]
        _csv_number(path, cell, row_no, "t")
        try:  # exact: t - t[0] loses nothing to a large clock offset
            t = Decimal(cell.strip())
        except InvalidOperation:
            raise DataFormatError(
                f"{path}: row {row_no}, column 't': {short(cell.strip())} is not a number"
            ) from None
        if cur.prev is None:
            cur.t0 = t
        else:
            prev_t, prev_text, prev_row = cur.prev
            step = t - prev_t
            of = f" of demonstration {short(cur.name)}" if cur.name else ""
            if step <= 0:
                raise DataFormatError(
                    f"{path}: row {row_no}, column 't': {short(cell.strip())} is not greater "
                    f"than {short(prev_text)} in row {prev_row}; expected t strictly "
                    f"increasing within a demonstration{of} (a 'demo' column separates "
                    "demonstrations)"
                )
            if abs(float(step) - Ts) > TS_RTOL * Ts:
                raise DataFormatError(
                    f"{path}: row {row_no}, column 't': time step {float(step):.9g} s after row "
                    f"{prev_row} differs from {ts_text(config)}; every demonstration must be "
                    "sampled at Ts (resample it first)"
                )
        cur.prev = (t, cell.strip(), row_no)
        cur.t.append(float(t - cur.t0))
        for name_j, j in zip(names, i_state, strict=True):
            cur.state.append(_csv_number(path, row[j], row_no, name_j))
        cur.rows.append(row_no)
        if i_dir is not None:
            label = row[i_dir].strip()
            if cur.direction is None:
                cur.direction = (label, row_no)
            elif label != cur.direction[0]:
                raise DataFormatError(
                    f"{path}: row {row_no}, column 'direction': {short(label)} differs from "
                    f"{short(cur.direction[0])} in row {cur.direction[1]}; expected one "
                    "direction per demonstration"
                )
    if cur is None:
        raise DataFormatError(
            f"{path}: row 2: no data rows after the header; expected at least 2 samples"
        )
    _csv_close(path, cur)
    return demos


def _csv_close(path: Path, demo: _CsvDemo) -> None:
    if len(demo.t) < 2:
        which = f"demonstration {short(demo.name)}" if demo.name else "the demonstration"
        raise DataFormatError(
            f"{path}: row {demo.first_row}: {which} has 1 sample; expected at least 2"
        )


# -- NPZ ----------------------------------------------------------------------------------------
