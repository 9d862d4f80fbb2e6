"""Algorithm 3 (imitation learning), plant-agnostic.

Each control step t, as the paper states it:

1. measure ``s_t``;
2. desired next state ``s_hat_{t+1} = R(s_t)`` (reference model; see ``models``);
3. input ``u_t = P^-1([s_t, wrap(s_hat_{t+1} - s_t)])`` (inverse model);
4. apply ``u_t``;
5. if t >= 1, learn from the *previous* transition: ``P^-1 <- LLR_Learn([s_{t-1},
   wrap(s_t - s_{t-1})], u_{t-1})`` — before the next measurement, so learning never delays
   the next input.

Steps 2, 3 and 5 run as one :class:`mbi_cli.llr.ControlStepper` call (the inverse query sees the
memory before the learning step, exactly as in the paper's order; one pass over memory
serves both neighbour searches). The
input learned is the one *applied*, after clipping to the plant's limits, since that is what
produced the transition. While the inverse memory (counting the step's learning) holds fewer
than ``inverse.bootstrap.steps`` samples (default k_P), the input comes from the bootstrap
rule (uniform random within the limits) instead of step 3: from an empty memory, exactly
the first ``bootstrap.steps`` steps. The inverse memory carries over from one episode to the
next; the last transition of an episode is learned once its final state has been measured.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mbi_cli import signals
from mbi_cli.config import Config
from mbi_cli.core.angles import wrap_periodic
from mbi_cli.core.episode import (
    BOOTSTRAP,
    DEADLINE_MISS,
    GUARD,
    NOT_LEARNED,
    SATURATED,
    EpisodeLog,
)
from mbi_cli.core.plant import Plant
from mbi_cli.errors import InputError, PlantError
from mbi_cli.imitation.delay import (
    DelayEstimate,
    estimate_delay,
    forward_model,
    min_transitions,
    roll_forward,
)
from mbi_cli.imitation.initial import InitialStates
from mbi_cli.imitation.recorder import EpisodeRecorder
from mbi_cli.imitation.state_filter import state_filter_for
from mbi_cli.imitation.stuck import StuckWatch
from mbi_cli.imitation.tracking import TrackingController
from mbi_cli.llr import LLR, ControlStepper, reference_step, warm_up

#: ``on_step(episode_index, t_seconds, tracking_error_norm, memory_size)``; a callback with
#: the attribute ``wants_detail = True`` (e.g. :class:`mbi_cli.view.RunView`) is also given a
#: fifth argument, the step's :class:`StepDetail`.
StepCallback = Callable[..., None]


@dataclass(frozen=True, slots=True)
class StepDetail:
    """What one control step did, for a ``wants_detail`` step callback (a live view).

    The arrays are the loop's own: valid during the call only (copy what you keep).

    Attributes
    ----------
    state : (d,) the measured state reached, ``s_{t+1}``
    desired : (d,) the desired next state ``R(s_t)``
    u : (n_u,) the input applied at step t (after clipping)
    error : (d,) the wrapped tracking error ``s_{t+1} - R(s_t)``
    flags : the step's bit set (see :mod:`mbi_cli.core.episode`)
    info : the plant's ``info`` of the step (e.g. ``lost``, ``corrupt``, ``rtt_s``)
    """

    state: np.ndarray
    desired: np.ndarray
    u: np.ndarray
    error: np.ndarray
    flags: int
    info: dict


@dataclass
class ImitationResult:
    """What :func:`imitate` returns: the episode logs and the learned inverse model.

    Attributes
    ----------
    episodes : list of EpisodeLog
    inverse : LLR
        The inverse model after the last completed step (the same object that was passed in).
    interrupted : bool
        True when a KeyboardInterrupt or a plant failure stopped the run; everything up to it
        is kept.
    plant_error : str or None
        The plant's failure (e.g. a dead serial link), when that stopped the run.
    message : str
        A sentence for the user about how the run ended.
    delay : int or None
        The measurement delay the run learned with, periods (stated, estimated, or the one the
        inverse memory was learned with); None when ``auto`` had too few bootstrap transitions
        to estimate it (they were learned as for a prompt sensor). Also kept in ``inverse.meta``
        (``delay_samples``), so the memory's file says it.
    delay_estimate : DelayEstimate or None
        The estimate, when this run made one.
    state_filter : list of float or None
        The state filter's gains at the end of the run, when ``inverse.state_filter: auto``
        chose them (also in ``inverse.chosen["state_filter"]``, with the evidence).
    explored : int
        Steps with random inputs because a state stood still (outside the demonstrated
        range, or the whole rig) while the reference asked it to move (``inverse.stuck_s``;
        flagged ``BOOTSTRAP`` in the episode logs).
    stuck_states : list of str
        The names of the states that were stuck then.
    """

    episodes: list[EpisodeLog] = field(default_factory=list)
    inverse: LLR | None = None
    interrupted: bool = False
    message: str = ""
    plant_error: str | None = None
    delay: int | None = None
    delay_estimate: DelayEstimate | None = None
    state_filter: list[float] | None = None
    explored: int = 0
    stuck_states: list[str] = field(default_factory=list)


#: ``inverse.stuck_s: auto`` in an episode the plant could not reset, s (the EdRo arm over
#: a link, ``rig: typical``: its shoulder freed from its stop; see :mod:`.stuck`).
AUTO_STUCK_S = 0.3

#: The longest bootstrap ``inverse.delay: auto`` runs while its estimate has no evidence, in
#: bootstrap steps (k_P): on the pendulum with noise (0.02 rad, 0.5 rad/s), 12 transitions
#: gave teacher seed 61 a delay of 1 (no lag explained anything: 0.38 / 0.37 / 0.39 of the
#: variance left), 22 and 37 transitions the true 0.
EVIDENCE_STEPS = 4


def episode_steps(config: Config) -> int:
    """Number of control steps of one episode (``episode.duration_s / Ts``, rounded)."""
    return max(1, int(round(config.episode.duration_s / config.system.Ts)))


def initial_states(
    config: Config, episodes: int, seed: int, demo_starts: np.ndarray | None = None
) -> np.ndarray:
    """The true initial state of each episode, shape (episodes, n_state), as the config's
    ``episode.initial`` says (see :mod:`mbi_cli.imitation.initial`), seeded by ``seed``."""
    return InitialStates(config, demo_starts).for_episodes(episodes, seed)


class _Controller:
    """The per-step work of Algorithm 3 on the two models (no plant, no logging).

    With a measurement delay d > 0 (``inverse.delay``, stated or estimated from the bootstrap
    steps) each transition is learned with the input that caused it, and the models are asked
    at the current state predicted by a forward model (see :mod:`mbi_cli.imitation.delay`).
    With d = 0 the step is the paper's, unchanged.
    """

    def __init__(
        self,
        reference: LLR,
        inverse: LLR,
        config: Config,
        rng: np.random.Generator,
        delay: int | None = None,
    ):
        sys_ = config.system
        self.reference, self.inverse = reference, inverse
        self.periodic = sys_.periodic_mask
        self.u_low = np.asarray(sys_.u_low, dtype=float)
        self.u_high = np.asarray(sys_.u_high, dtype=float)
        mid, half = (self.u_high + self.u_low) / 2, (self.u_high - self.u_low) / 2
        amp = config.inverse.bootstrap.amplitude
        self.boot_low, self.boot_high = mid - amp * half, mid + amp * half
        self._u_mid, self._u_half = mid, half  # of the input range
        self.boot_steps = config.inverse.bootstrap_steps
        self.rng = rng
        self.stepper = ControlStepper(reference, inverse)
        #: the delay in periods; None while ``auto`` has not estimated it yet
        self.delay: int | None = delay
        self.delay_max = config.inverse.delay_max
        self.estimate: DelayEstimate | None = None
        self.forward = forward_model(config, reference)
        if delay and len(inverse):  # the inverse memory's transitions are the forward's too
            n = reference.n_inputs
            X, U = inverse.inputs, inverse.outputs
            for i in np.argsort(inverse.ids):  # oldest first, as they were learned
                self.forward.learn(X[i, :n], U[i], X[i, n:])
        # a stall: the measured state has not changed for stall_steps steps although the
        # reference asks for motion (a command in a driver's dead zone, or under the static
        # friction, moves nothing, and the same state gets the same command again): the
        # input is pushed harder the way the model pushes until the state moves
        self.stall_steps = config.inverse.stall_steps
        self._still = 0
        stuck_s = config.inverse.stuck_s
        #: random inputs where a state does not follow the reference (None: off)
        self.stuck: StuckWatch | None = (
            None
            if stuck_s is None
            else StuckWatch.from_reference(
                reference.inputs, reference.outputs, self.periodic, sys_.Ts,
                AUTO_STUCK_S if stuck_s == "auto" else stuck_s,
            )
        )  # fmt: skip
        # auto: watching only in episodes the plant could not reset (see episode_began)
        self._stuck_auto = stuck_s == "auto"
        self._watching = not self._stuck_auto
        self.boot_amplitude = amp
        m = len(self.u_low)
        #: inverse.state_filter (None: off), with its own forward model on raw measurements
        self.state_filter = state_filter_for(config, reference, inverse)
        # the last inputs applied this episode (as many as a delay needs), and their count
        self.u_hist: deque[np.ndarray] = deque(maxlen=max(self.delay_max, delay or 0) + 2)
        self._t = 0
        # transitions waiting for the delay estimate: (y_t, y_t+1, inputs before it (D+1, m))
        self._pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._full = 0  # kept transitions with all delay_max + 1 inputs before them known
        # transitions a linear fit of the dynamics needs: the estimate's and the filter's
        self._needed = min_transitions(self.periodic, m)

    def act(self, s, prev_s, prev_u):
        """Return ``(desired, u, flags)`` for the measured state ``s`` and learn the previous
        transition ``prev_s -> s`` under ``prev_u`` (skipped when ``prev_s`` is None)."""
        if self.state_filter is not None:
            s, prev_s = self._filter(s, prev_s)
        still = prev_s is not None and self.stall_steps and np.array_equal(s, prev_s)
        if self.delay is None:
            desired, u, flags = self._act_unknown(s, prev_s)
        elif self.delay == 0:
            desired, u, flags = self._act_paper(s, prev_s, prev_u)
        else:
            if prev_s is not None:
                self._learn_delayed(prev_s, s)
            desired, u, flags = self._act_delayed(s)
        if self.stall_steps and not flags & BOOTSTRAP:
            self._still = self._still + 1 if still else 0
            if self._still >= self.stall_steps and self._asks_motion(s, desired):
                u = self._push(u)
        if self.stuck is not None and self._watching:
            if flags & BOOTSTRAP:  # the bootstrap's own random inputs are not watched
                self.stuck.start_episode()
            elif self.stuck.update(prev_s, s, desired) and self.stuck.exploring:
                u = self._explore()
                flags |= BOOTSTRAP
        u_applied = np.minimum(np.maximum(u, self.u_low), self.u_high)
        if np.any(u_applied != u):
            flags |= SATURATED
        self.u_hist.append(u_applied)
        self._t += 1
        return desired, u_applied, flags

    def _asks_motion(self, s, desired) -> bool:
        """Whether the reference asks for any change of the state at all."""
        return bool(np.any(_wrapped(desired - s, self.periodic) != 0))

    def _push(self, u):
        """The model's input, doubled for each step the stall has lasted beyond
        ``stall_steps`` - 1: push harder the way the model pushes until the state moves
        (relative to the middle of the input range)."""
        mid = self._u_mid
        return mid + (u - mid) * 2.0 ** (self._still - self.stall_steps + 1)

    def _explore(self) -> np.ndarray:
        """Random inputs about the middle of the range, as the bootstrap's, over a share of
        the range that doubles every step the state stays stuck (:mod:`.stuck`)."""
        mid, half = self._u_mid, self._u_half
        a = self.stuck.amplitude(self.boot_amplitude)
        return self.rng.uniform(mid - a * half, mid + a * half)

    def _bootstrap(self, s):
        _, desired, g_ref = reference_step(self.reference, s)
        return (
            desired,
            self.rng.uniform(self.boot_low, self.boot_high),
            BOOTSTRAP | (GUARD if g_ref else 0),
        )

    def _act_paper(self, s, prev_s, prev_u):
        # bootstrap while the memory, after this step's learning, is smaller than k_P
        if len(self.inverse) + (prev_s is not None) < self.boot_steps:
            if prev_s is not None:
                self.learn_last(prev_s, s, prev_u)
            return self._bootstrap(s)
        desired, u, g_ref, g_inv = self.stepper(s, prev_s, prev_u)
        return desired, u, GUARD if (g_ref or g_inv) else 0

    def _act_unknown(self, s, prev_s):
        """``auto`` before the estimate: the paper's bootstrap (random inputs, each
        transition learned as if the sensor were prompt), the transitions also kept for the
        estimate. It ends when the paper's would (the memory holds k_P samples), or later when
        the estimate needs more transitions (a small k_P), or has no evidence yet (the inputs
        explain no significant part of the changes: heavy sensor noise), up to
        ``EVIDENCE_STEPS`` x k_P transitions. A delay found then relearns the memory with the
        inputs that caused each transition; none leaves it as it is."""
        if prev_s is None:  # a step without a transition: nothing to add to the estimate
            return self._bootstrap(s)
        # the estimate uses the kept transitions; this one is learned after it
        more = len(self._pending) + 1 < self.boot_steps or self._full < self._needed
        if not more and len(self._pending) + 1 < EVIDENCE_STEPS * self.boot_steps:
            more = not self._fit_estimate().conclusive
        if more:
            self._keep(prev_s, s)
            self._learn_pair(prev_s, s, self.u_hist[-1])
            return self._bootstrap(s)
        self._estimate()
        if self.delay == 0:  # from here on the paper's step, which learns this transition
            return self._act_paper(s, prev_s, self.u_hist[-1])
        self._learn_delayed(prev_s, s)
        return self._act_delayed(s)

    def _keep(self, prev_s, s) -> None:
        t = self._t - 1  # the step whose input preceded y_t -> y_t+1
        window = np.full((self.delay_max + 1, len(self.u_low)), np.nan)
        for j in range(min(self.delay_max, t) + 1):
            window[j] = self.u_hist[-1 - j]
        self._pending.append((np.array(prev_s, dtype=float), np.array(s, dtype=float), window))
        self._full += t >= self.delay_max

    def _fit_estimate(self) -> DelayEstimate:
        """The delay estimate from the kept transitions (nothing changes)."""
        full = [p for p in self._pending if not np.isnan(p[2]).any()]
        return estimate_delay(
            np.array([p[0] for p in full]), np.array([p[1] for p in full]),
            np.array([p[2] for p in full]), self.periodic,
        )  # fmt: skip

    def _estimate(self) -> None:
        """Estimate the delay from the kept transitions; relearn them if it is not 0."""
        self.estimate = self._fit_estimate()
        self.delay = d = self.estimate.delay
        if d:  # the memory was learned with the wrong inputs: again, from empty
            self.inverse.adopt_memory(LLR(**self.inverse.hyperparameters()))
            for y0, y1, window in self._pending:
                if not np.isnan(window[d]).any():
                    self._learn_pair(y0, y1, window[d])
        self._pending.clear()
        self._full = 0

    def _learn_pair(self, y0, y1, u) -> None:
        ds = _wrapped(y1 - y0, self.periodic)
        self.inverse.learn(np.concatenate([y0, ds]), u)
        if self.delay:
            self.forward.learn(y0, u, ds)

    def _learn_delayed(self, prev_s, s) -> None:
        """Learn ``prev_s -> s`` with the input sent ``delay`` steps before its step."""
        if self._t - 1 - self.delay >= 0:  # else its cause came before the episode
            self._learn_pair(prev_s, s, self.u_hist[-1 - self.delay])

    def _act_delayed(self, s):
        if len(self.inverse) < self.boot_steps:
            return self._bootstrap(s)
        d = self.delay
        since = list(self.u_hist)[len(self.u_hist) - min(d, self._t) :]  # the last d sent
        s_hat = roll_forward(self.forward, s, since, self.periodic)
        ds, desired, g_ref = reference_step(self.reference, s_hat)
        u, g_inv = self.inverse.predict_with_info(np.concatenate([s_hat, ds]))
        return desired, u, GUARD if (g_ref or g_inv) else 0

    def _filter(self, y, prev_y):
        """``(s_hat, previous s_hat)``: the measurement ``y`` through the state filter, with
        the input that caused ``prev_y -> y``. While an ``auto`` delay is being estimated the
        measurements pass as they are (which input caused a transition is not sure yet, and
        the estimate must see raw measurements: a filter's lag reads as a delay); its
        forward model learns them as for a prompt sensor, as the bootstrap's memory does."""
        d = self.delay or 0
        cause = self.u_hist[-1 - d] if prev_y is not None and self._t - 1 - d >= 0 else None
        return self.state_filter.step(y, prev_y, cause, self._needed, passive=self.delay is None)

    def learn_last(self, prev_s, s, prev_u) -> None:
        if self.state_filter is not None:
            s, prev_s = self._filter(s, prev_s)
            if prev_s is None:
                return
        if self.delay is None:
            self._keep(prev_s, s)
            self._learn_pair(prev_s, s, prev_u)
        elif self.delay:
            self._learn_delayed(prev_s, s)
        else:
            self._learn_pair(prev_s, s, prev_u)

    def finish(self) -> None:
        """At the end of a run: an ``auto`` delay still unknown (the run was shorter than the
        bootstrap) is estimated from what was kept, if that is enough (else the memory stays
        as learned, as for a prompt sensor, and the delay unknown)."""
        if self.delay is None and self._pending:
            try:
                self._estimate()
            except InputError:
                pass  # too few transitions: the run reports the delay as not estimated

    def episode_began(self, reset_info: dict) -> None:
        """The plant's ``reset`` info of this episode: ``inverse.stuck_s: auto`` watches an
        episode that begins where the rig was (``reset == "read"``), not one that the plant
        reset to its initial state."""
        if self._stuck_auto:
            self._watching = isinstance(reset_info, dict) and reset_info.get("reset") == "read"

    def start_episode(self) -> None:
        """The models carry over between episodes; the inputs sent do not."""
        self.u_hist.clear()
        self._t = 0
        self._still = 0
        if self.stuck is not None:
            self.stuck.start_episode()
        if self.state_filter is not None:
            self.state_filter.start_episode()


class _TrackerAdapter:
    """Runs a :class:`TrackingController` in the imitation loop's place (learns nothing)."""

    def __init__(self, tracker: TrackingController, inverse: LLR, periodic: np.ndarray):
        self.tracker, self.inverse, self.periodic = tracker, inverse, periodic

    def act(self, s, prev_s, prev_u):
        return self.tracker.act(s)

    def learn_last(self, prev_s, s, prev_u) -> None:
        pass

    def finish(self) -> None:
        pass

    def start_episode(self) -> None:
        self.tracker.reset()


_wrapped = wrap_periodic


def run_episode(
    plant: Plant,
    controller: _Controller | _TrackerAdapter,
    *,
    index: int,
    n_steps: int,
    initial_state: np.ndarray | None,
    on_step: StepCallback | None = None,
) -> EpisodeLog:
    """Run one episode; a KeyboardInterrupt returns the completed steps, ``interrupted``.

    A plant may end the episode early: ``info["done"] = True`` from ``step`` ends it after
    that step (whose transition is still learned), and the log's ``info["plant_done"]`` says
    so. The episode is then shorter than ``n_steps`` but not ``interrupted``. The log's
    ``end`` says how the episode ended (see :func:`mbi_cli.core.episode.episode_end`; the
    plant's ``info["terminated"]`` / ``["truncated"]`` tell a terminal state from a time
    limit).
    """
    Ts = plant.Ts
    rec = EpisodeRecorder(n_steps, plant.n_state, plant.n_input)
    controller.start_episode()
    prev_s = prev_u = None
    interrupted = measured = False
    pc = time.perf_counter
    detailed = getattr(on_step, "wants_detail", False) is True
    try:
        s, reset_info = plant.reset(state=initial_state)  # a link can die here too
        began = getattr(controller, "episode_began", None)  # any act/learn_last object runs
        if began is not None:
            began(reset_info)
        rec.state[0] = s
        measured = True
        for t in range(n_steps):
            signals.check()  # Ctrl-C stops here, between steps, never inside the models
            t0 = pc()
            des, u, fl = controller.act(s, prev_s, prev_u)
            elapsed = pc() - t0
            if elapsed > Ts:
                fl |= DEADLINE_MISS
            s_next, info = plant.step(u)
            fl |= rec.plant_flags(info, t)
            rec.record(t, des, u, s_next, fl, elapsed, len(controller.inverse))
            if fl & NOT_LEARNED:  # a lost or corrupt frame: the transition into s_next is
                prev_s, prev_u = None, None  # not learned from
            else:
                prev_s, prev_u = s, u
            s = s_next
            if on_step is not None:
                err = _wrapped(s_next - des, controller.periodic)
                mem = rec.memory_size[t]
                if detailed:
                    step = StepDetail(s_next, rec.desired[t], rec.u[t], err, int(fl), info)
                    on_step(index, rec.done * Ts, float(np.linalg.norm(err)), mem, step)
                else:
                    on_step(index, rec.done * Ts, float(np.linalg.norm(err)), mem)
            if rec.plant_ended(info):
                break
        if prev_s is not None:
            controller.learn_last(prev_s, s, prev_u)
    except KeyboardInterrupt:
        interrupted = True
    except PlantError as exc:  # a dead link: keep what was done, the caller saves and says so
        interrupted = True
        rec.info["plant_error"] = str(exc)
    if rec.done:
        # the memory after the episode's last learning: also when the link died in the step
        # after it (that step's act learned the transition into state[done], which is logged)
        rec.memory_size[rec.done - 1] = len(controller.inverse)
    if not measured:  # the reset itself failed or was interrupted: no state to log
        rec.state[0] = np.nan
        rec.info["no_state"] = True
    return rec.log(index, Ts, interrupted)


def imitate(
    plant: Plant,
    reference: LLR,
    inverse: LLR,
    config: Config,
    *,
    episodes: int | None = None,
    seed: int | None = None,
    initial: Sequence[np.ndarray] | np.ndarray | None = None,
    on_step: StepCallback | None = None,
    on_episode: Callable[[EpisodeLog], None] | None = None,
    tracker: TrackingController | None = None,
    demo_starts: np.ndarray | None = None,
    delay: int | None = None,
) -> ImitationResult:
    """Algorithm 3 over several episodes, the inverse memory carried over between them.

    Parameters
    ----------
    plant : a Plant (simulator or hardware)
    reference : the reference model R (state -> wrapped state change)
    inverse : the inverse model P^-1, empty or previously learned; learned in place
    config : the run's config (episode length, bootstrap, limits)
    episodes : number of episodes (default ``run.episodes``)
    seed : seed of initial states and bootstrap inputs (default ``run.seed``)
    initial : (episodes, n_state) true initial states; default from ``episode.initial``
    on_step, on_episode : progress callbacks
    tracker : a time-indexed trajectory tracker to run instead of imitation (a baseline; the
        inverse model is then neither used nor changed)
    demo_starts : (k, n_state) first states of the demonstrations, for
        ``episode.initial.kind: demo_start`` (default: the plant's teacher start)
    delay : measurement delay, periods, instead of the config's ``inverse.delay``. By
        default: the config's number; with ``auto``, the one a learned inverse memory says it
        was learned with (``inverse.meta["delay_samples"]``), else estimated in the bootstrap

    Returns
    -------
    ImitationResult
        On Ctrl-C (KeyboardInterrupt) the run stops after the current step and returns what
        was learned and logged, with ``interrupted=True``.
    """
    from mbi_cli.imitation.choose import with_models

    config = with_models(config, reference, inverse)  # settings at auto: what the models use
    episodes = config.run.episodes if episodes is None else int(episodes)
    seed = config.run.seed if seed is None else int(seed)
    if episodes < 1:
        raise InputError(f"episodes: expected at least 1, got {episodes}")
    if reference.n_inputs != plant.n_state:
        raise InputError(
            f"reference: maps {reference.n_inputs} states, the plant has {plant.n_state}"
        )
    if initial is None:
        initial = initial_states(config, episodes, seed, demo_starts)
    else:
        initial = np.asarray(initial, dtype=float)
        if initial.shape != (episodes, plant.n_state):
            raise InputError(
                f"initial: expected shape ({episodes}, {plant.n_state}), got {initial.shape}"
            )
    rng = np.random.default_rng([seed, config.inverse.bootstrap.seed])
    if plant.n_state != config.system.n_state or plant.n_input != config.system.n_input:
        raise InputError(
            f"plant: {plant.n_state} states and {plant.n_input} inputs, the config's system "
            f"has {config.system.n_state} and {config.system.n_input}"
        )
    with signals.no_raise() as pending:  # numba's JIT would swallow a KeyboardInterrupt
        warm_up()  # no step should pay for JIT loading
    if tracker is None:
        controller = _Controller(
            reference, inverse, config, rng, _run_delay(config, inverse, delay)
        )
    else:
        controller = _TrackerAdapter(tracker, inverse, config.system.periodic_mask)
    n_steps = episode_steps(config)
    result = ImitationResult(inverse=inverse)
    if pending:  # library use: a signal held during the warm-up stops the run here
        result.interrupted = True
        result.message = "interrupted before the first step: kept 0 episode(s)"
        return result
    with signals.checkpointed() as stop:
        try:
            plant.reset(seed=seed)
            _run_episodes(plant, controller, result, episodes, n_steps, initial, on_step,
                          on_episode)  # fmt: skip
        except KeyboardInterrupt:  # between two episodes
            result.interrupted = True
        except PlantError as exc:  # the first reset: the link was dead from the start
            result.interrupted = True
            result.plant_error = str(exc)
    if stop:  # also a signal after the last step's check
        result.interrupted = True
    controller.finish()
    if tracker is None:
        result.delay, result.delay_estimate = controller.delay, controller.estimate
        if controller.delay is not None:
            inverse.meta["delay_samples"] = controller.delay
        sf = controller.state_filter
        if sf is not None and sf.choosing and sf.gains is not None:  # auto: the file keeps it
            inverse.chosen.update(sf.as_dict(config.system.state_names))
            result.state_filter = [float(g) for g in sf.gains]
    done = len(result.episodes)
    if result.plant_error:
        result.message = f"stopped by the plant: {result.plant_error}; kept {done} episode(s)"
        if done:
            result.message += f", the last one partial ({result.episodes[-1].n_steps} steps)"
    elif result.interrupted:
        last = result.episodes[-1] if done else None
        result.message = f"interrupted: kept {done} episode(s)" + (
            f", the last one partial ({last.n_steps} steps)" if last and last.interrupted else ""
        )
    else:
        result.message = f"completed {done} episode(s) of {n_steps} steps"
    if result.state_filter is not None:
        names = config.system.state_names
        gains = ", ".join(
            f"{names[i]} {result.state_filter[i]:g}" for i in controller.state_filter.free
        )
        result.message += (
            f"; noisy sensor: filtered with gains {gains} (inverse.state_filter: auto)"
        )
    stuck = getattr(controller, "stuck", None)  # a tracker explores nothing
    if stuck is not None and stuck.explored:
        names = config.system.state_names
        result.explored = stuck.explored
        result.stuck_states = [names[j] for j in sorted(stuck.stuck_states)]
        result.message += (
            f"; {result.explored} step(s) of random inputs where {', '.join(result.stuck_states)}"
            " did not follow the reference, standing still (inverse.stuck_s)"
        )
    if result.delay_estimate is not None:
        result.message += f"; {result.delay_estimate.describe()}"
    elif tracker is None and result.delay is None:
        result.message += (
            "; the measurement delay (inverse.delay: auto) was not estimated: the run was "
            "shorter than its bootstrap (its transitions were learned as for a prompt sensor)"
        )
    return result


def _run_delay(config: Config, inverse: LLR, delay: int | None) -> int | None:
    """The delay a run learns with (None: ``auto``, to be estimated in its bootstrap)."""
    stored = inverse.meta.get("delay_samples") if len(inverse) else None
    if stored is not None and (isinstance(stored, bool) or not isinstance(stored, int)):
        raise InputError(f"inverse memory: meta delay_samples is {stored!r}, expected an integer")
    if delay is None and config.inverse.delay != "auto":
        delay = int(config.inverse.delay)
        if stored is not None and stored != delay:
            raise InputError(
                f"inverse.delay is {delay} but the inverse memory was learned with a delay of "
                f"{stored} sample(s): its transitions are paired with other inputs (set "
                f"inverse.delay: {stored} or auto, or start from an empty memory)"
            )
    if delay is None:
        delay = stored
    if delay is None and len(inverse):
        raise InputError(
            "inverse.delay is auto but the inverse memory holds samples and does not say "
            "which delay they were learned with: state it (inverse.delay)"
        )
    return delay


def _run_episodes(plant, controller, result, episodes, n_steps, initial, on_step, on_episode):
    for i in range(episodes):
        signals.check()
        log = run_episode(
            plant, controller, index=i, n_steps=n_steps, initial_state=initial[i],
            on_step=on_step,
        )  # fmt: skip
        if not log.info.get("no_state"):  # an episode that never started is not logged
            result.episodes.append(log)
            if on_episode is not None:
                on_episode(log)
        if log.interrupted:
            result.interrupted = True
            result.plant_error = log.info.get("plant_error")
            break
