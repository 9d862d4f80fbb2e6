"""``mbi reproduce``: the paper's experiments, their numbers and figures."""

from __future__ import annotations

from pathlib import Path

import typer

from mbi_cli.cli.common import (
    app,
    console,
)


@app.command()
def reproduce(
    experiment: str = typer.Argument(..., help="fig1, pendulum or arm."),
    out: Path = typer.Option(
        None, "--out", "-o", help="Folder for the figures and RESULTS.md (default runs/<name>)."
    ),
    seeds: int = typer.Option(
        None, "--seeds", min=1, help="Repetitions (default: pendulum 3, arm 1)."
    ),
) -> None:
    """Reproduce one of the paper's experiments: figures (PNG) and a Markdown table.

    fig1: LLR memory management and sample adjustment in 1-D (Fig. 1). pendulum: the swing-up
    of Section V-A over --seeds seeds (first episode from hanging rest, 200 random starts,
    swing-up times against the teacher and the time-optimal bang-bang input). arm: Section
    V-B (tilted loop, figure-eight, an obstacle against the PD tracker).
    """
    from mbi_cli.reproduce import EXPERIMENTS
    from mbi_cli.reproduce import reproduce as run

    if experiment not in EXPERIMENTS:
        raise typer.BadParameter(
            f"expected one of {', '.join(EXPERIMENTS)}", param_hint="EXPERIMENT"
        )
    folder = out or Path("runs") / experiment
    with console.status(f"reproducing {experiment} ..."):
        text = run(experiment, folder, **({} if seeds is None else {"seeds": seeds}))
    typer.echo(text)
    console.print(f"[green]wrote[/] {folder / 'RESULTS.md'} and its figures")
