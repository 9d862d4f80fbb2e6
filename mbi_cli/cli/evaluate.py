"""``mbi evaluate``: tracking error, task success and plots of a run log."""

from __future__ import annotations

from pathlib import Path

import typer

from mbi_cli.cli.common import (
    _episode_choice,
    _print_plant_table,
    app,
    console,
    err_console,
)


@app.command()
def evaluate(
    run: Path = typer.Argument(..., help="Run log from 'mbi imitate'."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object instead of tables."),
    plots: Path = typer.Option(None, "--plots", help="Folder to write PNG plots into."),
    demos: Path = typer.Option(
        None, "--demos", help="Demonstrations file, drawn in the phase plot."
    ),
    use_run_paths: bool = typer.Option(
        False,
        "--use-run-paths",
        help="Also read the demonstrations (or, for an arm run, the reference model) that the "
        "run log names; without it mbi opens only the files given on the command line.",
    ),
    reference: Path = typer.Option(
        None, "--reference", "-r", help="Reference model: its field is drawn on the phase plane."
    ),
    episode: list[str] = typer.Option(
        [],
        "--episode",
        metavar="N|all",
        help="Episode for a detail plot: an index (repeatable) or 'all' (default: the first).",
    ),
    wide: bool = typer.Option(False, "--wide", help="Tables wider than 80 columns."),
    overrides: list[str] = typer.Option(
        [],
        "--set",
        help="Override a key of the run's stored config, e.g. --set success.hold_s=2.",
    ),
) -> None:
    """Tracking error, task success and timing of a run, per episode and in summary.

    Tracking error of step t: wrapped difference between the reached state s_t+1 and the
    desired state R(s_t). An episode succeeds when the states named in the config's
    success.bands stay within their bands at every step of its last success.hold_s seconds
    (the pendulum: |alpha| <= 0.1 rad for 1 s); time to success is the first step from
    which that holds to the end. A plant may judge success by its own metrics (the arm: its
    path error and pace).
    """
    import json

    from mbi_cli import pipeline
    from mbi_cli.evaluate.metrics import summary_table

    episodes = _episode_choice(episode)
    if episodes is not None and plots is None:
        raise typer.BadParameter("detail plots need a folder: --plots DIR", param_hint="--episode")
    result, paths = pipeline.evaluate(
        run, plots, demos, follow_meta=use_run_paths, overrides=overrides, episodes=episodes,
        reference_path=reference,
    )  # fmt: skip
    if json_out:
        typer.echo(json.dumps(result, indent=2))
    else:
        console.print(summary_table(result, wide=wide))
        _print_plant_table(result, wide=wide)
    for p in paths:
        (err_console if json_out else console).print(f"plot: {p}")
