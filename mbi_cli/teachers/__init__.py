"""Simulated demonstrators: they stand in for the human hand and record states only."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mbi_cli.errors import ConfigError, InputError
from mbi_cli.teachers.demo import Demo
from mbi_cli.teachers.edro import (
    EdroPath,
    demo_end_effector_path,
    edro_path_from_config,
    edro_teacher_start,
    record_edro_demos,
)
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
    "EdroPath",
    "PendulumTeacher",
    "bang_bang_min_time",
    "demo_end_effector_path",
    "edro_path_from_config",
    "edro_teacher_start",
    "final_direction",
    "pendulum_lqr_gain",
    "record_demos",
    "record_edro_demos",
    "record_pendulum_demos",
    "swing_up_time",
]


def record_demos(config: Config) -> list[Demo]:
    """Record the simulated teacher's demonstrations a config describes (``teacher``).

    Pendulum: the teacher's voltage limit is the smaller of ``|u_low|`` and ``u_high``.
    EdRo arm: one kinesthetic demonstration along ``teacher.path`` lasting
    ``teacher.duration_s``, through the plant's sensor model (noise seeded by
    ``teacher.seed``).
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
    if config.plant.type == "edro":
        t, s, p = config.teacher, config.system, config.plant
        try:
            return record_edro_demos(
                p.params,
                s.Ts,
                edro_path_from_config(config),
                duration=t.duration_s,
                loops=t.path.loops,
                ramp_s=t.path.ramp_s,
                elbow=t.path.elbow,  # type: ignore[arg-type]
                joint_limits=p.joint_limits,
                encoder_counts=p.sensor.encoder_counts,
                noise_std=p.sensor.noise_std,
                seed=t.seed,
            )
        except InputError as exc:
            raise ConfigError(f"{config.source}: teacher.path: {exc}") from None
    raise ConfigError(
        f"{config.source}: plant.type: no simulated teacher for {config.plant.type!r}"
    )
