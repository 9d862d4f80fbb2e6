"""Plants: the systems mbi controls (simulators here; hardware drivers beside them)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mbi_cli.errors import ConfigError
from mbi_cli.plants.base import Plant, wrap_angle, wrapped_diff
from mbi_cli.plants.edro import (
    EdroArm,
    EdroInitialSpec,
    EdroParams,
    JointLimits,
    Obstacle,
    check_joint_limits,
    check_obstacle,
    end_effector,
    inverse_kinematics,
)
from mbi_cli.plants.pendulum import InitialStateSpec, Pendulum, PendulumParams, pendulum_rhs

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = [
    "EdroArm",
    "EdroInitialSpec",
    "EdroParams",
    "InitialStateSpec",
    "JointLimits",
    "Obstacle",
    "Pendulum",
    "PendulumParams",
    "Plant",
    "check_joint_limits",
    "check_obstacle",
    "end_effector",
    "inverse_kinematics",
    "make_plant",
    "pendulum_rhs",
    "wrap_angle",
    "wrapped_diff",
]


def make_plant(config: Config) -> Plant:
    """Build the simulated plant a config describes (``plant.type``), with the episode's
    initial-state distribution (``episode.initial``) and the system's input limits.

    For the EdRo arm, ``episode.initial.kind: demo_start`` resolves to the teacher path's
    first joint angles at rest (the first demonstrated state), ``state`` to
    ``episode.initial.state``; ``episode.initial.spread`` adds a uniform offset. The plant
    then draws its initial state itself: call ``plant.reset()`` without ``state``."""
    plant, system = config.plant, config.system
    if plant.type == "pendulum":
        init = config.episode.initial
        return Pendulum(
            plant.params,
            Ts=system.Ts,
            substeps=plant.substeps,
            u_low=system.u_low[0],
            u_high=system.u_high[0],
            noise_std=plant.sensor.noise_std,
            encoder_counts=plant.sensor.encoder_counts,
            initial=InitialStateSpec(kind=init.kind, alpha=init.alpha, alpha_dot=init.alpha_dot),
        )
    if plant.type == "edro":
        init = config.episode.initial
        if init.kind == "demo_start":
            from mbi_cli.teachers.edro import edro_teacher_start

            centre = tuple(edro_teacher_start(config))
        elif init.kind == "state" and init.state is not None:
            centre = init.state
        else:
            raise ConfigError(
                f"{config.source}: episode.initial.kind: expected demo_start or state for the "
                f"EdRo arm, got {init.kind!r}"
            )
        return EdroArm(
            plant.params,
            Ts=system.Ts,
            substeps=plant.substeps,
            u_low=system.u_low,
            u_high=system.u_high,
            encoder_counts=plant.sensor.encoder_counts,
            noise_std=plant.sensor.noise_std,
            joint_limits=plant.joint_limits,
            joint_stops=plant.joint_stops,
            obstacles=plant.obstacles,
            initial=EdroInitialSpec(state=centre, spread=init.spread),
        )
    raise ConfigError(f"{config.source}: plant.type: no simulator for {plant.type!r}")
