"""Evaluation of imitation runs: metrics (``evaluate_run``), a table and plots.

``plot_run`` lives in :mod:`mbi_cli.evaluate.plots` and imports matplotlib only when used.
"""

from mbi_cli.evaluate.metrics import (
    angle_dimension,
    episode_metrics,
    evaluate_run,
    summary_table,
    tracking_errors,
    upright_analysis,
)

__all__ = [
    "angle_dimension",
    "episode_metrics",
    "evaluate_run",
    "plot_run",
    "summary_table",
    "tracking_errors",
    "upright_analysis",
]


def __getattr__(name: str):
    if name == "plot_run":
        from mbi_cli.evaluate.plots import plot_run

        return plot_run
    raise AttributeError(f"module 'mbi_cli.evaluate' has no attribute {name!r}")
