"""Any Gymnasium environment with a Box action space as an mbi plant (``plant.type:
gymnasium``): config section, validation against the environment, the Plant wrapper and two
scripted demonstrators.

Gymnasium is an optional extra (``pip install 'mbi-cli[gym]'``): this module imports it only
inside functions, so importing it (or listing plant types) works without it, and a config
that uses it without Gymnasium installed is a ConfigError that says how to install it.

The config (``configs/gym-pendulum.yaml`` is a complete example)::

    system:                          # optional: read from the environment (see below)
      Ts: 0.05                       # must equal the environment's dt
      state_names: [theta, theta_dot]
      periodic: [true, false]
      u_low: [-2.0]                  # within the action space (checked)
      u_high: [2.0]
    plant:
      type: gymnasium
      env_id: Pendulum-v1            # a registered id (no "module:" prefix)
      make_kwargs: {g: 10.0}         # keyword arguments of gymnasium.make
      observation:                   # state name -> how it is read from the observation
        theta: {atan2: [1, 0]}       # atan2(obs[1], obs[0]) = atan2(sin, cos)
        theta_dot: {column: 2}       # obs[2] (a bare integer means the same)
      set_state:
        kind: auto                   # auto | unwrapped_state | mujoco
        state: [theta, theta_dot]    # unwrapped_state: what env.unwrapped.state holds
    teacher:
      kind: pendulum_swing_up        # or lqr
      n_demos: 10
      duration_s: 5.0
      start: {state: [3.14159, 0.0], spread: [0.2, 0.3]}

Semantics:

- **System from the environment.** What the config's ``system`` leaves out is read from the
  environment (:func:`system_from_env`): ``Ts`` = its ``dt``, ``u_low``/``u_high`` = its
  action space's bounds, ``name`` = its id and, unless ``system.state_names`` is given, the
  states = the ``observation`` mapping's keys (``obs0``, ``obs1``, ... for ``observation:
  null``), periodic where read with ``atan2``. An environment without ``dt`` leaves
  ``system.Ts`` required (the error says so). A config stored in a file is read as written.
- **State.** Each state is one observation column or ``atan2`` of two (an angle from its
  sine and cosine, in (-pi, pi]: declare it ``periodic`` unless it never reaches pi, as a
  joint with limits inside (-pi, pi)). Periodic states are wrapped into [-pi, pi).
  ``observation: null`` reads state i from column i.
- **Initial states.** ``reset(state=s)`` resets the environment (seeded when asked), then
  puts it in ``s``: classic control through ``env.unwrapped.state`` (the array its ``step``
  integrates), MuJoCo through ``env.unwrapped.set_state(qpos, qvel)``. ``set_state.state`` /
  ``qpos`` / ``qvel`` say what each entry of those arrays is: a state name, a number, or null
  (left as the environment's reset drew it); null lists default to the states in order when
  the lengths agree. Every state must be set by some entry. An environment that exposes
  neither is refused when the config is loaded (mbi starts every demonstration and episode
  in a given state). The observation is then recomputed by the environment's ``_get_obs``
  (``_get_ob``; for classic control without one, the state array itself, as CartPole's and
  MountainCar's observation is).
- **Inputs** are clipped to ``[system.u_low, system.u_high]``, which validation requires to
  lie within the action space (so the input the loop learns is the one applied);
  ``info["saturated"]`` says when clipping happened.
- **Episode end.** ``step`` returns ``info["terminated"]``, ``info["truncated"]`` and
  ``info["done"]`` (either of them). The imitation loop ends an episode after a step with
  ``done`` (its transition is still learned); stepping on raises PlantError until
  ``reset``; the run log records how each episode ended (``EpisodeLog.end``: terminated,
  truncated, duration). A terminated episode (e.g. the pole fell) is judged by the success
  bands like any other: it fails when its last states are outside them. For a
  goal-reaching task, whose environment terminates at the goal (MountainCarContinuous-v0),
  ``success.goal: terminated`` makes a terminated episode a success at the time it
  terminated (a truncated one is not). Validation refuses an ``episode.duration_s``
  longer than the environment's time limit (raise it with ``make_kwargs.max_episode_steps``),
  so truncation does not cut episodes short unnoticed; a demo ends early where the
  environment ends it. ``episode.duration_s`` and ``teacher.duration_s`` are required:
  the core's defaults are a pendulum's seconds, an arbitrary number of steps here.
- **Ts** is the environment's ``dt`` where it has one (validation checks ``system.Ts``
  against it); otherwise one ``step`` simply is one period ``system.Ts``, which the config
  must then state (nothing can check it: the environment's own velocities are per step).

Teachers (``teacher.kind``), acting on the true simulator (they are the hand):

- ``lqr``: discrete LQR around ``teacher.target`` (zero input), the model linearised by
  central finite differences of the environment's own step through ``set_state``; for
  regulation tasks (balancing, reaching a pose) from ``teacher.start`` plus a spread.
- ``pendulum_swing_up``: Pendulum-v1 (the classic-control ``PendulumEnv``): energy pumping at
  the torque limit from the environment's g, m, l, then the LQR above within
  ``switch_angle`` of upright. Demos alternate the sense of the first push.
- ``pump``: full input along the motion, ``u = u_max sign(velocity)`` with ``velocity`` the
  state ``teacher.velocity`` names (default: the last state): it pumps energy into any
  oscillating system whose input pushes that state -- the textbook way up
  MountainCarContinuous-v0's hill. At rest it pushes the way demos alternate. No model,
  no LQR.
- ``policy``: a policy you have, replayed: ``teacher.policy`` names a function
  ``"file.py:name"`` (a path, relative to the current directory) or ``"package.module:name"``
  that takes the environment's own observation (as a trained RL policy does, e.g.
  ``lambda obs: model.predict(obs, deterministic=True)[0]`` of Stable-Baselines3) and
  returns the action (n_input values, clipped to the limits).
"""

from __future__ import annotations

import difflib
import functools
import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mbi_cli.config import TeacherConfig
from mbi_cli.core.angles import wrap_angle, wrapped_diff
from mbi_cli.core.registry import PlantSpec, import_target, register
from mbi_cli.errors import ConfigError, InputError, PlantError
from mbi_cli.plants.swing_up import EnergyPump
from mbi_cli.schema import (
    MAX_LIST_ITEMS,
    MAX_TOTAL_STEPS,
    Invalid,
    NamedValues,
    choice,
    got,
    integer,
    is_number,
    list_of,
    number,
    optional,
    section,
    setting,
    text,
)

if TYPE_CHECKING:
    from mbi_cli.config import Config
    from mbi_cli.core.demo import Demo
    from mbi_cli.schema import Context

__all__ = [
    "SPEC",
    "EnvInfo",
    "GymnasiumMissing",
    "GymPlant",
    "GymPlantConfig",
    "GymSetStateConfig",
    "GymTeacherConfig",
    "lqr_gain",
    "probe_env",
]

INSTALL_HINT = "pip install 'mbi-cli[gym]'"

# -- schema checkers -------------------------------------------------------------------------

# A registered id such as "Pendulum-v1" or "ALE/Pong-v5". Gymnasium's "module:Env-v0" form
# imports an arbitrary module, and a config also arrives inside run logs: refused.
_ENV_ID = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_./-]*")


def _env_id(value: Any) -> str:
    if not isinstance(value, str) or not _ENV_ID.fullmatch(value) or len(value) > 200:
        raise Invalid(
            f"expected a registered Gymnasium id such as Pendulum-v1 (letters, digits, "
            f"_ . / -; no 'module:' prefix), {got(value)}"
        )
    return value


def _kwarg_value(value: Any, depth: int = 0) -> Any:
    """A YAML value for ``gymnasium.make``: scalars, lists (kept as tuples) and mappings
    (kept as NamedValues), so the config stays hashable and writes back as it was read."""
    if value is None or isinstance(value, bool | str) or is_number(value):
        return value
    if depth >= 4:
        raise Invalid("nested too deeply (at most 4 levels)")
    if isinstance(value, list):
        if len(value) > MAX_LIST_ITEMS:
            raise Invalid(f"expected at most {MAX_LIST_ITEMS} items, got {len(value)}")
        return tuple(_kwarg_value(v, depth + 1) for v in value)
    if isinstance(value, dict):
        return _kwargs(value, depth + 1)
    raise Invalid(f"expected a number, string, boolean, null, list or mapping, {got(value)}")


def _kwargs(value: Any, depth: int = 0) -> NamedValues:
    if value is None and depth == 0:  # null: none
        return NamedValues()
    if not isinstance(value, dict):
        raise Invalid(f"expected a mapping of keyword arguments, {got(value)}")
    if len(value) > MAX_LIST_ITEMS:
        raise Invalid(f"expected at most {MAX_LIST_ITEMS} entries, got {len(value)}")
    out = []
    for key, item in value.items():
        if not isinstance(key, str) or not key.isidentifier():
            raise Invalid(f"expected keyword names as keys, {got(key)}")
        try:
            out.append((key, _kwarg_value(item, depth)))
        except Invalid as exc:
            raise Invalid(f"{key}: {exc}") from None
    return NamedValues(out)


def _plain(value: Any) -> Any:
    """A checked ``make_kwargs`` value as gymnasium.make takes it (NamedValues -> dict)."""
    if isinstance(value, NamedValues):
        return {k: _plain(v) for k, v in value}
    if isinstance(value, tuple):
        return tuple(_plain(v) for v in value)
    return value


_COLUMN = integer(0, 1_000_000)


def _observation_entry(value: Any) -> NamedValues:
    """``{column: i}`` (or a bare ``i``) or ``{atan2: [i_sin, i_cos]}``, as NamedValues."""
    if isinstance(value, int) and not isinstance(value, bool):
        value = {"column": value}
    if not isinstance(value, dict) or len(value) != 1:
        raise Invalid(
            "expected {column: i} (or i) or {atan2: [sin_column, cos_column]}, " + got(value)
        )
    ((kind, arg),) = value.items()
    if kind == "column":
        return NamedValues([("column", _COLUMN(arg))])
    if kind == "atan2":
        if not isinstance(arg, list) or len(arg) != 2:
            raise Invalid(f"atan2: expected [sin_column, cos_column], {got(arg)}")
        return NamedValues([("atan2", (_COLUMN(arg[0]), _COLUMN(arg[1])))])
    raise Invalid(f"unknown kind {kind!r} (expected column or atan2)")


def _observation(value: Any) -> NamedValues:
    if not isinstance(value, dict) or not value:
        raise Invalid(
            f"expected a mapping state name -> {{column: i}} or {{atan2: ...}}, {got(value)}"
        )
    out = []
    for key, item in value.items():
        if not isinstance(key, str) or not key:
            raise Invalid(f"expected state names as keys, {got(key)}")
        try:
            out.append((key, _observation_entry(item)))
        except Invalid as exc:
            raise Invalid(f"{key}: {exc}") from None
    return NamedValues(out)


def _set_entry(value: Any) -> str | float | None:
    """One entry of an environment state array: a state name, a number, or null."""
    if value is None or (isinstance(value, str) and value):
        return value
    if is_number(value) and math.isfinite(value):
        return float(value)
    raise Invalid(f"expected a state name, a number or null, {got(value)}")


_SET_LIST = optional(list_of(_set_entry, "state names, numbers or nulls"), "the states in order")


# -- schema ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class GymSetStateConfig:
    """How ``reset(state=...)`` puts the environment in a state (``plant.set_state``).

    Attributes
    ----------
    kind : {"auto", "unwrapped_state", "mujoco"}
        ``unwrapped_state``: assign ``env.unwrapped.state`` (classic control). ``mujoco``:
        ``env.unwrapped.set_state(qpos, qvel)``. ``auto``: mujoco for a MuJoCo environment,
        else unwrapped_state where the environment has a ``state`` array.
    state : tuple of (str, float or None), or None
        unwrapped_state: each entry of ``env.unwrapped.state``: a state name, a constant, or
        null (as reset drew it). None: the states in order.
    qpos, qvel : tuple of (str, float or None), or None
        mujoco: each entry of ``qpos`` (length nq) and ``qvel`` (length nv), as ``state``.
        Both None: the states in order are qpos then qvel.
    """

    kind: str = setting("auto", choice("auto", "unwrapped_state", "mujoco"))
    state: tuple | None = setting(None, _SET_LIST)
    qpos: tuple | None = setting(None, _SET_LIST)
    qvel: tuple | None = setting(None, _SET_LIST)


@dataclass(frozen=True)
class GymPlantConfig:
    """A Gymnasium environment (``plant.type: gymnasium``).

    Attributes
    ----------
    type : "gymnasium"
    env_id : str or None
        Registered id, e.g. ``Pendulum-v1``, ``InvertedPendulum-v5`` (required).
    make_kwargs : NamedValues
        Keyword arguments of ``gymnasium.make`` (e.g. ``g``, ``reset_noise_scale``,
        ``max_episode_steps``); null: none.
    observation : NamedValues or None
        State name -> ``{column: i}`` or ``{atan2: [sin_i, cos_i]}``, one per state; None:
        state i is column i.
    set_state : GymSetStateConfig
    """

    type: str = setting("gymnasium", choice("gymnasium"))
    env_id: str | None = setting(None, optional(_env_id, "none (required)"))
    make_kwargs: NamedValues = setting(NamedValues(), _kwargs)
    observation: NamedValues | None = setting(None, optional(_observation, "column i = state i"))
    set_state: GymSetStateConfig = section(GymSetStateConfig)


@dataclass(frozen=True)
class GymTeacherStartConfig:
    """Start states of the scripted demos: ``state`` plus a uniform offset.

    Attributes
    ----------
    state : tuple of n_state floats or None
        Centre (None: zeros); periodic states are wrapped after the offset.
    spread : tuple of n_state floats or None
        Half-widths of the uniform offset per state (None: none).
    """

    state: tuple[float, ...] | None = setting(None, optional(list_of(number(), "numbers"), "zeros"))
    spread: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0), "numbers >= 0"), "no spread")
    )


@dataclass(frozen=True)
class GymTeacherConfig(TeacherConfig):
    """The scripted demonstrator of a Gymnasium environment (``teacher``).

    Attributes
    ----------
    duration_s, seed : see :class:`~mbi_cli.config.TeacherConfig`
        ``seed`` seeds the start offsets and the environment's resets.
    kind : {"lqr", "pendulum_swing_up", "pump", "policy"}
        See the module docstring.
    n_demos : int
        Number of demonstrations.
    start : GymTeacherStartConfig
    target : tuple of n_state floats or None
        State the LQR regulates to (None: zeros); it should be an equilibrium under zero
        input.
    q : tuple of n_state floats or None
        Diagonal LQR state weights (None: 1 each).
    r : tuple of n_input floats or None
        Diagonal LQR input weights (None: 1 each).
    fd_step : float
        Step of the finite differences that linearise the environment, in state and input
        units.
    switch_angle : float
        pendulum_swing_up: the LQR acts within this angle of upright, rad.
    energy_gain : float
        pendulum_swing_up: torque per unit of energy error ((rad/s)^2), before clipping to
        the limits (large: bang-bang pumping until the upright energy is reached).
    velocity : str or None
        pump: the state whose sign sets the push (None: the last state).
    policy : str or None
        policy: ``"file.py:function"`` or ``"package.module:function"``, observation ->
        action (required for that kind).
    """

    kind: str = setting("lqr", choice("lqr", "pendulum_swing_up", "pump", "policy"))
    n_demos: int = setting(10, integer(1, 10_000))
    start: GymTeacherStartConfig = section(GymTeacherStartConfig)
    target: tuple[float, ...] | None = setting(
        None, optional(list_of(number(), "numbers"), "zeros")
    )
    q: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0), "numbers >= 0"), "1 each")
    )
    r: tuple[float, ...] | None = setting(
        None, optional(list_of(number(0.0, lo_open=True), "numbers > 0"), "1 each")
    )
    fd_step: float = setting(1e-3, number(1e-9, 1.0))
    switch_angle: float = setting(0.5, number(0.0, math.pi, lo_open=True))
    energy_gain: float = setting(10.0, number(0.0, lo_open=True))
    velocity: str | None = setting(None, optional(text, "the last state"))
    policy: str | None = setting(None, optional(text, "none"))


# -- the environment -------------------------------------------------------------------------


class GymnasiumMissing(ConfigError):
    """Gymnasium is not installed."""


def _gymnasium() -> Any:
    try:
        import gymnasium
    except ImportError:
        raise GymnasiumMissing(
            f"Gymnasium is not installed; plant.type gymnasium needs it: {INSTALL_HINT}"
        ) from None
    return gymnasium


def _make_env(env_id: str, make_kwargs: NamedValues) -> Any:
    """``gymnasium.make(env_id, **make_kwargs)``; any failure is a ConfigError naming it."""
    gym = _gymnasium()
    if env_id not in gym.registry:
        close = difflib.get_close_matches(env_id, list(gym.registry), n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ConfigError(f"{env_id!r} is not a registered Gymnasium environment{hint}")
    try:
        return gym.make(env_id, **_plain(make_kwargs))
    except ImportError as exc:  # e.g. a MuJoCo environment without imageio
        raise ConfigError(f"cannot make {env_id}: {exc} ({INSTALL_HINT})") from None
    except Exception as exc:  # noqa: BLE001 - any failure of third-party code: say which
        raise ConfigError(f"cannot make {env_id}: {type(exc).__name__}: {exc}") from None


def _is_mujoco(unwrapped: Any) -> bool:
    return all(hasattr(unwrapped, a) for a in ("set_state", "model", "data"))


def _observe_unwrapped(unwrapped: Any) -> np.ndarray:
    """The observation of the environment's current state (after setting it)."""
    for name in ("_get_obs", "_get_ob"):
        fn = getattr(unwrapped, name, None)
        if callable(fn):
            return np.asarray(fn(), dtype=float)
    return np.asarray(unwrapped.state, dtype=float)  # CartPole, MountainCar: obs = state


@dataclass(frozen=True)
class EnvInfo:
    """What validation needs to know of an environment (probed once per id and kwargs).

    Attributes
    ----------
    env_id : str
    action_space : str
        Its repr, e.g. ``Box(-2.0, 2.0, (1,), float32)``.
    box : bool
        Whether the action space is a 1-D Box.
    action_low, action_high : tuple of float, length n_input
        Action bounds (empty unless ``box``).
    obs_dim : int or None
        Length of the (flat Box) observation; None when it is not one.
    dt : float or None
        The environment's ``unwrapped.dt`` (s), if it has one.
    max_episode_steps : int or None
        Its TimeLimit.
    setters : tuple of str
        The ways its state can be set ("mujoco", "unwrapped_state").
    state_len, nq, nv : int or None
        Lengths of ``unwrapped.state`` and of MuJoCo's qpos and qvel.
    pendulum : bool
        Whether it is the classic-control pendulum (g, m, l, max_torque, 2 states).
    """

    env_id: str
    action_space: str
    box: bool
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    obs_dim: int | None
    dt: float | None
    max_episode_steps: int | None
    setters: tuple[str, ...]
    state_len: int | None
    nq: int | None
    nv: int | None
    pendulum: bool


def _time_limit(env: Any) -> int | None:
    gym = _gymnasium()
    w = env
    while isinstance(w, gym.Wrapper):
        if isinstance(w, gym.wrappers.TimeLimit):
            return int(w._max_episode_steps)
        w = w.env
    return None


@functools.lru_cache(maxsize=32)
def probe_env(env_id: str, make_kwargs: NamedValues = NamedValues()) -> EnvInfo:  # noqa: B008
    """Make the environment once, reset it, and describe it (cached).

    Raises
    ------
    ConfigError
        Gymnasium is missing, the id is unknown, or making or resetting it failed.
    """
    gym = _gymnasium()
    env = _make_env(env_id, make_kwargs)
    try:
        try:
            obs, _ = env.reset(seed=0)
        except Exception as exc:  # noqa: BLE001 - third-party code
            raise ConfigError(f"cannot reset {env_id}: {type(exc).__name__}: {exc}") from None
        u = env.unwrapped
        space = env.action_space
        box = isinstance(space, gym.spaces.Box) and len(space.shape) == 1
        obs_space = env.observation_space
        obs_dim = None
        if isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1:
            obs_dim = int(obs_space.shape[0])
        dt = getattr(u, "dt", None)
        dt = float(dt) if is_number(dt) and dt > 0 else None
        setters, state_len, nq, nv = [], None, None, None
        if _is_mujoco(u):
            setters.append("mujoco")
            nq, nv = int(u.model.nq), int(u.model.nv)
        state = getattr(u, "state", None)
        if state is not None and not _is_mujoco(u):
            arr = np.asarray(state)
            if arr.ndim == 1 and np.issubdtype(arr.dtype, np.number):
                state_len = int(arr.size)
                observable = any(callable(getattr(u, n, None)) for n in ("_get_obs", "_get_ob"))
                if observable or (obs_dim == state_len and np.allclose(obs, arr)):
                    setters.append("unwrapped_state")
        pendulum = state_len == 2 and all(
            is_number(getattr(u, a, None)) for a in ("g", "m", "l", "max_torque")
        )
        return EnvInfo(
            env_id=env_id,
            action_space=repr(space),
            box=box,
            action_low=tuple(float(v) for v in space.low) if box else (),
            action_high=tuple(float(v) for v in space.high) if box else (),
            obs_dim=obs_dim,
            dt=dt,
            max_episode_steps=_time_limit(env),
            setters=tuple(setters),
            state_len=state_len,
            nq=nq,
            nv=nv,
            pendulum=pendulum,
        )
    finally:
        env.close()


# -- state <-> environment ------------------------------------------------------------------


def _resolve_setter(cfg: Config, info: EnvInfo) -> tuple[str, tuple[tuple, ...]]:
    """The set_state kind and its entry lists (nulls in the config resolved), or ConfigError
    (a bare message; the caller adds the key path)."""
    s, names = cfg.plant.set_state, cfg.system.state_names
    kind = s.kind
    if kind == "auto":
        if not info.setters:
            raise _PathError(
                ("plant", "set_state", "kind"),
                f"{info.env_id} exposes neither env.unwrapped.state nor "
                "env.unwrapped.set_state(qpos, qvel), so its episodes cannot start in a given "
                "state, which mbi needs for every demonstration and episode",
            )
        kind = info.setters[0]
    elif kind not in info.setters:
        what = "set_state(qpos, qvel) (not a MuJoCo environment)"
        if kind == "unwrapped_state":
            what = "a numeric env.unwrapped.state array whose observation it can recompute"
        raise _PathError(("plant", "set_state", "kind"), f"{info.env_id} has no {what}")
    n = len(names)
    unused = ("qpos", "qvel") if kind == "unwrapped_state" else ("state",)
    for key in unused:
        if getattr(s, key) is not None:
            raise _PathError(
                ("plant", "set_state", key), f"not used by kind {kind}; expected null or none"
            )
    if kind == "unwrapped_state":
        lists = {"state": (s.state, info.state_len)}
        if s.state is None:
            if info.state_len != n:
                raise _PathError(
                    ("plant", "set_state", "state"),
                    f"required: {info.env_id}'s unwrapped.state has {info.state_len} entries, "
                    f"the system {n} states; say what each entry is (a state name, a number "
                    "or null)",
                )
            lists["state"] = (names, info.state_len)
    else:
        lists = {"qpos": (s.qpos, info.nq), "qvel": (s.qvel, info.nv)}
        if s.qpos is None and s.qvel is None:
            if info.nq + info.nv != n:
                raise _PathError(
                    ("plant", "set_state", "qpos"),
                    f"required: {info.env_id} has nq = {info.nq} positions and nv = {info.nv} "
                    f"velocities, the system {n} states; say what each entry of qpos and "
                    "qvel is (a state name, a number or null)",
                )
            lists = {"qpos": (names[: info.nq], info.nq), "qvel": (names[info.nq :], info.nv)}
        else:
            for key, (entries, _) in lists.items():
                if entries is None:
                    raise _PathError(("plant", "set_state", key), "required with the other list")
    covered = set()
    for key, (entries, length) in lists.items():
        path = ("plant", "set_state", key)
        if len(entries) != length:
            raise _PathError(
                path, f"expected {length} entries ({info.env_id}'s {key}), got {len(entries)}"
            )
        for i, e in enumerate(entries):
            if isinstance(e, str):
                if e not in names:
                    raise _PathError(path, f"item {i}: {e!r} is not a state ({', '.join(names)})")
                covered.add(e)
    missing = [name for name in names if name not in covered]
    if missing:
        keys = " / ".join(f"plant.set_state.{k}" for k in lists)
        raise _PathError(
            ("plant", "set_state", next(iter(lists))),
            f"states {missing} are set by no entry of {keys}, so episodes could not start "
            "where they are asked to",
        )
    return kind, tuple(tuple(entries) for entries, _ in lists.values())


class _PathError(Exception):
    def __init__(self, path: tuple[str, ...], message: str) -> None:
        super().__init__(message)
        self.path, self.message = path, message


class _Setter:
    """Puts the environment in a state: ``targets`` are the entry lists of the arrays
    (``state``; or ``qpos``, ``qvel``), each entry a state index, a constant or None."""

    def __init__(self, kind: str, lists: tuple[tuple, ...], names: tuple[str, ...]) -> None:
        self.kind = kind
        index = {n: j for j, n in enumerate(names)}
        self.lists = [
            [(i, index[e] if isinstance(e, str) else None, e) for i, e in enumerate(entries)]
            for entries in lists
        ]

    @staticmethod
    def _fill(current: np.ndarray, entries: list, state: np.ndarray) -> np.ndarray:
        out = np.array(current, dtype=float, copy=True)
        for i, j, e in entries:
            if j is not None:
                out[i] = state[j]
            elif e is not None:
                out[i] = e
        return out

    def apply(self, unwrapped: Any, state: np.ndarray) -> np.ndarray:
        """Set ``state`` (n_state,); return the observation the environment now gives."""
        if self.kind == "mujoco":
            qpos = self._fill(unwrapped.data.qpos, self.lists[0], state)
            qvel = self._fill(unwrapped.data.qvel, self.lists[1], state)
            unwrapped.set_state(qpos, qvel)
        else:
            unwrapped.state = self._fill(unwrapped.state, self.lists[0], state)
        return _observe_unwrapped(unwrapped)


class GymPlant:
    """A Gymnasium environment as a Plant: states from its observations, inputs clipped.

    Parameters
    ----------
    env : gymnasium.Env
        Made by ``gymnasium.make`` (wrappers included: its TimeLimit truncates).
    state_names, units : sequence of str, length n_state
    periodic : sequence of bool, length n_state
    input_names, input_units : sequence of str, length n_input
    Ts : float
        Sampling period, s (the environment's dt).
    u_low, u_high : sequence of float, length n_input
        Input limits, within the action space.
    observation : sequence of (kind, columns), length n_state
        ``("column", (i,))`` or ``("atan2", (i_sin, i_cos))`` per state.
    setter : _Setter
        How ``reset(state=...)`` sets the environment's state.
    env_id : str
        For messages.

    Attributes
    ----------
    env : gymnasium.Env
    last_info : dict
        The environment's own ``info`` of the last reset or step (and its ``reward``).
    """

    def __init__(
        self,
        env: Any,
        *,
        state_names: tuple[str, ...],
        units: tuple[str, ...],
        periodic: tuple[bool, ...],
        input_names: tuple[str, ...],
        input_units: tuple[str, ...],
        Ts: float,
        u_low: tuple[float, ...],
        u_high: tuple[float, ...],
        observation: list[tuple[str, tuple[int, ...]]],
        setter: _Setter,
        env_id: str = "",
    ) -> None:
        self.env, self.env_id = env, env_id
        self.state_names, self.units = tuple(state_names), tuple(units)
        self.input_names, self.input_units = tuple(input_names), tuple(input_units)
        self.periodic = np.asarray(periodic, dtype=bool)
        self.Ts = float(Ts)
        self.u_low = np.asarray(u_low, dtype=float)
        self.u_high = np.asarray(u_high, dtype=float)
        self.n_state, self.n_input = len(self.state_names), len(self.u_low)
        self._setter = setter
        self._dtype = getattr(env.action_space, "dtype", np.float64)
        cols = [(j, c[0]) for j, (k, c) in enumerate(observation) if k == "column"]
        trig = [(j, c) for j, (k, c) in enumerate(observation) if k == "atan2"]
        self._col_j = np.array([j for j, _ in cols], dtype=int)
        self._col_i = np.array([i for _, i in cols], dtype=int)
        self._trig_j = np.array([j for j, _ in trig], dtype=int)
        self._sin_i = np.array([c[0] for _, c in trig], dtype=int)
        self._cos_i = np.array([c[1] for _, c in trig], dtype=int)
        self._need = 1 + max([*self._col_i, *self._sin_i, *self._cos_i], default=-1)
        self._started = False
        self._done = False
        self.last_info: dict[str, Any] = {}
        #: the environment's own latest observation (what a policy of its own takes)
        self.last_obs: Any = None

    def state_of(self, obs: Any) -> np.ndarray:
        """The state of an observation, shape (n_state,), periodic states in [-pi, pi).

        Raises PlantError for an observation too short for the mapping or not finite.
        """
        o = np.asarray(obs, dtype=float).reshape(-1)
        if o.size < self._need:
            raise PlantError(
                f"{self.env_id}: an observation of {o.size} values, the plant.observation "
                f"mapping reads column {self._need - 1}"
            )
        s = np.empty(self.n_state)
        s[self._col_j] = o[self._col_i]
        s[self._trig_j] = np.arctan2(o[self._sin_i], o[self._cos_i])
        if not np.all(np.isfinite(s)):
            raise PlantError(f"{self.env_id}: the environment returned a non-finite state {s}")
        return np.where(self.periodic, wrap_angle(s), s)

    def reset(
        self, *, seed: int | None = None, state: np.ndarray | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the environment (``seed``: reseed it; None keeps its generator) and, when
        ``state`` (n_state,) is given, put it there; return (state, info).

        Without ``state`` the episode starts where the environment's own reset puts it.
        """
        if state is not None:
            state = np.asarray(state, dtype=float).reshape(-1)
            if state.shape != (self.n_state,) or not np.all(np.isfinite(state)):
                raise InputError(
                    f"state: expected {self.n_state} finite values "
                    f"({', '.join(self.state_names)}), got {state.tolist()}"
                )
        try:
            obs, info = self.env.reset(seed=seed)
            if state is not None:
                obs = self._setter.apply(self.env.unwrapped, state)
        except (PlantError, InputError):
            raise
        except Exception as exc:  # noqa: BLE001 - third-party code: say what failed
            raise PlantError(f"{self.env_id}: reset failed: {type(exc).__name__}: {exc}") from None
        self._started, self._done = True, False
        self.last_info, self.last_obs = dict(info), obs
        return self.state_of(obs), {}

    def step(self, u: np.ndarray | float) -> tuple[np.ndarray, dict[str, Any]]:
        """Apply ``u`` (n_input,), clipped to [u_low, u_high], for one step; return (state,
        info) with ``saturated``, ``terminated``, ``truncated`` and ``done`` (either)."""
        if not self._started:
            raise PlantError(f"{self.env_id}: step before reset")
        if self._done:
            raise PlantError(
                f"{self.env_id}: the episode has ended (terminated or truncated); reset first"
            )
        u = np.asarray(u, dtype=float).reshape(-1)
        if u.shape != (self.n_input,) or not np.all(np.isfinite(u)):
            raise InputError(f"u: expected {self.n_input} finite values, got {u.tolist()}")
        uc = np.minimum(np.maximum(u, self.u_low), self.u_high)
        try:
            obs, reward, terminated, truncated, info = self.env.step(uc.astype(self._dtype))
        except Exception as exc:  # noqa: BLE001 - third-party code: say what failed
            raise PlantError(f"{self.env_id}: step failed: {type(exc).__name__}: {exc}") from None
        self._done = bool(terminated or truncated)
        self.last_info, self.last_obs = {**info, "reward": float(reward)}, obs
        return self.state_of(obs), {
            "saturated": bool(np.any(uc != u)),
            "terminated": bool(terminated),
            "truncated": bool(truncated),
            "done": self._done,
        }

    def close(self) -> None:
        """Close the environment."""
        self.env.close()


def _observation_plan(cfg: Config) -> list[tuple[str, tuple[int, ...]]]:
    names = cfg.system.state_names
    if cfg.plant.observation is None:
        return [("column", (j,)) for j in range(len(names))]
    mapping = cfg.plant.observation.as_dict()
    out = []
    for name in names:
        ((kind, arg),) = mapping[name]
        out.append((kind, (arg,) if kind == "column" else tuple(arg)))
    return out


def states_of_observations(config: Config, obs: np.ndarray) -> np.ndarray:
    """The states (n, n_state) of observations (n, k) read through the config's
    ``plant.observation`` mapping (periodic states wrapped into [-pi, pi)), as the plant reads
    them: for recorded observations (a Minari dataset). Raises InputError when an observation
    is too short for the mapping."""
    obs = np.asarray(obs, dtype=float)
    plan = _observation_plan(config)
    need = 1 + max(max(cols) for _, cols in plan)
    if obs.ndim != 2 or obs.shape[1] < need:
        raise InputError(
            f"observations of shape {obs.shape}; the plant.observation mapping reads column "
            f"{need - 1}"
        )
    out = np.empty((obs.shape[0], len(plan)))
    for j, (kind, cols) in enumerate(plan):
        out[:, j] = (
            obs[:, cols[0]] if kind == "column" else np.arctan2(obs[:, cols[0]], obs[:, cols[1]])
        )
    periodic = config.system.periodic_mask
    out[:, periodic] = wrap_angle(out[:, periodic])
    return out


def make_plant(config: Config) -> GymPlant:
    """The environment of ``config`` wrapped as a Plant (a fresh ``gymnasium.make``)."""
    p, s = config.plant, config.system
    if p.env_id is None:
        raise ConfigError(f"{config.source}: plant.env_id: required: a Gymnasium environment id")
    info = probe_env(p.env_id, p.make_kwargs)
    try:
        kind, lists = _resolve_setter(config, info)
    except _PathError as exc:
        raise ConfigError(f"{config.source}: {'.'.join(exc.path)}: {exc.message}") from None
    try:
        env = _make_env(p.env_id, p.make_kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{config.source}: plant.env_id: {exc}") from None
    return GymPlant(
        env,
        state_names=s.state_names,
        units=s.units,
        periodic=s.periodic,
        input_names=s.input_names,
        input_units=s.input_units,
        Ts=s.Ts,
        u_low=s.u_low,
        u_high=s.u_high,
        observation=_observation_plan(config),
        setter=_Setter(kind, lists, s.state_names),
        env_id=p.env_id,
    )


# -- validation ------------------------------------------------------------------------------


def validate(config: Config, ctx: Context) -> None:
    """Check the config against the environment itself (made once and cached): action space
    and limits, dt, observation columns, state setting, time limit, teacher."""
    p, sys_ = config.plant, config.system
    if p.env_id is None:
        raise ctx.error(
            ("plant", "env_id"), "required: a Gymnasium environment id, e.g. Pendulum-v1"
        )
    from mbi_cli.core.registry import probing_allowed

    if not probing_allowed():  # a config stored in a file: never make what it names
        return
    try:
        info = probe_env(p.env_id, p.make_kwargs)
    except ConfigError as exc:
        path = ("plant", "type") if isinstance(exc, GymnasiumMissing) else ("plant", "env_id")
        raise ctx.error(path, str(exc)) from None
    if not info.box:
        raise ctx.error(
            ("plant", "env_id"),
            f"{p.env_id} has the action space {info.action_space}; mbi needs a 1-D Box "
            "(continuous inputs)",
        )
    m = len(info.action_low)
    if sys_.n_input != m:
        raise ctx.error(
            ("system", "u_low"),
            f"{p.env_id} takes {m} inputs (action space {info.action_space}), the system "
            f"declares {sys_.n_input}",
        )
    for key, limits, inside in (
        ("u_low", sys_.u_low, lambda v, b: v >= b - 1e-9 * max(1.0, abs(b))),
        ("u_high", sys_.u_high, lambda v, b: v <= b + 1e-9 * max(1.0, abs(b))),
    ):
        bounds = info.action_low if key == "u_low" else info.action_high
        for i, (v, b) in enumerate(zip(limits, bounds, strict=True)):
            if not inside(v, b):
                raise ctx.error(
                    ("system", key),
                    f"item {i}: {v:g} lies outside {p.env_id}'s action space "
                    f"[{info.action_low[i]:g}, {info.action_high[i]:g}]; the inputs mbi "
                    "learns must be the ones applied",
                )
    if info.dt is not None and abs(sys_.Ts - info.dt) > 1e-9 * max(1.0, info.dt):
        raise ctx.error(
            ("system", "Ts"),
            f"{p.env_id} steps dt = {info.dt:g} s; expected system.Ts: {info.dt:g}, got "
            f"{sys_.Ts:g}",
        )
    _validate_observation(config, ctx, info)
    try:
        _resolve_setter(config, info)
    except _PathError as exc:
        raise ctx.error(exc.path, exc.message) from None
    _validate_durations(config, ctx, info)
    _validate_teacher(config, ctx, info)


def _validate_observation(config: Config, ctx: Context, info: EnvInfo) -> None:
    p, sys_ = config.plant, config.system
    names, n = sys_.state_names, sys_.n_state
    if info.obs_dim is None:
        raise ctx.error(
            ("plant", "env_id"),
            f"{p.env_id}'s observation space is not a flat Box; mbi reads states from columns",
        )
    if p.observation is None:
        if info.obs_dim != n:
            raise ctx.error(
                ("plant", "observation"),
                f"required: {p.env_id}'s observation has {info.obs_dim} columns, the system "
                f"{n} states; map each state to a column or atan2 of two",
            )
        return
    mapping = p.observation.as_dict()
    for name in mapping:
        if name not in names:
            raise ctx.error(
                ("plant", "observation", name), f"{name!r} is not a state ({', '.join(names)})"
            )
    for name in names:
        path = ("plant", "observation", name)
        if name not in mapping:
            raise ctx.error(("plant", "observation"), f"no entry for the state {name!r}")
        ((kind, arg),) = mapping[name]
        cols = (arg,) if kind == "column" else arg
        for c in cols:
            if c >= info.obs_dim:
                raise ctx.error(
                    path,
                    f"column {c} does not exist: {p.env_id}'s observation has "
                    f"{info.obs_dim} columns (0 to {info.obs_dim - 1})",
                )


def _validate_durations(config: Config, ctx: Context, info: EnvInfo) -> None:
    limit, ts = info.max_episode_steps, config.system.Ts
    # The core's defaults (a 4 s episode, 2 s demos) are a pendulum's; for an environment
    # they are an arbitrary number of steps (4 at Ts = 1 s): the config must say.
    own = f"; {info.env_id} truncates after {limit} steps ({limit * ts:g} s)" if limit else ""
    for path, value, what in (
        (("episode", "duration_s"), config.episode.duration_s, "the length of an episode"),
        (("teacher", "duration_s"), config.teacher.duration_s, "the length of a demonstration"),
    ):
        if not ctx.given(path):
            raise ctx.error(
                path,
                f"required for plant.type gymnasium: {what}, s (the default {value:g} s "
                f"would be {int(round(value / ts))} steps of system.Ts = {ts:g} s{own})",
            )
    if limit is None:
        return
    # Only episodes: a config that imports its demonstrations need not size the teacher,
    # whose demos simply end where the environment truncates them.
    if int(round(config.episode.duration_s / ts)) > limit:
        raise ctx.error(
            ("episode", "duration_s"),
            f"{info.env_id} truncates after {limit} steps ({limit * ts:g} s); expected at "
            f"most {limit * ts:g} s, or raise plant.make_kwargs.max_episode_steps",
        )


def _validate_teacher(config: Config, ctx: Context, info: EnvInfo) -> None:
    t, sys_ = config.teacher, config.system
    n, m = sys_.n_state, sys_.n_input
    for key, values, length, what in (
        (("teacher", "start", "state"), t.start.state, n, "one per state"),
        (("teacher", "start", "spread"), t.start.spread, n, "one per state"),
        (("teacher", "target"), t.target, n, "one per state"),
        (("teacher", "q"), t.q, n, "one per state"),
        (("teacher", "r"), t.r, m, "one per input"),
    ):
        if values is not None and len(values) != length:
            raise ctx.error(key, f"expected {length} values ({what}), got {len(values)}")
    if t.kind == "pendulum_swing_up" and not info.pendulum:
        raise ctx.error(
            ("teacher", "kind"),
            f"pendulum_swing_up drives the classic-control pendulum (Pendulum-v1: g, m, l, "
            f"max_torque and a 2-entry state), which {info.env_id} is not; use lqr",
        )
    if t.kind == "policy" and t.policy is None:
        raise ctx.error(
            ("teacher", "policy"),
            "required for kind policy: 'file.py:function' or 'package.module:function'",
        )
    if t.policy is not None and not re.fullmatch(r".+:[A-Za-z_]\w*", t.policy.strip()):
        raise ctx.error(
            ("teacher", "policy"),
            f"expected 'file.py:function' or 'package.module:function', got {t.policy!r}",
        )
    if t.velocity is not None and t.velocity not in sys_.state_names:
        raise ctx.error(
            ("teacher", "velocity"),
            f"{t.velocity!r} is not a state; expected one of {list(sys_.state_names)}",
        )
    samples = t.n_demos * (t.duration_s / sys_.Ts + 1)
    if samples > MAX_TOTAL_STEPS:
        raise ctx.error(
            ("teacher", "n_demos"),
            f"n_demos demos of teacher.duration_s make {samples:.3g} samples, expected at "
            f"most {MAX_TOTAL_STEPS:_}",
        )


# -- teachers --------------------------------------------------------------------------------


def lqr_gain(
    plant: GymPlant,
    target: np.ndarray,
    q: np.ndarray,
    r: np.ndarray,
    *,
    step: float = 1e-3,
) -> np.ndarray:
    """Discrete LQR gain of the plant linearised at ``target`` under zero input.

    The linear model ``s' - target = A (s - target) + B u`` is taken from central finite
    differences of the plant's own step (``reset(state=...)`` then ``step``), periodic
    differences wrapped.

    Parameters
    ----------
    plant : GymPlant
    target : ndarray, shape (n_state,)
    q : ndarray, shape (n_state,)
        Diagonal state weights.
    r : ndarray, shape (n_input,)
        Diagonal input weights.
    step : float
        Finite-difference step.

    Returns
    -------
    ndarray, shape (n_input, n_state)
        ``K`` for ``u = -K (s - target)``.

    Raises
    ------
    PlantError
        The Riccati equation has no stabilising solution (e.g. the input cannot move the
        state there).
    """
    import scipy.linalg

    n, m = plant.n_state, plant.n_input
    u0 = np.clip(np.zeros(m), plant.u_low, plant.u_high)

    def f(s: np.ndarray, u: np.ndarray) -> np.ndarray:
        plant.reset(state=s)
        return plant.step(u)[0]

    A, B = np.empty((n, n)), np.empty((n, m))
    for j in range(n):
        e = np.zeros(n)
        e[j] = step
        A[:, j] = wrapped_diff(f(target + e, u0), f(target - e, u0), plant.periodic) / (2 * step)
    for k in range(m):
        e = np.zeros(m)
        e[k] = step
        B[:, k] = wrapped_diff(f(target, u0 + e), f(target, u0 - e), plant.periodic) / (2 * step)
    Q, R = np.diag(q), np.diag(r)
    try:
        X = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise PlantError(
            f"{plant.env_id}: no LQR around teacher.target: the linearised model is not "
            f"stabilisable with these weights ({exc})"
        ) from None
    return np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)


def _swing_up(unwrapped: Any, u_max: float, gain: float) -> EnergyPump:
    """Energy pumping for the classic-control pendulum (acting on ``unwrapped.state``), its
    model ``theta'' = a sin(theta) + 3 u / (m l^2)`` with ``a = 3 g / (2 l)``: the energy per
    unit inertia ``theta_dot^2 / 2 + a cos(theta)``."""
    a = 3.0 * float(unwrapped.g) / (2.0 * float(unwrapped.l))
    return EnergyPump(1.0, a, u_max, gain, moving_rate=0.3)


def _starts(config: Config, rng: np.random.Generator) -> np.ndarray:
    t, sys_ = config.teacher, config.system
    n = sys_.n_state
    centre = np.zeros(n) if t.start.state is None else np.asarray(t.start.state, dtype=float)
    out = np.tile(centre, (t.n_demos, 1))
    if t.start.spread is not None:
        w = np.asarray(t.start.spread, dtype=float)
        out += rng.uniform(-w, w, size=out.shape)
    return np.where(sys_.periodic_mask, wrap_angle(out), out)


def record_demos(config: Config) -> list[Demo]:
    """The scripted teacher's demos (states only): ``teacher.n_demos`` from
    ``teacher.start``, each ``floor(teacher.duration_s / Ts)`` steps (ending early when the
    environment terminates)."""
    from mbi_cli.core.demo import Demo

    t, sys_ = config.teacher, config.system
    plant = make_plant(config)
    try:
        n, m = sys_.n_state, sys_.n_input
        target = np.zeros(n) if t.target is None else np.asarray(t.target, dtype=float)
        q = np.ones(n) if t.q is None else np.asarray(t.q, dtype=float)
        r = np.ones(m) if t.r is None else np.asarray(t.r, dtype=float)
        plant.reset(seed=t.seed)
        # the pump and a policy need no model (a hill climb has no equilibrium to linearise)
        model_free = t.kind in ("pump", "policy")
        K = None if model_free else lqr_gain(plant, target, q, r, step=t.fd_step)
        policy = load_policy(t.policy) if t.kind == "policy" else None
        vel = n - 1 if t.velocity is None else sys_.state_names.index(t.velocity)
        rng = np.random.default_rng(t.seed)
        starts = _starts(config, rng)
        n_steps = int(math.floor(t.duration_s / sys_.Ts + 1e-9))
        u_max = np.minimum(-plant.u_low, plant.u_high)
        swing = None
        if t.kind == "pendulum_swing_up":
            swing = _swing_up(plant.env.unwrapped, float(u_max[0]), t.energy_gain)
        demos = []
        for i, start in enumerate(starts):
            s, _ = plant.reset(seed=t.seed + 1 + i, state=start)
            if swing is not None:
                swing.reset(1 if i % 2 else -1)
            states, done = [s], False
            true = [_true_pendulum(plant)] if swing is not None else []
            first = 1.0 if i % 2 == 0 else -1.0
            for _ in range(n_steps):
                if done:
                    break
                if policy is not None:
                    u = _policy_action(policy, plant, t.policy)
                elif K is None:  # pump: all along the motion (at rest: this demo's first push)
                    push = np.sign(s[vel]) if s[vel] != 0.0 else first
                    u = np.where(push > 0, plant.u_high, plant.u_low)
                else:
                    dev = wrapped_diff(s, target, plant.periodic)
                    u = np.clip(-K @ dev, plant.u_low, plant.u_high)
                if swing is not None and abs(true[-1][0]) >= t.switch_angle:
                    u = np.array([swing(*true[-1])])
                s, info = plant.step(u)
                states.append(s)
                if swing is not None:
                    true.append(_true_pendulum(plant))
                done = info["done"]
            states = np.array(states)
            direction = ""
            if swing is not None:
                direction = _check_swing_up(np.array(true), sys_.Ts, config, i)
            demos.append(
                Demo(
                    t=sys_.Ts * np.arange(len(states)),
                    state=states,
                    direction=direction,
                    source=f"sim-teacher:gymnasium-{t.kind}:{plant.env_id}",
                )
            )
        return demos
    finally:
        plant.close()


def load_policy(target: str) -> Any:
    """The function ``"file.py:name"`` (a path) or ``"package.module:name"`` names.

    Raises
    ------
    ConfigError
        No such file, module or function, or importing it failed (``teacher.policy: ...``).
    """
    where, _, name = target.strip().rpartition(":")
    try:
        module = import_target(where, "mbi_policy_")
    except InputError as exc:
        raise ConfigError(f"teacher.policy {target!r}: {where}: {exc}") from None
    fn = getattr(module, name, None)
    if not callable(fn):
        raise ConfigError(f"teacher.policy {target!r}: {where} has no function {name!r}")
    return fn


def _policy_action(policy: Any, plant: GymPlant, target: str) -> np.ndarray:
    """The policy's action at the environment's latest observation, checked."""
    try:
        u = policy(plant.last_obs)
    except Exception as exc:  # noqa: BLE001 - the user's own code: one line naming it
        raise PlantError(
            f"teacher.policy {target!r} failed on an observation: {type(exc).__name__}: {exc}"
        ) from None
    u = np.asarray(u, dtype=float).reshape(-1)
    if u.shape != (plant.n_input,) or not np.all(np.isfinite(u)):
        raise PlantError(
            f"teacher.policy {target!r}: expected {plant.n_input} finite action values, got "
            f"{u.tolist()}"
        )
    return u


def _true_pendulum(plant: GymPlant) -> tuple[float, float]:
    """The classic-control pendulum's true (theta wrapped, theta_dot)."""
    th, thd = (float(v) for v in plant.env.unwrapped.state)
    return float(wrap_angle(th)), thd


def _check_swing_up(true: np.ndarray, Ts: float, config: Config, i: int) -> str:
    """The sense of the final swing-up ("ccw": theta_dot > 0), from the true states (k, 2);
    PlantError if not upright over the demo's last 0.3 s."""
    theta = np.abs(true[:, 0])
    hold = int(math.ceil(0.3 / Ts - 1e-9)) + 1
    if len(true) < hold or np.any(theta[-hold:] > 0.1):
        raise PlantError(
            f"{config.source}: the swing-up teacher did not hold {config.plant.env_id} upright "
            f"(|theta| <= 0.1 rad) at the end of demo {i} within teacher.duration_s = "
            f"{config.teacher.duration_s:g} s; lengthen it or narrow teacher.start.spread"
        )
    outside = np.flatnonzero(theta > 0.1)
    if outside.size == 0:
        return ""
    return "ccw" if true[outside[-1], 1] > 0 else "cw"


def demo_start(config: Config) -> np.ndarray:
    """The centre of the teacher's start states, shape (n_state,)."""
    s = config.teacher.start.state
    return np.zeros(config.system.n_state) if s is None else np.asarray(s, dtype=float)


def sampling_hint(config: Config) -> str | None:
    """What the environment says of ``system.Ts`` (for the error when a config gives none):
    its ``dt``, or that it has none and the config must choose."""
    from mbi_cli.core.registry import probing_allowed

    env_id = config.plant.env_id
    if env_id is None or not probing_allowed():
        return None
    try:
        info = probe_env(env_id, config.plant.make_kwargs)
    except ConfigError:
        return None  # validation names the environment's problem once Ts is set
    if info.dt is not None:
        return f"{env_id} steps dt = {info.dt:g} s: set system.Ts: {info.dt:g}"
    return (
        f"{env_id} has no dt (its step lasts no stated time): set system.Ts to the period "
        "one step stands for; episode.duration_s, teacher.duration_s and success.hold_s "
        "count in it"
    )


def system_from_env(plant: Any, system: Any) -> dict[str, Any] | None:
    """``system`` defaults read from the environment the raw ``plant`` section names: ``Ts``
    = its ``dt`` (none when it has none: the config must state it), ``u_low``/``u_high`` =
    its (finite) Box action bounds, ``name`` = its id and, unless the file's ``system``
    names the states, ``state_names`` = the ``observation`` mapping's keys (or ``obs0``,
    ``obs1``, ... for ``observation: null``) with ``periodic`` true for the ``atan2`` ones.
    None when the section is not one that can be probed (validation says why)."""
    if not isinstance(plant, dict):
        return None
    try:
        env_id = _env_id(plant.get("env_id"))
        kwargs = _kwargs(plant.get("make_kwargs"))
        observation = plant.get("observation")
        observation = None if observation is None else _observation(observation)
    except Invalid:
        return None
    try:
        info = probe_env(env_id, kwargs)
    except ConfigError:
        return None
    given = system if isinstance(system, dict) else {}
    out: dict[str, Any] = {"name": env_id}
    if info.dt is not None:
        out["Ts"] = info.dt
    bounds = (*info.action_low, *info.action_high)
    if info.box and all(math.isfinite(v) for v in bounds):
        out["u_low"], out["u_high"] = list(info.action_low), list(info.action_high)
    if "state_names" not in given:
        if observation is not None:
            names = [name for name, _ in observation]
            periodic = ["atan2" in entry.as_dict() for _, entry in observation]
        elif info.obs_dim is not None:
            names, periodic = [f"obs{i}" for i in range(info.obs_dim)], [False] * info.obs_dim
        else:
            return out
        out["state_names"] = names
        if "periodic" not in given:
            out["periodic"] = periodic
    return out


SPEC = register(
    PlantSpec(
        name="gymnasium",
        section=GymPlantConfig,
        make_plant=make_plant,
        description="any Gymnasium environment with a Box action space (pip install "
        "'mbi-cli[gym]')",
        teacher_section=GymTeacherConfig,
        record_demos=record_demos,
        validate=validate,
        demo_start=demo_start,
        terminates=True,
        sampling_hint=sampling_hint,
        system_from=system_from_env,
        states_of_observations=states_of_observations,
    )
)
