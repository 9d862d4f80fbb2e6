"""Plants: the systems mbi controls (simulators here; hardware drivers beside them)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mbi_cli.errors import ConfigError
from mbi_cli.plants.base import Plant, wrap_angle, wrapped_diff
from mbi_cli.plants.pendulum import InitialStateSpec, Pendulum, PendulumParams, pendulum_rhs

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = [
    "InitialStateSpec",
    "Pendulum",
    "PendulumParams",
    "Plant",
    "make_plant",
    "pendulum_rhs",
    "wrap_angle",
    "wrapped_diff",
]


def make_plant(config: Config) -> Plant:
    """Build the simulated plant a config describes (``plant.type``), with the episode's
    initial-state distribution (``episode.initial``) and the system's input limits."""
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
    raise ConfigError(f"{config.source}: plant.type: no simulator for {plant.type!r}")
