"""Simulated demonstrators: they stand in for the human hand and record states only."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mbi_cli.errors import ConfigError
from mbi_cli.teachers.demo import Demo
from mbi_cli.teachers.pendulum import (
    BangBangResult,
    PendulumTeacher,
    bang_bang_min_time,
    final_direction,
    pendulum_lqr_gain,
    record_pendulum_demos,
    swing_up_time,
)

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = [
    "BangBangResult",
    "Demo",
    "PendulumTeacher",
    "bang_bang_min_time",
    "final_direction",
    "pendulum_lqr_gain",
    "record_demos",
    "record_pendulum_demos",
    "swing_up_time",
]


def record_demos(config: Config) -> list[Demo]:
    """Record the simulated teacher's demonstrations a config describes (``teacher``).

    The teacher's voltage limit is the smaller of ``|u_low|`` and ``u_high``.
    """
    if config.plant.type == "pendulum":
        t, s, p = config.teacher, config.system, config.plant
        return record_pendulum_demos(
            p.params,
            s.Ts,
            n_per_direction=t.n_per_direction,
            duration=t.duration_s,
            seed=t.seed,
            alpha_spread=t.initial.alpha_spread,
            alpha_dot_spread=t.initial.alpha_dot_spread,
            substeps=p.substeps,
            u_max=min(-s.u_low[0], s.u_high[0]),
            noise_std=p.sensor.noise_std,
            encoder_counts=p.sensor.encoder_counts,
        )
    raise ConfigError(
        f"{config.source}: plant.type: no simulated teacher for {config.plant.type!r}"
    )
