"""``plant.sensor``: one sensor section for every simulated plant.

The same keys, spelled the same and off the same way, whatever the plant, so that one sweep
can vary a sensor setting across plants (``--grid plant.sensor.delay_samples=0,1``). A plant
says which stages it models and rejects the others in its ``validate`` (the EdRo arm has no
tachometer: its velocity is always differenced). Older spellings are read for one version,
with a note (:class:`~mbi_cli.schema.ConfigDeprecationWarning`): the pendulum's
``delay_steps`` (now ``delay_samples``) and ``velocity_filter_s: 0`` for no filter (now
``null``).
"""

from __future__ import annotations

from dataclasses import dataclass

from mbi_cli.schema import (
    MAX_DURATION_S,
    choice,
    integer,
    is_number,
    list_of,
    number,
    optional,
    setting,
)

__all__ = ["SensorConfig", "noise_or_zeros"]

#: Older spellings of the keys: old -> new (read as the new one, with a note).
RENAMED = {"delay_steps": "delay_samples"}


def _velocity_mode(value):
    """``plant.sensor.velocity``; a bare YAML ``true`` is the string "true"."""
    return choice("true", "difference")("true" if value is True else value)


def _upgrade(data: dict) -> list[tuple[str, str]]:
    v = data.get("velocity_filter_s")
    if is_number(v) and v == 0:
        data["velocity_filter_s"] = None
        return [
            (
                "velocity_filter_s",
                "0 (no filter) is now null: write that (0 is read as null until the next version)",
            )
        ]
    return []


@dataclass(frozen=True)
class SensorConfig:
    """How a simulated plant's state is measured, for the plant and its teacher's recording
    alike. Every stage is off by default (the measured state is the true one); off is
    ``null`` (``0`` for the delay). Order: angles quantised, angle noise; velocity true or
    differenced (then filtered), velocity noise; then the delay.

    Attributes
    ----------
    noise_std : tuple of float or None
        Standard deviation of additive Gaussian noise, one per measured quantity the plant
        lists (the pendulum: alpha rad, alpha_dot rad/s; the EdRo arm: its 3 joint angles,
        rad); null = none.
    encoder_counts : int or None
        Angle encoder resolution, counts per revolution (the reading is the nearest count's
        centre); null = no quantisation.
    velocity : {"true", "difference"}
        ``true``: the true velocity (a tachometer); ``difference``: the (wrapped) backward
        difference of the measured angles over one period, as a rig with only encoders
        computes it. The plant's default (the EdRo arm knows only ``difference``).
    velocity_filter_s : float or None
        Time constant of a first-order low-pass on the differenced velocity, s; null = none.
    delay_samples : int
        Measurement delay, sampling periods: the state seen at step t is that of step
        t - delay (0 = none; a real rig's serial round trip is typically 1).
    """

    noise_std: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0), "numbers >= 0"), "no noise")
    )
    encoder_counts: int | None = setting(None, optional(integer(1, 2**31), "no quantisation"))
    velocity: str = setting("true", _velocity_mode)
    velocity_filter_s: float | None = setting(
        None, optional(number(0.0, MAX_DURATION_S, lo_open=True), "no filter")
    )
    delay_samples: int = setting(0, integer(0, 100))

    __mbi_renamed__ = RENAMED
    __mbi_upgrade__ = staticmethod(_upgrade)


def noise_or_zeros(sensor: SensorConfig, n: int) -> tuple[float, ...]:
    """``sensor.noise_std``, or ``n`` zeros when it is null (no noise)."""
    return (0.0,) * n if sensor.noise_std is None else tuple(sensor.noise_std)
