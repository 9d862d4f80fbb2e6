"""``mbi record``: demonstrations from the simulated teacher or a rig moved by hand."""

from __future__ import annotations

from pathlib import Path

import typer

from mbi_cli.cli.common import (
    ForceOpt,
    OldConfigArg,
    OptionalConfigOpt,
    PlantOpt,
    SetOpt,
    ViewOpt,
    _closing_view,
    _config,
    _config_either,
    _open_view,
    _plural,
    app,
    console,
)


@app.command()
def record(
    config_pos: Path = OldConfigArg,
    config: Path = OptionalConfigOpt,
    out: Path = typer.Option(..., "--out", "-o", help="Demonstrations file to write (HDF5)."),
    force: bool = ForceOpt,
    plant: str = PlantOpt,
    duration: float = typer.Option(
        None, "--duration", help="serial: seconds per demonstration (default: Enter stops it)."
    ),
    demos: int = typer.Option(
        None, "--demos", min=1, help="serial: number of demonstrations (default: until Ctrl-C)."
    ),
    view: str = ViewOpt,
    overrides: list[str] = SetOpt,
) -> None:
    """Record demonstrations (states only).

    With the simulator, its teacher demonstrates. With --plant serial:PORT the motors are
    held at zero while you move the rig by hand: one demonstration per --duration seconds, or
    from one Enter key press to the next; each is saved as soon as it ends, so a crash loses
    none. Ctrl-C (or SIGTERM) ends the recording, keeping what was recorded.
    """
    from mbi_cli import pipeline

    cfg = _config(_config_either(config, config_pos, "record"), overrides)
    if plant is None and cfg.serial.port:
        plant = f"serial:{cfg.serial.port}"
    live = _open_view(cfg, view, force, name=f"record {out.name}")
    with _closing_view(live):
        if plant in (None, "sim"):
            with console.status("recording demonstrations from the simulated teacher..."):
                ds = pipeline.record(cfg, out, overwrite=force)
            if live is not None:
                live.log_demos(ds)
            for i, d in enumerate(ds.demos[:20]):  # one line per demonstration, as by hand
                console.print(
                    f"demonstration {i + 1}: {len(d.state)} states"
                    + (f" ({d.direction})" if d.direction else "")
                )
            if len(ds.demos) > 20:
                console.print(f"... and {len(ds.demos) - 20} more")
        else:
            ds = _record_by_hand(cfg, plant, out, duration, demos, force, live)
            if ds is None:
                console.print("[yellow]no demonstration recorded[/]")
                raise typer.Exit(1)
        n = sum(len(d.state) for d in ds.demos)
        console.print(
            f"[green]wrote[/] {out}: {_plural(len(ds.demos), 'demonstration')}, {n} states at "
            f"Ts={ds.Ts:g} s"
        )


def _record_by_hand(cfg, plant: str, out: Path, duration, n_demos, force: bool, view=None):
    import threading

    from rich.live import Live

    from mbi_cli import pipeline

    names = cfg.system.state_names
    live = Live(console=console, refresh_per_second=10, transient=True)

    demo = {"i": 0}

    def on_sample(t, s, info):
        if view is not None:
            view.demo_sample(demo["i"], t, s)
        vals = "  ".join(f"{n}={v:+8.3f}" for n, v in zip(names, s, strict=False))
        live.update(f"[bold]recording[/] t={t:6.2f} s  {vals}")

    def stop_factory(i):
        if duration is not None:
            return None
        console.input(f"demonstration {i + 1}: press Enter to start, Enter again to stop ")
        event = threading.Event()
        threading.Thread(target=lambda: (input(), event.set()), daemon=True).start()
        return event.is_set

    def on_demo(i, rec, saved):
        if view is not None:
            view.end_demo(i)
        demo["i"] = i + 1
        live.stop()
        lost = f", {rec.lost} lost / {rec.filled} filled / {rec.corrupt} corrupt frames"
        n = 0 if rec.demo is None else len(rec.demo.state)
        console.print(f"demonstration {i + 1}: {n} states, saved to {out}{lost}")
        live.start()

    with live:
        return pipeline.record_hand(
            cfg, plant, out, n_demos=n_demos, duration_s=duration,
            stop_factory=stop_factory if duration is None else None, on_sample=on_sample,
            on_demo=on_demo, overwrite=force,
        )  # fmt: skip
