"""The DC-motor pendulum of the paper's Section V-A as an mbi plant: config section, defaults,
simulator, simulated teacher and success criterion, registered as ``plant.type: pendulum``.

The model is :mod:`mbi_cli.plants.pendulum.sim`, the teacher :mod:`mbi_cli.plants.pendulum.teacher`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mbi_cli.config import TeacherConfig
from mbi_cli.core.registry import PlantSpec, register
from mbi_cli.plants.pendulum.sim import Pendulum, PendulumParams
from mbi_cli.plants.rig import RigConfig, check_rig, resolve
from mbi_cli.plants.sensor import SensorConfig, noise_or_zeros
from mbi_cli.schema import (
    MAX_TOTAL_STEPS,
    choice,
    integer,
    number,
    section,
    setting,
)

if TYPE_CHECKING:
    from mbi_cli.config import Config
    from mbi_cli.core.demo import Demo
    from mbi_cli.schema import Context

__all__ = ["SPEC", "PendulumPlantConfig", "PendulumTeacherConfig"]


@dataclass(frozen=True)
class PendulumParamsConfig:
    """Schema of ``plant.params`` (converted to :class:`PendulumParams`)."""

    J: float = setting(1.91e-4, number(0.0, lo_open=True))
    m: float = setting(0.055, number(0.0, lo_open=True))
    g: float = setting(9.81, number(0.0, lo_open=True))
    l: float = setting(0.042, number(0.0, lo_open=True))  # noqa: E741
    b: float = setting(3e-6, number(0.0))
    K: float = setting(0.0536, number(0.0, lo_open=True))
    R: float = setting(9.5, number(0.0, lo_open=True))

    __mbi_convert__ = staticmethod(lambda values: PendulumParams(**values))


@dataclass(frozen=True)
class PendulumPlantConfig:
    """The simulated pendulum (``plant.type: pendulum``).

    Attributes
    ----------
    type : "pendulum"
    params : PendulumParams
        Physical parameters (J kg m^2, m kg, g m/s^2, l m, b N m s/rad, K N m/A, R ohm).
    substeps : int
        RK4 steps per sampling period.
    sensor : SensorConfig
        The sensor model (:mod:`mbi_cli.plants.sensor`, the section every plant shares).
    rig : RigConfig
        Rig effects (:mod:`mbi_cli.plants.rig`, the section every plant shares): dry
        friction at the axis (one joint), dead zone, input quantisation, period jitter.
    """

    type: str = setting("pendulum", choice("pendulum"))
    params: PendulumParams = section(PendulumParamsConfig)
    substeps: int = setting(5, integer(1, 10_000))
    sensor: SensorConfig = section(SensorConfig)
    rig: RigConfig = section(RigConfig)


@dataclass(frozen=True)
class TeacherInitialConfig:
    """Start states of the simulated demos: hanging down plus a uniform offset.

    Attributes
    ----------
    alpha_spread : float
        Half-width of the uniform offset of alpha around pi, rad.
    alpha_dot_spread : float
        Half-width of the uniform alpha_dot around 0, rad/s.
    """

    alpha_spread: float = setting(0.2, number(0.0))
    alpha_dot_spread: float = setting(0.3, number(0.0))


@dataclass(frozen=True)
class PendulumTeacherConfig(TeacherConfig):
    """The pendulum's simulated demonstrator (energy pumping, then a linear stabiliser).

    Attributes
    ----------
    duration_s, seed : see :class:`~mbi_cli.config.TeacherConfig`
    n_per_direction : int
        Demos per direction (clockwise and counter-clockwise), at most 1000.
    initial : TeacherInitialConfig
        Start states.
    """

    n_per_direction: int = setting(5, integer(1, 1000))
    initial: TeacherInitialConfig = section(TeacherInitialConfig)


def sensor_kwargs(sensor: SensorConfig) -> dict:
    """The keyword arguments of :class:`Pendulum` (and the teacher) for a sensor section."""
    return {
        "noise_std": noise_or_zeros(sensor, 2),
        "encoder_counts": sensor.encoder_counts,
        "velocity": sensor.velocity,
        "velocity_filter_s": 0.0 if sensor.velocity_filter_s is None else sensor.velocity_filter_s,
        "delay_steps": sensor.delay_samples,
    }


def make_plant(config: Config) -> Pendulum:
    """The RK4 pendulum of ``config`` (initial states drawn as ``episode.initial`` says)."""
    from mbi_cli.imitation.initial import InitialStates

    p, s = config.plant, config.system
    return Pendulum(
        p.params,
        Ts=s.Ts,
        substeps=p.substeps,
        u_low=s.u_low[0],
        u_high=s.u_high[0],
        initial=InitialStates(config).sample,
        rig=resolve(p.rig, "pendulum"),
        **sensor_kwargs(p.sensor),
    )


def record_demos(config: Config) -> list[Demo]:
    """The teacher's swing-ups (its voltage limit: the smaller of ``|u_low|`` and ``u_high``)."""
    from mbi_cli.plants.pendulum.teacher import record_pendulum_demos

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
        **sensor_kwargs(p.sensor),
    )


def validate(config: Config, ctx: Context) -> None:
    """The pendulum's layout (2 states, 1 input), sensor and teacher sizes."""
    n, m = config.system.n_state, config.system.n_input
    if (n, m) != (2, 1):
        raise ctx.error(
            ("plant", "type"),
            f"the pendulum has 2 states and 1 input, but system declares {n} and {m}",
        )
    noise = config.plant.sensor.noise_std
    if noise is not None and len(noise) != n:
        raise ctx.error(
            ("plant", "sensor", "noise_std"),
            f"expected {n} values (one per state), got {len(noise)}",
        )
    check_rig(config.plant.rig, 1, 1, ctx, {})
    t, ts = config.teacher, config.system.Ts
    samples = 2 * t.n_per_direction * (t.duration_s / ts + 1)
    if samples > MAX_TOTAL_STEPS:
        raise ctx.error(
            ("teacher", "n_per_direction"),
            f"2 x n_per_direction demos of teacher.duration_s make {samples:.3g} samples, "
            f"expected at most {MAX_TOTAL_STEPS:_}",
        )


SPEC = register(
    PlantSpec(
        name="pendulum",
        section=PendulumPlantConfig,
        make_plant=make_plant,
        description="DC-motor pendulum swing-up (the paper's Section V-A), RK4 simulator",
        defaults={
            "system": {
                "name": "pendulum",
                "Ts": 0.03,
                "state_names": ["alpha", "alpha_dot"],
                "units": ["rad", "rad/s"],
                "periodic": [True, False],
                "input_names": ["u"],
                "input_units": ["V"],
                "u_low": [-3.0],
                "u_high": [3.0],
            },
            "reference": {"weights": [1.0, 0.1]},
            "inverse": {"weights": [1.0, 0.1, 1.0, 0.1]},
            "episode": {
                "initial": {
                    "kind": "state",
                    "state": [-math.pi, 0.0],
                    "box": {"alpha": [-math.pi, math.pi], "alpha_dot": [-10.0, 10.0]},
                }
            },
            "success": {"kind": "bands", "bands": {"alpha": [-0.1, 0.1]}, "hold_s": 1.0},
        },
        teacher_section=PendulumTeacherConfig,
        record_demos=record_demos,
        validate=validate,
    )
)
