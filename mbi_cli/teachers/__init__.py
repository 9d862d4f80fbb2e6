"""Simulated demonstrators: they stand in for the human hand and record states only.

Each plant names its own teacher (``PlantSpec.record_demos``); :func:`record_demos` asks the
registry. The plant-specific names below (``PendulumTeacher``, ``record_edro_demos``, ...)
still work and import their module on first use, so importing this package imports no plant.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from mbi_cli.core.demo import Demo
from mbi_cli.errors import ConfigError

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = ["Demo", "record_demos"]

_LAZY = {
    **dict.fromkeys(
        ("EdroPath", "demo_end_effector_path", "edro_path_from_config", "edro_teacher_start",
         "record_edro_demos"),
        "mbi_cli.teachers.edro",
    ),
    **dict.fromkeys(
        ("BangBangResult", "PendulumTeacher", "bang_bang_min_time", "final_direction",
         "pendulum_lqr_gain", "record_pendulum_demos", "swing_up_time"),
        "mbi_cli.teachers.pendulum",
    ),
}  # fmt: skip


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mbi_cli.teachers' has no attribute {name!r}")


def record_demos(config: Config) -> list[Demo]:
    """Record the simulated teacher's demonstrations of a config's plant (states only)."""
    spec = config.plant_spec
    if spec.record_demos is None:
        raise ConfigError(
            f"{config.source}: plant.type {spec.name!r} has no simulated teacher; record by "
            "hand (mbi record --plant serial:PORT) or import demonstrations (mbi import)"
        )
    return spec.record_demos(config)
