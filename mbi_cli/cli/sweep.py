"""``mbi sweep``: a grid of settings times seeds, run in parallel, into one table."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from mbi_cli.cli.common import (
    SetOpt,
    _interrupted_exit_code,
    app,
    console,
    err_console,
)
from mbi_cli.errors import (
    InputError,
)


@app.command()
def sweep(
    config: Path = typer.Option(
        ...,
        "--config",
        "-c",
        help="YAML config file, or the name of a packaged one (pendulum, edro, ...).",
        show_default=False,
    ),
    grid: list[str] = typer.Option(
        [],
        "--grid",
        metavar="KEY=V1,V2,...",
        help="key=v1,v2,...: values of one config key, read like --set values (repeatable: "
        "a cartesian product), e.g. --grid inverse.k=10,15,20 --grid reference.k=5,10.",
    ),
    seeds: str = typer.Option(
        ...,
        "--seeds",
        help="Seeds of each grid point, A-B inclusive (e.g. 0-9; also 3 or 0-4,7). A seed "
        "sets teacher.seed and run.seed.",
        show_default=False,
    ),
    out: Path = typer.Option(
        ..., "--out", "-o", help="Sweep folder: runs/ and sweep.h5 (the same folder resumes)."
    ),
    workers: int = typer.Option(
        None, "--workers", "-j", min=1, help="Parallel runs (default: the CPUs available)."
    ),
    engine: str = typer.Option(
        "local",
        "--engine",
        help="local: a process pool on this machine. dask: a Dask cluster (pip install "
        "'mbi-cli[cluster]'): --scheduler, or a local cluster of --workers processes.",
    ),
    scheduler: str = typer.Option(
        None, "--scheduler", help="dask: a running scheduler's address (OUT on a shared disk)."
    ),
    overrides: list[str] = SetOpt,
) -> None:
    """Independent runs (record -> fit-reference -> imitate -> evaluate) over a grid of config
    values x seeds, in parallel; one results table (OUT/sweep.h5) and a summary with means
    and 95 % confidence intervals over seeds.

    Resumable: run the same command again after Ctrl-C (exit 130) and the finished runs are
    skipped. The table as CSV: mbi export OUT/sweep.h5 --out runs.csv; in pandas:
    pd.DataFrame(mbi_cli.sweep.read_table("OUT/sweep.h5")[0]); layout: the docstring of
    mbi_cli.sweep.
    """
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from mbi_cli import sweep as sweeps

    try:  # malformed options are usage errors (exit 2), like click's own
        axes = sweeps.parse_grid(grid)
        seed_list = sweeps.parse_seeds(seeds)
        sweeps.check_engine(engine, workers, scheduler)
    except InputError as exc:
        raise typer.BadParameter(str(exc)) from None
    progress = Progress(
        TextColumn("[bold]sweep[/]"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.description}"), TimeElapsedColumn(), TimeRemainingColumn(),
        console=console,
    )  # fmt: skip
    task = progress.add_task("planning", total=None)

    def on_progress(p: sweeps.SweepProgress) -> None:
        if not progress.live.is_started:
            progress.start()
        failed = f", [red]{p.failed} failed[/]" if p.failed else ""
        progress.update(task, total=p.total, completed=p.done,
                        description=f"{p.skipped} done before{failed}")  # fmt: skip

    try:
        result = sweeps.sweep(
            config, axes, seed_list, out, overrides=overrides, workers=workers, engine=engine,
            scheduler=scheduler, on_progress=on_progress,
        )  # fmt: skip
    finally:
        progress.stop()
    console.print(sweeps.summary_table(result))
    console.print(f"table: {result.path} ({len(result.table['run'])} runs); runs: {out}/runs")
    failed = [
        (n, e) for n, st, e in zip(result.table["run"], result.table["status"],
                                   result.table["error"], strict=True) if st == "failed"
    ]  # fmt: skip
    for name, error in failed[:3]:
        err_console.print(f"[red]failed[/] {escape(name)}: {escape(error)}")
    if result.interrupted:
        err_console.print(
            f"[yellow]interrupted[/]: {len(result.table['run'])} of {result.n_planned} runs "
            "finished are in the table; the same command resumes"
        )
        raise typer.Exit(_interrupted_exit_code())
    if failed:
        err_console.print(f"{len(failed)} of {result.n_planned} runs failed; see the table")
        raise typer.Exit(1)
