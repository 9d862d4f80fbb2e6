"""``mbi inspect``: what an mbi file holds."""

from __future__ import annotations

from pathlib import Path

import typer

from mbi_cli.cli.common import (
    _width,
    app,
)


@app.command()
def inspect(
    file: Path = typer.Argument(..., help="Any mbi file (demos, reference, inverse, run)."),
    config: bool = typer.Option(
        False,
        "--show-config",
        "--config",  # the old spelling, kept: inspect reads no config
        help="Also print the config it was made with.",
    ),
) -> None:
    """What an mbi file holds: kind, version, sizes, and the config that made it."""
    from mbi_cli.io.inspect import describe, format_description

    typer.echo(format_description(describe(file), show_config=config, columns=_width()))
