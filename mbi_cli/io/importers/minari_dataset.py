"""Demonstrations from a Minari dataset (``mbi import minari:DATASET_ID`` or its folder).

Minari is the offline-dataset format of the Gymnasium world: episodes of observations,
actions, rewards, terminations and truncations, written by Minari's ``DataCollector`` around
a Gymnasium environment. mbi reads it with Minari itself (``pip install 'mbi-cli[minari]'``):
``minari:ID`` is a dataset in Minari's local data path (``$MINARI_DATASETS_PATH``, default
``~/.minari/datasets``; mbi never downloads one: ``minari download ID`` does), a folder is a
dataset's own folder (holding ``data/metadata.json``).

Decisions:

- Each episode's observations (n + 1 of them for n steps) become one demonstration's states:
  as the config's plant reads its own (``PlantSpec.states_of_observations``: a Gymnasium
  config's ``plant.observation`` mapping, columns and ``atan2`` of two), else column i as
  state i when the observation has exactly the config's number of entries (noted).
  Actions, rewards and infos are not read: mbi learns from states.
- Minari stores no time: sample k is at ``k Ts``, ``Ts`` the config's (for a ``gymnasium``
  config the environment's ``dt``, checked when the config was loaded). A dataset recorded
  from another environment than the config's ``plant.env_id`` is noted.
- Only flat (Box) observations; a dict or tuple observation space is refused naming it.
- A dataset written by ``mbi export`` (:func:`export_minari`) says so in its metadata (key
  ``mbi``: state names, Ts, each episode's direction): its observations are mbi states, taken
  by name (any column order), not read as the environment's observations; a Ts other than the
  config's is refused naming both.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mbi_cli.errors import DataFormatError, InputError, optional_module

if TYPE_CHECKING:
    from mbi_cli.config import Config
    from mbi_cli.io.demos import DemoSet

#: The prefix that names a dataset by its id: ``minari:namespace/name-v0``.
PREFIX = "minari:"
_ID = re.compile(r"[A-Za-z0-9_.\-]+(/[A-Za-z0-9_.\-]+)*")


def is_minari_source(path: str | os.PathLike) -> bool:
    """``minari:ID``, or a Minari dataset folder (it holds ``data/metadata.json``)."""
    text = os.fspath(path)
    if text.startswith(PREFIX):
        return True
    p = Path(text)
    return p.is_dir() and (p / "data" / "metadata.json").is_file()


def _minari() -> Any:
    return optional_module("minari", "reading a Minari dataset needs Minari", "minari")


def _open(source: str, minari: Any) -> Any:
    if source.startswith(PREFIX):
        dataset_id = source[len(PREFIX) :]
        if not _ID.fullmatch(dataset_id) or len(dataset_id) > 200:
            raise InputError(f"{source}: expected minari:ID, e.g. minari:D4RL/door/human-v2")
        try:
            return minari.load_dataset(dataset_id, download=False)
        except Exception as exc:  # noqa: BLE001 - Minari's errors say which dataset
            raise DataFormatError(
                f"{source}: no local Minari dataset of that id ({type(exc).__name__}: {exc}); "
                f"mbi never downloads: 'minari download {dataset_id}' first, or give its folder"
            ) from None
    try:
        return minari.MinariDataset(Path(source) / "data")
    except Exception as exc:  # noqa: BLE001 - a damaged dataset: one line
        raise DataFormatError(
            f"{source}: cannot read it as a Minari dataset ({type(exc).__name__}: {exc})"
        ) from None


def read_minari(source: str | os.PathLike, config: Config, notes: list[str] | None) -> DemoSet:
    """The demonstrations of a Minari dataset (see the module docstring)."""
    from mbi_cli.io.importers.common import RawDemo, finish

    minari = _minari()
    text = os.fspath(source)
    ds = _open(text, minari)
    # the plant's own reading of an observation (a Gymnasium config's plant.observation)
    reader = config.plant_spec.states_of_observations
    ours = _mbi_metadata(ds, text)
    if ours is not None:
        reader = _reader_of_export(ours, config, text)
    env_id = getattr(getattr(getattr(ds, "spec", None), "env_spec", None), "id", None)
    mine = getattr(config.plant, "env_id", None)
    foreign = ours is None and env_id is not None and mine is not None and env_id != mine
    if foreign and notes is not None:
        notes.append(
            f"{text}: recorded from {env_id}, the config's environment is {mine}: states "
            "read as the config's plant reads its observations"
        )
    Ts, n = config.system.Ts, config.system.n_state
    raws = []
    noted = False
    directions = ours["directions"] if ours is not None else []
    for episode in ds.iterate_episodes():
        obs = episode.observations
        if not isinstance(obs, np.ndarray):
            raise DataFormatError(
                f"{text}: episode {episode.id}: observations of type {type(obs).__name__}; "
                "mbi imports flat (Box) observations only"
            )
        obs = np.asarray(obs, dtype=float).reshape(len(obs), -1)
        if reader is not None:
            try:
                state = np.asarray(reader(config, obs), dtype=float)
            except InputError as exc:
                raise DataFormatError(f"{text}: episode {episode.id}: {exc}") from None
        elif obs.shape[1] == n:
            state = obs.copy()
            if not noted and notes is not None:
                names = ", ".join(config.system.state_names)
                notes.append(f"{text}: observation entries taken in order as {names}")
                noted = True
        else:
            raise DataFormatError(
                f"{text}: episode {episode.id}: observations of {obs.shape[1]} entries, the "
                f"config's states are {n}; use a config whose plant reads them (a Gymnasium "
                "config's plant.observation)"
            )
        bad = ~np.isfinite(state).all(axis=1)
        if bad.any():
            raise DataFormatError(
                f"{text}: episode {episode.id}, step {int(np.argmax(bad))}: a value that is "
                "not finite"
            )
        if len(state) < 2:
            raise DataFormatError(f"{text}: episode {episode.id}: fewer than 2 observations")
        direction = directions[len(raws)] if len(raws) < len(directions) else ""
        raws.append(RawDemo(t=Ts * np.arange(len(state)), state=state, direction=direction,
                         source=f"minari:{episode.id}",
                         where=lambda i, e=episode.id: f"episode {e}, step {i}"))  # fmt: skip
    if not raws:
        raise DataFormatError(f"{text}: no episodes")
    if notes is not None:
        how = "written by mbi export, states by name" if ours is not None else "the config's"
        notes.append(f"{text}: {len(raws)} episode(s), sample k at k Ts = {Ts:g} s ({how})")
    return finish(raws, config, Path(text), notes)


# -- mbi's own datasets: written by mbi export, read back by name -----------------------------

#: The metadata key of a dataset that mbi wrote (its observations are mbi states).
META_KEY = "mbi"


def _mbi_metadata(ds: Any, text: str) -> dict | None:
    meta = getattr(getattr(ds, "storage", None), "metadata", {}).get(META_KEY)
    if meta is None:
        return None
    names, Ts, dirs = (meta.get(k) if isinstance(meta, dict) else None
                       for k in ("state_names", "Ts", "directions"))  # fmt: skip
    if not (isinstance(names, list) and all(isinstance(n, str) for n in names)
            and isinstance(Ts, int | float) and isinstance(dirs, list)):  # fmt: skip
        raise DataFormatError(
            f"{text}: metadata '{META_KEY}': expected state_names (list of text), Ts (s) and "
            "directions (list), as mbi export writes them"
        )
    return {"state_names": names, "Ts": float(Ts), "directions": [str(d) for d in dirs]}


def _reader_of_export(meta: dict, config: Config, text: str) -> Any:
    names, wanted = meta["state_names"], config.system.state_names
    missing = [s for s in wanted if s not in names]
    if missing:
        raise DataFormatError(
            f"{text}: states {names} (written by mbi export); the config's "
            f"system.state_names {list(wanted)} need {missing} too"
        )
    if not np.isclose(meta["Ts"], config.system.Ts, rtol=1e-9, atol=0.0):
        raise DataFormatError(
            f"{text}: recorded at Ts = {meta['Ts']:.9g} s (written by mbi export), the config's "
            f"system.Ts is {config.system.Ts:.9g} s; use a config with that Ts"
        )
    columns = [names.index(s) for s in wanted]

    def read(_config: Config, obs: np.ndarray) -> np.ndarray:
        if obs.shape[1] != len(names):
            raise InputError(f"observations of {obs.shape[1]} entries, expected {len(names)}")
        return obs[:, columns]

    return read


def export_minari(demo_set: DemoSet, target: str | os.PathLike, *, overwrite: bool = True) -> Path:
    """Write ``demo_set`` as a Minari dataset, in a folder or in Minari's local data path.

    Each demonstration becomes an episode: its n states the observations (float64, a Box of
    the states' size without bounds), n - 1 steps with an *empty* action (a Box of shape
    (0,): demonstrations hold states only, and Minari requires an action per step), reward 0,
    no termination, truncated at the last step. No environment spec: the observations are
    mbi's states (e.g. a pendulum's angle and velocity), not an environment's own. The
    metadata's ``mbi`` key keeps the state names, Ts and directions; :func:`read_minari`
    reads such a dataset back bit for bit. Written with Minari itself (no jax needed), built
    beside the target and renamed into place.

    Parameters
    ----------
    demo_set : DemoSet with at least one demonstration
    target : ``minari:ID`` (``(namespace/)name-vN``, in ``$MINARI_DATASETS_PATH`` or
        ``~/.minari/datasets``, where ``minari.load_dataset(ID)`` finds it) or a folder (its
        dataset id is the folder's name, with ``-v0`` added when it has no version)

    Returns
    -------
    Path
        The dataset's folder (it holds ``data/metadata.json`` and ``data/main_data.hdf5``).

    Raises
    ------
    InputError
        An empty set, a malformed id, or Minari missing.
    OutputError
        The target exists and ``overwrite`` is False, or it is not a Minari dataset (never
        replaced), or it cannot be written (nothing is changed).
    """
    from mbi_cli.storage.outputs import replace_folder

    minari = optional_module("minari", "writing a Minari dataset needs Minari", "minari")
    from minari.dataset.minari_dataset import parse_dataset_id

    if not demo_set.demos:
        raise InputError(f"{target}: expected a DemoSet with at least one demonstration")
    text = os.fspath(target)
    if text.startswith(PREFIX):
        dataset_id = text[len(PREFIX) :]
        try:
            namespace = parse_dataset_id(dataset_id)[0]
        except ValueError:
            raise InputError(
                f"{text}: expected minari:(namespace/)name-vN, e.g. minari:mbi/pendulum-v0"
            ) from None
        from minari.storage import get_dataset_path

        folder = Path(get_dataset_path(dataset_id))
    else:
        folder, namespace = Path(text), None
        name = re.sub(r"[^A-Za-z0-9_.\-]", "_", folder.name) or "mbi"
        dataset_id = name if re.search(r"-v\d+$", name) else f"{name}-v0"
    path = replace_folder(
        folder,
        lambda tmp: _write_minari(tmp, dataset_id, demo_set, minari),
        "exported Minari dataset",
        overwrite=overwrite,
        replaceable=lambda p: (p / "data" / "metadata.json").is_file(),
        kind="a Minari dataset folder (data/metadata.json)",
    )
    if namespace is not None:
        from minari.namespace import create_namespace, list_local_namespaces

        if namespace not in list_local_namespaces():
            create_namespace(namespace)
    return path


@contextlib.contextmanager
def _datasets_path(root: Path) -> Iterator[None]:
    # Minari writes where $MINARI_DATASETS_PATH says; pointed at a scratch folder for the build
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _write_minari(folder: Path, dataset_id: str, demo_set: DemoSet, minari: Any) -> None:
    import gymnasium as gym
    from minari.data_collector.episode_buffer import EpisodeBuffer

    d = len(demo_set.state_names)
    buffers = []
    for i, demo in enumerate(demo_set.demos):
        n = len(demo.t) - 1
        buffers.append(EpisodeBuffer(
            id=i, observations=np.asarray(demo.state, np.float64), actions=np.zeros((n, 0)),
            rewards=np.zeros(n), terminations=np.zeros(n, bool),
            truncations=np.arange(n) == n - 1, infos={},
        ))  # fmt: skip
    root = folder.resolve() / ".build"  # absolute: Minari joins a relative one twice
    with _datasets_path(root), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Minari's advice to name an author, a permalink, an env
        ds = minari.create_dataset_from_buffers(
            dataset_id,
            buffers,
            observation_space=gym.spaces.Box(-np.inf, np.inf, (d,), np.float64),
            action_space=gym.spaces.Box(np.zeros(0), np.zeros(0), (0,), np.float64),
            algorithm_name="mbi demonstrations (states only)",
            description=(
                f"{len(buffers)} demonstration(s) exported by mbi: observations are the states "
                f"{', '.join(demo_set.state_names)} ({', '.join(demo_set.units)}) sampled every "
                f"{demo_set.Ts:g} s; actions are empty (states only), rewards 0"
            ),
        )
        ds.storage.update_metadata({META_KEY: {
            "state_names": list(demo_set.state_names), "units": list(demo_set.units),
            "Ts": float(demo_set.Ts), "periodic": [bool(p) for p in demo_set.periodic],
            "directions": [d.direction for d in demo_set.demos],
        }})  # fmt: skip
        del ds
    os.replace(root / dataset_id / "data", folder / "data")
    shutil.rmtree(root)
