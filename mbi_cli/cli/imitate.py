"""``mbi imitate``: closed-loop control with online inverse learning (Algorithm 3)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from mbi_cli.cli.common import (
    ConfigOpt,
    ForceOpt,
    PlantOpt,
    SeedOpt,
    SetOpt,
    ViewOpt,
    _closing_view,
    _compile_kernels_visibly,
    _config,
    _interrupted_exit_code,
    _open_view,
    _progress_imitate,
    app,
    console,
    err_console,
)


@app.command()
def imitate(
    config: Path = ConfigOpt,
    reference: Path = typer.Option(..., "--reference", "-r", help="Reference model file."),
    inverse: Path = typer.Option(
        None, "--inverse", help="Inverse model to start from (default: an empty memory)."
    ),
    inverse_out: Path = typer.Option(
        None,
        "--inverse-out",
        help="Where to save the learned inverse model (needed by --controller mbi).",
        show_default=False,
    ),
    run_out: Path = typer.Option(..., "--run-out", help="Where to save the run log (HDF5)."),
    episodes: int = typer.Option(
        None, "--episodes", "-n", min=1, help="Episodes (default run.episodes)."
    ),
    seed: int = SeedOpt,
    controller: str = typer.Option(
        "mbi",
        "--controller",
        help="mbi: imitation (Algorithm 3). tracking: the time-indexed PD tracker of the "
        "config's 'tracking' gains along the demonstration (a baseline; needs --demos).",
    ),
    demos: Path = typer.Option(
        None,
        "--demos",
        help="Demonstrations file (needed by --controller tracking; kept in "
        "the run log for evaluation).",
    ),
    plant: str = PlantOpt,
    force: bool = ForceOpt,
    view: str = ViewOpt,
    overrides: list[str] = SetOpt,
) -> None:
    """Closed-loop imitation with online inverse learning (Algorithm 3).

    The inverse memory carries over between episodes and is saved at the end, and also on
    Ctrl-C (the loop stops; what was learned and logged is saved intact; exit code 130) and
    when a serial link fails (zero voltage is sent if the port still takes it; exit code 6).
    """
    from mbi_cli import pipeline

    if inverse_out is None and controller == "mbi":
        raise typer.BadParameter("needed to save what is learned", param_hint="--inverse-out")
    cfg = _config(config, overrides)
    progress, on_step = _progress_imitate(cfg, episodes)
    live = _open_view(cfg, view, force, name=f"imitate {run_out.name}")
    if live is not None:
        on_step = live.chain(on_step)
    _compile_kernels_visibly()
    with _closing_view(live):
        try:
            outcome = pipeline.imitate_files(
                cfg, reference, inverse_out, run_out, inverse_path=inverse, episodes=episodes,
                seed=seed, on_step=on_step, on_episode=progress.on_episode,
                controller=controller, demos_path=demos, plant_spec=plant, overwrite=force,
            )  # fmt: skip
        finally:
            if progress.live.is_started:
                progress.stop()
    res = outcome.result
    model = (
        f"inverse model {outcome.inverse_out} ({len(res.inverse)} samples) and "
        if outcome.inverse_out is not None
        else ""
    )
    console.print(f"[green]saved[/] {model}run log {outcome.run_out}: {res.message}")
    from mbi_cli.io.inspect import chosen_lines

    for line in chosen_lines(res.inverse.chosen, "inverse"):  # what auto chose, and why
        console.print(escape(line))
    for warning in outcome.warnings:
        err_console.print(f"[yellow]warning[/]: {escape(warning)}")
    if res.interrupted:
        err_console.print("[yellow]interrupted[/]: the data above were saved intact")
        raise typer.Exit(_interrupted_exit_code())
