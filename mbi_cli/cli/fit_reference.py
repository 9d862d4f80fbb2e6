"""``mbi fit-reference``: the reference model of a demonstrations file."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from mbi_cli.cli.common import (
    ConfigOpt,
    ForceOpt,
    SetOpt,
    _compiling_status,
    _config,
    _fmt_map,
    _loo_text,
    _plural,
    app,
    console,
    err_console,
)


@app.command("fit-reference")
def fit_reference(
    demos: Path = typer.Argument(
        ...,
        help="Demonstrations file from 'mbi record', or the name of an example that ships "
        "with mbi (pendulum: 10 swing-ups by the simulated teacher).",
    ),
    config: Path = ConfigOpt,
    out: Path = typer.Option(..., "--out", "-o", help="Reference model file to write (HDF5)."),
    force: bool = ForceOpt,
    overrides: list[str] = SetOpt,
) -> None:
    """Build the reference model R from demonstrations and report its quality.

    Quality: leave-one-demo-out one-step prediction error of the state change (RMSE per
    state dimension), i.e. how well the other demonstrations predict each one.

    A setting left at auto (reference.ridge: auto in the shipped configs) is chosen here
    from the demonstrations; the candidates and their scores are printed and kept in the
    file ('mbi inspect' shows them), and 'mbi imitate' uses the chosen value.
    """
    from mbi_cli import pipeline
    from mbi_cli.io.demos import resolve_demos_path
    from mbi_cli.io.inspect import chosen_lines

    cfg = _config(config, overrides)
    with _compiling_status("fit"):
        rep = pipeline.fit_reference(resolve_demos_path(demos), cfg, out, overwrite=force)
    console.print(
        f"[green]wrote[/] {out}: {rep.n_samples} samples from "
        f"{_plural(rep.n_demos, 'demonstration')}"
    )
    for line in _conditioning_lines(rep, cfg):
        console.print(line)
    for line in chosen_lines(rep.chosen):
        console.print(escape(line))
    if rep.loo_rmse_raw is None:
        console.print(f"leave-one-demo-out one-step RMSE: {_loo_text(rep)}")
    else:
        console.print(
            f"leave-one-demo-out one-step RMSE: conditioned {_loo_text(rep)}; "
            f"as recorded {_fmt_map(rep.loo_rmse_raw)}"
        )
    for warning in rep.warnings:
        err_console.print(f"[yellow]warning[/]: {escape(warning)}")


def _conditioning_lines(rep, cfg, most: int = 20) -> list[str]:
    """The noise estimate per demonstration and state (``reference.preprocess``)."""
    import numpy as np

    c = rep.conditioning
    if c is None or c.mode == "off":
        return ["demonstrations used as recorded (reference.preprocess.mode: off)"]
    names, units = cfg.system.state_names, cfg.system.units
    head = ", ".join(f"{n} ({u})" if u else n for n, u in zip(names, units, strict=True))
    verb = "estimated" if c.mode == "auto" else "given"
    lines = [f"conditioned (reference.preprocess.mode: {c.mode}); noise std {verb}, {head}:"]
    table = c.noise_table()
    for i, row in enumerate(table[:most]):
        lines.append(f"  demo {i}: " + ", ".join(f"{v:.3g}" for v in row))
    if len(table) > most:
        lines.append(f"  ... {len(table) - most} more")
    if len(table) > 1:
        lines.append("  median: " + ", ".join(f"{v:.3g}" for v in np.median(table, axis=0)))
    diffed = sorted({j for d in c.demos for j in d.differenced})
    for j in diffed:
        n = sum(j in d.differenced for d in c.demos)
        lines.append(
            f"  {names[j]}: a difference of an exact position ({n} of {len(c.demos)} "
            "demos): kept as recorded"
        )
    dropped = sum(d.rest_dropped for d in c.demos)
    if dropped:
        lines.append(
            f"  {dropped} samples at rest left out (reference.preprocess.rest_keep: "
            f"{cfg.reference.preprocess.rest_keep} per rest)"
        )
    return lines
