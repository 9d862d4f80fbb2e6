"""``mbi configs``, ``mbi plants``, ``mbi config keys`` and ``mbi init``: what there is to
start from."""

from __future__ import annotations

from pathlib import Path

import typer

from mbi_cli.cli.common import (
    _plant_types,
    _width,
    app,
    console,
)


@app.command("configs")
def configs_cmd() -> None:
    """List the configs that ship with mbi (use a name wherever a config file goes)."""
    import textwrap

    from mbi_cli.catalog import config_summary
    from mbi_cli.config import packaged_configs

    width = _width()
    for name, path in packaged_configs().items():
        for line in textwrap.wrap(
            f"{name:16s} {config_summary(path.read_text())}",
            width,
            subsequent_indent=" " * 17,
            break_on_hyphens=False,
        ):
            typer.echo(line)  # fmt: skip
    typer.echo("plant types: " + ", ".join(_plant_types()) + " (mbi plants)")


@app.command("plants")
def plants_cmd() -> None:
    """List the plant types a config can name (plant.type): where each comes from (built
    in, or a package's entry point), what it is, its states and inputs."""
    from mbi_cli.catalog import format_plants, plants

    for line in format_plants(plants(), _width()):
        typer.echo(line)


config_app = typer.Typer(
    help="What a config can hold: 'mbi config keys' lists every key.", no_args_is_help=True
)


app.add_typer(config_app, name="config")


@config_app.command("keys")
def config_keys_cmd(
    plant: str = typer.Option(
        None, "--plant", help="Plant type whose keys and defaults to list (default: pendulum)."
    ),
    json_out: bool = typer.Option(False, "--json", help="One JSON list instead of text."),
) -> None:
    """List every config key: name, default, unit, what it accepts and a line of doc,
    generated from the schema (the plant's sections and defaults with --plant)."""
    import json

    from mbi_cli.catalog import config_keys, format_keys
    from mbi_cli.core.registry import DEFAULT_PLANT, available

    keys = config_keys(plant)
    if json_out:
        typer.echo(json.dumps([k.as_dict() for k in keys], indent=1))
        return
    if plant is None:
        others = ", ".join(p for p in available() if p != DEFAULT_PLANT)
        typer.echo(f"plant.type {DEFAULT_PLANT} (the default; --plant NAME for {others})")
    for line in format_keys(keys, _width()):
        typer.echo(line)


@app.command()
def init(
    folder: Path = typer.Argument(..., help="Folder to copy the packaged configs into."),
    force: bool = typer.Option(False, "--force", help="Overwrite configs already there."),
) -> None:
    """Copy the packaged configs into FOLDER, to edit them."""
    from mbi_cli.config import packaged_configs
    from mbi_cli.storage.outputs import check_folder, write_atomic

    out = check_folder(folder, "config folder")
    shipped = packaged_configs()
    clash = [n for n in shipped if (out / f"{n}.yaml").exists()]
    if clash and not force:
        raise typer.BadParameter(
            f"{', '.join(f'{n}.yaml' for n in clash)} already in {out}; --force overwrites"
        )
    for name, path in shipped.items():
        write_atomic(out / f"{name}.yaml", path.read_bytes(), "config")
        console.print(f"[green]wrote[/] {out / f'{name}.yaml'}")
