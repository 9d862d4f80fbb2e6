"""``mbi emulate``: a simulated rig behind a pseudo-terminal, speaking a serial protocol."""

from __future__ import annotations

from pathlib import Path

import typer

from mbi_cli.cli.common import (
    OldConfigArg,
    OptionalConfigOpt,
    SetOpt,
    _config,
    _config_either,
    app,
    console,
)


@app.command()
def emulate(
    config_pos: Path = OldConfigArg,
    config: Path = OptionalConfigOpt,
    link: Path = typer.Option(
        None, "--link", help="Also make this path a symlink to the pseudo-terminal."
    ),
    passive: bool = typer.Option(
        False, "--passive", help="Replay the teacher's demonstrations as if moved by hand."
    ),
    drop: float = typer.Option(None, "--drop", help="Fraction of state frames dropped."),
    corrupt: float = typer.Option(None, "--corrupt", help="Fraction of frames corrupted."),
    delay: float = typer.Option(None, "--delay", help="Fraction of frames sent late."),
    delay_s: float = typer.Option(None, "--delay-s", help="How late, s."),
    disconnect_after: float = typer.Option(
        None, "--disconnect-after", help="Pull the cable after this many seconds."
    ),
    seed: int = typer.Option(None, "--seed", help="Seed of the fault injection."),
    overrides: list[str] = SetOpt,
) -> None:
    """A device emulator on a pseudo-terminal, backed by the config's simulator in real
    time: run record / imitate against it with --plant serial:PATH exactly as against a rig.

    Speaks the config's serial protocol (mbi-line, or edro-legacy for the arm); injects the
    faults of the config's emulator section or of the options. Stops on Ctrl-C.
    """
    from mbi_cli.hardware.emulator import serve
    from mbi_cli.hardware.from_config import emulator as make_emulator

    sets = list(overrides)
    for key, value in (("drop", drop), ("corrupt_frames", corrupt), ("delay", delay),
                       ("delay_s", delay_s), ("disconnect_after_s", disconnect_after),
                       ("seed", seed)):  # fmt: skip
        if value is not None:
            sets.append(f"emulator.faults.{key}={value}")
    cfg = _config(_config_either(config, config_pos, "emulate"), sets)
    emu = make_emulator(cfg, link=None if link is None else str(link), passive=passive)

    def ready(e):
        console.print(
            f"[green]serving[/] {cfg.system.name} over {emu.protocol} on [bold]{e.path}[/]"
            + (f" ({e.pty_path})" if e.path != e.pty_path else "")
            + (", passive (replaying demonstrations)" if passive else "")
            + f"; use --plant serial:{e.path}; Ctrl-C stops"
        )

    counters = serve(emu, on_ready=ready)
    c = counters.as_dict()
    served = ", ".join(
        f"{c.get(k, 0)} {k.replace('_', ' ')}"
        for k in ("frames_sent", "commands_received", "resets", "polls", "watchdog_trips")
        if c.get(k)
    )
    faults = ", ".join(f"{c[k]} {k}" for k in ("dropped", "corrupted", "delayed") if c.get(k))
    console.print(
        (f"stopped after {served}; " if served else "stopped; nothing was served; ")
        + (f"faults injected: {faults}" if faults else "no faults injected")
        + ("; the link was disconnected" if c.get("disconnected") else "")
        + "."
    )
