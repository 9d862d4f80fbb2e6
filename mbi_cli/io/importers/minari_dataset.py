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
"""

from __future__ import annotations

import os
import re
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
    env_id = getattr(getattr(getattr(ds, "spec", None), "env_spec", None), "id", None)
    mine = getattr(config.plant, "env_id", None)
    if env_id is not None and mine is not None and env_id != mine and notes is not None:
        notes.append(
            f"{text}: recorded from {env_id}, the config's environment is {mine}: states "
            "read as the config's plant reads its observations"
        )
    Ts, n = config.system.Ts, config.system.n_state
    raws = []
    noted = False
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
        raws.append(RawDemo(t=Ts * np.arange(len(state)), state=state, direction="",
                         source=f"minari:{episode.id}",
                         where=lambda i, e=episode.id: f"episode {e}, step {i}"))  # fmt: skip
    if not raws:
        raise DataFormatError(f"{text}: no episodes")
    if notes is not None:
        notes.append(f"{text}: {len(raws)} episode(s), sample k at k Ts = {Ts:g} s (the config's)")
    return finish(raws, config, Path(text), notes)
