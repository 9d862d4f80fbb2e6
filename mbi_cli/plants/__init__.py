"""Plants: the systems mbi controls (simulators here; hardware drivers beside them).

Which plants exist is the registry's business (:mod:`mbi_cli.core.registry`); importing
this package imports no plant. The names below (``Pendulum``, ``EdroArm``, ...) still work
and import their module on first use; :func:`~mbi_cli.plants.check.check_plant` checks a
plant against the protocol (as Gymnasium's ``check_env``).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from mbi_cli.core.angles import wrap_angle, wrapped_diff
from mbi_cli.core.plant import Plant

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = ["Plant", "check_plant", "make_plant", "wrap_angle", "wrapped_diff"]

#: Names re-exported lazily: name -> module.
_LAZY = {
    **dict.fromkeys(
        ("EdroArm", "EdroInitialSpec", "EdroParams", "JointLimits", "Obstacle",
         "check_joint_limits", "check_obstacle", "end_effector", "inverse_kinematics"),
        "mbi_cli.plants.edro",
    ),
    **dict.fromkeys(
        ("InitialStateSpec", "Pendulum", "PendulumParams", "pendulum_rhs"),
        "mbi_cli.plants.pendulum",
    ),
    "check_plant": "mbi_cli.plants.check",
}  # fmt: skip


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mbi_cli.plants' has no attribute {name!r}")


def make_plant(config: Config) -> Plant:
    """The simulated plant a config describes (``plant.type``, through the registry), with
    the episode's initial-state distribution and the system's input limits."""
    return config.plant_spec.make_plant(config)
