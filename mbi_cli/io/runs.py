"""Run logs (kind ``run``): what ``mbi imitate`` did, episode by episode and step by step.

Layout (HDF5)::

    /                          root attributes of every mbi file (see mbi_cli.storage.hdf5):
                                 mbi_format = "run/1", mbi_version, created, config (YAML)
                               and of a run file:
                                 state_names, units (str, d), periodic (bool, d), Ts (s),
                                 input_names, input_units (str, n_u), n_episodes (int),
                                 meta (JSON text: reference/inverse file, seed, interrupted,
                                 message, ...)
    /episodes/ep_000/t           (T,) float64   time of each control step, s
    /episodes/ep_000/state       (T+1, d) float64  measured states s_0 .. s_T
    /episodes/ep_000/desired     (T, d) float64  desired next state R(s_t)
    /episodes/ep_000/u           (T, n_u) float64  applied input (after clipping)
    /episodes/ep_000/step_time   (T,) float64   compute time of each step, s
    /episodes/ep_000/flags       (T,) uint8     bit set, see mbi_cli.core.episode
                                                (1 saturated, 2 guard, 4 bootstrap,
                                                8 deadline miss, 16 not learned)
    /episodes/ep_000/memory_size (T,) int64     inverse memory size after each step
                               attributes: index (int), interrupted (bool), info (JSON text),
                                 end (how it ended: duration, terminated, truncated,
                                 plant or interrupted; absent in older files: read
                                 as None, not recorded)
    /episodes/ep_000/extras/<name> (T,) float64  optional per-step numbers the plant reported,
                                                e.g. contact_force (N), state_age_s (s)
    /episodes/ep_001/...

Episodes of 1024 steps or more are stored chunked and gzip-compressed. Groups are named
``ep_%03d`` by position and ordered by their number (``ep_1000`` follows ``ep_999``).

Reading one episode into pandas (no mbi needed)::

    import h5py
    import numpy as np
    import pandas as pd

    with h5py.File("run.h5") as f:
        names = list(f.attrs["state_names"])      # e.g. ["alpha", "alpha_dot"]
        inputs = list(f.attrs["input_names"])     # e.g. ["u"]
        ep = f["episodes/ep_000"]
        cols = {"t": ep["t"][()]}
        state = ep["state"][()]                   # (T+1, d): drop s_0 to align with t
        desired = ep["desired"][()]
        u = ep["u"][()]
        for j, n in enumerate(names):
            cols[n] = state[:-1, j]               # s_t, measured at step t
            cols[n + "_next"] = state[1:, j]      # s_{t+1}, reached by the step's input
            cols[n + "_desired"] = desired[:, j]  # R(s_t)
        for j, n in enumerate(inputs):
            cols[n] = u[:, j]
        cols["step_time"] = ep["step_time"][()]
        flags = ep["flags"][()]
        cols["saturated"] = (flags & 1).astype(bool)
        cols["bootstrap"] = (flags & 4).astype(bool)
        cols["memory_size"] = ep["memory_size"][()]
    df = pd.DataFrame(cols)

In mbi: ``read_run(path).episodes[0]`` is an :class:`~mbi_cli.core.episode.EpisodeLog`.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from mbi_cli.core.episode import ENDS, FLAG_NAMES, EpisodeLog
from mbi_cli.errors import DataFormatError, InputError, MbiError
from mbi_cli.storage.hdf5 import (
    annotate,
    atomic_h5,
    dataset_options,
    open_mbi,
    read_dataset,
    read_str_list,
    str_list,
)
from mbi_cli.storage.untrusted import (
    attr_bool,
    attr_bool_list,
    attr_float,
    attr_int,
    attr_str,
    dataset_shape,
    read_attr,
)

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = ["RunLog", "episode_group_name", "read_run", "to_jsonable", "write_run"]

#: Episodes with at least this many steps are written chunked and gzip-compressed.
COMPRESS_FROM = 1024

_GROUP_RE = re.compile(r"^ep_(\d+)$")

#: Most state dimensions or inputs a run file may declare.
MAX_DIM = 256
#: Most JSON text of a ``meta`` or ``info`` attribute, characters.
MAX_JSON_CHARS = 1 << 20
#: Fields stored as integers (a float there is a damaged or foreign file).
_INTEGRAL = {"flags", "memory_size"}

#: (field, dtype) of the per-episode datasets, in file order.
_FIELDS: tuple[tuple[str, type], ...] = (
    ("t", np.float64),
    ("state", np.float64),
    ("desired", np.float64),
    ("u", np.float64),
    ("step_time", np.float64),
    ("flags", np.uint8),
    ("memory_size", np.int64),
)


_FLAG_TEXT = ", ".join(f"{bit} {name}" for bit, name in FLAG_NAMES.items())

#: dataset -> (description, unit: a unit, or "state"/"input" for the columns' units)
_DESCRIPTIONS = {
    "t": ("time of each control step from the episode's start", "s"),
    "state": ("measured states s_0 .. s_T, one column per state_names", "state"),
    "desired": ("desired next state R(s_t) of each step (angles wrapped)", "state"),
    "u": ("input applied at each step, after clipping to the limits", "input"),
    "step_time": ("compute time of each step's model work", "s"),
    "flags": (f"bit set per step (root attribute flag_bits): {_FLAG_TEXT}", ""),
    "memory_size": ("inverse-model memory size after each step", "samples"),
}
_EXTRA_DESCRIPTIONS = {
    "contact_force": ("contact force on the robot at each step (simulator)", "N"),
    "state_age_s": ("age of the state when it was used (serial link)", "s"),
    "rtt_s": ("round trip of the serial link, NaN where unknown", "s"),
    "lost": ("state frames lost since the previous step", "frames"),
    "corrupt": ("damaged frames seen since the previous step", "frames"),
}


def episode_group_name(i: int) -> str:
    """Name of the group of the ``i``-th episode (``ep_000``, ..., ``ep_1000``)."""
    return f"ep_{i:03d}"


def to_jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays, tuples and Paths turned into JSON types."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        value = float(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise InputError(f"cannot store a value of type {type(value).__name__} as JSON: {value!r}")


def _json_text(value: dict, what: str) -> str:
    try:
        return json.dumps(to_jsonable(value), sort_keys=True)
    except InputError as exc:
        raise InputError(f"{what}: {exc}") from None


def _check_episode_shapes(
    where: str, shapes: dict[str, tuple[int, ...]], d: int, n_u: int, err: type[MbiError]
) -> None:
    """Check the shapes of one episode's arrays against each other (before reading data)."""
    t = shapes["t"]
    if len(t) != 1:
        raise err(f"{where}: 't' has shape {t}, expected (T,)")
    T = t[0]
    want = {
        "state": (T + 1, d),
        "desired": (T, d),
        "u": (T, n_u),
        "step_time": (T,),
        "flags": (T,),
        "memory_size": (T,),
    }
    for name, shape in want.items():
        got = shapes[name]
        if got != shape:
            raise err(f"{where}: '{name}' has shape {got}, expected {shape} (T = {T} steps)")


def _check_episode(
    where: str, arrays: dict[str, np.ndarray], d: int, n_u: int, err: type[MbiError]
) -> None:
    """Check the shapes and finiteness of one episode's arrays (``err`` on failure)."""
    _check_episode_shapes(where, {k: v.shape for k, v in arrays.items()}, d, n_u, err)
    for name in ("t", "state", "desired", "u", "step_time"):
        bad = ~np.isfinite(arrays[name])
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            raise err(f"{where}: '{name}' contains NaN or inf (first at {first}); expected finite")


def _episode_arrays(ep: EpisodeLog) -> dict[str, np.ndarray]:
    return {name: np.asarray(getattr(ep, name)) for name, _ in _FIELDS}


@dataclass(frozen=True, eq=False)
class RunLog:
    """The log of one ``mbi imitate`` run.

    Attributes
    ----------
    episodes : list of EpisodeLog
        In the order they ran (the list may grow while a run is recorded).
    Ts : float
        Sampling period, s.
    state_names, units : tuple of str, length d
    periodic : ndarray of bool, shape (d,)
    input_names : tuple of str, length n_u
    config_yaml : str
        YAML of the config the run used.
    meta : dict
        JSON-serialisable facts about the run, e.g. ``reference`` (file), ``inverse`` (file
        it started from or None), ``inverse_out``, ``seed``, ``interrupted`` (bool),
        ``message``, ``warnings`` (sentences the run printed, e.g. that it has no success
        criterion).
    input_units : tuple of str, length n_u (default: empty strings)
    source : str
        File the log was read from ("<memory>" when built in memory).
    """

    episodes: list[EpisodeLog]
    Ts: float
    state_names: tuple[str, ...]
    units: tuple[str, ...]
    periodic: np.ndarray
    input_names: tuple[str, ...]
    config_yaml: str = ""
    meta: dict = field(default_factory=dict)
    input_units: tuple[str, ...] = ()
    source: str = "<memory>"

    def __post_init__(self) -> None:
        Ts = float(self.Ts)
        if not (math.isfinite(Ts) and Ts > 0):
            raise InputError(f"RunLog.Ts: expected a number > 0 (s), got {self.Ts!r}")
        names = tuple(str(s) for s in self.state_names)
        units = tuple(str(s) for s in self.units)
        periodic = np.array(self.periodic, dtype=bool).reshape(-1)
        inputs = tuple(str(s) for s in self.input_names)
        input_units = tuple(str(s) for s in self.input_units) or ("",) * len(inputs)
        d = len(names)
        if d == 0 or len(units) != d or periodic.shape != (d,):
            raise InputError(
                f"RunLog: state_names ({d}), units ({len(units)}) and periodic "
                f"({periodic.size}) must have the same, non-zero length"
            )
        if not inputs or len(input_units) != len(inputs):
            raise InputError(
                f"RunLog: input_names ({len(inputs)}) and input_units ({len(input_units)}) "
                "must have the same, non-zero length"
            )
        if not isinstance(self.meta, dict):
            raise InputError(f"RunLog.meta: expected a dict, got {type(self.meta).__name__}")
        periodic.setflags(write=False)
        object.__setattr__(self, "Ts", Ts)
        object.__setattr__(self, "state_names", names)
        object.__setattr__(self, "units", units)
        object.__setattr__(self, "periodic", periodic)
        object.__setattr__(self, "input_names", inputs)
        object.__setattr__(self, "input_units", input_units)
        object.__setattr__(self, "episodes", list(self.episodes))

    @classmethod
    def from_config(
        cls,
        config: Config,
        episodes: Sequence[EpisodeLog] = (),
        meta: dict | None = None,
    ) -> RunLog:
        """A log with the state/input layout and ``Ts`` of ``config.system`` and its YAML."""
        s = config.system
        return cls(
            episodes=list(episodes),
            Ts=s.Ts,
            state_names=s.state_names,
            units=s.units,
            periodic=s.periodic_mask,
            input_names=s.input_names,
            input_units=s.input_units,
            config_yaml=config.to_yaml(),
            meta=dict(meta or {}),
        )

    @property
    def n_state(self) -> int:
        """State dimension d."""
        return len(self.state_names)

    @property
    def n_input(self) -> int:
        """Input dimension n_u."""
        return len(self.input_names)

    @property
    def n_steps(self) -> int:
        """Total number of control steps over all episodes."""
        return sum(ep.n_steps for ep in self.episodes)

    @property
    def interrupted(self) -> bool:
        """True when the run or any of its episodes was cut short."""
        return bool(self.meta.get("interrupted", False)) or any(
            ep.interrupted for ep in self.episodes
        )

    def stored_config(self, overrides: Sequence[str] = ()) -> Config | None:
        """The config the run was made with, validated without making its plant (the text
        comes from inside a file, see ``mbi_cli.core.registry.stored_config``).

        None only when the log stores no config (a run log built in Python without one).
        With ``overrides`` (``dotted.key=value``) the user asked for something: a missing
        config is a ConfigError too. The result is kept per run log (without overrides), so
        the metrics, the plots and a plant's hooks parse it once.

        Raises
        ------
        ConfigError
            The stored config does not validate here (e.g. its plant is not installed, or it
            was written by another version): what the run is judged by would be a guess.
        """
        from mbi_cli.config import config_from_yaml_text
        from mbi_cli.core.registry import stored_config
        from mbi_cli.errors import ConfigError

        source = f"{self.source} (its config)"
        if overrides:
            if not self.config_yaml.strip():
                raise ConfigError(f"{self.source}: --set needs the run's config, it stores none")
            with stored_config():
                return config_from_yaml_text(self.config_yaml, source=source, overrides=overrides)
        cache = self.__dict__.setdefault("_stored_config", [])
        if not cache:
            cfg: Config | MbiError | None = None
            if self.config_yaml.strip():
                try:
                    with stored_config():
                        cfg = config_from_yaml_text(self.config_yaml, source=source)
                except MbiError as e:  # kept, so every later caller gets the same error
                    cfg = e
            cache.append(cfg)
        if isinstance(cache[0], MbiError):
            raise ConfigError(
                f"{cache[0]} -- the run's own config does not validate here, so neither does "
                "its success criterion (install what it names, or judge it another way on "
                "purpose: --set success.kind=bands --set 'success.bands.NAME=[low, high]')"
            )
        return cache[0]


def write_run(path: str | os.PathLike, run: RunLog) -> None:
    """Write a run log to ``path`` atomically (the old file survives any failure).

    Parameters
    ----------
    path : target file; replaced only once the new file is complete
    run : RunLog (zero episodes allowed: a run interrupted before its first episode)

    Raises
    ------
    InputError
        An episode's arrays do not agree in shape, hold NaN/inf, or ``meta``/``info`` is
        not JSON-serialisable; the message names the episode and field; nothing is written.
    DataFormatError
        The target folder does not exist.
    """
    if not isinstance(run, RunLog):
        raise InputError(f"run: expected a RunLog, got {type(run).__name__}")
    meta_text = _json_text(run.meta, f"{path}: RunLog.meta")
    d, n_u = run.n_state, run.n_input
    with atomic_h5(path, "run", run.config_yaml) as f:
        f.attrs["state_names"] = str_list(run.state_names)
        f.attrs["units"] = str_list(run.units)
        f.attrs["periodic"] = np.asarray(run.periodic, dtype=bool)
        f.attrs["Ts"] = float(run.Ts)
        f.attrs["input_names"] = str_list(run.input_names)
        f.attrs["input_units"] = str_list(run.input_units)
        f.attrs["n_episodes"] = len(run.episodes)
        f.attrs["meta"] = meta_text
        f.attrs["flag_bits"] = json.dumps({str(bit): name for bit, name in FLAG_NAMES.items()})
        root = f.create_group("episodes")
        for i, ep in enumerate(run.episodes):
            name = episode_group_name(i)
            if not isinstance(ep, EpisodeLog):
                raise InputError(f"{path}: {name}: expected an EpisodeLog, got {type(ep).__name__}")
            arrays = _episode_arrays(ep)
            _check_episode(f"{path}: {name}", arrays, d, n_u, InputError)
            info_text = _json_text(ep.info, f"{path}: {name}: EpisodeLog.info")
            g = root.create_group(name)
            comp = dataset_options(compress=ep.n_steps >= COMPRESS_FROM)
            for fname, dtype in _FIELDS:
                ds = g.create_dataset(fname, data=arrays[fname].astype(dtype, copy=False), **comp)
                what, unit = _DESCRIPTIONS[fname]
                annotate(ds, what, run.units if unit == "state" else
                         run.input_units if unit == "input" else unit)  # fmt: skip
            g.attrs["index"] = int(ep.index)
            g.attrs["interrupted"] = bool(ep.interrupted)
            g.attrs["info"] = info_text
            if ep.end is not None:
                if ep.end not in ENDS:
                    raise InputError(
                        f"{path}: {name}: EpisodeLog.end is {ep.end!r}, expected one of "
                        f"{', '.join(ENDS)} or None"
                    )
                g.attrs["end"] = ep.end
            if ep.extras:
                xg = g.create_group("extras")
                for xname, values in ep.extras.items():
                    values = np.asarray(values, dtype=np.float64)
                    if values.shape != (ep.n_steps,):
                        raise InputError(
                            f"{path}: {name}: extras '{xname}' has shape {values.shape}, "
                            f"expected ({ep.n_steps},)"
                        )
                    ds = xg.create_dataset(str(xname), data=values, **comp)
                    what, unit = _EXTRA_DESCRIPTIONS.get(
                        str(xname), ("a per-step number the plant reported", "")
                    )
                    annotate(ds, what, unit)


def _load_json(text: Any, where: str, attr: str) -> dict:
    if isinstance(text, np.str_):
        text = str(text)
    if not isinstance(text, str):
        raise DataFormatError(f"{where}: attribute '{attr}' is not text (JSON), expected an object")
    if len(text) > MAX_JSON_CHARS:
        raise DataFormatError(
            f"{where}: attribute '{attr}' holds {len(text)} characters of JSON, more than "
            f"{MAX_JSON_CHARS}"
        )
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"{where}: attribute '{attr}' is not valid JSON: {exc}") from None
    except RecursionError:
        raise DataFormatError(f"{where}: attribute '{attr}' is JSON nested too deeply") from None
    if not isinstance(value, dict):
        raise DataFormatError(f"{where}: attribute '{attr}' is not a JSON object")
    return value


#: Types of the ``meta`` keys mbi itself reads (others are kept as they are).
_META_TYPES: dict[str, tuple[type, ...]] = {
    "reference": (str, type(None)),
    "inverse": (str, type(None)),
    "inverse_out": (str, type(None)),
    "demos": (str, type(None)),
    "controller": (str, type(None)),
    "message": (str, type(None)),
    "plant": (str, type(None)),
    "interrupted": (bool,),
    "seed": (int, type(None)),
    "link": (dict,),
    "warnings": (list,),
    "sha256": (dict,),
}


def _check_meta(meta: dict, where: str) -> None:
    for key, types in _META_TYPES.items():
        if key in meta and not isinstance(meta[key], types):
            want = " or ".join("null" if t is type(None) else t.__name__ for t in types)
            raise DataFormatError(
                f"{where}: attribute 'meta': key '{key}' is {type(meta[key]).__name__}, "
                f"expected {want}"
            )
    if isinstance(meta.get("seed"), bool):
        raise DataFormatError(f"{where}: attribute 'meta': key 'seed' is bool, expected int")


def read_run(path: str | os.PathLike) -> RunLog:
    """Read and validate a run log written by :func:`write_run`.

    Parameters
    ----------
    path : the file

    Returns
    -------
    RunLog
        Episodes in file order; ``source`` is ``str(path)``.

    Raises
    ------
    DataFormatError
        Missing or truncated file, another kind (the message names both), a newer version,
        or inconsistent content (the message names the file, the episode and the field).
    """
    path = Path(path)
    with open_mbi(path, ("run",)) as f:
        config_yaml = attr_str(f, "config", path)
        state_names = read_str_list(f, "state_names", path)
        units = read_str_list(f, "units", path)
        periodic = attr_bool_list(f, "periodic", path)
        input_names = read_str_list(f, "input_names", path)
        input_units = read_str_list(f, "input_units", path) if "input_units" in f.attrs else []
        Ts = attr_float(f, "Ts", path, 0.0, lo_open=True)
        meta = _load_json(read_attr(f, "meta", path), str(path), "meta")
        _check_meta(meta, str(path))
        d, n_u = len(state_names), len(input_names)
        if not (0 < d <= MAX_DIM and 0 < n_u <= MAX_DIM):
            raise DataFormatError(
                f"{path}: declares {d} state dimensions and {n_u} inputs, expected 1 to "
                f"{MAX_DIM} of each"
            )
        if "episodes" not in f or not isinstance(f["episodes"], h5py.Group):
            raise DataFormatError(f"{path}: missing group '/episodes'")
        root = f["episodes"]
        names = []
        for name in root:
            m = _GROUP_RE.match(name)
            if m is None or not isinstance(root[name], h5py.Group):
                raise DataFormatError(
                    f"{path}: unexpected entry '/episodes/{name}', expected groups ep_000, ..."
                )
            names.append((int(m.group(1)), name))
        n_episodes = attr_int(f, "n_episodes", path, 0, default=None)
        if n_episodes is not None and n_episodes != len(names):
            raise DataFormatError(
                f"{path}: root attribute 'n_episodes' is {n_episodes}, but the file holds "
                f"{len(names)} episodes"
            )
        episodes = []
        for _, name in sorted(names):
            g = root[name]
            where = f"{path}: episode {name}"
            # every shape from metadata first: nothing is read from an episode that cannot fit
            shapes = {fname: dataset_shape(g, fname, where) for fname, _ in _FIELDS}
            _check_episode_shapes(where, shapes, d, n_u, DataFormatError)
            arrays = {
                fname: read_dataset(
                    g, fname, where, shapes[fname], dtype, integral=fname in _INTEGRAL
                )
                for fname, dtype in _FIELDS
            }
            _check_episode(where, arrays, d, n_u, DataFormatError)
            if (arrays["memory_size"] < 0).any() or (arrays["step_time"] < 0).any():
                raise DataFormatError(
                    f"{where}: 'memory_size' and 'step_time' must not be negative"
                )
            info = _load_json(read_attr(g, "info", path, default="{}"), where, "info")
            end = attr_str(g, "end", path, default=None)  # absent: an older file
            if end is not None and end not in ENDS:
                raise DataFormatError(
                    f"{where}: attribute 'end' is {end[:40]!r}, expected one of {', '.join(ENDS)}"
                )
            extras = {}
            if "extras" in g:
                xg = g["extras"]
                if not isinstance(xg, h5py.Group):
                    raise DataFormatError(f"{where}: 'extras' is not a group")
                for xname in xg:
                    # NaN is allowed here: a step the plant reported nothing for
                    extras[xname] = read_dataset(xg, xname, f"{where}: extras", shapes["t"])
            episodes.append(
                EpisodeLog(
                    index=attr_int(g, "index", path, 0),
                    interrupted=attr_bool(g, "interrupted", path),
                    info=info,
                    extras=extras,
                    end=end,
                    **arrays,
                )
            )
    try:
        return RunLog(
            episodes=episodes,
            Ts=Ts,
            state_names=tuple(state_names),
            units=tuple(units),
            periodic=periodic,
            input_names=tuple(input_names),
            input_units=tuple(input_units),
            config_yaml=config_yaml,
            meta=meta,
            source=str(path),
        )
    except InputError as exc:
        raise DataFormatError(f"{path}: {exc}") from None
