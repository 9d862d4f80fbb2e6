"""``plant.rig``: what a real rig does that the paper's models do not, one section for every
simulated plant (and so for the device emulator, which serves a simulated plant).

- **Dry friction** at the joints: a Coulomb torque against the motion and a static
  (breakaway) torque that holds a joint at rest until the other torques exceed it.
- **Driver dead zone**: a command whose magnitude is within the dead zone moves nothing.
- **Input quantisation**: the command reaches the motor as one of ``2**input_bits - 1``
  levels over ``[u_low, u_high]``, symmetric about its middle (an 8-bit sign-magnitude PWM:
  255, 0 V and both limits among them).
- **Sample-time jitter**: each period lasts ``Ts (1 + e)``, ``e`` Gaussian of std
  ``jitter_std`` (clipped at 3 std), while the controller believes it lasts ``Ts``.
- **Gear backlash**, at the sensor: the encoder sits on the motor side of a gear with play
  ``backlash_rad``, so its reading follows the joint only once the play is taken up
  (hysteresis). The load's dynamics are not decoupled within the play.

``profile: typical`` turns on a plausible set of all of them (each plant states its own
values, :data:`TYPICAL` by plant type); a key given as well overrides the profile's value.
``plant.rig: typical`` is short for ``plant.rig: {profile: typical}``. The sensor's effects
(noise, encoder, differenced velocity, delay) are ``plant.sensor``'s. A plant says which
rig effects it models and rejects the others in its ``validate``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from mbi_cli.schema import choice, integer, list_of, number, optional, setting

__all__ = ["Backlash", "RigConfig", "InputStage", "TYPICAL", "jitter_factor", "resolve"]


@dataclass(frozen=True)
class RigConfig:
    """The rig effects of a simulated plant; every one off by default (``null``).

    Attributes
    ----------
    profile : "typical" or None
        A named set of values (the plant's own, :data:`TYPICAL`); keys given override it.
    coulomb_friction : tuple of float or None
        Coulomb (sliding) friction torque per joint, N m (one number: every joint).
    static_friction : tuple of float or None
        Breakaway torque per joint, N m, at least the Coulomb torque: a joint at rest stays
        at rest while the other torques on it are smaller (one number: every joint).
    dead_zone : tuple of float or None
        Per input, input units: a command with ``|u| <= dead_zone`` gives 0 (one number:
        every input).
    input_bits : int or None
        The command quantised to ``2**input_bits - 1`` levels over ``[u_low, u_high]``,
        symmetric about its middle.
    jitter_std : float or None
        Std of the relative error of each period's length (0.05: 5 % of Ts).
    backlash_rad : tuple of float or None
        Play of each joint's gear between the joint and its encoder, rad (one number: every
        joint).
    """

    profile: str | None = setting(None, optional(choice("typical"), "none"))
    coulomb_friction: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0), "numbers >= 0 (N m)"), "none")
    )
    static_friction: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0), "numbers >= 0 (N m)"), "none")
    )
    dead_zone: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0), "numbers >= 0 (input units)"), "none")
    )
    input_bits: int | None = setting(None, optional(integer(1, 32), "no quantisation"))
    jitter_std: float | None = setting(None, optional(number(0.0, 0.3), "no jitter"))
    backlash_rad: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0, 0.5), "numbers in [0, 0.5] (rad)"), "none")
    )

    __mbi_shorthand__ = "profile"


#: The ``typical`` profile of each plant type: a small DC-motor rig. Pendulum (direct drive,
#: no gear): dry friction about 1 % of the motor's stall torque at 3 V (0.017 N m), a 0.1 V
#: driver dead zone, an 8-bit PWM, 5 % period jitter. EdRo arm: 0.01 N m of dry friction per
#: joint (about 2 % of its 12 V holding torque), 0.3 V dead zone, 8-bit PWM, 5 % jitter,
#: 0.01 rad (0.6 degrees) of gear play.
TYPICAL: dict[str, RigConfig] = {
    "pendulum": RigConfig(
        coulomb_friction=(2e-4,),
        static_friction=(3e-4,),
        dead_zone=(0.1,),
        input_bits=8,
        jitter_std=0.05,
    ),  # fmt: skip
    "edro": RigConfig(
        coulomb_friction=(0.01,),
        dead_zone=(0.3,),
        input_bits=8,
        jitter_std=0.05,
        backlash_rad=(0.01,),
    ),  # fmt: skip
}


def resolve(rig: RigConfig, plant_type: str) -> RigConfig:
    """``rig`` with its profile's values filled in where no key was given (profile None)."""
    if rig.profile is None:
        return rig
    base = TYPICAL.get(plant_type)
    if base is None:
        raise ValueError(f"no typical rig profile for plant type {plant_type!r}")
    given = {
        f.name: getattr(rig, f.name)
        for f in dataclasses.fields(rig)
        if f.name != "profile" and getattr(rig, f.name) is not None
    }
    return dataclasses.replace(base, **given)


def per_item(values: tuple[float, ...] | None, n: int, what: str) -> np.ndarray | None:
    """One value per joint/input from a list of ``n`` or of one (every item); None = off."""
    if values is None:
        return None
    if len(values) not in (1, n):
        raise ValueError(f"{what}: expected 1 or {n} numbers, got {len(values)}")
    return np.broadcast_to(np.asarray(values, dtype=float), (n,)).copy()


class InputStage:
    """What the driver makes of a command: dead zone, then quantisation (in that order: the
    PWM quantises what the driver passes on).

    Parameters
    ----------
    rig : RigConfig (resolved)
    u_low, u_high : (m,) input limits
    """

    def __init__(self, rig: RigConfig, u_low: np.ndarray, u_high: np.ndarray) -> None:
        self.u_low = np.asarray(u_low, dtype=float).reshape(-1)
        self.u_high = np.asarray(u_high, dtype=float).reshape(-1)
        m = len(self.u_low)
        self.dead = per_item(rig.dead_zone, m, "plant.rig.dead_zone")
        # 2**bits - 1 levels symmetric about the middle of the range (a sign-magnitude PWM):
        # the middle (0 V) and both limits are levels
        self.mid = (self.u_high + self.u_low) / 2
        self.step = (
            None
            if rig.input_bits is None
            else (self.u_high - self.u_low) / 2 / max(2 ** (rig.input_bits - 1) - 1, 1)
        )
        self.active = self.dead is not None or self.step is not None

    def __call__(self, u: np.ndarray) -> np.ndarray:
        """The command (m,) the motor gets for ``u`` (m,), within the limits."""
        out = np.array(u, dtype=float).reshape(-1)
        if self.dead is not None:
            out = np.where(np.abs(out) <= self.dead, 0.0, out)
        if self.step is not None:
            out = self.mid + np.round((out - self.mid) / self.step) * self.step
            out = np.minimum(np.maximum(out, self.u_low), self.u_high)
        return out


class Backlash:
    """The reading of an encoder behind a gear with play: it moves only once the joint has
    taken up the play, by as much as the joint moves beyond it (hysteresis).

    Parameters
    ----------
    width : (n,) play per joint, rad
    periodic : (n,) bool, joints whose angle wraps at +-pi
    """

    def __init__(self, width: np.ndarray, periodic: np.ndarray) -> None:
        self.half = np.asarray(width, dtype=float) / 2
        self.periodic = np.asarray(periodic, dtype=bool)
        self._m: np.ndarray | None = None

    def reset(self, q: np.ndarray) -> None:
        """The motor side starts at the joint's angle ``q`` (n,), the play centred."""
        self._m = np.array(q, dtype=float)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """The motor-side angle (n,) for the joint at ``q`` (n,)."""
        q = np.asarray(q, dtype=float)
        if self._m is None:
            self._m = q.copy()
        d = self._m - q
        d = np.where(self.periodic, (d + math.pi) % (2 * math.pi) - math.pi, d)
        m = q + np.clip(d, -self.half, self.half)
        self._m = np.where(self.periodic, (m + math.pi) % (2 * math.pi) - math.pi, m)
        return self._m.copy()


def jitter_factor(rng: np.random.Generator, std: float | None) -> float:
    """``1 + e`` for one period: ``e`` ~ N(0, std) clipped at 3 std (1.0 when off)."""
    if not std:
        return 1.0
    return 1.0 + float(np.clip(rng.standard_normal() * std, -3 * std, 3 * std))


def dry_friction(w: float, drive: float, coulomb: float, static: float, w_slip: float) -> float:
    """The friction torque on a joint turning at ``w`` (rad/s) under the other torques
    ``drive``: at rest (``|w| < w_slip``) it cancels ``drive`` up to the static torque;
    moving, the Coulomb torque against ``w`` (smoothed over ``w_slip``, so that RK4 sees a
    continuous right-hand side)."""
    if abs(w) < w_slip and abs(drive) <= static:
        return -drive - w * coulomb / w_slip  # held: what moves it is cancelled
    return -coulomb * math.tanh(w / w_slip)


def check_rig(rig: RigConfig, n_joints: int, n_inputs: int, ctx, unsupported: dict[str, str]):
    """A plant's ``validate`` for its ``plant.rig``: list lengths, static >= Coulomb, and the
    effects it does not model (``unsupported``: key -> why) refused by name."""
    key = ("plant", "rig")
    for name, why in unsupported.items():
        if getattr(rig, name) is not None:
            raise ctx.error((*key, name), why)
    try:
        r = resolve(rig, _plant_type(ctx))
    except ValueError as exc:  # a plant (a plugin's) that has no typical values
        raise ctx.error((*key, "profile"), f"{exc}: give the effects' keys instead") from None
    values = {}
    for name, n in (("coulomb_friction", n_joints), ("static_friction", n_joints),
                    ("dead_zone", n_inputs), ("backlash_rad", n_joints)):  # fmt: skip
        try:
            values[name] = per_item(getattr(r, name), n, name)
        except ValueError as exc:
            raise ctx.error((*key, name), str(exc).split(": ", 1)[1]) from None
    fc, fs = values["coulomb_friction"], values["static_friction"]
    if fc is not None and fs is not None and np.any(fs < fc):
        raise ctx.error(
            (*key, "static_friction"),
            f"expected at least the Coulomb friction {fc.tolist()} N m, got {fs.tolist()}",
        )


def _plant_type(ctx) -> str:
    spec = getattr(ctx, "plant_spec", None)
    return getattr(spec, "name", "")
