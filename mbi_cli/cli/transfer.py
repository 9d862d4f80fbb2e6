"""``mbi import`` and ``mbi export``: demonstrations from and to other tools' files."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from mbi_cli.cli.common import (
    ForceOpt,
    SetOpt,
    _config,
    app,
    console,
)


@app.command("import")
def import_demos(
    files: list[Path] = typer.Argument(
        ...,
        metavar="FILE",
        help="CSV, NPZ or ROS bag files (ROS 2: the bag folder, .db3 or .mcap), LeRobot "
        "dataset folders (meta/info.json, data/*.parquet), or Minari datasets (minari:ID, or "
        "the dataset's folder).",
    ),
    config: Path = typer.Option(..., "--config", "-c", help="YAML config (states, Ts, importer)."),
    out: Path = typer.Option(..., "--out", "-o", help="Demonstrations file to write (HDF5)."),
    fmt: str = typer.Option(
        None, "--format", help="csv, npz, ros, lerobot or minari (default: from the name)."
    ),
    force: bool = ForceOpt,
    overrides: list[str] = SetOpt,
) -> None:
    """Import demonstrations logged by anything else, checked like recorded ones.

    CSV: a header row with t and the config's state names (optional demo, direction
    columns). NPZ: arrays t, state (optional demo, direction, state_names). ROS 1/2 bags:
    the config's importer.ros maps topics and message fields to states; resampled to Ts.
    Layouts: docs/formats.md.
    """

    from mbi_cli import pipeline

    cfg = _config(config, overrides)
    rep = pipeline.import_demos_file(files, cfg, out, fmt=fmt, overwrite=force)
    for note in rep.notes:
        console.print(f"note: {escape(note)}")
    ds = rep.demo_set
    console.print(
        f"[green]wrote[/] {escape(str(out))}: {len(ds.demos)} demonstrations, {ds.n_samples} "
        f"states at Ts={ds.Ts:g} s"
    )


@app.command("export")
def export_demos(
    demos: Path = typer.Argument(
        ..., help="Demonstrations file (from 'mbi record' or import), or a sweep's sweep.h5."
    ),
    out: Path = typer.Option(
        ...,
        "--out",
        "-o",
        help="File to write: .csv or .npz, a folder (no suffix) for a LeRobot dataset, "
        "minari:ID for a Minari dataset in Minari's data path (or a folder with --format "
        "minari); a sweep table: .csv, .parquet.",
    ),
    fmt: str = typer.Option(
        None, "--format", help="csv, npz, lerobot, minari or parquet (default: from the name)."
    ),
    table: str = typer.Option(
        "runs", "--table", help="sweep.h5: runs (one row per run) or summary (per grid point)."
    ),
    force: bool = ForceOpt,
) -> None:
    """Write demonstrations as CSV, NPZ, a LeRobot or a Minari dataset, as 'mbi import' reads
    them; or the table of a sweep (sweep.h5) as CSV or Parquet, for pandas.read_csv, R, a
    spreadsheet."""
    from mbi_cli import pipeline
    from mbi_cli.sweep.tables import export_table, is_sweep_file

    if is_sweep_file(demos):
        path = export_table(demos, out, table=table, fmt=fmt, overwrite=force)
    else:
        path = pipeline.export_demos_file(demos, out, fmt=fmt, overwrite=force)
    console.print(f"[green]wrote[/] {path}")
