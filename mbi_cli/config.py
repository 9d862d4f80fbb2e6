"""The configuration: YAML -> validated, typed, frozen dataclasses, one schema for every command.

Every key is optional and defaults to the paper's pendulum setting (Section V-A); an
unknown key, a value of the wrong type or out of range raises :class:`ConfigError` naming
the file (or the ``--set`` override) and the key path, e.g.::

    configs/pendulum.yaml: inverse.gamma: expected a number in (0, 1], got 'abc'
    --set inverse.kk=3: unknown key inverse.kk (expected one of: k, n_max, ...)

Sections: ``system`` (what is controlled: state and input layout, sampling period),
``plant`` (the simulator, chosen by ``plant.type``: ``pendulum`` or ``edro``, each with its
own keys), ``teacher`` (simulated demos; ``teacher.path`` is the EdRo hand's path and is
validated only for ``plant.type: edro``),
``reference`` (the reference model R), ``inverse`` (the online inverse model P^-1 and its
bootstrap), ``episode`` (length and initial states of imitation episodes), ``run``
(episode count and seed).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mbi_cli.errors import ConfigError, InputError
from mbi_cli.plants.edro import EdroParams, JointLimits, Obstacle, check_obstacle
from mbi_cli.plants.pendulum import PendulumParams

__all__ = [
    "PLANT_TYPES",
    "BootstrapConfig",
    "CirclePathConfig",
    "Config",
    "EdroPathConfig",
    "EdroPlantConfig",
    "EdroSensorConfig",
    "EpisodeConfig",
    "EpisodeInitialConfig",
    "InverseConfig",
    "PendulumPlantConfig",
    "ReferenceConfig",
    "RunConfig",
    "SensorConfig",
    "SystemConfig",
    "TeacherConfig",
    "TeacherInitialConfig",
    "TrackingConfig",
    "TiltedLoopConfig",
    "config_from_yaml_text",
    "load_config",
    "parse_override",
]

_PI = math.pi

# -- bounds ----------------------------------------------------------------------------------
# Values that are valid numbers but absurd would otherwise surface as MemoryError,
# OverflowError or a run without end; each has a bound and a message instead.

#: Largest magnitude of any number in a config unless a key has its own bounds.
MAX_MAGNITUDE = 1e9
#: Largest integer in a config unless a key has its own bounds (fits an int64).
MAX_INTEGER = 2**63 - 1
#: Most items in any list of a config.
MAX_LIST_ITEMS = 1000
#: Longest config text (file or stored in an mbi file), characters.
MAX_CONFIG_CHARS = 1 << 20
#: Deepest nesting of mappings and lists in a config document.
MAX_DEPTH = 20
#: Most samples in one demonstration or one imitation episode (duration_s / Ts).
MAX_STEPS = 10_000_000
#: Most control steps of a run over all episodes, and samples over all simulated demos.
MAX_TOTAL_STEPS = 10_000_000
#: Longest demonstration or episode, s (one day).
MAX_DURATION_S = 86_400.0
#: Largest inverse memory (inverse.n_max) and bootstrap length.
MAX_MEMORY = 10_000_000
#: Largest k of a model.
MAX_K = 100_000
#: Largest |input limit| (system.u_low, system.u_high).
MAX_INPUT = 1e6

# -- value checkers ------------------------------------------------------------------------
# Each checker takes the raw YAML value and returns the typed value, or raises _Invalid
# with the tail of the message ("expected ..., got ...").


class _Invalid(Exception):
    pass


Checker = Callable[[Any], Any]


def _got(value: Any) -> str:
    if isinstance(value, dict | list):
        return f"got {type(value).__name__}"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**30:
        return f"got an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return f"got {text}" if len(text) <= 60 else f"got {text[:57]}..."


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _number(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> Checker:
    if lo is not None and hi is not None:
        desc = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    elif lo is not None:
        desc = f"a number {'>' if lo_open else '>='} {lo:g}"
    else:
        desc = "a number"

    def check(value: Any) -> float:
        if not _is_number(value):
            raise _Invalid(f"expected {desc}, {_got(value)}")
        try:
            v = float(value)  # a huge YAML integer does not fit a float
        except OverflowError:
            v = math.inf
        if not math.isfinite(v):
            raise _Invalid(f"expected {desc}, {_got(value)}")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise _Invalid(f"expected {desc}, {_got(value)}")
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise _Invalid(f"expected {desc}, {_got(value)}")
        if abs(v) > MAX_MAGNITUDE:
            raise _Invalid(f"expected {desc} of magnitude at most {MAX_MAGNITUDE:g}, {_got(value)}")
        return v

    return check


def _integer(lo: int, hi: int = MAX_INTEGER) -> Checker:
    def check(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            raise _Invalid(f"expected an integer >= {lo}, {_got(value)}")
        if value > hi:
            raise _Invalid(f"expected an integer <= {hi}, {_got(value)}")
        return int(value)

    return check


def _boolean(value: Any) -> bool:
    if not isinstance(value, bool):
        raise _Invalid(f"expected true or false, {_got(value)}")
    return value


def _choice(*options: str) -> Checker:
    def check(value: Any) -> str:
        if value not in options:
            raise _Invalid(f"expected one of {', '.join(options)}, {_got(value)}")
        return value

    return check


def _text(value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _Invalid(f"expected a non-empty string, {_got(value)}")
    return value


def _optional(check: Checker, meaning: str) -> Checker:
    def opt(value: Any) -> Any:
        if value is None:
            return None
        try:
            return check(value)
        except _Invalid as exc:
            raise _Invalid(f"{exc} (or null for {meaning})") from None

    return opt


def _list_of(check: Checker, what: str, min_len: int = 1) -> Checker:
    def check_list(value: Any) -> tuple:
        if not isinstance(value, list) or len(value) < min_len:
            raise _Invalid(f"expected a list of {what} (at least {min_len}), {_got(value)}")
        if len(value) > MAX_LIST_ITEMS:
            raise _Invalid(
                f"expected a list of {what} (at most {MAX_LIST_ITEMS}), got {len(value)} items"
            )
        out = []
        for i, item in enumerate(value):
            try:
                out.append(check(item))
            except _Invalid as exc:
                raise _Invalid(f"item {i}: {exc}") from None
        return tuple(out)

    return check_list


def _interval(value: Any) -> tuple[float, float]:
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(_is_number(v) and math.isfinite(v) for v in value)
        or value[0] > value[1]
    ):
        raise _Invalid(f"expected [low, high], two numbers with low <= high, {_got(value)}")
    return (float(value[0]), float(value[1]))


def _vector(n: int, check: Checker, what: str) -> Checker:
    """Exactly ``n`` items, each passed through ``check``."""

    def check_vector(value: Any) -> tuple:
        if not isinstance(value, list) or len(value) != n:
            raise _Invalid(f"expected a list of {n} {what}, {_got(value)}")
        out = []
        for i, item in enumerate(value):
            try:
                out.append(check(item))
            except _Invalid as exc:
                raise _Invalid(f"item {i}: {exc}") from None
        return tuple(out)

    return check_vector


_OBSTACLE_KEYS = ("center", "half_size", "appear_at_s")


def _obstacles(value: Any) -> tuple[Obstacle, ...]:
    """A list of boxes ``{center: [x, y, z], half_size: [hx, hy, hz], appear_at_s: t}``."""
    if value is None:
        return ()
    if not isinstance(value, list):
        raise _Invalid(
            "expected a list of boxes {center: [x, y, z], half_size: [hx, hy, hz], "
            f"appear_at_s: t}}, {_got(value)}"
        )
    center = _vector(3, _number(), "numbers (m)")
    half = _vector(3, _number(0.0, lo_open=True), "numbers > 0 (m)")
    when = _number(0.0)
    out = []
    for i, item in enumerate(value):
        if not isinstance(item, dict):
            raise _Invalid(f"item {i}: expected a mapping with keys {', '.join(_OBSTACLE_KEYS)}")
        for key in item:
            if key not in _OBSTACLE_KEYS:
                raise _Invalid(
                    f"item {i}: unknown key {key!r} (expected one of: {', '.join(_OBSTACLE_KEYS)})"
                )
        for key in ("center", "half_size"):
            if key not in item:
                raise _Invalid(f"item {i}: missing key {key!r}")
        try:
            c = center(item["center"])
        except _Invalid as exc:
            raise _Invalid(f"item {i}: center: {exc}") from None
        try:
            h = half(item["half_size"])
        except _Invalid as exc:
            raise _Invalid(f"item {i}: half_size: {exc}") from None
        try:
            t = when(item.get("appear_at_s", 0.0))
        except _Invalid as exc:
            raise _Invalid(f"item {i}: appear_at_s: {exc}") from None
        out.append(Obstacle(center=c, half_size=h, appear_at_s=t))
    return tuple(out)


def _setting(default: Any, check: Checker) -> Any:
    """A leaf setting with its default and checker."""
    if isinstance(default, list | dict):
        raise TypeError("use a tuple or a section for non-scalar defaults")
    return field(default=default, metadata={"check": check})


def _section(cls: type) -> Any:
    """A nested section (a frozen dataclass) defaulting to its own defaults."""
    return field(default_factory=cls, metadata={"section": cls})


# -- schema --------------------------------------------------------------------------------


@dataclass(frozen=True)
class SystemConfig:
    """What is controlled: the layout of state and input and the sampling period.

    Attributes
    ----------
    name : {"pendulum", "edro"}
        The task.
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

    name: str = _setting("pendulum", _choice("pendulum", "edro"))
    Ts: float = _setting(0.03, _number(1e-4, 10.0))
    state_names: tuple[str, ...] = _setting(("alpha", "alpha_dot"), _list_of(_text, "names"))
    units: tuple[str, ...] = _setting(("rad", "rad/s"), _list_of(_text, "units"))
    periodic: tuple[bool, ...] = _setting((True, False), _list_of(_boolean, "true/false"))
    input_names: tuple[str, ...] = _setting(("u",), _list_of(_text, "names"))
    input_units: tuple[str, ...] = _setting(("V",), _list_of(_text, "units"))
    u_low: tuple[float, ...] = _setting(
        (-3.0,), _list_of(_number(-MAX_INPUT, MAX_INPUT), "numbers")
    )
    u_high: tuple[float, ...] = _setting(
        (3.0,), _list_of(_number(-MAX_INPUT, MAX_INPUT), "numbers")
    )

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
class SensorConfig:
    """Sensor model of a simulated plant (off by default: measured = true state).

    Attributes
    ----------
    noise_std : tuple of float, length n_state
        Standard deviation of additive Gaussian noise per state dimension (0 = none).
    encoder_counts : int or None
        Angle encoder resolution in counts per revolution; None = no quantisation.
    """

    noise_std: tuple[float, ...] = _setting((0.0, 0.0), _list_of(_number(0.0), "numbers >= 0"))
    encoder_counts: int | None = _setting(None, _optional(_integer(1, 2**31), "no quantisation"))


@dataclass(frozen=True)
class PendulumParamsConfig:
    """Schema of ``plant.params`` for the pendulum (converted to :class:`PendulumParams`)."""

    J: float = _setting(1.91e-4, _number(0.0, lo_open=True))
    m: float = _setting(0.055, _number(0.0, lo_open=True))
    g: float = _setting(9.81, _number(0.0, lo_open=True))
    l: float = _setting(0.042, _number(0.0, lo_open=True))  # noqa: E741
    b: float = _setting(3e-6, _number(0.0))
    K: float = _setting(0.0536, _number(0.0, lo_open=True))
    R: float = _setting(9.5, _number(0.0, lo_open=True))


@dataclass(frozen=True)
class PendulumPlantConfig:
    """The simulated pendulum (``plant.type: pendulum``).

    Attributes
    ----------
    type : "pendulum"
        Discriminator of the plant section (other plant types will add their own).
    params : PendulumParams
        Physical parameters (J kg m^2, m kg, g m/s^2, l m, b N m s/rad, K N m/A, R ohm).
    substeps : int
        RK4 steps per sampling period.
    sensor : SensorConfig
    """

    type: str = _setting("pendulum", _choice("pendulum"))
    params: PendulumParams = field(
        default_factory=PendulumParams, metadata={"section": PendulumParamsConfig}
    )
    substeps: int = _setting(5, _integer(1, 10_000))
    sensor: SensorConfig = _section(SensorConfig)


@dataclass(frozen=True)
class EdroParamsConfig:
    """Schema of ``plant.params`` for the EdRo arm (converted to :class:`EdroParams`).

    All are assumptions (the paper gives none); see :class:`EdroParams` for the meaning.
    """

    shoulder_height: float = _setting(0.12, _number(0.0))
    upper_arm_length: float = _setting(0.30, _number(0.0, lo_open=True))
    upper_arm_mass: float = _setting(0.40, _number(0.0, lo_open=True))
    upper_arm_radius: float = _setting(0.02, _number(0.0, lo_open=True))
    forearm_length: float = _setting(0.25, _number(0.0, lo_open=True))
    forearm_mass: float = _setting(0.25, _number(0.0, lo_open=True))
    forearm_radius: float = _setting(0.015, _number(0.0, lo_open=True))
    base_inertia: float = _setting(5e-3, _number(0.0, lo_open=True))
    gear_ratio: float = _setting(100.0, _number(0.0, lo_open=True))
    R: float = _setting(2.2, _number(0.0, lo_open=True))
    K: float = _setting(0.0115, _number(0.0, lo_open=True))
    rotor_inertia: float = _setting(1e-6, _number(0.0, lo_open=True))
    friction: float = _setting(1e-3, _number(0.0))
    g: float = _setting(9.81, _number(0.0, lo_open=True))


@dataclass(frozen=True)
class EdroSensorConfig:
    """The EdRo arm's encoders (velocities are always differenced measured angles).

    Attributes
    ----------
    encoder_counts : int or None
        Counts per joint revolution; None = no quantisation.
    noise_std : tuple of 3 floats
        Standard deviation of additive Gaussian noise on alpha, delta, phi, rad (0 = none).
    """

    encoder_counts: int | None = _setting(None, _optional(_integer(1, 2**31), "no quantisation"))
    noise_std: tuple[float, ...] = _setting((0.0, 0.0, 0.0), _list_of(_number(0.0), "numbers >= 0"))


@dataclass(frozen=True)
class JointLimitsConfig:
    """Schema of ``plant.joint_limits`` (converted to :class:`JointLimits`), rad."""

    alpha: tuple[float, float] = _setting((-2.5, 2.5), _interval)
    delta: tuple[float, float] = _setting((-1.5, 1.5), _interval)
    phi: tuple[float, float] = _setting((-2.5, 1.3), _interval)


@dataclass(frozen=True)
class EdroPlantConfig:
    """The simulated EdRo arm (``plant.type: edro``; MuJoCo, see :mod:`mbi_cli.plants.edro`).

    Attributes
    ----------
    type : "edro"
    params : EdroParams
        Geometry, masses, motors (assumptions).
    substeps : int
        RK4 steps per sampling period (10 at Ts = 0.05 s: 5 ms).
    sensor : EdroSensorConfig
    joint_limits : JointLimits
        Joint ranges, rad; demonstrations must stay within them.
    joint_stops : bool
        Whether the simulated joints have mechanical stops at the limits.
    obstacles : tuple of Obstacle
        Boxes (center, half_size m; appear_at_s s into each episode); each must lie within
        the arm's reach.
    """

    type: str = _setting("edro", _choice("edro"))
    params: EdroParams = field(default_factory=EdroParams, metadata={"section": EdroParamsConfig})
    substeps: int = _setting(10, _integer(1, 10_000))
    sensor: EdroSensorConfig = _section(EdroSensorConfig)
    joint_limits: JointLimits = field(
        default_factory=JointLimits, metadata={"section": JointLimitsConfig}
    )
    joint_stops: bool = _setting(True, _boolean)
    obstacles: tuple[Obstacle, ...] = _setting((), _obstacles)


# Plant sections by ``plant.type``.
PLANT_TYPES: dict[str, type] = {"pendulum": PendulumPlantConfig, "edro": EdroPlantConfig}
PlantConfig = PendulumPlantConfig | EdroPlantConfig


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

    alpha_spread: float = _setting(0.2, _number(0.0))
    alpha_dot_spread: float = _setting(0.3, _number(0.0))


@dataclass(frozen=True)
class TiltedLoopConfig:
    """An ellipse in a tilted plane (``teacher.path.tilted_loop``).

    Attributes
    ----------
    center : (float, float, float)
        Centre, m (world frame: z up, the arm faces +x at alpha = 0).
    radii : (float, float)
        Semi-axes, m: sideways (along y) and forward (along x tilted up by tilt_deg).
    tilt_deg : float
        Tilt of the forward axis above the horizontal, degrees.
    """

    center: tuple[float, float, float] = _setting(
        (0.28, 0.0, 0.30), _vector(3, _number(), "numbers (m)")
    )
    radii: tuple[float, float] = _setting(
        (0.12, 0.10), _vector(2, _number(0.0, lo_open=True), "numbers > 0 (m)")
    )
    tilt_deg: float = _setting(30.0, _number(-90.0, 90.0))


@dataclass(frozen=True)
class CirclePathConfig:
    """A horizontal circle (``teacher.path.circle``).

    Attributes
    ----------
    center : (float, float, float)
        Centre, m.
    radius : float
        Radius, m.
    """

    center: tuple[float, float, float] = _setting(
        (0.30, 0.0, 0.25), _vector(3, _number(), "numbers (m)")
    )
    radius: float = _setting(0.08, _number(0.0, lo_open=True))


@dataclass(frozen=True)
class EdroPathConfig:
    """The EdRo teacher's hand path (``teacher.path``; used only for ``plant.type: edro``).

    Attributes
    ----------
    kind : {"tilted_loop", "circle"}
        Which of the two geometries below the hand follows.
    loops : float
        Times around the path in ``teacher.duration_s`` (a whole number closes the demo).
    ramp_s : float
        The hand's smooth speed-up from rest, s.
    elbow : {"up", "down"}
        Inverse-kinematics branch.
    tilted_loop : TiltedLoopConfig
    circle : CirclePathConfig
    """

    kind: str = _setting("tilted_loop", _choice("tilted_loop", "circle"))
    loops: float = _setting(3.0, _number(0.0, lo_open=True))
    ramp_s: float = _setting(0.5, _number(0.0))
    elbow: str = _setting("up", _choice("up", "down"))
    tilted_loop: TiltedLoopConfig = _section(TiltedLoopConfig)
    circle: CirclePathConfig = _section(CirclePathConfig)


@dataclass(frozen=True)
class TeacherConfig:
    """The simulated demonstrator (stands in for the hand; records states only).

    Attributes
    ----------
    n_per_direction : int
        Pendulum: demos per direction (clockwise and counter-clockwise), at most 1000.
    duration_s : float
        Length of each demo, s (floor(duration_s / Ts) transitions); for the EdRo arm the
        length of its one demonstration (10 s in the paper). At most one day and
        ``MAX_STEPS`` samples.
    seed : int
        Seed of the start states and sensor noise.
    initial : TeacherInitialConfig
        Pendulum: start states.
    path : EdroPathConfig
        EdRo arm: the hand's path.
    """

    n_per_direction: int = _setting(5, _integer(1, 1000))
    duration_s: float = _setting(2.0, _number(0.0, MAX_DURATION_S, lo_open=True))
    seed: int = _setting(0, _integer(0))
    initial: TeacherInitialConfig = _section(TeacherInitialConfig)
    path: EdroPathConfig = _section(EdroPathConfig)


@dataclass(frozen=True)
class ReferenceConfig:
    """The reference model R: LLR over the demonstrated transitions (static memory).

    Attributes
    ----------
    k : int
        Nearest neighbours per local fit.
    weights : tuple of float, length n_state
        Weights (> 0) of the weighted L1 metric over the state.
    guard : bool
        Extrapolation guard: evaluate the local model at the query clamped to the
        neighbours' bounding box.
    ridge : float
        Relative ridge on the local slopes, in [0, 1).
    rcond : float
        Dependence tolerance of the local fit, in [0, 1): an input direction that is, within
        it, a combination of the others among the neighbours gets slope 0.
    """

    k: int = _setting(10, _integer(1, MAX_K))
    weights: tuple[float, ...] = _setting(
        (1.0, 0.1), _list_of(_number(0.0, lo_open=True), "numbers > 0")
    )
    guard: bool = _setting(False, _boolean)
    ridge: float = _setting(1e-12, _number(0.0, 1.0, hi_open=True))
    rcond: float = _setting(1e-6, _number(0.0, 1.0, hi_open=True))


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

    rule: str = _setting("random", _choice("random"))
    steps: int | None = _setting(None, _optional(_integer(1, MAX_MEMORY), "inverse.k"))
    seed: int = _setting(0, _integer(0))
    amplitude: float = _setting(1.0, _number(0.0, 1.0, lo_open=True))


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
    weights : tuple of float, length 2 n_state
        Weights (> 0) of the L1 metric over [state, state change].
    adjust : bool
        Sample adjustment (Section III-B).
    guard : bool
        Extrapolation guard (see ``reference.guard``).
    ridge : float
        Relative ridge on the local slopes, in [0, 1).
    rcond : float
        Dependence tolerance of the local fit, in [0, 1): an input direction that is, within
        it, a combination of the others among the neighbours gets slope 0.
    replace : {"relevance", "oldest"}
        Which sample leaves a full memory: the least relevant (the paper) or the oldest.
    bootstrap : BootstrapConfig
    """

    k: int = _setting(15, _integer(1, MAX_K))
    n_max: int = _setting(1000, _integer(1, MAX_MEMORY))
    gamma: float = _setting(0.9, _number(0.0, 1.0, lo_open=True))
    weights: tuple[float, ...] = _setting(
        (1.0, 0.1, 1.0, 0.1), _list_of(_number(0.0, lo_open=True), "numbers > 0")
    )
    adjust: bool = _setting(True, _boolean)
    guard: bool = _setting(False, _boolean)
    ridge: float = _setting(1e-12, _number(0.0, 1.0, hi_open=True))
    rcond: float = _setting(1e-6, _number(0.0, 1.0, hi_open=True))
    replace: str = _setting("relevance", _choice("relevance", "oldest"))
    bootstrap: BootstrapConfig = _section(BootstrapConfig)

    @property
    def bootstrap_steps(self) -> int:
        """Bootstrap steps with the default resolved (``bootstrap.steps`` or ``k``)."""
        return self.k if self.bootstrap.steps is None else self.bootstrap.steps


@dataclass(frozen=True)
class EpisodeInitialConfig:
    """True initial state of each imitation episode.

    Attributes
    ----------
    kind : {"hanging", "uniform", "demo_start", "state"}
        Pendulum: hanging-down rest, or uniform over the boxes below. EdRo arm:
        ``demo_start`` (at rest at the first demonstrated joint angles, i.e. the teacher
        path's start) or ``state`` (the state below); both plus a uniform ``spread``.
    alpha : (float, float)
        Pendulum: range of alpha for ``uniform``, rad.
    alpha_dot : (float, float)
        Pendulum: range of alpha_dot for ``uniform``, rad/s.
    state : tuple of n_state floats or None
        EdRo arm: the initial state for ``kind: state``.
    spread : tuple of n_state floats or None
        EdRo arm: half-widths of a uniform offset added to the initial state (None = none).
    """

    kind: str = _setting("hanging", _choice("hanging", "uniform", "demo_start", "state"))
    alpha: tuple[float, float] = _setting((-_PI, _PI), _interval)
    alpha_dot: tuple[float, float] = _setting((-10.0, 10.0), _interval)
    state: tuple[float, ...] | None = _setting(
        None, _optional(_list_of(_number(), "numbers"), "none")
    )
    spread: tuple[float, ...] | None = _setting(
        None, _optional(_list_of(_number(0.0), "numbers >= 0"), "no spread")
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

    duration_s: float = _setting(4.0, _number(0.0, MAX_DURATION_S, lo_open=True))
    initial: EpisodeInitialConfig = _section(EpisodeInitialConfig)


@dataclass(frozen=True)
class RunConfig:
    """A run of Algorithm 3 over several episodes, the inverse memory carried across.

    Attributes
    ----------
    episodes : int
    seed : int
        Seed of the initial states.
    """

    episodes: int = _setting(10, _integer(1, 100_000))
    seed: int = _setting(0, _integer(0))


@dataclass(frozen=True)
class CalibrationConfig:
    """EdRo legacy protocol calibration (see ``docs/protocols.md``); defaults are assumptions.

    Attributes
    ----------
    offsets, gains : 7 numbers each: joint value = (raw reading + offset) * gain
    joint_channels : sensor channel (0-6) of base, shoulder, elbow
    actuator_channels : actuator (0-5) of base, shoulder, elbow
    supply_voltage : V of a full-scale command (normalised command = u / supply_voltage)
    command_limit : largest |normalised command| sent, in (0, 1]
    """

    offsets: tuple[float, ...] = _setting((-32768.0,) * 7, _list_of(_number(), "7 numbers"))
    gains: tuple[float, ...] = _setting((1e-4,) * 7, _list_of(_number(), "7 numbers"))
    joint_channels: tuple[int, ...] = _setting((0, 1, 2), _list_of(_integer(0), "channels"))
    actuator_channels: tuple[int, ...] = _setting((0, 1, 2), _list_of(_integer(0), "channels"))
    supply_voltage: float = _setting(12.0, _number(0.0, lo_open=True))
    command_limit: float = _setting(1.0, _number(0.0, 1.0, lo_open=True))


@dataclass(frozen=True)
class SerialConfig:
    """A rig over a serial port (``--plant serial:PORT``); see ``docs/protocols.md``.

    Attributes
    ----------
    port : str or None
        The rig's port (any pyserial URL, e.g. ``/dev/ttyUSB0``): commands use it when no
        ``--plant`` is given; None: the simulator.
    protocol : {"auto", "mbi-line", "edro-legacy"}
        ``auto``: edro-legacy for ``system.name: edro``, mbi-line otherwise.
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

    port: str | None = _setting(None, _optional(_text, "the simulator"))
    protocol: str = _setting("auto", _choice("auto", "mbi-line", "edro-legacy"))
    baudrate: int = _setting(115200, _integer(1, 100_000_000))
    timeout_s: float | None = _setting(
        None, _optional(_number(0.0, 3600.0, lo_open=True), "the driver's default")
    )
    hello_retries: int = _setting(5, _integer(1, 1000))
    reset: str = _setting("rst", _choice("rst", "none"))
    reset_pause_s: float = _setting(0.0, _number(0.0, 3600.0))
    calibration: CalibrationConfig = _section(CalibrationConfig)

    def resolved_protocol(self, system_name: str) -> str:
        """The protocol to use for a system (``auto`` resolved)."""
        if self.protocol != "auto":
            return self.protocol
        return "edro-legacy" if system_name == "edro" else "mbi-line"


@dataclass(frozen=True)
class FaultsConfig:
    """Faults the device emulator injects (seeded); fractions in [0, 1]."""

    drop: float = _setting(0.0, _number(0.0, 1.0))
    corrupt_frames: float = _setting(0.0, _number(0.0, 1.0))
    corrupt_bytes: float = _setting(0.0, _number(0.0, 1.0))
    delay: float = _setting(0.0, _number(0.0, 1.0))
    delay_s: float = _setting(0.0, _number(0.0, 60.0))
    disconnect_after_s: float | None = _setting(
        None, _optional(_number(0.0, lo_open=True), "never")
    )
    seed: int = _setting(0, _integer(0))


@dataclass(frozen=True)
class EmulatorConfig:
    """The device emulator of ``mbi emulate``.

    Attributes
    ----------
    watchdog_periods : float
        Device watchdog: zero the input after this many periods without a command.
    faults : FaultsConfig
    """

    watchdog_periods: float = _setting(3.0, _number(0.0, 1e6, lo_open=True))
    faults: FaultsConfig = _section(FaultsConfig)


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

    kp: tuple[float, ...] | None = _setting(
        None, _optional(_list_of(_number(0.0), "numbers >= 0"), "no tracker")
    )
    kd: tuple[float, ...] | None = _setting(
        None, _optional(_list_of(_number(0.0), "numbers >= 0"), "no tracker")
    )


def _ros_mapping(value: Any) -> dict | None:
    """``importer.ros``: checked by :func:`mbi_cli.io.importers.check_ros_mapping`."""
    if value is None:
        return None
    from mbi_cli.io.importers import check_ros_mapping  # the mapping's schema lives there

    try:
        return check_ros_mapping(value)
    except InputError as exc:
        raise _Invalid(str(exc)) from None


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


@dataclass(frozen=True)
class Config:
    """The whole configuration. Build it with :func:`load_config`; ``Config()`` = defaults.

    ``source`` (the file it came from) is kept for messages and not compared.
    """

    system: SystemConfig = _section(SystemConfig)
    plant: PlantConfig = _section(PendulumPlantConfig)
    teacher: TeacherConfig = _section(TeacherConfig)
    reference: ReferenceConfig = _section(ReferenceConfig)
    inverse: InverseConfig = _section(InverseConfig)
    episode: EpisodeConfig = _section(EpisodeConfig)
    run: RunConfig = _section(RunConfig)
    tracking: TrackingConfig = _section(TrackingConfig)
    serial: SerialConfig = _section(SerialConfig)
    emulator: EmulatorConfig = _section(EmulatorConfig)
    importer: ImportConfig = _section(ImportConfig)
    source: str = field(default="<defaults>", compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict of the settings (lists, not tuples), without ``source``."""
        return _to_plain(self)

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


# -- building and validation ---------------------------------------------------------------


class _Context:
    """Where values came from, so errors name the file or the override that set them."""

    def __init__(self, source: str, overrides: Mapping[tuple[str, ...], str]) -> None:
        self.source = source
        self.overrides = dict(overrides)

    def origin(self, path: tuple[str, ...]) -> str:
        best: tuple[str, ...] | None = None
        for opath in self.overrides:
            n = min(len(opath), len(path))
            if opath[:n] == path[:n] and (best is None or len(opath) > len(best)):
                best = opath
        return f"--set {self.overrides[best]}" if best is not None else self.source

    def error(self, path: tuple[str, ...], message: str) -> ConfigError:
        return ConfigError(f"{self.origin(path)}: {'.'.join(path)}: {message}")

    def unknown(self, path: tuple[str, ...], known: Iterable[str]) -> ConfigError:
        return ConfigError(
            f"{self.origin(path)}: unknown key {'.'.join(path)} "
            f"(expected one of: {', '.join(known)})"
        )


def _build(cls: type, data: Any, path: tuple[str, ...], ctx: _Context) -> Any:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        where = ".".join(path) if path else "top level"
        raise ConfigError(f"{ctx.origin(path)}: {where}: expected a mapping of keys, {_got(data)}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    for key in data:
        if key not in fields:
            raise ctx.unknown((*path, str(key)), fields)
    values = {}
    for name, f in fields.items():
        if name not in data:
            continue
        sub = (*path, name)
        if "section" in f.metadata:
            section_cls = f.metadata["section"]
            if path == () and name == "plant":
                section_cls = _plant_class(data[name], sub, ctx)
            values[name] = _build(section_cls, data[name], sub, ctx)
        else:
            try:
                values[name] = f.metadata["check"](data[name])
            except _Invalid as exc:
                raise ctx.error(sub, str(exc)) from None
    if cls is PendulumParamsConfig:
        return PendulumParams(**values)
    if cls is EdroParamsConfig:
        return EdroParams(**values)
    if cls is JointLimitsConfig:
        try:
            return JointLimits(**values)
        except InputError as exc:
            raise ctx.error(path, str(exc)) from None
    return cls(**values)


def _plant_class(data: Any, path: tuple[str, ...], ctx: _Context) -> type:
    kind = data.get("type", "pendulum") if isinstance(data, dict) else "pendulum"
    if kind not in PLANT_TYPES:
        raise ctx.error((*path, "type"), f"expected one of {', '.join(PLANT_TYPES)}, {_got(kind)}")
    return PLANT_TYPES[kind]


def _validate(cfg: Config, ctx: _Context) -> None:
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

    plant = cfg.plant
    init = cfg.episode.initial
    if plant.type == "pendulum":
        if (n, m) != (2, 1):
            raise ctx.error(
                ("plant", "type"),
                f"the pendulum has 2 states and 1 input, but system declares {n} and {m}",
            )
        need("plant.sensor.noise_std", plant.sensor.noise_std, n, "one per state")
        if init.kind not in ("hanging", "uniform"):
            raise ctx.error(
                ("episode", "initial", "kind"),
                f"expected hanging or uniform for the pendulum, got {init.kind!r}",
            )
    elif plant.type == "edro":
        _validate_edro(cfg, ctx, need)

    need("reference.weights", cfg.reference.weights, n, "one per state")
    need("inverse.weights", cfg.inverse.weights, 2 * n, "one per state, then one per state change")
    if cfg.inverse.n_max < cfg.inverse.k:
        raise ctx.error(
            ("inverse", "n_max"), f"expected n_max >= k = {cfg.inverse.k}, got {cfg.inverse.n_max}"
        )
    ts = sys_.Ts
    if cfg.teacher.duration_s < 2 * ts:
        got = cfg.teacher.duration_s
        raise ctx.error(
            ("teacher", "duration_s"), f"expected at least 2 periods ({2 * ts:g} s), got {got:g}"
        )
    if cfg.episode.duration_s < ts:
        got = cfg.episode.duration_s
        raise ctx.error(
            ("episode", "duration_s"), f"expected at least 1 period ({ts:g} s), got {got:g}"
        )
    _check_steps(cfg, ctx)


def _check_steps(cfg: Config, ctx: _Context) -> None:
    """Bound the work a config asks for: samples per demo/episode and in all."""
    ts = cfg.system.Ts
    for section, duration in (
        ("teacher", cfg.teacher.duration_s),
        ("episode", cfg.episode.duration_s),
    ):
        steps = duration / ts
        if steps > MAX_STEPS:
            raise ctx.error(
                (section, "duration_s"),
                f"expected at most {MAX_STEPS:_} steps of system.Ts = {ts:g} s "
                f"({MAX_STEPS * ts:g} s), got {duration:g} s ({steps:.3g} steps)",
            )
    demo_samples = 2 * cfg.teacher.n_per_direction * (cfg.teacher.duration_s / ts + 1)
    if demo_samples > MAX_TOTAL_STEPS:
        raise ctx.error(
            ("teacher", "n_per_direction"),
            f"2 x n_per_direction demos of teacher.duration_s make {demo_samples:.3g} samples, "
            f"expected at most {MAX_TOTAL_STEPS:_}",
        )
    run_steps = cfg.run.episodes * (cfg.episode.duration_s / ts)
    if run_steps > MAX_TOTAL_STEPS:
        raise ctx.error(
            ("run", "episodes"),
            f"run.episodes episodes of episode.duration_s make {run_steps:.3g} control steps, "
            f"expected at most {MAX_TOTAL_STEPS:_}",
        )


def _validate_edro(cfg: Config, ctx: _Context, need: Callable[..., None]) -> None:
    """Checks of an ``edro`` config: layout, sensor, obstacles, teacher path, start."""
    sys_, plant, init = cfg.system, cfg.plant, cfg.episode.initial
    n, m = sys_.n_state, sys_.n_input
    if (n, m) != (6, 3):
        raise ctx.error(
            ("plant", "type"),
            f"the EdRo arm has 6 states [alpha, alpha_dot, delta, delta_dot, phi, phi_dot] and "
            f"3 inputs, but system declares {n} and {m}",
        )
    if sys_.name != "edro":
        raise ctx.error(("system", "name"), f"expected edro for plant.type edro, got {sys_.name!r}")
    if any(sys_.periodic):
        raise ctx.error(
            ("system", "periodic"),
            "the EdRo joint angles are not periodic (the joints have limits inside (-pi, pi)); "
            "expected all false",
        )
    need("plant.sensor.noise_std", plant.sensor.noise_std, 3, "one per joint angle, rad")
    for i, obstacle in enumerate(plant.obstacles):
        try:
            check_obstacle(obstacle, plant.params, f"item {i}")
        except InputError as exc:
            raise ctx.error(("plant", "obstacles"), str(exc)) from None
    if init.kind not in ("demo_start", "state"):
        raise ctx.error(
            ("episode", "initial", "kind"),
            f"expected demo_start or state for the EdRo arm, got {init.kind!r}",
        )
    if init.kind == "state":
        if init.state is None:
            raise ctx.error(("episode", "initial", "state"), "expected 6 numbers for kind: state")
        need("episode.initial.state", init.state, 6, "one per state")
    if init.spread is not None:
        need("episode.initial.spread", init.spread, 6, "one per state")
    path = cfg.teacher.path
    if path.ramp_s >= 2 * cfg.teacher.duration_s:
        raise ctx.error(
            ("teacher", "path", "ramp_s"),
            f"expected less than twice teacher.duration_s ({2 * cfg.teacher.duration_s:g} s), "
            f"got {path.ramp_s:g}",
        )
    # The demonstration must be feasible: within reach and the joint limits, no jumps.
    from mbi_cli.teachers.edro import edro_path_from_config, record_edro_demos

    try:
        record_edro_demos(
            plant.params,
            sys_.Ts,
            edro_path_from_config(cfg),
            duration=cfg.teacher.duration_s,
            loops=path.loops,
            ramp_s=path.ramp_s,
            elbow=path.elbow,  # type: ignore[arg-type]
            joint_limits=plant.joint_limits,
        )
    except InputError as exc:
        raise ctx.error(("teacher", "path", path.kind), str(exc)) from None


def _to_plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: _to_plain(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if f.name != "source"
        }
    if isinstance(obj, tuple | list):
        return [_to_plain(v) for v in obj]
    return obj


# -- public API ----------------------------------------------------------------------------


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
        raise ConfigError(f"{source}: top level: expected a mapping of sections, {_got(data)}")
    origins: dict[tuple[str, ...], str] = {}
    for item in overrides:
        parts, value = parse_override(item)
        _apply_override(data, parts, value, item)
        origins[parts] = _shown(item)
    ctx = _Context(source, origins)
    cfg = _build(Config, data, (), ctx)
    _validate(cfg, ctx)
    return dataclasses.replace(cfg, source=source)


def load_config(path: str | Path, overrides: Iterable[str] = ()) -> Config:
    """Read, validate and freeze a config file, with optional ``dotted.key=value`` overrides.

    Raises
    ------
    ConfigError
        The file cannot be read, is not valid YAML, or has an unknown key or a bad value;
        the message names the file (or override) and the key path.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read the config file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{source}: not a UTF-8 text file") from None
    return config_from_yaml_text(text, source=source, overrides=overrides)
