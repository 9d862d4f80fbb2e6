"""Many episodes at once from a frozen model: evaluation in lockstep, learning off.

:func:`imitate_frozen` runs N episodes of Algorithm 3 side by side with the reference and
inverse models fixed (nothing is learned). Each control step makes one compiled call for all
N episodes -- per episode exactly the model work of :class:`mbi_cli.llr.ControlStepper`
without a previous transition (the reference query with its guard, the desired state, the
inverse query at ``[s, ds]``) -- then clips the inputs and steps each episode's own plant.

Episode k comes out exactly as if it had run alone through
:func:`mbi_cli.imitation.loop.run_episode` with learning switched off
(:class:`FrozenController`; :func:`frozen_one_by_one` is that one-by-one run), from a fresh
plant made by ``make_plant`` and reseeded with :func:`plant_seed`. The only differences
are timings: ``step_time`` is the lockstep call's time shared out over the episodes it
served, so ``DEADLINE_MISS`` compares that share with ``Ts``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from numba import njit

from mbi_cli import signals
from mbi_cli.config import Config
from mbi_cli.core.episode import (
    DEADLINE_MISS,
    GUARD,
    SATURATED,
    EpisodeLog,
)
from mbi_cli.core.plant import Plant
from mbi_cli.errors import InputError, PlantError
from mbi_cli.imitation.loop import _Controller, _run_delay, episode_steps, run_episode
from mbi_cli.imitation.recorder import EpisodeRecorder
from mbi_cli.imitation.state_filter import state_filter_for
from mbi_cli.llr import LLR, kernels, warm_up

__all__ = ["FrozenController", "frozen_one_by_one", "imitate_frozen", "plant_seed"]


@njit(cache=True)
def _frozen_step(
    Xr, Yr, idsr, nr, wpr, hpr, Sr, Xi, Yi, epsi, idsi, ni, wpi, hpi, Si, S, active, info,
    DS, DES, U, GREF, GINV,
):  # fmt: skip
    """``kernels.control_step`` without learning for each active row of ``S`` (N, d).

    ``Sr``, ``Si``: the models' search states. Writes ``DS``, ``DES`` (N, d), ``U`` (N, n_u)
    and the guard flags ``GREF``, ``GINV`` (N,). Returns -1 - r for the first row r that
    holds NaN or inf, else 0.
    """
    zero_u = np.zeros(Yi.shape[1])
    for r in range(S.shape[0]):
        if not active[r]:
            continue
        s = S[r]
        st = kernels.control_step(
            Xr, Yr, idsr, nr, wpr, hpr, Sr, Xi, Yi, epsi, idsi, ni, wpi, hpi, Si, s, s,
            zero_u, False, 0, info, DS[r], DES[r], U[r],
        )  # fmt: skip
        if st < 0:
            return -1 - r
        GREF[r] = info[5] == 1.0
        GINV[r] = info[4] == 1.0
    return 0


def _batched_model_step(
    reference: LLR, inverse: LLR, S: np.ndarray, active: np.ndarray, out: tuple
) -> None:
    """One compiled call: desired states, unclipped inputs and guard flags of active rows."""
    ref, inv = reference, inverse
    DS, DES, U, GREF, GINV = out
    info = np.zeros(6)
    st = _frozen_step(
        ref._X, ref._Y, ref._ids, ref._n, ref._wp, ref._hp, ref._search(), inv._X, inv._Y,
        inv._eps, inv._ids, inv._n, inv._wp, inv._hp, inv._search(), S, active, info, DS, DES,
        U, GREF, GINV,
    )  # fmt: skip
    if st < 0:
        raise InputError(f"episode {-1 - st}: the measured state contains NaN or inf")


class FrozenController(_Controller):
    """The loop's controller with learning switched off: every step queries the models as
    the first step of an episode does (no previous transition), and nothing is learned.
    Under the delay the inverse memory was learned with, the current state is predicted
    from a forward model rebuilt from that memory (and not learned further either). A state
    filter (``inverse.state_filter``; ``auto`` with the gains the inverse file keeps) filters
    along each episode with a forward model rebuilt from the memory, and learns nothing."""

    def __init__(self, reference: LLR, inverse: LLR, config: Config, rng: np.random.Generator):
        super().__init__(reference, inverse, config, rng, _run_delay(config, inverse, None))
        self.stuck = None  # an evaluation explores nothing (and the lockstep kernel cannot)
        if self.state_filter is not None:
            self.state_filter.freeze_from(inverse)

    def act(self, s, prev_s, prev_u):
        sf = self.state_filter
        if sf is None:
            return super().act(s, None, None)
        s, _ = self._filter(s, prev_s)  # along the episode (the filter needs the last step)
        self.state_filter = None  # the models are asked as at an episode's first step
        try:
            return super().act(s, None, None)
        finally:
            self.state_filter = sf

    def learn_last(self, prev_s, s, prev_u) -> None:
        pass


def plant_seed(seed: int, episode: int) -> int:
    """The seed episode ``episode``'s plant is reset with (its sensor noise), from ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1)[0])


def _check(reference: LLR, inverse: LLR, config: Config, initial) -> np.ndarray:
    d = config.system.n_state
    init = np.asarray(initial, dtype=float)
    if init.ndim != 2 or init.shape[0] < 1 or init.shape[1] != d:
        raise InputError(
            f"initial_states: expected shape (N, {d}) with N >= 1, got {np.shape(initial)}"
        )
    if not np.all(np.isfinite(init)):
        raise InputError("initial_states: contains NaN or inf")
    if reference.n_inputs != d or reference.n_outputs != d:
        raise InputError(
            f"reference: maps {reference.n_inputs} -> {reference.n_outputs}, the config's "
            f"system has {d} states"
        )
    if inverse.n_inputs != 2 * d or inverse.n_outputs != config.system.n_input:
        raise InputError(
            f"inverse: maps {inverse.n_inputs} -> {inverse.n_outputs}, expected {2 * d} -> "
            f"{config.system.n_input} for the config's system"
        )
    if len(reference) == 0:
        raise InputError("reference: the memory is empty; fit it from demonstrations first")
    boot = config.inverse.bootstrap_steps
    if len(inverse) < max(1, boot):
        # a frozen memory never grows: the loop would draw bootstrap inputs every step
        raise InputError(
            f"inverse: a frozen model needs at least {max(1, boot)} samples "
            f"(inverse.bootstrap.steps), it holds {len(inverse)}"
        )
    return init


def _new_plant(make_plant: Callable[[], Plant], config: Config) -> Plant:
    plant = make_plant()
    if plant.n_state != config.system.n_state or plant.n_input != config.system.n_input:
        raise InputError(
            f"plant: {plant.n_state} states and {plant.n_input} inputs, the config's system "
            f"has {config.system.n_state} and {config.system.n_input}"
        )
    return plant


def imitate_frozen(
    make_plant: Callable[[], Plant],
    reference: LLR,
    inverse: LLR,
    config: Config,
    initial_states: np.ndarray,
    *,
    seed: int,
) -> list[EpisodeLog]:
    """N episodes of ``episode_steps(config)`` steps in lockstep, learning off.

    Parameters
    ----------
    make_plant : () -> Plant
        Makes one plant per episode (each is reset with ``seed=plant_seed(seed, k)``, then
        with ``state=initial_states[k]``).
    reference : LLR, d -> d
    inverse : LLR, 2 d -> n_u
        Read only: neither model changes.
    config : the run's config (episode length, input limits, bootstrap size)
    initial_states : (N, d) true initial states, N >= 1
    seed : seeds the plants' random sources (sensor noise)

    An inverse memory learned under a measurement delay (``inverse.meta["delay_samples"]``
    > 0), or a run whose state filter acts (:func:`~mbi_cli.imitation.state_filter.
    state_filter_for`), runs its episodes one by one instead (:func:`frozen_one_by_one`):
    the lockstep kernel predicts and filters no state.

    Returns
    -------
    list of EpisodeLog, length N
        Episode k has ``index`` k. A plant that ends its episode (``info["done"]``) or fails
        (PlantError) ends only that episode, as the loop would; Ctrl-C ends all of them
        after the current step, each ``interrupted``.

    Raises
    ------
    InputError
        Bad ``initial_states`` shape or values, models that do not fit the config, or an
        inverse model too small to run without bootstrap inputs.
    """
    from mbi_cli.imitation.choose import with_models

    config = with_models(config, reference, inverse)  # settings at auto: what the models use
    init = _check(reference, inverse, config, initial_states)
    if (
        _run_delay(config, inverse, None)
        or state_filter_for(config, reference, inverse) is not None
    ):
        # the lockstep kernel knows no delay and no state filter: one by one
        return frozen_one_by_one(make_plant, reference, inverse, config, init, seed=seed)
    N, d = init.shape
    n_u = config.system.n_input
    n_steps = episode_steps(config)
    Ts = config.system.Ts
    u_low = np.asarray(config.system.u_low, dtype=float)
    u_high = np.asarray(config.system.u_high, dtype=float)
    plants = [_new_plant(make_plant, config) for _ in range(N)]
    S = np.empty((N, d))
    for k, plant in enumerate(plants):
        plant.reset(seed=plant_seed(seed, k))
        S[k], _ = plant.reset(state=init[k])
    recs = [EpisodeRecorder(n_steps, d, n_u) for _ in range(N)]
    for k, rec in enumerate(recs):
        rec.state[0] = S[k]
    active = np.ones(N, dtype=np.bool_)
    interrupted = np.zeros(N, dtype=bool)
    out = (np.zeros((N, d)), np.zeros((N, d)), np.zeros((N, n_u)), np.zeros(N, np.bool_),
           np.zeros(N, np.bool_))  # fmt: skip
    _, DES, U, GREF, GINV = out
    with signals.no_raise():  # numba's JIT would swallow a KeyboardInterrupt
        warm_up()
        _batched_model_step(reference, inverse, S, np.zeros(N, np.bool_), out)  # compiles
    mem = len(inverse)
    pc = time.perf_counter
    with signals.checkpointed() as stop:
        try:
            for t in range(n_steps):
                signals.check()  # between steps, never inside the models
                rows = np.flatnonzero(active)
                if rows.size == 0:
                    break
                t0 = pc()
                _batched_model_step(reference, inverse, S, active, out)
                share = (pc() - t0) / rows.size
                # the loop's clip and flags, all episodes at once (elementwise: bit-identical)
                ua = np.minimum(np.maximum(U, u_low), u_high)
                fl = np.where(GREF | GINV, GUARD, 0).astype(np.uint8)
                fl[np.any(ua != U, axis=1)] |= SATURATED
                if share > Ts:
                    fl |= DEADLINE_MISS
                for k in rows:
                    rec = recs[k]
                    try:
                        s_next, info = plants[k].step(ua[k].copy())
                    except PlantError as exc:
                        interrupted[k], active[k] = True, False
                        rec.info["plant_error"] = str(exc)
                        continue
                    f = int(fl[k]) | rec.plant_flags(info, t)
                    rec.record(t, DES[k], ua[k], s_next, f, share, mem)
                    S[k] = s_next
                    if rec.plant_ended(info):
                        active[k] = False
        except KeyboardInterrupt:
            interrupted[active] = True
    if stop:
        interrupted[active] = True
    return [rec.log(k, Ts, bool(interrupted[k])) for k, rec in enumerate(recs)]


def frozen_one_by_one(
    make_plant: Callable[[], Plant],
    reference: LLR,
    inverse: LLR,
    config: Config,
    initial_states: np.ndarray,
    *,
    seed: int,
) -> list[EpisodeLog]:
    """The same episodes as :func:`imitate_frozen`, one after another through the loop's
    :func:`~mbi_cli.imitation.loop.run_episode` with a :class:`FrozenController` (the
    baseline it is checked and timed against). Parameters and result as there."""
    init = _check(reference, inverse, config, initial_states)
    with signals.no_raise():
        warm_up()
    # the rng feeds only bootstrap inputs, which a model that passed _check never draws
    controller = FrozenController(reference, inverse, config, np.random.default_rng(seed))
    n_steps = episode_steps(config)
    logs = []
    for k in range(init.shape[0]):
        plant = _new_plant(make_plant, config)
        plant.reset(seed=plant_seed(seed, k))
        logs.append(run_episode(plant, controller, index=k, n_steps=n_steps, initial_state=init[k]))
    return logs
