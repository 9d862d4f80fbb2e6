"""The configuration: YAML -> validated, typed, frozen dataclasses, one schema for every command.

Every key is optional: an omitted key takes the plant's default (its
:class:`~mbi_cli.core.registry.PlantSpec` ``defaults``) or the schema's. An unknown key, a
value of the wrong type or out of range raises :class:`ConfigError` naming the file (or the
``--set`` override) and the key path, e.g.::

    configs/pendulum.yaml: inverse.gamma: expected a number in (0, 1], got 'abc'
    --set inverse.kk=3: unknown key inverse.kk (expected one of: k, n_max, ...)

Sections: ``system`` (what is controlled: names, units, periodic flags and limits of the
states and inputs, the sampling period), ``plant`` (chosen by ``plant.type``; its keys are the
plant's own schema, found through :mod:`mbi_cli.core.registry`), ``teacher`` (the plant's
simulated demonstrator, also the plant's schema), ``reference`` (the reference model R),
``inverse`` (the online inverse model P^-1 and its bootstrap), ``episode`` (length and initial
states of imitation episodes), ``success`` (when an episode counts as a success), ``run``
(episode count and seed), ``tracking`` (the PD baseline), ``serial`` and ``emulator``
(hardware). This module names no plant: the validation primitives live in
:mod:`mbi_cli.schema`, below both this module and every plant's section.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
import stat
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mbi_cli.errors import ConfigError, InputError
from mbi_cli.schema import (
    MAX_CONFIG_CHARS,
    MAX_DEPTH,
    MAX_DURATION_S,
    MAX_INPUT,
    MAX_K,
    MAX_MEMORY,
    MAX_STEPS,
    MAX_TOTAL_STEPS,
    Context,
    Invalid,
    NamedValues,
    boolean,
    build,
    choice,
    got,
    integer,
    interval,
    is_number,
    list_of,
    mapping_of,
    number,
    optional,
    or_auto,
    section,
    setting,
    to_plain,
    unit,
)
from mbi_cli.schema import text as text_

__all__ = [
    "BootstrapConfig",
    "CalibrationConfig",
    "Config",
    "EpisodeConfig",
    "EpisodeInitialConfig",
    "FaultsConfig",
    "InverseConfig",
    "PreprocessConfig",
    "ReferenceConfig",
    "RunConfig",
    "SuccessConfig",
    "SystemConfig",
    "TeacherConfig",
    "TrackingConfig",
    "config_from_yaml_text",
    "load_config",
    "parse_override",
]


# -- schema --------------------------------------------------------------------------------


@dataclass(frozen=True)
class SystemConfig:
    """What is controlled: the layout of state and input and the sampling period.

    Attributes
    ----------
    name : str
        A name for messages (e.g. the rig's).
    Ts : float
        Sampling period, s, in [1e-4, 10].
    state_names, units : tuple of str, length n_state
        Names and units of the state dimensions.
    periodic : tuple of bool, length n_state
        Which state dimensions are angles in [-pi, pi) (distances wrap there).
    input_names, input_units : tuple of str, length n_input
    u_low, u_high : tuple of float, length n_input
        Input limits (u_low < u_high), each within [-1e6, 1e6].
    """

    name: str = setting("system", text_)
    Ts: float | None = setting(None, optional(number(1e-4, 10.0), "none (required)"))
    state_names: tuple[str, ...] = setting((), list_of(text_, "names"))
    units: tuple[str, ...] | None = setting(None, optional(list_of(unit, "units"), "none"))
    periodic: tuple[bool, ...] | None = setting(
        None, optional(list_of(boolean, "true/false"), "none periodic")
    )
    input_names: tuple[str, ...] | None = setting(None, optional(list_of(text_, "names"), "u0..."))
    input_units: tuple[str, ...] | None = setting(None, optional(list_of(unit, "units"), "none"))
    u_low: tuple[float, ...] = setting((), list_of(number(-MAX_INPUT, MAX_INPUT), "numbers"))
    u_high: tuple[float, ...] = setting((), list_of(number(-MAX_INPUT, MAX_INPUT), "numbers"))

    @property
    def n_state(self) -> int:
        """Number of state dimensions."""
        return len(self.state_names)

    @property
    def n_input(self) -> int:
        """Number of inputs."""
        return len(self.u_low)

    @property
    def periodic_mask(self) -> np.ndarray:
        """``periodic`` as a bool array, shape (n_state,)."""
        return np.array(self.periodic, dtype=bool)


@dataclass(frozen=True)
class TeacherConfig:
    """The simulated demonstrator's keys every plant has (a plant's teacher schema adds its
    own, e.g. the pendulum's number of demos, the arm's hand path).

    Attributes
    ----------
    duration_s : float
        Length of each demonstration, s (at most one day and ``MAX_STEPS`` samples).
    seed : int
        Seed of the teacher's randomness (start states, sensor noise).
    """

    duration_s: float = setting(2.0, number(0.0, MAX_DURATION_S, lo_open=True))
    seed: int = setting(0, integer(0))


def _velocity_pairs(value: Any) -> tuple:
    """``reference.preprocess.velocity_of``: velocity name -> position name ({} = none)."""
    if value == {}:
        return NamedValues(())
    return mapping_of(text_, "velocity name: position name")(value)


def _preprocess_mode(value: Any) -> str:
    """``reference.preprocess.mode``; YAML 1.1 reads a bare ``off`` as false: that is off."""
    return choice("auto", "off", "explicit")("off" if value is False else value)


@dataclass(frozen=True)
class PreprocessConfig:
    """Conditioning of the demonstrations before the reference model is fitted
    (:mod:`mbi_cli.imitation.preprocess`): noise estimated per state and demonstration,
    positions and velocities smoothed together (Rauch-Tung-Striebel on a kinematic model),
    periodic positions unwrapped and wrapped back.

    Attributes
    ----------
    mode : {"auto", "off", "explicit"}
        ``auto``: noise and acceleration std estimated (maximum likelihood) for each
        demonstration; ``off``: the demonstrations as recorded; ``explicit``: smoothed with
        ``noise_std`` and ``accel_std``.
    velocity_of : mapping velocity name -> position name, or None
        Which state is the time derivative of which (the velocity in position units per
        second). None: every ``NAME_dot`` whose ``NAME`` is a state; ``{}``: none (each
        state smoothed alone).
    noise_std : tuple of float, length n_state, or None
        ``explicit``: measurement noise std of each state, its units (0 = exact).
    accel_std : mapping position name -> float, or None
        ``explicit``: std of the acceleration per period of each position (every state that
        is no velocity), position unit/s^2; smaller smooths more.
    rest_keep : int or None
        Where a conditioned demonstration rests (5 samples or more with every velocity
        within 2 noise std of 0) only its first ``rest_keep`` samples are kept; None: all.
        Only demonstrations found (or said) to be noisy; see
        :func:`mbi_cli.imitation.preprocess.rest_mask`.
    """

    mode: str = setting("auto", _preprocess_mode)
    velocity_of: tuple | None = setting(
        None, optional(_velocity_pairs, "each NAME_dot the velocity of NAME")
    )
    noise_std: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0), "numbers >= 0"), "estimated")
    )
    accel_std: tuple | None = setting(
        None,
        optional(mapping_of(number(0.0, lo_open=True), "position name: number > 0"), "estimated"),
    )
    rest_keep: int | None = setting(3, optional(integer(1, MAX_STEPS), "keep every sample"))


def _weights_setting(what: str, null_means: str):
    """``*.weights``: ``auto`` (chosen from the data), a list of numbers > 0, or null."""
    return or_auto(optional(list_of(number(0.0, lo_open=True), "numbers > 0"), null_means), what)


@dataclass(frozen=True)
class ReferenceConfig:
    """The reference model R: LLR over the demonstrated transitions (static memory).

    Attributes
    ----------
    k : int
        Nearest neighbours per local fit.
    weights : tuple of float, length n_state, or "auto"
        Weights (> 0) of the weighted L1 metric over the state (null in the file: the
        plant's default, else 1 each). ``auto`` (the default of a plant that sets none): 1 /
        each state's spread over the demonstrations, the largest 1, chosen by
        ``fit-reference`` and kept in its file.
    guard : bool
        Extrapolation guard: evaluate the local model at the query clamped to the
        neighbours' bounding box.
    ridge : float or "auto"
        Relative ridge on the local slopes, in [0, 1). ``auto``: chosen by ``fit-reference``
        from perturbed rollouts of the demonstrations' reference (the smallest candidate
        whose rollouts stay on the demonstrated path; :mod:`mbi_cli.imitation.choose`), kept
        in the reference file with its evidence and used from there.
    rcond : float
        Dependence tolerance of the local fit, in [0, 1): an input direction that is, within
        it, a combination of the others among the neighbours gets slope 0.
    preprocess : PreprocessConfig
        Conditioning of the demonstrations (noise estimate, smoothing) before the fit.
    """

    k: int = setting(10, integer(1, MAX_K))
    weights: tuple[float, ...] | str | None = setting(
        "auto",
        _weights_setting("1 / each state's spread in the demonstrations", "1 for every state"),
    )
    guard: bool = setting(False, boolean)
    ridge: float | str = setting(
        "auto", or_auto(number(0.0, 1.0, hi_open=True), "chosen from the demonstrations")
    )
    rcond: float = setting(1e-6, number(0.0, 1.0, hi_open=True))
    preprocess: PreprocessConfig = section(PreprocessConfig)


@dataclass(frozen=True)
class BootstrapConfig:
    """How inputs are chosen while the inverse memory is too small for LLR.

    Attributes
    ----------
    rule : "random"
        Uniform random inputs within [u_low, u_high].
    steps : int or None
        Number of bootstrap steps; None = ``inverse.k``.
    seed : int
        Seed of the random inputs.
    amplitude : float
        Fraction of the input range the random inputs span, in (0, 1], centred on the middle
        of [u_low, u_high] (1 = the whole range).
    """

    rule: str = setting("random", choice("random"))
    steps: int | None = setting(None, optional(integer(1, MAX_MEMORY), "inverse.k"))
    seed: int = setting(0, integer(0))
    amplitude: float = setting(1.0, number(0.0, 1.0, lo_open=True))


#: The largest measurement delay, periods, that ``inverse.delay`` accepts.
MAX_DELAY = 50


@dataclass(frozen=True)
class InverseConfig:
    """The inverse model P^-1: online LLR from [s_t, wrap(s_t+1 - s_t)] to u_t.

    Attributes
    ----------
    k : int
        Nearest neighbours per local fit.
    n_max : int
        Memory size (>= k, at most 1e7); beyond it the least relevant sample is removed.
    gamma : float
        Relevance forgetting factor, in (0, 1].
    weights : tuple of float, length 2 n_state, or "auto"
        Weights (> 0) of the L1 metric over [state, state change] (null: the plant's
        default, else 1 each). ``auto`` (the default of a plant that sets none): 1 / the
        spread of each state and each state change over the reference model's samples (the
        demonstrated transitions), the largest 1, chosen when a new inverse model is made
        and kept in its file.
    adjust : bool
        Sample adjustment (Section III-B).
    guard : bool
        Extrapolation guard (see ``reference.guard``).
    ridge : float
        Relative ridge on the local slopes, in [0, 1).
    rcond : float
        Dependence tolerance of the local fit, in [0, 1): an input direction that is, within
        it, a combination of the others among the neighbours gets slope 0.
    replace : {"relevance", "oldest", "adaptive"}
        Which sample leaves a full memory: the least relevant (the paper), the oldest, or
        ``adaptive``: the paper's until the new samples' a-priori errors say the plant has
        changed, then the oldest for ``n_max`` evictions (:mod:`mbi_cli.llr.change`).
    bootstrap : BootstrapConfig
    delay : "auto" or int
        Measurement delay, sampling periods: the state measured at step t is the plant's at
        t - delay (a serial rig's reading arrives after the command is sent). Each transition
        is learned with the input that caused it, and the controller acts on the current state
        predicted by a forward model learned online from the same transitions (see
        :mod:`mbi_cli.imitation.delay`). ``auto``: estimated from the bootstrap steps (random
        inputs), among 0 .. ``delay_max``, and reported; ``0`` is the paper's Algorithm 3.
    delay_max : int
        The largest delay ``auto`` considers, periods.
    stall_steps : int
        After this many steps in which the measured state did not change at all while the
        reference asks for a change, the model's input is doubled (about the middle of the
        input range) for each further such step, until the state moves: a command inside a
        driver's dead zone or under static friction moves nothing, and the same state would
        get the same command forever. 0 = never (the default: on the pendulum with
        ``plant.rig: typical`` 3 frees the one seed of 0-4 whose later learning episodes
        stayed at the bottom, 7 more swing-ups, but lowers 200 random starts from 0.990 to
        0.923, mean of the 5 seeds, as the pushes near upright overshoot).
    stuck_s : float, "auto" or None
        Seconds a state outside the demonstrated range may stay put while the reference asks
        it to move (by at least its typical demonstrated step; it moved by at most a tenth of
        that), or the whole rig may stand still while the reference asks for motion (at
        least 3 steps either way), before the controller sends random inputs, their range
        doubling every step from the bootstrap's amplitude to the whole input range (the
        limits the controller may send anyway), until it moves; those transitions are
        learned. Where inputs do nothing (a joint held on its end stop by gravity and dry
        friction) the memory otherwise has no sample that says how to leave. ``auto`` (the
        default): 0.3 s in an episode that the plant could not reset (its ``reset`` info says
        ``"read"``: a serial rig that begins where it is), never where it was reset to the
        episode's initial state (a simulator: the next episode starts afresh anyway). None =
        never (:mod:`mbi_cli.imitation.stuck`).
    state_filter : tuple of float, "auto" or None
        Per state, the gain in (0, 1] with which a new measurement corrects the state
        predicted from the last filtered state and input (one-step linear forward model): the
        models are asked at, and learn from, the filtered states. 1 = the measurement as it
        is, smaller = smoother; null = off (the paper). ``auto`` (the default): off unless
        the reference file found sensor noise in its demonstrations; then each noisy
        velocity's gain is chosen online by least one-step prediction error, positions as
        measured (:mod:`mbi_cli.imitation.state_filter`).
    forward : {"linear", "llr"}
        The forward model that predicts the current state under a delay: ``linear``, one
        affine map of [state (angles as sin, cos), input] fitted to every transition (older
        ones fading over about n_max), or ``llr``, a local one.
    """

    k: int = setting(15, integer(1, MAX_K))
    n_max: int = setting(1000, integer(1, MAX_MEMORY))
    gamma: float = setting(0.9, number(0.0, 1.0, lo_open=True))
    weights: tuple[float, ...] | str | None = setting(
        "auto",
        _weights_setting(
            "1 / the spread of each state and state change of the demonstrations",
            "1 for every input",
        ),
    )
    adjust: bool = setting(True, boolean)
    guard: bool = setting(False, boolean)
    ridge: float = setting(1e-12, number(0.0, 1.0, hi_open=True))
    rcond: float = setting(1e-6, number(0.0, 1.0, hi_open=True))
    replace: str = setting("relevance", choice("relevance", "oldest", "adaptive"))
    bootstrap: BootstrapConfig = section(BootstrapConfig)
    delay: str | int = setting(
        "auto", or_auto(integer(0, MAX_DELAY), "estimated from the bootstrap steps")
    )
    delay_max: int = setting(2, integer(0, MAX_DELAY))
    forward: str = setting("linear", choice("linear", "llr"))
    state_filter: tuple[float, ...] | str | None = setting(
        "auto",
        or_auto(
            optional(list_of(number(0.0, 1.0, lo_open=True), "gains in (0, 1]"), "off"),
            "on where the reference file found noise in its demonstrations, the gains chosen "
            "online",
        ),
    )
    stall_steps: int = setting(0, integer(0, MAX_STEPS))
    stuck_s: float | str | None = setting(
        "auto",
        or_auto(
            optional(number(0.0, 60.0, lo_open=True), "off"),
            "0.3 s in the episodes a plant could not reset (a link: they begin where the rig "
            "is), off where it did",
        ),
    )

    @property
    def bootstrap_steps(self) -> int:
        """Bootstrap steps with the default resolved (``bootstrap.steps`` or ``k``)."""
        return self.k if self.bootstrap.steps is None else self.bootstrap.steps


@dataclass(frozen=True)
class EpisodeInitialConfig:
    """True initial state of each imitation episode, drawn by the loop (seed ``run.seed``).

    Attributes
    ----------
    kind : {"state", "box", "list", "demo_start"}
        ``state``: ``state`` every episode. ``box``: each state named in ``box`` uniform in
        its [low, high] (drawn in state order), the others as in ``state`` (or 0).
        ``list``: ``states`` in turn, cycled over the episodes. ``demo_start``: where the
        demonstrations start (the demonstrations file given to ``imitate``, cycled; else the
        plant's teacher).
    state : tuple of n_state floats or None
    box : mapping state name -> (low, high), or None
    states : tuple of tuples of n_state floats, or None
    spread : tuple of n_state floats or None
        Half-widths of a uniform offset added to the state of any kind (None = none).
    """

    kind: str = setting("state", choice("state", "box", "list", "demo_start"))
    state: tuple[float, ...] | None = setting(None, optional(list_of(number(), "numbers"), "zeros"))
    box: tuple[tuple[str, tuple[float, float]], ...] | None = setting(
        None, optional(mapping_of(interval, "state name: [low, high]"), "none")
    )
    states: tuple[tuple[float, ...], ...] | None = setting(
        None, optional(list_of(list_of(number(), "numbers"), "states"), "none")
    )
    spread: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0), "numbers >= 0"), "no spread")
    )


@dataclass(frozen=True)
class EpisodeConfig:
    """One imitation episode (the plant knows nothing of episode length).

    Attributes
    ----------
    duration_s : float
        Episode length, s (at most one day and ``MAX_STEPS`` control steps).
    initial : EpisodeInitialConfig
    """

    duration_s: float = setting(4.0, number(0.0, MAX_DURATION_S, lo_open=True))
    initial: EpisodeInitialConfig = section(EpisodeInitialConfig)


@dataclass(frozen=True)
class SuccessConfig:
    """When an episode counts as a success (``mbi evaluate``).

    Attributes
    ----------
    kind : {"bands", "none"}
        ``bands``: every state named in ``bands`` within its [low, high] (periodic states
        wrapped into [-pi, pi) first) at every measured state of the episode's last
        ``hold_s`` seconds; "time to success" is the first step from which that holds to the
        end. ``none``: no criterion (a plant's own metrics may still judge success), unless
        ``goal`` is set.
    bands : mapping state name -> (low, high), or None
    hold_s : float
        How long the bands must hold at the end of an episode, s (> 0). Not used with
        ``goal: terminated``.
    goal : {"none", "terminated"}
        ``terminated``: for goal-reaching tasks, whose plant ends the episode at the goal
        (a Gymnasium environment such as MountainCarContinuous-v0 that *terminates* there):
        an episode the plant terminated is a success, at the time it terminated; one that
        ran its ``episode.duration_s``, that the plant's time limit truncated, or that was
        cut short is not. With ``kind: bands`` its last state must also lie in the bands
        (to tell a goal from another terminal state, e.g. a fallen pole); ``hold_s`` is not
        used. Only for plants that report terminal states (Gymnasium). ``none``: as
        ``kind`` says.
    count_started_in_band : bool
        An episode that starts inside its success bands and stays there learned nothing:
        by default it is reported as started in band and not counted as a success;
        ``true`` counts it (time to success 0).
    """

    kind: str = setting("none", choice("bands", "none"))
    bands: tuple[tuple[str, tuple[float, float]], ...] | None = setting(
        None, optional(mapping_of(interval, "state name: [low, high]"), "none")
    )
    hold_s: float = setting(1.0, number(0.0, MAX_DURATION_S, lo_open=True))
    goal: str = setting("none", choice("none", "terminated"))
    count_started_in_band: bool = setting(False, boolean)


@dataclass(frozen=True)
class RunConfig:
    """A run of Algorithm 3 over several episodes, the inverse memory carried across.

    Attributes
    ----------
    episodes : int
    seed : int
        Seed of the initial states.
    """

    episodes: int = setting(10, integer(1, 100_000))
    seed: int = setting(0, integer(0))


def _sign(value: Any) -> float:
    if not is_number(value) or float(value) not in (1.0, -1.0):
        raise Invalid(f"expected +1 or -1, {got(value)}")
    return float(value)


@dataclass(frozen=True)
class CalibrationConfig:
    """EdRo legacy protocol calibration (see ``docs/protocols.md``); defaults are assumptions.

    The one definition of the calibration: the runtime
    :class:`~mbi_cli.hardware.edro_legacy.Calibration` (host and emulator) is this section
    with the byte mapping added, so every key here reaches the link and every field of the
    link is a key here.

    Attributes
    ----------
    offsets : tuple of 7 float
        Added to each raw reading (counts) before scaling.
    gains : tuple of 7 float
        Physical units per count, e.g. rad/count: value = (raw + offset) * gain (non-zero).
    joint_channels : tuple of int
        Sensor channel (0-6) of each modelled joint, base first (default: 0, 1, 2).
    actuator_channels : tuple of int
        Actuator (0-5) driving each modelled joint (default: 0, 1, 2); the others get 127.
    supply_voltage : float
        Volts of a full-scale command: normalised command = sign * u / supply_voltage.
        Set it to 1 when the plant's input is already the normalised command.
    command_limit : float
        Largest |normalised command| ever sent, in (0, 1]; larger ones are clamped and
        flagged as saturated.
    command_sign : tuple of float or None
        +1 or -1 per joint, for motors wired the other way round; None = all +1. On the
        emulator (the device side) it is the wiring: -1 is a motor wired the other way round,
        which a host with the same sign drives the right way.
    max_speed : float or None
        A joint speed, units/s, above which a difference of successive readings is treated
        as a corrupt reading (the transition is not learned from); None = no check.

    The defaults are assumptions (16-bit readings centred at 32768, 1e-4 rad per count,
    a +-12 V supply); the real arm's values belong in the config. Constructed directly (the
    library), the same checks apply and raise InputError.
    """

    offsets: tuple[float, ...] = setting((-32768.0,) * 7, list_of(number(), "7 numbers"))
    gains: tuple[float, ...] = setting((1e-4,) * 7, list_of(number(), "7 numbers"))
    joint_channels: tuple[int, ...] = setting((0, 1, 2), list_of(integer(0), "channels"))
    actuator_channels: tuple[int, ...] = setting((0, 1, 2), list_of(integer(0), "channels"))
    supply_voltage: float = setting(12.0, number(0.0, lo_open=True))
    command_limit: float = setting(1.0, number(0.0, 1.0, lo_open=True))
    command_sign: tuple[float, ...] | None = setting(
        None, optional(list_of(_sign, "+1 or -1, one per joint"), "all +1")
    )
    max_speed: float | None = setting(None, optional(number(0.0, lo_open=True), "no check"))

    def __post_init__(self) -> None:
        # checks across keys (and, for direct construction, of each value): the YAML path
        # reports them as serial.calibration errors
        off = tuple(float(v) for v in self.offsets)
        gains = tuple(float(v) for v in self.gains)
        if len(off) != 7 or len(gains) != 7:
            raise InputError("calibration offsets and gains need 7 values each (one per sensor)")
        if not all(math.isfinite(v) for v in off + gains) or any(g == 0 for g in gains):
            raise InputError("calibration offsets and gains must be finite, gains non-zero")
        jc = tuple(int(v) for v in self.joint_channels)
        ac = tuple(int(v) for v in self.actuator_channels)
        if len(jc) < 1 or len(ac) != len(jc):
            raise InputError("calibration needs one sensor channel and one actuator per joint")
        if len(set(jc)) != len(jc) or not all(0 <= c < 7 for c in jc):
            raise InputError(f"joint_channels must be distinct channels in 0..6, got {jc}")
        if len(set(ac)) != len(ac) or not all(0 <= c < 6 for c in ac):
            raise InputError(f"actuator_channels must be distinct actuators in 0..5, got {ac}")
        sign = None if self.command_sign is None else tuple(float(v) for v in self.command_sign)
        if sign is not None and (len(sign) != len(jc) or any(v not in (1.0, -1.0) for v in sign)):
            raise InputError(f"command_sign needs +1 or -1 per joint ({len(jc)}), got {sign}")
        if not (math.isfinite(self.supply_voltage) and self.supply_voltage > 0):
            raise InputError(f"supply_voltage must be > 0 V, got {self.supply_voltage!r}")
        if not (0 < self.command_limit <= 1):
            raise InputError(f"command_limit must be in (0, 1], got {self.command_limit!r}")
        if self.max_speed is not None and not self.max_speed > 0:
            raise InputError(f"max_speed must be > 0 or None, got {self.max_speed!r}")
        for name, value in (
            ("offsets", off),
            ("gains", gains),
            ("joint_channels", jc),
            ("actuator_channels", ac),
            ("command_sign", sign),
            ("supply_voltage", float(self.supply_voltage)),
            ("command_limit", float(self.command_limit)),
            ("max_speed", None if self.max_speed is None else float(self.max_speed)),
        ):
            object.__setattr__(self, name, value)


def _protocol_name(value: Any) -> str:
    from mbi_cli.core import protocols

    if value == "auto" or value in protocols.BUILTIN:  # no plugin lookup at each config load
        return value
    names = ["auto", *protocols.available()]
    if value not in names:
        raise Invalid(f"expected one of {', '.join(names)}, {got(value)}")
    return value


@dataclass(frozen=True)
class SerialConfig:
    """A rig over a serial port (``--plant serial:PORT``); see ``docs/protocols.md``.

    Attributes
    ----------
    port : str or None
        The rig's port (any pyserial URL, e.g. ``/dev/ttyUSB0``): commands use it when no
        ``--plant`` is given; None: the simulator.
    protocol : str
        ``auto``: the plant type's own protocol (see its PlantSpec; mbi-line unless it says);
        else a registered protocol: ``mbi-line``, ``edro-legacy``, or one a plugin registers
        (:mod:`mbi_cli.core.protocols`).
    baudrate : int
    timeout_s : float or None
        How long to wait for a state before the link counts as dead (None: the driver's
        default, a few periods).
    hello_retries : int
        Handshake attempts at connect.
    reset : {"rst", "none"}
        mbi-line: send RST at the start of each episode/demo (honoured by the emulator).
    reset_pause_s : float
        edro-legacy: pause polling this long at each reset.
    calibration : CalibrationConfig
    """

    port: str | None = setting(None, optional(text_, "the simulator"))
    protocol: str = setting("auto", _protocol_name)
    baudrate: int = setting(115200, integer(1, 100_000_000))
    timeout_s: float | None = setting(
        None, optional(number(0.0, 3600.0, lo_open=True), "the driver's default")
    )
    hello_retries: int = setting(5, integer(1, 1000))
    reset: str = setting("rst", choice("rst", "none"))
    reset_pause_s: float = setting(0.0, number(0.0, 3600.0))
    calibration: CalibrationConfig = section(CalibrationConfig)

    def resolved_protocol(self, plant_type: str) -> str:
        """The protocol to use for a plant type (``auto``: the plant's own)."""
        if self.protocol != "auto":
            return self.protocol
        from mbi_cli.core import registry

        return registry.get(plant_type).serial_protocol


@dataclass(frozen=True)
class FaultsConfig:
    """Seeded fault injection on what the device emulator sends (state frames, sensor
    replies): the config's ``emulator.faults`` and the emulator's own
    :class:`~mbi_cli.hardware.emulator.Faults` (the same class, one definition).

    Attributes
    ----------
    drop : float
        Fraction of frames not sent at all (mbi-line: the sequence number still advances).
    corrupt_frames : float
        Fraction of frames with one byte replaced by a different random byte.
    corrupt_bytes : float
        Probability that any single byte of a frame is replaced (on top of the above).
    delay : float
        Fraction of frames sent ``delay_s`` late (order is kept, as on a UART).
    delay_s : float
        The delay, s.
    disconnect_after_s : float or None
        Close the pseudo-terminal this long after the emulator starts (a pulled cable).
    seed : int
        Seed of the fault generator.
    """

    drop: float = setting(0.0, number(0.0, 1.0))
    corrupt_frames: float = setting(0.0, number(0.0, 1.0))
    corrupt_bytes: float = setting(0.0, number(0.0, 1.0))
    delay: float = setting(0.0, number(0.0, 1.0))
    delay_s: float = setting(0.0, number(0.0, 60.0))
    disconnect_after_s: float | None = setting(None, optional(number(0.0, lo_open=True), "never"))
    seed: int = setting(0, integer(0))

    def __post_init__(self) -> None:
        # the schema checks YAML values; these keep direct construction (the library) safe
        for name in ("drop", "corrupt_frames", "corrupt_bytes", "delay"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise InputError(f"faults.{name} is a fraction in [0, 1], got {v!r}")
        if not self.delay_s >= 0:
            raise InputError(f"faults.delay_s must be >= 0, got {self.delay_s!r}")
        d = self.disconnect_after_s
        if d is not None and not d >= 0:
            raise InputError(f"faults.disconnect_after_s must be >= 0 or None, got {d!r}")

    @property
    def enabled(self) -> bool:
        """Whether any fault is switched on."""
        return bool(
            self.drop
            or self.corrupt_frames
            or self.corrupt_bytes
            or (self.delay and self.delay_s)
            or self.disconnect_after_s is not None
        )


@dataclass(frozen=True)
class EmulatorConfig:
    """The device emulator of ``mbi emulate``.

    Attributes
    ----------
    watchdog_periods : float
        Device watchdog: zero the input after this many periods without a command.
    faults : FaultsConfig
    """

    watchdog_periods: float = setting(3.0, number(0.0, 1e6, lo_open=True))
    faults: FaultsConfig = section(FaultsConfig)


@dataclass(frozen=True)
class TrackingConfig:
    """Gains of the time-indexed PD trajectory tracker (``mbi imitate --controller
    tracking``), the baseline imitation is compared with.

    Attributes
    ----------
    kp : tuple of float or None
        Proportional gain per joint (input j drives position j), V per state unit.
    kd : tuple of float or None
        Derivative gain per joint, V per state-velocity unit. None: no tracker configured.
    """

    kp: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0), "numbers >= 0"), "no tracker")
    )
    kd: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0), "numbers >= 0"), "no tracker")
    )


def _ros_mapping(value: Any) -> dict | None:
    """``importer.ros``: checked by :func:`mbi_cli.config.ros_mapping.check_ros_mapping`."""
    from mbi_cli.errors import InputError
    from mbi_cli.schema import Invalid

    if value is None:
        return None
    from mbi_cli.config.ros_mapping import check_ros_mapping

    try:
        return check_ros_mapping(value)
    except InputError as exc:
        raise Invalid(str(exc)) from None


@dataclass(frozen=True)
class ImportConfig:
    """How ``mbi import`` reads other loggers' files (see :mod:`mbi_cli.io.importers`).

    Attributes
    ----------
    ros : dict or None
        ROS bags: the topic and message field of each state, e.g. ``{topics: [{topic:
        /joint_states, fields: {alpha: "position[0]", alpha_dot: "velocity[0]"}}]}``, and
        optionally ``stamp``, ``gap_s``, ``typestore``. None: bags cannot be imported.
    """

    # a plain mapping (as YAML writes it back); not hashed, so Config stays hashable
    ros: dict | None = field(default=None, hash=False, metadata={"check": _ros_mapping})


def _plant_schema(data: Any, path: tuple[str, ...], ctx: Context) -> type:
    return _spec_for(data, path, ctx).section


def _teacher_schema(data: Any, path: tuple[str, ...], ctx: Context) -> type:
    return ctx.plant_spec.teacher_section or TeacherConfig


def _spec_for(data: Any, path: tuple[str, ...], ctx: Context):
    from mbi_cli.core import registry

    kind = data.get("type", registry.DEFAULT_PLANT) if isinstance(data, dict) else None
    if not isinstance(kind, str):
        kind = registry.DEFAULT_PLANT if data is None else kind
    if not isinstance(kind, str):
        raise ctx.error((*path, "type"), f"expected a plant type name, {got(kind)}")
    try:
        return registry.get(kind)
    except ConfigError as exc:
        raise ctx.error((*path, "type"), str(exc)) from None


def _section_of(name: str) -> Any:
    f = {f.name: f for f in dataclasses.fields(Config)}.get(name)
    return f.metadata.get("section") if f is not None else None


def _default_plant_config() -> Config:
    return config_from_yaml_text("", source="<defaults>")


def _default(name: str) -> Any:
    return lambda: getattr(_default_plant_config(), name)


@dataclass(frozen=True)
class Config:
    """The whole configuration. Build it with :func:`load_config`; ``Config()`` = the
    defaults of the default plant (the paper's pendulum).

    ``source`` (the file it came from) is kept for messages and not compared.
    """

    system: SystemConfig = section(SystemConfig, default=_default("system"))
    plant: Any = section(object, default=_default("plant"), dispatch=_plant_schema)
    teacher: Any = section(TeacherConfig, default=_default("teacher"), dispatch=_teacher_schema)
    reference: ReferenceConfig = section(ReferenceConfig, default=_default("reference"))
    inverse: InverseConfig = section(InverseConfig, default=_default("inverse"))
    episode: EpisodeConfig = section(EpisodeConfig, default=_default("episode"))
    success: SuccessConfig = section(SuccessConfig, default=_default("success"))
    run: RunConfig = section(RunConfig)
    tracking: TrackingConfig = section(TrackingConfig)
    serial: SerialConfig = section(SerialConfig)
    emulator: EmulatorConfig = section(EmulatorConfig)
    importer: ImportConfig = section(ImportConfig)
    source: str = field(default="<defaults>", compare=False, repr=False)

    @property
    def plant_spec(self):
        """The :class:`~mbi_cli.core.registry.PlantSpec` of ``plant.type``."""
        from mbi_cli.core import registry

        return registry.get(self.plant.type)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict of the settings (lists, not tuples), without ``source``."""
        return to_plain(self)

    def to_yaml(self) -> str:
        """YAML text that :func:`config_from_yaml_text` reads back to an equal Config."""
        return yaml.dump(
            self.to_dict(), Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=100
        )


# -- YAML loading --------------------------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """Safe loader that reads 1e-6 as a float (YAML 1.1 wants 1.0e-6) and rejects
    duplicate keys (PyYAML would silently keep the last)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        try:
            return super().construct_yaml_int(node)
        except ValueError:  # Python's limit on converting long digit strings (4300 digits)
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f"an integer of {len(str(node.value))} characters, more digits than mbi reads "
                f"({sys.get_int_max_str_digits()})",
                node.start_mark,
            ) from None


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.yaml_implicit_resolvers = {
    k: [(tag, rx) for tag, rx in v if tag != "tag:yaml.org,2002:float"]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


class _Dumper(yaml.SafeDumper):
    pass


def reflow_yaml(text: str, width: int) -> str:
    """Config YAML laid out again for a terminal of ``width`` columns (the same data; flow
    lists and mappings broken over lines), or ``text`` as it is when it does not parse."""
    try:
        data = _load_yaml(text, "<yaml>")
    except ConfigError:
        return text
    # PyYAML's width is a target it may pass by one item: aim short, else one item a line
    out = yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=None,
                    width=max(20, width - 20))  # fmt: skip
    if max(map(len, out.splitlines()), default=0) > width:
        out = yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False)
    return out


def _depth(data: Any) -> int:
    """Nesting depth of mappings and lists (each shared YAML alias counted once)."""
    deepest, seen = 0, set()
    stack = [(data, 1)]
    while stack:
        node, level = stack.pop()
        if not isinstance(node, dict | list) or id(node) in seen:
            continue
        seen.add(id(node))
        deepest = max(deepest, level)
        if deepest > MAX_DEPTH:
            break
        children = node.values() if isinstance(node, dict) else node
        stack.extend((child, level + 1) for child in children)
    return deepest


def _load_yaml(text: str, source: str) -> Any:
    if len(text) > MAX_CONFIG_CHARS:
        raise ConfigError(
            f"{source}: {len(text)} characters, more than the {MAX_CONFIG_CHARS} a config may have"
        )
    try:
        data = yaml.load(text, Loader=_Loader)  # a SafeLoader subclass: no arbitrary objects
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{source}: invalid YAML{where}: {problem}") from None
    except RecursionError:  # PyYAML composes nested nodes recursively
        raise ConfigError(
            f"{source}: YAML nested too deeply (at most {MAX_DEPTH} levels of mappings/lists)"
        ) from None
    if _depth(data) > MAX_DEPTH:
        raise ConfigError(
            f"{source}: YAML nested too deeply (at most {MAX_DEPTH} levels of mappings/lists)"
        )
    return data


# -- validation across keys ----------------------------------------------------------------


def _resolve(cfg: Config, ctx: Context) -> Config:
    """Fill what defaults from other keys (units, names, weights) and check the layout."""
    sys_ = cfg.system
    n, m = sys_.n_state, len(sys_.u_low)
    if sys_.Ts is None:
        hint = ctx.plant_spec.sampling_hint
        why = hint(cfg) if hint is not None else None
        raise ctx.error(
            ("system", "Ts"), "required: the sampling period, s" + (f"; {why}" if why else "")
        )
    if n == 0:
        raise ctx.error(("system", "state_names"), "required: the names of the state dimensions")
    if m == 0:
        raise ctx.error(("system", "u_low"), "required: the lower limit of each input")
    sys_ = dataclasses.replace(
        sys_,
        units=sys_.units if sys_.units is not None else ("",) * n,
        periodic=sys_.periodic if sys_.periodic is not None else (False,) * n,
        input_names=sys_.input_names or tuple(f"u{i}" for i in range(m)),
        input_units=sys_.input_units if sys_.input_units is not None else ("",) * m,
    )
    ref, inv = cfg.reference, cfg.inverse
    if ref.weights is None:
        ref = dataclasses.replace(ref, weights=(1.0,) * n)
    if inv.weights is None:
        inv = dataclasses.replace(inv, weights=(1.0,) * (2 * n))
    return dataclasses.replace(cfg, system=sys_, reference=ref, inverse=inv)


def _validate(cfg: Config, ctx: Context) -> None:
    """Checks that relate several keys (lengths against the state dimension, ...)."""
    sys_ = cfg.system
    n, m = sys_.n_state, sys_.n_input

    def need(path: str, values: tuple, length: int, what: str) -> None:
        if len(values) != length:
            raise ctx.error(
                tuple(path.split(".")),
                f"expected {length} values ({what}), got {len(values)}",
            )

    if len(set(sys_.state_names)) != n:
        raise ctx.error(
            ("system", "state_names"), f"names must be distinct, got {list(sys_.state_names)}"
        )
    need("system.units", sys_.units, n, "one per state in system.state_names")
    need("system.periodic", sys_.periodic, n, "one per state in system.state_names")
    need("system.u_high", sys_.u_high, m, "one per input, as system.u_low")
    need("system.input_names", sys_.input_names, m, "one per input in system.u_low")
    need("system.input_units", sys_.input_units, m, "one per input in system.u_low")
    for i, (lo, hi) in enumerate(zip(sys_.u_low, sys_.u_high, strict=True)):
        if not lo < hi:
            raise ctx.error(
                ("system", "u_low"), f"item {i}: expected u_low < u_high, got {lo:g} >= {hi:g}"
            )
    spec = ctx.plant_spec
    if spec.validate is not None:  # the plant's layout first: its message says the most
        spec.validate(cfg, ctx)
    _validate_initial(cfg, ctx, need)
    _validate_success(cfg, ctx)
    _validate_preprocess(cfg, ctx, need)
    if cfg.reference.weights != "auto":
        need("reference.weights", cfg.reference.weights, n, "one per state")
    if cfg.inverse.weights != "auto":
        need("inverse.weights", cfg.inverse.weights, 2 * n,
             "one per state, then one per state change")  # fmt: skip
    if cfg.inverse.state_filter not in (None, "auto"):
        need("inverse.state_filter", cfg.inverse.state_filter, n, "one gain per state")
    if cfg.inverse.n_max < cfg.inverse.k:
        raise ctx.error(
            ("inverse", "n_max"), f"expected n_max >= k = {cfg.inverse.k}, got {cfg.inverse.n_max}"
        )
    ts = sys_.Ts
    if cfg.teacher.duration_s < 2 * ts:
        got_ = cfg.teacher.duration_s
        raise ctx.error(
            ("teacher", "duration_s"), f"expected at least 2 periods ({2 * ts:g} s), got {got_:g}"
        )
    if cfg.episode.duration_s < ts:
        got_ = cfg.episode.duration_s
        raise ctx.error(
            ("episode", "duration_s"), f"expected at least 1 period ({ts:g} s), got {got_:g}"
        )
    _check_steps(cfg, ctx)


def _validate_initial(cfg: Config, ctx: Context, need) -> None:
    init, names = cfg.episode.initial, cfg.system.state_names
    n = len(names)
    path = ("episode", "initial")
    if init.state is not None:
        need("episode.initial.state", init.state, n, "one per state")
    if init.spread is not None:
        need("episode.initial.spread", init.spread, n, "one per state")
    if init.kind == "box":
        if not init.box:
            raise ctx.error((*path, "box"), "expected state name: [low, high] for kind: box")
        for name, _ in init.box:
            if name not in names:
                raise ctx.error((*path, "box"), f"{name!r} is not a state ({', '.join(names)})")
    if init.kind == "list":
        if not init.states:
            raise ctx.error((*path, "states"), "expected a list of states for kind: list")
        for i, s in enumerate(init.states):
            if len(s) != n:
                raise ctx.error(
                    (*path, "states"),
                    f"item {i}: expected {n} values (one per state), got {len(s)}",
                )


def _validate_preprocess(cfg: Config, ctx: Context, need) -> None:
    """Names and lengths of ``reference.preprocess`` (pairings are checked when it runs)."""
    pre, names = cfg.reference.preprocess, cfg.system.state_names
    path = ("reference", "preprocess")
    for key, pairs in (("velocity_of", pre.velocity_of), ("accel_std", pre.accel_std)):
        for name, value in pairs or ():
            for n in (name, value) if key == "velocity_of" else (name,):
                if n not in names:
                    raise ctx.error((*path, key), f"{n!r} is not a state ({', '.join(names)})")
    if pre.noise_std is not None:
        need("reference.preprocess.noise_std", pre.noise_std, len(names), "one per state")
    if pre.mode == "explicit" and (pre.noise_std is None or pre.accel_std is None):
        missing = "noise_std" if pre.noise_std is None else "accel_std"
        raise ctx.error(
            (*path, missing),
            "required for mode: explicit (noise_std: one per state; accel_std: position "
            "name: acceleration std per period)",
        )


def _validate_success(cfg: Config, ctx: Context) -> None:
    suc = cfg.success
    if suc.goal == "terminated" and not ctx.plant_spec.terminates:
        raise ctx.error(
            ("success", "goal"),
            f"terminated: the {ctx.plant_spec.name} plant never ends an episode in a terminal "
            "state, so no episode could succeed; expected none (use kind: bands)",
        )
    _check_success(suc, cfg.system.state_names, ctx)


def _check_success(suc: SuccessConfig, names: Sequence[str], ctx: Context) -> None:
    if suc.kind == "bands":
        if not suc.bands:
            raise ctx.error(
                ("success", "bands"), "expected state name: [low, high] for kind: bands"
            )
        for name, _ in suc.bands:
            if name not in names:
                raise ctx.error(
                    ("success", "bands"), f"{name!r} is not a state ({', '.join(names)})"
                )


def _check_steps(cfg: Config, ctx: Context) -> None:
    """Bound the work a config asks for: samples per demo/episode and in all."""
    ts = cfg.system.Ts
    for part, duration in (
        ("teacher", cfg.teacher.duration_s),
        ("episode", cfg.episode.duration_s),
    ):
        steps = duration / ts
        if steps > MAX_STEPS:
            raise ctx.error(
                (part, "duration_s"),
                f"expected at most {MAX_STEPS:_} steps of system.Ts = {ts:g} s "
                f"({MAX_STEPS * ts:g} s), got {duration:g} s ({steps:.3g} steps)",
            )
    run_steps = cfg.run.episodes * (cfg.episode.duration_s / ts)
    if run_steps > MAX_TOTAL_STEPS:
        raise ctx.error(
            ("run", "episodes"),
            f"run.episodes episodes of episode.duration_s make {run_steps:.3g} control steps, "
            f"expected at most {MAX_TOTAL_STEPS:_}",
        )


def _shown(text: str) -> str:
    """An override as quoted in messages (a huge one shortened, so errors stay one line)."""
    return text if len(text) <= 80 else text[:77] + "..."


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """Parse ``"dotted.key=value"``; the value is read as a YAML scalar or list.

    Returns
    -------
    (key path, value)
        e.g. ``(("inverse", "gamma"), 0.95)`` for ``"inverse.gamma=0.95"``.
    """
    shown = _shown(text)
    key, sep, raw = text.partition("=")
    key = key.strip()
    parts = tuple(key.split("."))
    if not sep or not key or not all(re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", p) for p in parts):
        raise ConfigError(f"--set {shown}: expected dotted.key=value, e.g. inverse.gamma=0.95")
    if not raw.strip():
        raise ConfigError(f"--set {shown}: no value after '='; write null to unset a key")
    value = _load_yaml(raw, f"--set {shown}")
    if isinstance(value, dict):
        raise ConfigError(f"--set {shown}: expected a scalar or a list, got a mapping")
    return parts, value


def _apply_override(data: dict, parts: tuple[str, ...], value: Any, text: str) -> None:
    node = data
    for i, p in enumerate(parts[:-1]):
        child = node.get(p)
        if child is None:
            child = node[p] = {}
        elif not isinstance(child, dict):
            raise ConfigError(
                f"--set {_shown(text)}: {'.'.join(parts[: i + 1])} is a value, not a section"
            )
        node = child
    node[parts[-1]] = value


def _key_paths(data: Any, prefix: tuple[str, ...] = ()) -> set[tuple[str, ...]]:
    """Every key path of a YAML mapping (sections and their keys), e.g. ``("episode",
    "duration_s")``."""
    out: set[tuple[str, ...]] = set()
    if isinstance(data, dict):
        for key, value in data.items():
            path = (*prefix, str(key))
            out.add(path)
            if len(path) < MAX_DEPTH:
                out |= _key_paths(value, path)
    return out


def _merged(defaults: Any, data: Any, schema: Any) -> Any:
    """``data`` over ``defaults``, following ``schema``: sections merged key by key, every
    setting (a mapping-valued one too, e.g. ``success.bands``) replaced whole."""
    if data is None:
        return copy.deepcopy(defaults)
    if not (isinstance(defaults, Mapping) and isinstance(data, dict)):
        return data
    fields = {f.name: f for f in dataclasses.fields(schema)} if schema else {}
    out = {k: copy.deepcopy(v) for k, v in defaults.items()}
    for k, v in data.items():
        f = fields.get(k)
        if k in out and f is not None and "section" in f.metadata:
            sub = f.metadata["section"]
            out[k] = _merged(out[k], v, sub if dataclasses.is_dataclass(sub) else None)
        else:
            out[k] = v
    return out


def _plant_defaults(spec: Any, data: Mapping) -> Mapping:
    """The plant's defaults, their ``system`` completed from what the plant section names
    where the plant can read it (``PlantSpec.system_from``; never for a stored config)."""
    from mbi_cli.core.registry import probing_allowed

    if spec.system_from is None or not probing_allowed():
        return spec.defaults
    found = spec.system_from(data.get("plant"), data.get("system"))
    if not found:
        return spec.defaults
    return {**spec.defaults, "system": {**(spec.defaults.get("system") or {}), **found}}


def config_from_yaml_text(
    text: str, source: str = "<string>", overrides: Iterable[str] = ()
) -> Config:
    """Build a validated :class:`Config` from YAML text.

    Parameters
    ----------
    text : str
        The YAML document.
    source : str
        Name used in error messages (usually the file path).
    overrides : iterable of str
        ``"dotted.key=value"`` settings applied on top, validated like the file.
    """
    data = _load_yaml(text, source)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level: expected a mapping of sections, {got(data)}")
    origins: dict[tuple[str, ...], str] = {}
    for item in overrides:
        parts, value = parse_override(item)
        _apply_override(data, parts, value, item)
        origins[parts] = _shown(item)
    ctx = Context(source, origins, _key_paths(data))
    spec = _spec_for(data.get("plant"), ("plant",), ctx)
    ctx.plant_spec = spec
    schema = {"plant": spec.section, "teacher": spec.teacher_section or TeacherConfig}
    defaults = _plant_defaults(spec, data)
    data = {
        name: _merged(defaults.get(name), data.get(name), schema.get(name) or _section_of(name))
        for name in dict.fromkeys([*data, *defaults])  # file order first, for messages
    }
    for f in dataclasses.fields(Config):  # every section built here, none from a default
        if f.name != "source":
            data.setdefault(f.name, None)
    cfg = _resolve(build(Config, data, (), ctx), ctx)
    _validate(cfg, ctx)
    return dataclasses.replace(cfg, source=source)


def success_from_yaml_text(
    text: str, state_names: Sequence[str], source: str = "<string>", overrides: Iterable[str] = ()
) -> SuccessConfig:
    """The ``success`` section of a config on its own, the rest neither read nor validated.

    For judging a run whose stored config no longer validates (its plant is not installed,
    say) by a criterion the user gives on purpose: only ``success.*`` overrides are allowed,
    and the section must end up a whole criterion (``kind: bands`` with its bands), checked
    against ``state_names`` (the run's states).

    Raises
    ------
    ConfigError
        An override outside ``success``, a bad value, a band on an unknown state, or no
        criterion (``kind: none``) after the overrides.
    """
    data = _load_yaml(text, source) if text.strip() else {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level: expected a mapping of sections, {got(data)}")
    section = data.get("success")
    data = {"success": copy.deepcopy(section) if isinstance(section, dict) else section}
    origins: dict[tuple[str, ...], str] = {}
    for item in overrides:
        parts, value = parse_override(item)
        if parts[0] != "success":
            raise ConfigError(
                f"--set {_shown(item)}: only success.* keys can be set on a run whose own "
                "config does not validate"
            )
        _apply_override(data, parts, value, item)
        origins[parts] = _shown(item)
    ctx = Context(source, origins)
    suc = build(SuccessConfig, data.get("success"), ("success",), ctx)
    _check_success(suc, state_names, ctx)
    if suc.kind != "bands":
        raise ctx.error(
            ("success",),
            "no criterion to judge by: give a whole one, e.g. --set success.kind=bands "
            f"--set 'success.bands.{state_names[0]}=[-0.1, 0.1]' --set success.hold_s=1",
        )
    return suc


#: Where the configs that ship with mbi live (``mbi configs`` lists them).
PACKAGED_CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def packaged_configs() -> dict[str, Path]:
    """The configs that ship with mbi: name -> path (``pendulum`` -> .../pendulum.yaml)."""
    if not PACKAGED_CONFIGS.is_dir():
        return {}
    return {p.stem: p for p in sorted(PACKAGED_CONFIGS.glob("*.yaml"))}


def resolve_config_path(name: str | os.PathLike) -> Path:
    """A config file by path, or by the name of a packaged config (``pendulum``, ``edro``).

    Raises ConfigError when neither exists (the message lists the packaged names).
    """
    p = Path(name)
    if p.exists() or p.is_symlink():
        return p
    shipped = packaged_configs()
    key = p.name[:-5] if p.name.endswith(".yaml") else p.name
    if str(name) in (key, f"{key}.yaml", f"configs/{key}.yaml") and key in shipped:
        return shipped[key]
    names = ", ".join(shipped) or "none"
    raise ConfigError(
        f"{name}: cannot read the config file (no such file), nor is it the name of a packaged "
        f"config ({names})"
    )


def load_config(path: str | os.PathLike, overrides: Iterable[str] = ()) -> Config:
    """Read, validate and freeze a config file, with optional ``dotted.key=value`` overrides.

    ``path`` may also name a packaged config (``pendulum``; see :func:`packaged_configs`).

    Raises
    ------
    ConfigError
        The file cannot be read, is not valid YAML, or has an unknown key or a bad value;
        the message names the file (or override) and the key path.
    """
    source = str(path)
    p = resolve_config_path(path)
    try:
        st = os.stat(p)
        if not stat.S_ISREG(st.st_mode):  # a FIFO would hang the read
            raise ConfigError(f"{source}: not a regular file; a config is a YAML text file")
        if st.st_size > MAX_CONFIG_CHARS * 4:
            raise ConfigError(f"{source}: {st.st_size} bytes, too large for a config file")
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read the config file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{source}: not a UTF-8 text file") from None
    return config_from_yaml_text(text, source=source, overrides=overrides)
