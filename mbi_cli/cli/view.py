"""``mbi view``: a run log or demonstrations replayed in the Rerun viewer."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from mbi_cli.cli.common import (
    ForceOpt,
    _plural,
    app,
    console,
)


@app.command("view")
def view_cmd(
    file: Path = typer.Argument(..., help="Run log or demonstrations file (HDF5)."),
    save: Path = typer.Option(
        None, "--save", help="Write a Rerun recording (.rrd) instead of opening a viewer."
    ),
    force: bool = ForceOpt,
) -> None:
    """Replay a run log or demonstrations file in Rerun (pip install 'mbi-cli[view]').

    The same entities as the live view of --view: states and desired states, inputs,
    tracking error, memory size, deadline misses, link faults, the arm in 3-D.
    """
    from mbi_cli.view import view_file

    kind, n, saved = view_file(file, save, overwrite=force)
    what = _plural(n, "step") if kind == "run" else _plural(n, "demonstration")
    where = f"written to {saved}" if saved is not None else "sent to the Rerun viewer"
    console.print(escape(f"{file.name}: {what} {where}"))
