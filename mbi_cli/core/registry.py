"""The plant registry: ``plant.type`` -> :class:`PlantSpec`.

A plant is one module that builds a :class:`PlantSpec` and registers it, the way Gymnasium
environments register with ``register(id=...)`` and LeRobot robot configs with
``RobotConfig.register_subclass(...)``. The spec owns everything plant-specific: the schema of
the config's ``plant`` section (and ``teacher`` section), defaults for the rest of the config
(state names, metric weights, initial states, success criterion...), the simulator or driver,
an optional simulated teacher, and optional metrics and plots of its own. The core (LLR, the
Algorithm 3 loop, files, generic metrics, the command line) only ever asks this registry.

Where plants come from, looked up by name only when a config asks for one (so importing the
core imports no plant):

1. :func:`register` called by already imported code (e.g. a test, a user's script);
2. the built-in plants of this package (:data:`BUILTIN`);
3. other installed packages, through the Python entry-point group ``mbi.plants``: a
   distribution declares ``[project.entry-points."mbi.plants"] myrobot =
   "mypkg.myrobot:SPEC"`` and ``plant: {type: myrobot}`` then works.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mbi_cli.errors import ConfigError, InputError

if TYPE_CHECKING:
    from mbi_cli.config import Config
    from mbi_cli.core.demo import Demo
    from mbi_cli.core.plant import Plant
    from mbi_cli.io.demos import DemoSet
    from mbi_cli.io.runs import RunLog
    from mbi_cli.schema import Context

__all__ = [
    "BUILTIN",
    "DEFAULT_PLANT",
    "ENTRY_POINT_GROUP",
    "PLUGINS_ENV",
    "PlantSpec",
    "available",
    "get",
    "load_env_plugins",
    "load_plugin",
    "probing_allowed",
    "use_plugins",
    "register",
    "stored_config",
]

#: Entry-point group through which other packages add plants.
ENTRY_POINT_GROUP = "mbi.plants"

#: Plants of this package: name -> "module:attribute" of their spec (imported on demand).
BUILTIN: dict[str, str] = {
    "pendulum": "mbi_cli.plants.pendulum.spec:SPEC",
    "edro": "mbi_cli.plants.edro.spec:SPEC",
    "gymnasium": "mbi_cli.plants.gym.spec:SPEC",
}

#: ``plant.type`` of a config that names none (the paper's first experiment).
DEFAULT_PLANT = "pendulum"


@dataclass(frozen=True)
class PlantSpec:
    """Everything mbi needs to know about one kind of plant.

    Attributes
    ----------
    name : str
        The ``plant.type`` it registers under.
    section : type
        Schema of the config's ``plant`` section (a frozen dataclass of
        :func:`mbi_cli.schema.setting` / :func:`~mbi_cli.schema.section` fields, with a
        ``type`` setting).
    make_plant : callable ``(config) -> Plant``
        The simulator (or driver) of a validated config.
    description : str
        One line for listings.
    defaults : mapping
        Defaults for the rest of the config, as a partial YAML mapping (e.g.
        ``{"system": {"state_names": [...]}, "reference": {"weights": [...]}}``); the file's
        keys override them.
    teacher_section : type, optional
        Schema of the ``teacher`` section (keys of the simulated teacher); default the core
        :class:`~mbi_cli.config.TeacherConfig` (``duration_s``, ``seed``).
    record_demos : callable ``(config) -> list of Demo``, optional
        The simulated teacher (``mbi record`` without hardware, ``mbi run``).
    validate : callable ``(config, ctx) -> None``, optional
        Checks across keys (raise ``ctx.error(path, message)``).
    demo_start : callable ``(config) -> (n_state,) array``, optional
        The start of the demonstrations, for ``episode.initial.kind: demo_start`` when no
        demonstrations file is at hand.
    check_demos : callable ``(demo_set, config, path) -> None``, optional
        Plant-specific checks of demonstrations before a reference model is fitted.
    metrics : callable ``(run, demos, config) -> dict or None``, optional
        Extra evaluation of a run: a JSON-able dict with ``"episodes"`` (one dict per
        episode; a ``"success"`` key there overrides the generic criterion) and
        ``"summary"``, stored in the evaluation under ``metrics_key``.
    metrics_key : str
        Key of those metrics in the evaluation (e.g. ``"arm"``).
    summary_keys : tuple of str
        Keys of those metrics' ``"summary"`` copied into the evaluation's own summary (the
        headline numbers ``mbi evaluate`` and a sweep's table show), e.g. the arm's path error.
    table : callable ``(metrics) -> rich renderable``, optional
        How ``mbi evaluate`` prints them.
    plots : callable ``(run, folder, demos, config) -> list of Path``, optional
        Extra plots.
    serial_protocol : str
        The serial protocol of this kind of rig when ``serial.protocol: auto``.
    terminates : bool
        Whether its ``step`` may end an episode in a terminal state (``info["terminated"]``,
        as a Gymnasium environment at its goal); ``success.goal: terminated`` needs it.
    sampling_hint : callable ``(config) -> str or None``, optional
        A sentence on the plant's own sampling period (e.g. a simulator's step), added to
        the error when the config gives no ``system.Ts``.
    system_from : callable ``(plant, system) -> mapping or None``, optional
        Defaults of the ``system`` section read from what the raw ``plant`` section names
        (e.g. a Gymnasium environment's ``dt``, spaces and observation layout); ``system``
        is the file's own raw section (keys it gives win; a callable should not guess
        what depends on them). Called while a config is loaded, never for a config stored
        in a file (:func:`probing_allowed`); None (or a failure, left to ``validate`` to
        name) adds nothing.
    states_of_observations : callable ``(config, obs) -> states``, optional
        The states (n, n_state) of recorded observations (n, k), read as the plant reads its
        own (``mbi import`` of a Minari dataset's episodes); without it observation entry i
        is state i.
    view_3d : callable ``(states, config) -> {part: (n, k, 3) array}``, optional
        The plant in 3-D for the live view (``--view``, :mod:`mbi_cli.view`): for states of
        shape (n, d), each part's k points per state, m (k = 1: a point, e.g. an end
        effector; k > 1: a polyline, e.g. the links of an arm).
    """

    name: str
    section: type
    make_plant: Callable[[Config], Plant]
    description: str = ""
    defaults: Mapping[str, Any] = field(default_factory=dict)
    teacher_section: type | None = None
    record_demos: Callable[[Config], list[Demo]] | None = None
    validate: Callable[[Config, Context], None] | None = None
    demo_start: Callable[[Config], Any] | None = None
    check_demos: Callable[[DemoSet, Config, str], None] | None = None
    metrics: Callable[[RunLog, DemoSet | None, Config], dict | None] | None = None
    metrics_key: str = "plant"
    summary_keys: tuple[str, ...] = ()
    table: Callable[[dict], Any] | None = None
    plots: Callable[[RunLog, Path, DemoSet | None, Config], list[Path]] | None = None
    serial_protocol: str = "mbi-line"
    terminates: bool = False
    sampling_hint: Callable[[Config], str | None] | None = None
    view_3d: Callable[[Any, Config], Mapping[str, Any]] | None = None
    system_from: Callable[[Any, Any], Mapping[str, Any] | None] | None = None
    states_of_observations: Callable[[Config, Any], Any] | None = None

    def __post_init__(self) -> None:
        if not dataclasses.is_dataclass(self.section):
            raise InputError(f"PlantSpec {self.name!r}: section must be a dataclass schema")
        names = {f.name for f in dataclasses.fields(self.section)}
        if "type" not in names:
            raise InputError(f"PlantSpec {self.name!r}: its section needs a 'type' setting")


_registered: dict[str, PlantSpec] = {}


def register(spec: PlantSpec, *, replace: bool = False) -> PlantSpec:
    """Make ``spec`` available as ``plant.type: spec.name``; returns it.

    Raises InputError when the name is taken by another spec and ``replace`` is False.
    """
    if not isinstance(spec, PlantSpec):
        raise InputError(f"register: expected a PlantSpec, got {type(spec).__name__}")
    old = _registered.get(spec.name)
    if old is not None and old is not spec and not replace:
        raise InputError(f"plant type {spec.name!r} is already registered; pass replace=True")
    _registered[spec.name] = spec
    return spec


def _entry_points() -> dict[str, metadata.EntryPoint]:
    try:
        return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    except Exception:  # noqa: BLE001 - a broken installed distribution must not break mbi
        return {}


def _load(target: str, name: str) -> PlantSpec:
    module, _, attr = target.partition(":")
    try:
        obj = getattr(importlib.import_module(module), attr or "SPEC")
    except ImportError as exc:
        raise ConfigError(
            f"plant.type {name!r}: cannot import {module} ({exc}); is its package installed "
            "(with its optional extra, e.g. pip install 'mbi-cli[gym]')?"
        ) from None
    if not isinstance(obj, PlantSpec):
        raise ConfigError(f"plant.type {name!r}: {target} is not a PlantSpec")
    return _registered.setdefault(name, obj)


#: Environment variable naming plugin files or modules to import (os.pathsep-separated),
#: read by every mbi process when a plant type is not found otherwise (so a sweep's workers
#: and an evaluation see the plugins ``mbi --plugin`` loaded).
PLUGINS_ENV = "MBI_PLUGINS"
_plugins_loaded: set[str] = set()


def import_target(text: str, prefix: str) -> Any:
    """Import a Python file (``text`` ends in ``.py`` or holds a path separator; it is made
    the module ``prefix + its stem``) or a module by name, and return the module.

    Raises
    ------
    InputError
        Its message is the reason alone, for the caller to prefix with what named it: "no
        such Python file", "not a Python file Python can import", "importing it failed:
        <error>".
    """
    path = Path(text).expanduser()
    if not (text.endswith(".py") or os.sep in text or "/" in text):
        try:
            return importlib.import_module(text)
        except Exception as exc:  # noqa: BLE001 - the user's own code: one line naming it
            raise InputError(f"importing it failed: {type(exc).__name__}: {exc}") from None
    if not path.is_file():
        raise InputError("no such Python file")
    name = prefix + "".join(c if c.isalnum() else "_" for c in path.stem)
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise InputError("not a Python file Python can import")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickling look their module up
    try:
        spec.loader.exec_module(module)
    except BaseException as exc:
        sys.modules.pop(name, None)
        if not isinstance(exc, Exception):
            raise
        raise InputError(f"importing it failed: {type(exc).__name__}: {exc}") from None
    return module


def load_plugin(target: str | os.PathLike) -> str:
    """Import a plugin that registers plants: a Python file (``rail.py``) or a module name
    (``mypkg.myrobot``). Each target is imported once per process. Returns how
    ``$MBI_PLUGINS`` names it (a file by its absolute path).

    Raises
    ------
    InputError
        No such file or module, or importing it failed (the message names it and why).
    """
    text = os.fspath(target).strip()
    if not text:
        raise InputError("--plugin: expected a Python file or a module name, got nothing")
    is_file = text.endswith(".py") or os.sep in text
    key = str(Path(text).expanduser().resolve()) if is_file else text
    if key in _plugins_loaded:
        return key
    try:
        import_target(text, "mbi_plugin_")
    except InputError as exc:
        raise InputError(f"--plugin {text}: {exc}") from None
    _plugins_loaded.add(key)
    return key


def use_plugins(targets: Sequence[str | os.PathLike]) -> None:
    """Import the plugins of ``$MBI_PLUGINS`` and ``targets`` (``mbi --plugin``), and add
    ``targets`` to ``$MBI_PLUGINS``, so that the processes this one starts (a sweep's
    workers) find the same plants.

    Raises
    ------
    InputError
        A plugin that cannot be imported (a broken ``$MBI_PLUGINS`` entry says so).
    """
    try:
        load_env_plugins()
    except InputError as exc:
        raise InputError(f"${PLUGINS_ENV}: {exc}") from None
    given = [load_plugin(t) for t in targets]
    known = [p for p in os.environ.get(PLUGINS_ENV, "").split(os.pathsep) if p]
    if given:
        os.environ[PLUGINS_ENV] = os.pathsep.join(dict.fromkeys([*known, *given]))


def load_env_plugins() -> None:
    """Import the plugins ``$MBI_PLUGINS`` names (see :data:`PLUGINS_ENV`)."""
    for item in os.environ.get(PLUGINS_ENV, "").split(os.pathsep):
        if item.strip():
            load_plugin(item)


def available() -> list[str]:
    """Names of every plant type that can be looked up (registered, built in, installed)."""
    return sorted({*_registered, *BUILTIN, *_entry_points()})


def get(name: str) -> PlantSpec:
    """The spec of ``plant.type: name``, importing its module on first use.

    Raises
    ------
    ConfigError
        No such plant type (the message lists the known ones) or its module failed to load.
    """
    if name in _registered:
        return _registered[name]
    if name in BUILTIN:
        return _load(BUILTIN[name], name)
    eps = _entry_points()
    if name in eps:
        return _load(eps[name].value, name)
    if os.environ.get(PLUGINS_ENV):  # a worker or a later command of `mbi --plugin FILE`
        try:
            load_env_plugins()
        except InputError as exc:
            raise ConfigError(f"plant.type {name!r}: ${PLUGINS_ENV}: {exc}") from None
        if name in _registered:
            return _registered[name]
    raise ConfigError(f"unknown plant type {name!r} (expected one of: {', '.join(available())})")


_probing = contextvars.ContextVar("mbi_plant_probing", default=True)


@contextlib.contextmanager
def stored_config() -> Iterator[None]:
    """Within the block, configs being validated come from inside a file (a run log's or a
    model's stored config), not from the user: a plant's ``validate`` must not act on them
    (make an environment, open a path they name), only check what the text itself says."""
    token = _probing.set(False)
    try:
        yield
    finally:
        _probing.reset(token)


def probing_allowed() -> bool:
    """False while validating a config stored inside a file (see :func:`stored_config`)."""
    return _probing.get()
