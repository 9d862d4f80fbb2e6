"""Plants: the systems mbi controls, each in its own package (its room).

``plants/<name>/`` holds all of one plant: ``spec.py`` (its config section, defaults and
registration), ``sim.py`` (the simulator), ``teacher.py`` (the simulated demonstrator that
stands in for the hand, recording states only), and where it has them ``metrics.py`` and
``plots.py``. Shared by all plants: :mod:`~mbi_cli.plants.sensor` (the ``plant.sensor``
section), :mod:`~mbi_cli.plants.rig` (the ``plant.rig`` effects) and
:mod:`~mbi_cli.plants.check` (:func:`check_plant`). A plant is named nowhere else
(``tests/test_layers.py`` checks the imports).

Which plants exist is the registry's business (:mod:`mbi_cli.core.registry`); importing
this package imports no plant. The names below (``Pendulum``, ``EdroArm``, ...) still work
and import their module on first use; :func:`~mbi_cli.plants.check.check_plant` checks a
plant against the protocol (as Gymnasium's ``check_env``).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from mbi_cli.core.angles import wrap_angle, wrapped_diff
from mbi_cli.core.demo import Demo
from mbi_cli.core.plant import Plant
from mbi_cli.errors import ConfigError

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = [
    "Demo",
    "Plant",
    "check_plant",
    "make_plant",
    "record_demos",
    "wrap_angle",
    "wrapped_diff",
]

#: Names re-exported lazily: name -> module.
_LAZY = {
    **dict.fromkeys(
        ("EdroArm", "EdroInitialSpec", "EdroParams", "JointLimits", "Obstacle",
         "check_joint_limits", "check_obstacle", "end_effector", "inverse_kinematics"),
        "mbi_cli.plants.edro.sim",
    ),
    **dict.fromkeys(
        ("InitialStateSpec", "Pendulum", "PendulumParams", "pendulum_rhs"),
        "mbi_cli.plants.pendulum.sim",
    ),
    **dict.fromkeys(
        ("EdroPath", "demo_end_effector_path", "edro_path_from_config", "edro_teacher_start",
         "record_edro_demos"),
        "mbi_cli.plants.edro.teacher",
    ),
    **dict.fromkeys(
        ("BangBangResult", "PendulumTeacher", "bang_bang_min_time", "final_direction",
         "pendulum_lqr_gain", "record_pendulum_demos", "swing_up_time"),
        "mbi_cli.plants.pendulum.teacher",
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


def record_demos(config: Config) -> list[Demo]:
    """Record the simulated teacher's demonstrations of a config's plant (states only)."""
    spec = config.plant_spec
    if spec.record_demos is None:
        raise ConfigError(
            f"{config.source}: plant.type {spec.name!r} has no simulated teacher; record by "
            "hand (mbi record --plant serial:PORT) or import demonstrations (mbi import)"
        )
    return spec.record_demos(config)
