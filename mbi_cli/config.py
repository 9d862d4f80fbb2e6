"""The configuration: YAML -> validated, typed, frozen dataclasses, one schema for every command.

Every key is optional and defaults to the paper's pendulum setting (Section V-A); an
unknown key, a value of the wrong type or out of range raises :class:`ConfigError` naming
the file (or the ``--set`` override) and the key path, e.g.::

    configs/pendulum.yaml: inverse.gamma: expected a number in (0, 1], got 'abc'
    --set inverse.kk=3: unknown key inverse.kk (expected one of: k, n_max, ...)

Sections: ``system`` (what is controlled: state and input layout, sampling period),
``plant`` (the simulator, chosen by ``plant.type``), ``teacher`` (simulated demos),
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

from mbi_cli.errors import ConfigError
from mbi_cli.plants.pendulum import PendulumParams

__all__ = [
    "BootstrapConfig",
    "Config",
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
    "config_from_yaml_text",
    "load_config",
    "parse_override",
]

_PI = math.pi

# -- value checkers ------------------------------------------------------------------------
# Each checker takes the raw YAML value and returns the typed value, or raises _Invalid
# with the tail of the message ("expected ..., got ...").


class _Invalid(Exception):
    pass


Checker = Callable[[Any], Any]


def _got(value: Any) -> str:
    return f"got {value!r}" if not isinstance(value, dict | list) else f"got {type(value).__name__}"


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
        if not _is_number(value) or not math.isfinite(value):
            raise _Invalid(f"expected {desc}, {_got(value)}")
        v = float(value)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise _Invalid(f"expected {desc}, {_got(value)}")
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise _Invalid(f"expected {desc}, {_got(value)}")
        return v

    return check


def _integer(lo: int) -> Checker:
    def check(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            raise _Invalid(f"expected an integer >= {lo}, {_got(value)}")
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
        Sampling period, s (> 0).
    state_names, units : tuple of str, length n_state
        Names and units of the state dimensions.
    periodic : tuple of bool, length n_state
        Which state dimensions are angles in [-pi, pi) (distances wrap there).
    input_names, input_units : tuple of str, length n_input
    u_low, u_high : tuple of float, length n_input
        Input limits (u_low < u_high).
    """

    name: str = _setting("pendulum", _choice("pendulum", "edro"))
    Ts: float = _setting(0.03, _number(0.0, lo_open=True))
    state_names: tuple[str, ...] = _setting(("alpha", "alpha_dot"), _list_of(_text, "names"))
    units: tuple[str, ...] = _setting(("rad", "rad/s"), _list_of(_text, "units"))
    periodic: tuple[bool, ...] = _setting((True, False), _list_of(_boolean, "true/false"))
    input_names: tuple[str, ...] = _setting(("u",), _list_of(_text, "names"))
    input_units: tuple[str, ...] = _setting(("V",), _list_of(_text, "units"))
    u_low: tuple[float, ...] = _setting((-3.0,), _list_of(_number(), "numbers"))
    u_high: tuple[float, ...] = _setting((3.0,), _list_of(_number(), "numbers"))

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
    encoder_counts: int | None = _setting(None, _optional(_integer(1), "no quantisation"))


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
    substeps: int = _setting(5, _integer(1))
    sensor: SensorConfig = _section(SensorConfig)


# Plant sections by ``plant.type``; an ``edro`` entry joins here.
PLANT_TYPES: dict[str, type] = {"pendulum": PendulumPlantConfig}
PlantConfig = PendulumPlantConfig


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
class TeacherConfig:
    """The simulated demonstrator (stands in for the hand; records states only).

    Attributes
    ----------
    n_per_direction : int
        Demos per direction (clockwise and counter-clockwise).
    duration_s : float
        Length of each demo, s (floor(duration_s / Ts) transitions).
    seed : int
        Seed of the start states and sensor noise.
    initial : TeacherInitialConfig
    """

    n_per_direction: int = _setting(5, _integer(1))
    duration_s: float = _setting(2.0, _number(0.0, lo_open=True))
    seed: int = _setting(0, _integer(0))
    initial: TeacherInitialConfig = _section(TeacherInitialConfig)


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

    k: int = _setting(10, _integer(1))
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
    """

    rule: str = _setting("random", _choice("random"))
    steps: int | None = _setting(None, _optional(_integer(1), "inverse.k"))
    seed: int = _setting(0, _integer(0))


@dataclass(frozen=True)
class InverseConfig:
    """The inverse model P^-1: online LLR from [s_t, wrap(s_t+1 - s_t)] to u_t.

    Attributes
    ----------
    k : int
        Nearest neighbours per local fit.
    n_max : int
        Memory size (>= k); beyond it the least relevant sample is removed.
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

    k: int = _setting(15, _integer(1))
    n_max: int = _setting(1000, _integer(1))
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
    kind : {"hanging", "uniform"}
        Hanging-down rest, or uniform over the boxes below.
    alpha : (float, float)
        Range of alpha for ``uniform``, rad.
    alpha_dot : (float, float)
        Range of alpha_dot for ``uniform``, rad/s.
    """

    kind: str = _setting("hanging", _choice("hanging", "uniform"))
    alpha: tuple[float, float] = _setting((-_PI, _PI), _interval)
    alpha_dot: tuple[float, float] = _setting((-10.0, 10.0), _interval)


@dataclass(frozen=True)
class EpisodeConfig:
    """One imitation episode (the plant knows nothing of episode length).

    Attributes
    ----------
    duration_s : float
        Episode length, s.
    initial : EpisodeInitialConfig
    """

    duration_s: float = _setting(4.0, _number(0.0, lo_open=True))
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

    episodes: int = _setting(10, _integer(1))
    seed: int = _setting(0, _integer(0))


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


def _load_yaml(text: str, source: str) -> Any:
    try:
        return yaml.load(text, Loader=_Loader)  # a SafeLoader subclass: no arbitrary objects
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{source}: invalid YAML{where}: {problem}") from None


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
    if plant.type == "pendulum" and (n, m) != (2, 1):
        raise ctx.error(
            ("plant", "type"),
            f"the pendulum has 2 states and 1 input, but system declares {n} and {m}",
        )
    need("plant.sensor.noise_std", plant.sensor.noise_std, n, "one per state")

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


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """Parse ``"dotted.key=value"``; the value is read as a YAML scalar or list.

    Returns
    -------
    (key path, value)
        e.g. ``(("inverse", "gamma"), 0.95)`` for ``"inverse.gamma=0.95"``.
    """
    key, sep, raw = text.partition("=")
    key = key.strip()
    parts = tuple(key.split("."))
    if not sep or not key or not all(re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", p) for p in parts):
        raise ConfigError(f"--set {text}: expected dotted.key=value, e.g. inverse.gamma=0.95")
    if not raw.strip():
        raise ConfigError(f"--set {text}: no value after '='; write null to unset a key")
    value = _load_yaml(raw, f"--set {text}")
    if isinstance(value, dict):
        raise ConfigError(f"--set {text}: expected a scalar or a list, got a mapping")
    return parts, value


def _apply_override(data: dict, parts: tuple[str, ...], value: Any, text: str) -> None:
    node = data
    for i, p in enumerate(parts[:-1]):
        child = node.get(p)
        if child is None:
            child = node[p] = {}
        elif not isinstance(child, dict):
            raise ConfigError(f"--set {text}: {'.'.join(parts[: i + 1])} is a value, not a section")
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
        origins[parts] = item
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
