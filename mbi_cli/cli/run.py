"""``mbi run``: record -> fit-reference -> imitate -> evaluate into one folder."""

from __future__ import annotations

import contextlib
from pathlib import Path

import typer
from rich.markup import escape

from mbi_cli.cli.common import (
    ForceOpt,
    OldConfigArg,
    OptionalConfigOpt,
    PlantOpt,
    SeedOpt,
    SetOpt,
    ViewOpt,
    _closing_view,
    _compile_kernels_visibly,
    _compiling_status,
    _config,
    _config_either,
    _interrupted_exit_code,
    _loo_text,
    _open_view,
    _print_plant_table,
    _progress_imitate,
    app,
    console,
    err_console,
)


@app.command("run")
def run_cmd(
    config_pos: Path = OldConfigArg,
    config: Path = OptionalConfigOpt,
    out: Path = typer.Option(
        None,
        "--out",
        "-o",
        help="Output folder (default: a new runs/YYYYmmdd-HHMMSS; runs/latest links to it).",
        show_default=False,
    ),
    episodes: int = typer.Option(
        None, "--episodes", "-n", min=1, help="Episodes (default run.episodes)."
    ),
    seed: int = SeedOpt,
    plant: str = PlantOpt,
    force: bool = ForceOpt,
    view: str = ViewOpt,
    overrides: list[str] = SetOpt,
) -> None:
    """record -> fit-reference -> imitate -> evaluate in a row, into one folder.

    The demonstrations come from the config's simulated teacher; --plant picks where the
    imitation runs. A folder that holds results already is refused unless --force.
    """
    from mbi_cli import pipeline
    from mbi_cli.evaluate.metrics import summary_table
    from mbi_cli.io.inspect import fmt_value

    cfg = _config(_config_either(config, config_pos, "run"), overrides)
    if out is None:
        out = _new_run_folder(Path("runs"))

    live = _open_view(cfg, view, force, name=f"run {out.name}")

    # the fit stage's status line (a cold kernel cache), until the next stage
    fitting = contextlib.ExitStack()
    phases = _Phases()

    def on_stage(name: str) -> None:
        phases.begin("kernels loaded" if name == "imitate" else name)
        fitting.close()
        if name in ("plots", "write evaluation.json"):  # within evaluate: timed, not shown
            return
        if name == "evaluate":
            progress.stop()
        console.print(f"[bold cyan]{name}[/]")
        if name == "fit-reference":
            fitting.enter_context(_compiling_status("fit"))
        if name == "fit-reference" and live is not None:  # the demonstrations just recorded
            from mbi_cli.io.demos import read_demos

            live.log_demos(read_demos(out / "demos.h5"))
        if name == "imitate":
            _compile_kernels_visibly()
            phases.begin("imitate")

    def on_evaluation(rep, evaluation: dict) -> None:  # on screen while the plots are drawn
        phases.begin("summary on screen")
        chosen = "".join(
            f", sensor noise {fmt_value(info.get('value'))}"
            if name == "sensor_noise"
            else f", {name} auto -> {fmt_value(info.get('value'))}"
            for name, info in rep.chosen.items()
        )
        console.print(
            f"reference: {rep.n_samples} samples{chosen}, leave-one-demo-out RMSE {_loo_text(rep)}"
        )
        console.print(summary_table(evaluation))
        _print_plant_table(evaluation)

    progress, on_step = _progress_imitate(cfg, episodes)
    if live is not None:
        on_step = live.chain(on_step)
    with _closing_view(live):
        try:
            outcome = pipeline.run_all(
                cfg, out, on_stage=on_stage, on_step=on_step, episodes=episodes, seed=seed,
                plant_spec=plant, overwrite=force, on_evaluation=on_evaluation,
            )  # fmt: skip
        finally:
            fitting.close()
            progress.stop()
    rep = outcome.reference_report
    phases.begin("files listed")
    for name in ("demos", "reference", "inverse", "run"):
        console.print(f"{name}: {getattr(outcome, name)}")
    console.print(f"evaluation: {outcome.evaluation_file}")
    for p in outcome.plots:
        console.print(f"plot: {p}")
    for warning in [*rep.warnings, *outcome.imitation.warnings]:
        err_console.print(f"[yellow]warning[/]: {escape(warning)}")
    phases.write()
    if outcome.imitation.result.interrupted:
        raise typer.Exit(_interrupted_exit_code())


class _Phases:
    """CPU seconds of each stage of this run, written as JSON to the file ``$MBI_PHASES``
    names, when it is set (``benchmarks/cli_times.py``: where a warm run's time goes)."""

    def __init__(self) -> None:
        import os

        self.path = os.environ.get("MBI_PHASES")
        self.cpu: dict[str, float] = {}
        self.name, self.t0 = "start-up and imports", 0.0  # process_time counts from the start

    def begin(self, name: str) -> None:
        if self.path:
            import time

            now = time.process_time()
            self.cpu[self.name] = self.cpu.get(self.name, 0.0) + now - self.t0
            self.name, self.t0 = name, now

    def write(self) -> None:
        if self.path:
            import json

            self.begin("")
            Path(self.path).write_text(json.dumps(self.cpu, indent=1) + "\n")


def _new_run_folder(root: Path) -> Path:
    """runs/YYYYmmdd-HHMMSS (a suffix if taken), with runs/latest re-pointed to it."""
    import datetime as dt
    import os

    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    folder, i = root / stamp, 1
    while folder.exists():
        folder, i = root / f"{stamp}-{i}", i + 1
    folder.mkdir(parents=True)
    latest = root / "latest"
    if latest.is_symlink() or not latest.exists():  # never replace a real folder by that name
        tmp = root / f".latest.{os.getpid()}"
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(folder.name)
        os.replace(tmp, latest)
    return folder
