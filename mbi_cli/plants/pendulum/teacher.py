"""A simulated demonstrator for the pendulum swing-up: it stands in for the hand of Fig. 3.

The teacher knows the true model (it is the teacher; the learner never sees it). It pumps
energy bang-bang at the voltage limit until the weight has the energy of the upright rest,
then a discrete LQR balances it. Only the states it produces are recorded.

Conventions: alpha = 0 is upright; ``"ccw"`` means alpha_dot > 0 as the weight rises
through the final swing-up, ``"cw"`` alpha_dot < 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from mbi_cli.core.angles import wrap_angle
from mbi_cli.core.demo import Demo
from mbi_cli.errors import InputError, PlantError
from mbi_cli.plants.pendulum.sim import Pendulum, PendulumParams
from mbi_cli.plants.swing_up import EnergyPump

__all__ = [
    "BangBangResult",
    "PendulumTeacher",
    "bang_bang_min_time",
    "final_direction",
    "pendulum_lqr_gain",
    "record_pendulum_demos",
    "swing_up_time",
]

SOURCE = "sim-teacher:pendulum-energy-lqr"


def pendulum_lqr_gain(
    params: PendulumParams,
    Ts: float,
    *,
    q: Sequence[float] = (400.0, 0.25),
    r: float = 1.0 / 9.0,
) -> np.ndarray:
    """Discrete LQR gain for the upright equilibrium, for u = -K @ [alpha, alpha_dot].

    The model is linearised at alpha = 0 and discretised with a zero-order hold over
    ``Ts``, as the plant applies ``u``. The default weights scale alpha by 0.05 rad,
    alpha_dot by 2 rad/s and u by 3 V.

    Returns
    -------
    ndarray, shape (2,)
        Gain in V/rad and V/(rad/s).
    """
    a = np.array([[0.0, 1.0], [params.mgl / params.J, -params.damping / params.J]])
    b = np.array([[0.0], [params.gain / params.J]])
    m = np.zeros((3, 3))
    m[:2, :2], m[:2, 2:] = a, b
    e = scipy.linalg.expm(m * Ts)
    ad, bd = e[:2, :2], e[:2, 2:]
    qm, rm = np.diag(np.asarray(q, dtype=float)), np.array([[float(r)]])
    x = scipy.linalg.solve_discrete_are(ad, bd, qm, rm)
    return np.linalg.solve(rm + bd.T @ x @ bd, bd.T @ x @ ad).ravel()


class PendulumTeacher:
    """Bang-bang energy pump plus LQR balance, acting on the true state.

    Phases: (0) push at ``u_max`` in the sense ``first_push`` until the weight moves that
    way, (1) keep pushing until it turns back, (2) pump
    ``u = sat(k_E (E_ref - E) sign(alpha_dot))`` with a large ``k_E`` (bang-bang until the
    energy of the upright rest ``E_ref = m g l`` is reached, then just enough to make up for
    friction). Whenever ``|alpha| < switch_angle`` the LQR takes over.

    Parameters
    ----------
    params : PendulumParams
        True model.
    Ts : float
        Sampling period, s (the LQR is designed for it).
    u_max : float
        Voltage limit, V.
    switch_angle : float
        Angle from upright, rad, inside which the LQR acts.
    energy_band : float
        Fraction of m g l over which the pump goes from 0 to ``u_max``.
    """

    def __init__(
        self,
        params: PendulumParams | None = None,
        Ts: float = 0.03,
        *,
        u_max: float = 3.0,
        switch_angle: float = 0.3,
        energy_band: float = 0.02,
    ) -> None:
        self.params = params if params is not None else PendulumParams()
        if not (u_max > 0 and switch_angle > 0 and energy_band > 0):
            raise InputError("u_max, switch_angle and energy_band must be positive")
        self.Ts = float(Ts)
        self.u_max = float(u_max)
        self.switch_angle = float(switch_angle)
        self.k_energy = self.u_max / (energy_band * self.params.mgl)  # V/J
        self.gain = pendulum_lqr_gain(self.params, self.Ts)
        self._pump = EnergyPump(self.params.J, self.params.mgl, self.u_max, self.k_energy,
                                moving_rate=0.5)  # fmt: skip

    def reset(self, first_push: int) -> None:
        """Start a swing-up whose first push has sign ``first_push`` (+1 or -1)."""
        if first_push not in (1, -1):
            raise InputError(f"first_push must be +1 or -1, got {first_push!r}")
        self._pump.reset(first_push)

    def __call__(self, state: np.ndarray) -> float:
        """Voltage, V, for the true state ``[alpha (rad), alpha_dot (rad/s)]``, shape (2,)."""
        a, w = float(state[0]), float(state[1])
        if abs(a) < self.switch_angle:
            u = -(self.gain[0] * a + self.gain[1] * w)
            return max(-self.u_max, min(self.u_max, u))
        return self._pump(a, w)


def swing_up_time(state: np.ndarray, Ts: float, alpha_tol: float = 0.1) -> float:
    """Time, s, from which ``|alpha| <= alpha_tol`` holds to the end of the trajectory.

    Parameters
    ----------
    state : ndarray, shape (n, 2)
        Trajectory sampled every ``Ts`` s from t = 0.

    Returns
    -------
    float
        ``k * Ts`` for the first such sample ``k``; ``inf`` if the last sample is outside.
    """
    outside = np.flatnonzero(np.abs(np.asarray(state)[:, 0]) > alpha_tol)
    if outside.size == 0:
        return 0.0
    k = int(outside[-1]) + 1
    return math.inf if k >= len(state) else k * Ts


def final_direction(state: np.ndarray, alpha_tol: float = 0.1) -> str | None:
    """Sense of the final swing-up: ``"ccw"`` (alpha_dot > 0) or ``"cw"``, None if not up.

    Taken from alpha_dot at the last sample outside ``|alpha| <= alpha_tol``, i.e. just
    before the final entry into the upright band.
    """
    state = np.asarray(state)
    outside = np.flatnonzero(np.abs(state[:, 0]) > alpha_tol)
    if outside.size == 0 or outside[-1] == len(state) - 1:
        return None
    return "ccw" if state[outside[-1], 1] > 0 else "cw"


def record_pendulum_demos(
    plant_params: PendulumParams | None = None,
    Ts: float = 0.03,
    n_per_direction: int = 5,
    duration: float = 2.0,
    seed: int = 0,
    *,
    alpha_spread: float = 0.2,
    alpha_dot_spread: float = 0.3,
    substeps: int = 5,
    u_max: float = 3.0,
    noise_std: Sequence[float] | None = None,
    encoder_counts: int | None = None,
    velocity: str = "true",
    velocity_filter_s: float = 0.0,
    delay_steps: int = 0,
    alpha_tol: float = 0.1,
    hold_s: float = 0.3,
    max_attempts: int = 20,
) -> list[Demo]:
    """Record the teacher's swing-ups: ``n_per_direction`` clockwise, then as many ccw.

    Each demo starts near hanging down, leaning and moving the way the hand first pushes:
    alpha = pi + p U(0, alpha_spread) (wrapped) and alpha_dot = p U(0, alpha_dot_spread)
    with p = +-1 the sense of the first push, and lasts
    ``floor(duration / Ts)`` transitions (2 s at 0.03 s: 67 states, 66 transitions; ten
    demos give the paper's 660-sample reference memory). For each start the teacher tries
    both senses of first push (one back-swing usually reverses the sense, so the first push
    is usually opposite to the requested direction) and keeps the faster one whose final
    swing-up goes the requested way and that stays within ``alpha_tol`` of upright over the
    last ``hold_s`` s; a start where neither works is redrawn.

    Parameters
    ----------
    plant_params : PendulumParams, optional
        The true model (the paper's by default), used by the plant and the teacher.
    Ts, duration : float
        Sampling period and demo length, s.
    n_per_direction : int
        Demos per direction.
    seed : int
        Seeds the start states and the sensor noise; equal seeds give equal demos.
    alpha_spread, alpha_dot_spread : float
        Half-widths of the start box around hanging rest, rad and rad/s.
    substeps, noise_std, encoder_counts, velocity, velocity_filter_s, delay_steps
        The sensor model, passed to :class:`~mbi_cli.plants.pendulum.sim.Pendulum`; the
        recorded states are the *measured* ones, the teacher acts on the true state (it is
        the hand). A delayed sensor records the same measurements ``delay_steps`` periods
        later: the rollout runs that much longer and the first delayed readings (copies of
        the initial one) are dropped, so a demo still starts at its start state.
    u_max : float
        The teacher's voltage limit, V (also the plant's clipping limit).
    alpha_tol, hold_s : float
        Success test: ``|alpha| <= alpha_tol`` rad over the last ``hold_s`` s.
    max_attempts : int
        Start states tried per demo before giving up.

    Returns
    -------
    list of Demo
        ``2 * n_per_direction`` demos; ``state`` has shape (n, 2), ``t = Ts * arange(n)``.
    """
    params = plant_params if plant_params is not None else PendulumParams()
    if int(n_per_direction) != n_per_direction or n_per_direction < 1:
        raise InputError(f"n_per_direction must be a positive integer, got {n_per_direction!r}")
    n_steps = int(math.floor(duration / Ts + 1e-9))
    n_hold = int(math.ceil(hold_s / Ts - 1e-9)) + 1
    if n_steps < n_hold:
        raise InputError(f"duration {duration} s is too short for Ts {Ts} s and hold {hold_s} s")

    plant = Pendulum(
        params,
        Ts=Ts,
        substeps=substeps,
        u_low=-u_max,
        u_high=u_max,
        noise_std=noise_std,
        encoder_counts=encoder_counts,
        velocity=velocity,
        velocity_filter_s=velocity_filter_s,
        delay_steps=delay_steps,
    )
    teacher = PendulumTeacher(params, Ts, u_max=u_max)
    rng = np.random.default_rng(seed)
    t = Ts * np.arange(n_steps + 1)
    demos: list[Demo] = []
    for direction, sense in (("cw", -1), ("ccw", 1)):
        for _ in range(n_per_direction):
            for _attempt in range(max_attempts):
                # the hand pushes the way the pendulum already leans and moves, so each
                # start lies on the side of its first push (this gives the reference
                # model a consistent field around hanging rest instead of a cancelling mix)
                lean = rng.uniform(0.0, alpha_spread)
                speed = rng.uniform(0.0, alpha_dot_spread)
                noise_seed = int(rng.integers(2**63))
                best: tuple[float, np.ndarray] | None = None
                for first_push in (-sense, sense):
                    start = np.array([wrap_angle(math.pi + first_push * lean), first_push * speed])
                    true, measured = _rollout(
                        plant, teacher, start, first_push, n_steps, noise_seed
                    )
                    ok = bool(np.all(np.abs(true[-n_hold:, 0]) <= alpha_tol)) and (
                        final_direction(true, alpha_tol) == direction
                    )
                    if ok:
                        ts = swing_up_time(true, Ts, alpha_tol)
                        if best is None or ts < best[0]:
                            best = (ts, measured)
                if best is not None:
                    demos.append(Demo(t=t, state=best[1], direction=direction, source=SOURCE))
                    break
            else:
                raise PlantError(
                    f"the pendulum teacher found no {direction} swing-up within {duration} s "
                    f"in {max_attempts} start states; lengthen teacher.duration_s or narrow "
                    "the initial-state spread"
                )
    return demos


def _rollout(
    plant: Pendulum,
    teacher: PendulumTeacher,
    start: np.ndarray,
    first_push: int,
    n_steps: int,
    noise_seed: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Run one demo; return (true states, measured states), each shape (n_steps + 1, 2).

    ``measured[i]`` is the reading of ``true[i]``: with a delayed sensor the readings that
    arrive ``plant.delay_steps`` periods later.
    """
    lag = getattr(plant, "delay_steps", 0)
    true = np.empty((n_steps + 1 + lag, 2))
    measured = np.empty((n_steps + 1 + lag, 2))
    measured[0], _ = plant.reset(seed=noise_seed, state=start)
    true[0] = plant.true_state
    teacher.reset(first_push)
    for i in range(n_steps + lag):
        measured[i + 1], _ = plant.step(teacher(true[i]))
        true[i + 1] = plant.true_state
    return true[: n_steps + 1], measured[lag:]


# -- time-optimal reference figure ---------------------------------------------------------


@dataclass(frozen=True)
class BangBangResult:
    """Outcome of :func:`bang_bang_min_time`.

    Attributes
    ----------
    time : float
        Minimum time, s, from hanging-down rest to a catchable upright state.
    switch_times : tuple of float
        Switching instants, s, of the best sequence (the first arc is at ``u_first``).
    u_first : float
        Voltage of the first arc, V (the mirror image with ``-u_first`` is as fast).
    capture_state : tuple of float
        ``(alpha, alpha_dot)`` at ``time``, rad and rad/s.
    by_switches : dict of int to float
        Best time found with exactly that many switches; ``inf`` where none does as well
        as fewer switches (the search is pruned at the best time so far).
    """

    time: float
    switch_times: tuple[float, ...]
    u_first: float
    capture_state: tuple[float, float]
    by_switches: dict[int, float]


def bang_bang_min_time(
    params: PendulumParams | None = None,
    Ts: float = 0.03,
    *,
    u_max: float = 3.0,
    alpha_tol: float = 0.1,
    max_switches: int = 3,
    horizon: float = 1.5,
    dt: float = 2e-3,
    coarse_steps: int = 4,
    n_refine: int = 10,
) -> BangBangResult:
    """Time-optimal swing-up figure for ``|u| <= u_max`` from hanging-down rest.

    The target is the *capture set*: states with ``|alpha| <= alpha_tol`` from which the
    teacher's saturated LQR (sampled at ``Ts``) keeps ``|alpha| <= alpha_tol`` for good,
    i.e. the same test as the teacher's swing-up time (:func:`swing_up_time`). It is
    tabulated once as an interval of alpha_dot per alpha.

    Time-optimal control with a bounded input is bang-bang, so the search runs over inputs
    ``+-u_max`` with 1 to ``max_switches`` switches, on switching instants that are
    multiples of ``dt``: every sequence for 1 and 2 switches; for 3 or more a grid with
    step ``coarse_steps * dt``, then every sequence within ``+-coarse_steps * dt`` of the
    ``n_refine`` best. Candidates are integrated together (vectorised RK4 at step ``dt``);
    a sequence's time is its first entry into the capture set, so the answer is exact up to
    ``dt`` and the RK4 error. Only switches before the best capture so far are tried. By
    symmetry only ``u_first = +u_max`` is searched.

    Returns
    -------
    BangBangResult
    """
    params = params if params is not None else PendulumParams()
    if max_switches < 1 or coarse_steps < 1 or n_refine < 1:
        raise InputError("max_switches, coarse_steps and n_refine must be >= 1")
    gain = pendulum_lqr_gain(params, Ts)
    band = _capture_band(params, Ts, gain, u_max, alpha_tol)
    n_horizon = int(round(horizon / dt))

    best_steps, best_sw = n_horizon + 1, None
    by_switches: dict[int, float] = {}
    for k in range(1, max_switches + 1):
        # Switches at or after the best capture so far cannot help, nor can later captures.
        limit = min(n_horizon, best_steps)
        sw = _sorted_grid(np.arange(1, limit, coarse_steps), k)
        steps = _capture_steps(params, u_max, sw, limit, dt, band, alpha_tol)
        if k <= 2:
            # Exhaustive at step dt, within the bound the coarse grid just gave.
            bound = min(limit, int(steps.min(initial=limit)))
            sw = _sorted_grid(np.arange(1, bound), k)
            steps = _capture_steps(params, u_max, sw, bound, dt, band, alpha_tol)
        elif coarse_steps > 1 and np.any(steps <= limit):
            top = sw[np.argsort(steps, kind="stable")[:n_refine]]
            offsets = _sorted_grid(np.arange(-coarse_steps + 1, coarse_steps), k, strictly=False)
            fine = np.unique((top[:, None, :] + offsets[None, :, :]).reshape(-1, k), axis=0)
            fine = fine[np.all(fine >= 1, axis=1) & np.all(np.diff(fine, axis=1) > 0, axis=1)]
            sw = np.concatenate([sw, fine])
            steps = np.concatenate(
                [steps, _capture_steps(params, u_max, fine, limit, dt, band, alpha_tol)]
            )
        i = int(np.argmin(steps)) if len(steps) else -1
        found = i >= 0 and steps[i] <= limit
        by_switches[k] = float(steps[i] * dt) if found else math.inf
        if found and steps[i] < best_steps:
            best_steps, best_sw = int(steps[i]), sw[i]
    if best_sw is None:
        raise PlantError(
            f"no bang-bang sequence with <= {max_switches} switches reaches the top in {horizon} s"
        )
    a, w = _simulate(params, u_max, best_sw[None, :], best_steps, dt)
    return BangBangResult(
        time=best_steps * dt,
        switch_times=tuple(float(s * dt) for s in best_sw),
        u_first=u_max,
        capture_state=(float(wrap_angle(float(a[0]))), float(w[0])),
        by_switches=by_switches,
    )


def _sorted_grid(axis: np.ndarray, k: int, strictly: bool = True) -> np.ndarray:
    """All k-tuples of ``axis`` values (increasing when ``strictly``), shape (n, k)."""
    grids = np.meshgrid(*([axis] * k), indexing="ij")
    out = np.stack([g.ravel() for g in grids], axis=1)
    if strictly and k > 1:
        out = out[np.all(np.diff(out, axis=1) > 0, axis=1)]
    return out


def _rhs(params: PendulumParams, a: np.ndarray, w: np.ndarray, u: np.ndarray) -> np.ndarray:
    return (params.mgl * np.sin(a) - params.damping * w + params.gain * u) / params.J


def _rk4(
    params: PendulumParams, a: np.ndarray, w: np.ndarray, u: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray]:
    k1w = _rhs(params, a, w, u)
    w2 = w + 0.5 * h * k1w
    k2w = _rhs(params, a + 0.5 * h * w, w2, u)
    w3 = w + 0.5 * h * k2w
    k3w = _rhs(params, a + 0.5 * h * w2, w3, u)
    w4 = w + h * k3w
    k4w = _rhs(params, a + h * w3, w4, u)
    return a + h / 6 * (w + 2 * w2 + 2 * w3 + w4), w + h / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)


def _inputs(u_max: float, sw: np.ndarray, i: int) -> np.ndarray:
    """Input at step ``i`` for switch steps ``sw``, shape (n, k): +u_max until the first."""
    return np.where((sw <= i).sum(axis=1) % 2 == 0, u_max, -u_max)


def _simulate(
    params: PendulumParams, u_max: float, sw: np.ndarray, n_steps: int, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    a = np.full(len(sw), math.pi)
    w = np.zeros(len(sw))
    for i in range(n_steps):
        a, w = _rk4(params, a, w, _inputs(u_max, sw, i), dt)
    return a, w


def _capture_steps(
    params: PendulumParams,
    u_max: float,
    sw: np.ndarray,
    n_steps: int,
    dt: float,
    band: tuple[np.ndarray, np.ndarray, np.ndarray],
    alpha_tol: float,
    chunk: int = 50_000,
) -> np.ndarray:
    """First step (1-based) at which each sequence of ``sw`` (n, k) is in the capture set.

    Returns an int array, shape (n,), with ``n_steps + 1`` for sequences not captured
    within ``n_steps``. Chunks bound the memory of the vectorised integration.
    """
    alpha_grid, w_lo, w_hi = band
    out = np.full(len(sw), n_steps + 1, dtype=int)
    for c0 in range(0, len(sw), chunk):
        part = sw[c0 : c0 + chunk]
        a = np.full(len(part), math.pi)
        w = np.zeros(len(part))
        res = out[c0 : c0 + chunk]
        for i in range(n_steps):
            a, w = _rk4(params, a, w, _inputs(u_max, part, i), dt)
            aw = np.mod(a + math.pi, 2 * math.pi) - math.pi
            hit = (np.abs(aw) <= alpha_tol) & (res > n_steps)
            if hit.any():
                hit &= (w >= np.interp(aw, alpha_grid, w_lo)) & (
                    w <= np.interp(aw, alpha_grid, w_hi)
                )
                res[hit] = i + 1
    return out


def _capture_band(
    params: PendulumParams,
    Ts: float,
    gain: np.ndarray,
    u_max: float,
    alpha_tol: float,
    n_alpha: int = 41,
    w_step: float = 0.05,
    w_max: float = 20.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tabulate the capture set as alpha_dot in [lo(alpha), hi(alpha)], shapes (n_alpha,).

    A state is captured when the saturated LQR, run for 2 s at ``Ts`` (RK4, 10 substeps
    checked for the band), keeps ``|alpha| <= alpha_tol`` and ends near rest.
    """
    alpha = np.linspace(-alpha_tol, alpha_tol, n_alpha)
    wgrid = np.arange(-w_max, w_max + w_step / 2, w_step)
    a0, w0 = np.meshgrid(alpha, wgrid, indexing="ij")
    a, w = a0.ravel().copy(), w0.ravel().copy()
    ok = np.ones(a.size, dtype=bool)
    h = Ts / 10
    for _ in range(int(round(2.0 / Ts))):
        u = np.clip(-(gain[0] * a + gain[1] * w), -u_max, u_max)
        for _ in range(10):
            a, w = _rk4(params, a, w, u, h)
            ok &= np.abs(a) <= alpha_tol
    ok &= (np.abs(a) < 1e-2) & (np.abs(w) < 1e-1)
    ok = ok.reshape(a0.shape)
    lo = np.full(n_alpha, np.nan)
    hi = np.full(n_alpha, np.nan)
    centre = len(wgrid) // 2
    for i in range(n_alpha):
        # Keep the run of captured velocities nearest to alpha_dot = 0 (the set is an
        # interval in practice; this guards the interpolation if it were not).
        idx = np.flatnonzero(ok[i])
        if idx.size == 0:
            continue
        runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        run = min(runs, key=lambda r: 0 if r[0] <= centre <= r[-1] else min(abs(r - centre)))
        lo[i], hi[i] = wgrid[run[0]], wgrid[run[-1]]
    keep = np.isfinite(lo)
    if not keep.any():
        raise PlantError("the stabiliser captures no state near upright; check the parameters")
    return alpha[keep], lo[keep], hi[keep]
