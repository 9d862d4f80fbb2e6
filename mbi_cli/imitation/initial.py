"""Initial states of imitation episodes, from the config's ``episode.initial`` (any plant).

Kinds (see :class:`mbi_cli.config.EpisodeInitialConfig`): a fixed ``state``; a per-state
``box`` (each named state uniform in its range, drawn in state order); a ``list`` of states
cycled over the episodes; the demonstrations' starts (``demo_start``, cycled). Any kind takes
a uniform ``spread`` around it. Periodic states are wrapped into [-pi, pi) at the end.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mbi_cli.core.angles import wrap_angle
from mbi_cli.errors import ConfigError, InputError

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = ["InitialStates"]


class InitialStates:
    """The initial-state distribution of a config.

    Parameters
    ----------
    config : Config
    demo_starts : (k, n_state) array, optional
        First states of the demonstrations, for ``kind: demo_start``; default the plant's
        teacher start (its ``PlantSpec.demo_start``).
    """

    def __init__(self, config: Config, demo_starts: np.ndarray | None = None) -> None:
        self.init = config.episode.initial
        self.names = tuple(config.system.state_names)
        self.periodic = np.asarray(config.system.periodic, dtype=bool)
        self._config = config
        self._starts = None if demo_starts is None else np.atleast_2d(np.asarray(demo_starts))
        n = len(self.names)
        if self._starts is not None and self._starts.shape[1] != n:
            raise InputError(f"demo_starts: expected {n} columns, got {self._starts.shape[1]}")

    def _base(self) -> np.ndarray:
        n = len(self.names)
        return np.zeros(n) if self.init.state is None else np.asarray(self.init.state, float)

    def _demo_starts(self) -> np.ndarray:
        if self._starts is None:
            spec = self._config.plant_spec
            if spec.demo_start is None:
                raise ConfigError(
                    f"{self._config.source}: episode.initial.kind: demo_start needs the "
                    "demonstrations (imitate --demos FILE): this plant has no teacher start"
                )
            self._starts = np.atleast_2d(np.asarray(spec.demo_start(self._config), float))
        return self._starts

    def for_episodes(self, episodes: int, seed: int) -> np.ndarray:
        """The true initial state of each of ``episodes`` episodes, shape (episodes, n)."""
        init = self.init
        out = np.tile(self._base(), (episodes, 1))
        if init.kind == "box":
            rng = np.random.default_rng(seed)
            ranges = dict(init.box or ())
            for j, name in enumerate(self.names):
                if name in ranges:
                    out[:, j] = rng.uniform(*ranges[name], size=episodes)
        elif init.kind == "list":
            states = np.asarray(init.states, dtype=float)
            out = states[np.arange(episodes) % len(states)].copy()
        elif init.kind == "demo_start":
            starts = self._demo_starts()
            out = starts[np.arange(episodes) % len(starts)].copy()
        if init.spread is not None:
            rng = np.random.default_rng([seed, 1])
            w = np.asarray(init.spread, dtype=float)
            out += rng.uniform(-w, w, size=out.shape)
        return self._wrapped(out)

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """One true initial state, shape (n,), from ``rng`` (a plant's own draws)."""
        init = self.init
        s = self._base()
        if init.kind == "box":
            ranges = dict(init.box or ())
            for j, name in enumerate(self.names):
                if name in ranges:
                    s[j] = rng.uniform(*ranges[name])
        elif init.kind == "list":
            states = np.asarray(init.states, dtype=float)
            s = states[rng.integers(len(states))].copy()
        elif init.kind == "demo_start":
            starts = self._demo_starts()
            s = starts[rng.integers(len(starts))].copy()
        if init.spread is not None:
            w = np.asarray(init.spread, dtype=float)
            s = s + rng.uniform(-w, w)
        return self._wrapped(s)

    def _wrapped(self, x: np.ndarray) -> np.ndarray:
        return np.where(self.periodic, wrap_angle(x), x)
