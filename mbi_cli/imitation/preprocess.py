"""Demonstration conditioning: estimate the sensor noise of demonstrations and smooth them.

Real demonstrations are measured: noisy, quantised, coarsely sampled. Stored as they are,
the reference model learns the noise as dynamics (near a rest state, where the true motion is
smaller than the noise, the best one-step predictor of noisy samples pulls back by the noise
itself). This module removes it before the reference model is fitted, for any plant; it
knows only the state names, which are periodic, the sampling period and which state is the
velocity of which (``reference.preprocess.velocity_of``; by default each ``NAME_dot`` is the
velocity of ``NAME``).

Each *chain* (a position and, if the state has it, its velocity) is smoothed with a
Rauch-Tung-Striebel smoother on a kinematic model, piecewise-constant acceleration (the
input of a sampled plant is held over a period)::

    p_{t+1} = p_t + Ts v_t + Ts^2/2 a_t,   v_{t+1} = v_t + Ts a_t,   a_t ~ N(0, lambda_t s_a^2)

measured ``z_t = [p_t, v_t] + noise`` (or ``z_t = p_t`` for a position without a velocity
state), noise std ``(s_p, s_v)``. Smoothing a position and its velocity jointly keeps them
consistent (``p_{t+1} - p_t = Ts (v_t + v_{t+1}) / 2`` holds for the smoothed states), which a
separate filter per dimension would not; it also re-derives a velocity that was differenced
from an encoder (half a period late) consistently with the positions. The acceleration is
heavy-tailed (Student-t with 3 degrees of freedom, as per-step scales ``lambda_t`` found by
reweighting), so that a bang-bang push or a collision is followed rather than smeared.
Periodic positions are unwrapped before and wrapped into [-pi, pi) after.

In ``mode: auto`` ``s_p``, ``s_v`` and ``s_a`` of every chain of every demonstration are
maximum-likelihood estimates (the Kalman filter's innovations likelihood, maximised over
their logarithms, alternated with the reweighting): the noise estimate is a by-product. A
first fit that grants exact samples the within-period curvature of a real motion decides
whether there is noise at all; a chain without is left bit for bit as recorded, and so is a
chain whose velocity is a finite difference of its exact position (see :func:`fit_chain`).
In ``mode: explicit`` the settings are the config's ``noise_std`` and ``accel_std``.

Where a noisy demonstration rests (every velocity within 2 noise std of 0 for 5 samples or
more), only the first ``reference.preprocess.rest_keep`` samples of the rest are kept
(:func:`rest_mask`): what is left of the noise there would otherwise be learned as the
dynamics near the rest state. Noise-free demonstrations are never touched.

Also here: :func:`still_starts`, which finds demonstrations whose start state the fitted
reference model would hold still (imitation would then never leave it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from mbi_cli.core.angles import wrap_angle, wrapped_diff
from mbi_cli.core.demo import Demo
from mbi_cli.errors import ConfigError, InputError

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = [
    "Chain",
    "ChainFit",
    "ConditioningReport",
    "DemoConditioning",
    "chains_of",
    "condition_demos",
    "smooth_chain",
    "rest_mask",
    "still_starts",
    "velocity_pairs",
]

#: Suffix that names a velocity state after its position when ``velocity_of`` is null.
VELOCITY_SUFFIX = "_dot"

# Lower bound of the noise search, relative to the signal's median step (keeps the filter
# well conditioned), and the estimate below which a dimension counts as exact: 1% of its
# median step is below what sampling a smooth motion already gets wrong under the model
# (measured: 0.1-0.4% for exact samples of smooth and of bang-bang motions).
_NOISE_LO, _NOISE_NONE = 1e-3, 1e-2


@dataclass(frozen=True)
class Chain:
    """A position and (optionally) its velocity among the state dimensions.

    Attributes
    ----------
    position : int
        Index of the position in the state.
    velocity : int or None
        Index of its velocity, None if the state has none.
    periodic : bool
        The position is an angle in [-pi, pi).
    """

    position: int
    velocity: int | None
    periodic: bool

    @property
    def dims(self) -> tuple[int, ...]:
        """The state dimensions of the chain, position first."""
        return (self.position,) if self.velocity is None else (self.position, self.velocity)


def velocity_pairs(
    state_names: Sequence[str], velocity_of: Mapping[str, str] | Sequence | None
) -> dict[int, int]:
    """Which state is the velocity of which: ``{velocity index: position index}``.

    Parameters
    ----------
    state_names : sequence of str, length d
    velocity_of : mapping velocity name -> position name, or None
        None: every ``NAME_dot`` whose ``NAME`` is a state (the convention of the built-in
        plants); an empty mapping: no pairs.

    Raises
    ------
    InputError
        A name that is no state, a state paired twice, a position that is a velocity.
    """
    names = list(state_names)
    if velocity_of is None:
        pairs = {
            n: n[: -len(VELOCITY_SUFFIX)]
            for n in names
            if n.endswith(VELOCITY_SUFFIX) and n[: -len(VELOCITY_SUFFIX)] in names
        }
    else:
        pairs = dict(velocity_of)
    out: dict[int, int] = {}
    for vel, pos in pairs.items():
        for name in (vel, pos):
            if name not in names:
                raise InputError(f"velocity_of: {name!r} is not a state ({', '.join(names)})")
        if vel == pos:
            raise InputError(f"velocity_of: {vel!r} cannot be its own velocity")
        out[names.index(vel)] = names.index(pos)
    positions = list(out.values())
    if len(set(positions)) != len(positions):
        raise InputError("velocity_of: a position has two velocities")
    if set(positions) & set(out):
        raise InputError("velocity_of: a velocity is also a position (one derivative only)")
    return out


def chains_of(
    state_names: Sequence[str], periodic: Sequence[bool], velocity_of: Mapping | None = None
) -> list[Chain]:
    """The chains of a state layout: every paired position with its velocity, every other
    dimension alone (as a position), in state order of the positions.

    A periodic velocity is refused (InputError): velocities do not wrap.
    """
    pairs = velocity_pairs(state_names, velocity_of)
    per = [bool(p) for p in periodic]
    for v in pairs:
        if per[v]:
            raise InputError(f"velocity_of: {state_names[v]!r} is periodic; velocities do not wrap")
    vel_of_pos = {p: v for v, p in pairs.items()}
    return [Chain(i, vel_of_pos.get(i), per[i]) for i in range(len(state_names)) if i not in pairs]


# -- the Kalman filter and RTS smoother (compiled: the ML search runs it hundreds of times) --


@njit(cache=True)
def _kf(z, Ts, sigma, s_a, lam, slack, x0, P0, smooth):  # pragma: no cover - compiled
    """Kalman filter (and RTS smoother) of one chain, written out for the 2-state model
    (scalar arithmetic: it compiles in a second and runs in microseconds).

    z (T, r) measurements, r = 1 (position) or 2 (position, velocity); sigma (r,) their
    noise std; s_a the acceleration std; lam (T,) per-step variance scales of the
    acceleration between t and t + 1; slack (T,) a per-step variance added to the position
    only (0: positions and velocities tied by the kinematics); x0 (2,), P0 (2, 2) the prior
    of the first state. Returns (negative log-likelihood, states (T, 2): smoothed if
    ``smooth``, else filtered).
    """
    T, r = z.shape
    g0, g1 = 0.5 * Ts * Ts, Ts
    r0 = sigma[0] * sigma[0]
    r1 = sigma[1] * sigma[1] if r == 2 else 0.0
    out = np.empty((T, 2))
    pred = np.empty((T, 5))  # predicted x0, x1, p00, p01, p11 (for the smoother)
    filt = np.empty((T, 3))  # filtered p00, p01, p11
    x0_, x1_ = x0[0], x0[1]
    p00, p01, p11 = P0[0, 0], P0[0, 1], P0[1, 1]
    nll = 0.0
    for t in range(T):
        if t > 0:
            q = s_a * s_a * lam[t - 1]
            x0_ = x0_ + Ts * x1_
            p00 = p00 + 2.0 * Ts * p01 + Ts * Ts * p11 + q * g0 * g0 + slack[t - 1]
            p01 = p01 + Ts * p11 + q * g0 * g1
            p11 = p11 + q * g1 * g1
        pred[t, 0], pred[t, 1], pred[t, 2], pred[t, 3], pred[t, 4] = x0_, x1_, p00, p01, p11
        v0 = z[t, 0] - x0_
        if r == 2:
            v1 = z[t, 1] - x1_
            s00, s01, s11 = p00 + r0, p01, p11 + r1
            det = s00 * s11 - s01 * s01
            i00, i01, i11 = s11 / det, -s01 / det, s00 / det
            # K = P S^-1
            k00 = p00 * i00 + p01 * i01
            k01 = p00 * i01 + p01 * i11
            k10 = p01 * i00 + p11 * i01
            k11 = p01 * i01 + p11 * i11
            x0_ = x0_ + k00 * v0 + k01 * v1
            x1_ = x1_ + k10 * v0 + k11 * v1
            # Joseph form (I - K) P (I - K)' + K R K': stays positive for near-exact data
            m00, m01, m10, m11 = 1.0 - k00, -k01, -k10, 1.0 - k11
            b00 = m00 * p00 + m01 * p01
            b01 = m00 * p01 + m01 * p11
            b10 = m10 * p00 + m11 * p01
            b11 = m10 * p01 + m11 * p11
            n00 = b00 * m00 + b01 * m01 + k00 * k00 * r0 + k01 * k01 * r1
            n01 = b00 * m10 + b01 * m11 + k00 * k10 * r0 + k01 * k11 * r1
            n11 = b10 * m10 + b11 * m11 + k10 * k10 * r0 + k11 * k11 * r1
            p00, p01, p11 = n00, n01, n11
            nll += 0.5 * (math.log(det) + v0 * (i00 * v0 + i01 * v1) + v1 * (i01 * v0 + i11 * v1))
        else:
            s00 = p00 + r0
            k0, k1 = p00 / s00, p01 / s00
            x0_ = x0_ + k0 * v0
            x1_ = x1_ + k1 * v0
            m0 = 1.0 - k0  # Joseph form, as above
            n00 = m0 * m0 * p00 + k0 * k0 * r0
            n01 = m0 * (p01 - k1 * p00) + k0 * k1 * r0
            n11 = p11 - 2.0 * k1 * p01 + k1 * k1 * p00 + k1 * k1 * r0
            p00, p01, p11 = n00, n01, n11
            nll += 0.5 * (math.log(s00) + v0 * v0 / s00)
        out[t, 0], out[t, 1] = x0_, x1_
        filt[t, 0], filt[t, 1], filt[t, 2] = p00, p01, p11
    if not smooth:
        return nll, out
    for t in range(T - 2, -1, -1):
        # G = Pf A' Pp^-1, with A' = [[1, 0], [Ts, 1]]
        f00, f01, f11 = filt[t, 0], filt[t, 1], filt[t, 2]
        a00, a01 = f00 + Ts * f01, f01
        a10, a11 = f01 + Ts * f11, f11
        q00, q01, q11 = pred[t + 1, 2], pred[t + 1, 3], pred[t + 1, 4]
        det = q00 * q11 - q01 * q01
        if not det > 0.0:
            det = 1e-300
        j00, j01, j11 = q11 / det, -q01 / det, q00 / det
        G00 = a00 * j00 + a01 * j01
        G01 = a00 * j01 + a01 * j11
        G10 = a10 * j00 + a11 * j01
        G11 = a10 * j01 + a11 * j11
        d0 = out[t + 1, 0] - pred[t + 1, 0]
        d1 = out[t + 1, 1] - pred[t + 1, 1]
        out[t, 0] += G00 * d0 + G01 * d1
        out[t, 1] += G10 * d0 + G11 * d1
    return nll, out


#: Degrees of freedom of the heavy-tailed acceleration, and reweighting rounds.
_NU, _ROUNDS = 3.0, 4


def _prior(z: np.ndarray, Ts: float, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A diffuse prior on the first state: the first measurement with its noise."""
    r = z.shape[1]
    x0 = np.zeros(2)
    x0[0] = z[0, 0]
    spread = float(np.ptp(z[:, 0])) + 1e-12
    if r == 2:
        x0[1] = z[0, 1]
        var_v = sigma[1] ** 2 + (float(np.ptp(z[:, 1])) + 1e-12) ** 2
    else:
        var_v = (spread / Ts) ** 2
    return x0, np.diag([sigma[0] ** 2 + (1e-6 * spread) ** 2, var_v])


def _run(
    z: np.ndarray,
    Ts: float,
    sigma: np.ndarray,
    s_a: float,
    lam: np.ndarray,
    slack: np.ndarray,
    smooth: bool,
) -> tuple[float, np.ndarray]:
    x0, P0 = _prior(z, Ts, sigma)
    return _kf(z, Ts, np.asarray(sigma, dtype=float), float(s_a), lam, slack, x0, P0, smooth)


def _reweight(xs: np.ndarray, Ts: float, s_a: float) -> np.ndarray:
    """Per-step acceleration variance scales from smoothed states (Student-t, E-step)."""
    a = np.diff(xs[:, 1]) / Ts
    m = np.minimum((a / s_a) ** 2, 1e12)
    return np.append((_NU + m) / (_NU + 1.0), 1.0)


def _slack(z: np.ndarray, Ts: float) -> np.ndarray:
    """Per-step position variance that exact samples of a motion need under the model.

    Within a period the acceleration of a real plant is not constant, so exact samples miss
    ``p_{t+1} - p_t = Ts (v_t + v_{t+1}) / 2`` by about ``Ts^3 / 12`` times the jerk, i.e.
    ``Ts / 12 |v_{t+1} - 2 v_t + v_{t-1}|``; allowing that much keeps the noise test from
    calling this curvature noise. Shape (T,); zeros without a velocity.
    """
    T = len(z)
    out = np.zeros(T)
    if z.shape[1] == 2 and T >= 3:
        d2 = np.abs(np.diff(z[:, 1], n=2))
        m = np.zeros(T)
        m[:-2] = d2
        m[1:-1] = np.maximum(m[1:-1], d2)
        out = (Ts / 12.0 * m) ** 2
    return out


@dataclass(frozen=True)
class ChainFit:
    """The smoother settings of one chain of one demonstration.

    Attributes
    ----------
    noise_std : tuple of float
        Measurement noise std of the chain's dimensions (position, then velocity), in
        their units.
    accel_std : float
        Std of the acceleration per period (before the per-step scales), position unit/s^2.
    estimated : bool
        True when maximum likelihood chose them (``mode: auto``).
    differenced : bool
        The velocity is, to rounding, a finite difference of the position (a simulator's or
        an environment's own, e.g. MuJoCo's or Pendulum-v1's integration step): with an
        exact position it carries no noise of its own, and the chain is left as recorded.
    """

    noise_std: tuple[float, ...]
    accel_std: float
    estimated: bool
    differenced: bool = False


def _step_scale(x: np.ndarray) -> float:
    """Median nonzero step of a signal ``x`` (1 when it never moves)."""
    steps = np.abs(np.diff(x))
    return float(np.median(steps[steps > 0])) if np.any(steps > 0) else 1.0


def _noise_floor(x: np.ndarray) -> float:
    """Smallest noise std the search considers for a signal ``x`` (never 0)."""
    return max(_NOISE_LO * _step_scale(x), 1e-12)


def _ml(
    z: np.ndarray, Ts: float, slack: np.ndarray, theta0: np.ndarray | None = None
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Maximum-likelihood ``(sigma (r,), s_a)`` of one chain, alternated with the
    Student-t reweighting; returns them with the final weights ``lam`` and ``log`` params."""
    import scipy.optimize  # here: a run that needs no noise estimate does not import it

    T, r = z.shape
    floors = np.array([_noise_floor(z[:, j]) for j in range(r)])
    spreads = np.ptp(z, axis=0) + 1e-9
    accel = max(float(spreads[-1] / Ts if r == 2 else spreads[0] / Ts**2), 1e-9)
    lo = np.log(np.append(floors, accel * 1e-6))
    hi = np.maximum(np.log(np.append(spreads, accel * 10.0)), lo + 1.0)
    if theta0 is None:
        # start: noise a tenth of the second differences' spread, acceleration a tenth of
        # its range (the search is local: it only needs the right order of magnitude)
        rough = [float(np.std(np.diff(z[:, j], n=2))) / 10 for j in range(r)]
        theta0 = np.log(np.append(np.maximum(rough, floors), accel / 10.0))
    theta = np.clip(theta0, lo, hi)
    lam = np.ones(T)

    def unpack(th: np.ndarray) -> tuple[np.ndarray, float]:
        e = np.exp(np.clip(th, lo, hi))
        return e[:r], float(e[r])

    for _ in range(_ROUNDS):

        def nll(th: np.ndarray, lam: np.ndarray = lam) -> float:
            value, _ = _run(z, Ts, *unpack(th), lam, slack, False)
            return float(value) if math.isfinite(value) else 1e300

        res = scipy.optimize.minimize(
            nll, theta, method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-4}
        )
        theta = np.clip(res.x, lo, hi)
        sigma, s_a = unpack(theta)
        _, xs = _run(z, Ts, sigma, s_a, lam, slack, True)
        lam = _reweight(xs, Ts, s_a)
    sigma, s_a = unpack(theta)
    return sigma, s_a, lam, theta


def _shown(sigma: np.ndarray, z: np.ndarray) -> tuple[float, ...]:
    """Noise std as reported: below 1% of the median step it is none (0)."""
    tiny = [_NOISE_NONE * _step_scale(z[:, j]) for j in range(z.shape[1])]
    return tuple(0.0 if s <= t else float(s) for s, t in zip(sigma, tiny, strict=True))


#: A velocity within this share of the position's RMS step rate of a finite difference of the
#: position (backward, forward or central) is that difference: float64 differencing gives
#: ~1e-13, a float32 observation (Gymnasium's) ~1e-5; a measured velocity's noise, or a
#: differenced encoder's quantisation, is orders of magnitude more (measured: 2e-2 and more).
_DIFFERENCED_TOL = 1e-4


#: The roughness (:func:`_rough`) below which a differenced chain's position counts as exact:
#: exact samples of the shipped simulators' motions measured at most 0.017 (the arm's
#: figure-eight; Pendulum-v1's bang-bang swing-up 0.010), Gaussian noise of 2.3 % of a step
#: 0.023 and of 7 % 0.066. Noise on a position is the first thing a differenced velocity
#: amplifies, so the first fit cannot tell it from the differencing's lag; this can.
_ROUGH_NONE = 0.05


def _rough(p: np.ndarray) -> float:
    """Noise of a position relative to its median step, from its third differences: white
    noise of std s gives a median |third difference| of ~3 s (0.6745 sqrt(20)); a motion's
    own third differences are its jerk times Ts^3, small but where its acceleration jumps
    (few samples: the median ignores them)."""
    d3 = np.abs(np.diff(p, n=3))
    return float(np.median(d3)) / 3.0 / _step_scale(p) if len(d3) else 0.0


def _on_a_lattice(p: np.ndarray) -> bool:
    """Whether every step of ``p`` is a whole multiple of one quantum (a quantised position,
    e.g. an encoder's counts; the quantum a whole fraction, up to 1/10, of the smallest
    step): its noise is the quantisation, which stays conditioned."""
    steps = np.abs(np.diff(p))
    steps = steps[steps > 1e-12 * max(float(np.max(np.abs(p))), 1.0)]
    if len(steps) < 3:
        return False
    for k in range(1, 11):
        ratio = steps * (k / steps.min())
        if np.max(np.abs(ratio - np.round(ratio))) < 1e-6:
            return True
    return False


def _differenced(z: np.ndarray, Ts: float) -> bool:
    """Whether the velocity ``z[:, 1]`` is a finite difference of the position ``z[:, 0]``."""
    p, v = z[:, 0], z[:, 1]
    d = np.diff(p) / Ts
    tol = _DIFFERENCED_TOL * max(float(np.sqrt(np.mean(d**2))), 1e-12)
    central = (p[2:] - p[:-2]) / (2 * Ts)
    return bool(
        np.max(np.abs(v[1:] - d)) <= tol
        or np.max(np.abs(v[:-1] - d)) <= tol
        or np.max(np.abs(v[1:-1] - central)) <= tol
    )


def differenced_velocities(demos: Sequence[Demo], config: Config) -> list[int]:
    """The velocity states that are a finite difference of their measured position (exact,
    quantised or noisy) in every demonstration of 3 samples or more: their noise is the
    position's, differenced, not a sensor's own (``inverse.state_filter: auto`` leaves them
    as measured).

    Parameters
    ----------
    demos : the demonstrations as recorded
    config : Config (its state layout and ``reference.preprocess.velocity_of``)
    """
    sys_ = config.system
    chains = chains_of(sys_.state_names, sys_.periodic,
                       _pairs(config.reference.preprocess.velocity_of))  # fmt: skip
    out = []
    for ch in chains:
        if ch.velocity is None:
            continue
        zs = [np.asarray(d.state, dtype=float)[:, [ch.position, ch.velocity]] for d in demos]
        zs = [z for z in zs if len(z) >= 3]
        for z in zs:
            if ch.periodic:
                z[:, 0] = np.unwrap(z[:, 0])
        if zs and all(_differenced(z, sys_.Ts) for z in zs):
            out.append(ch.velocity)
    return out


def fit_chain(z: np.ndarray, Ts: float) -> tuple[ChainFit, np.ndarray]:
    """Estimate the noise of one chain and smooth it (``mode: auto``).

    Two maximum-likelihood fits. The first decides *whether* there is noise: it allows the
    position the slack of a real motion's within-period curvature (:func:`_slack`), so that
    exact samples of a fast motion come out noise-free and are returned unchanged (smoothing
    them could only add error). If noise is found, the second fit, with positions and
    velocities tied by the kinematics, gives the reported noise and the smoothed states:
    that tie is what makes the smoothed velocity consistent with the smoothed position,
    e.g. it also removes the half-period lag of a velocity differenced from an encoder.
    A velocity that *is* a finite difference of the position (:func:`_differenced`) differs
    from the model's instantaneous velocity by the differencing itself, which the first fit
    calls noise (of the velocity, or at another optimum of the position); where the
    position is exact (not quantised, and smooth by its third differences: :func:`_rough`),
    such a chain is exact (left as recorded, ``differenced``): the plant reports the same
    differenced velocity while it is imitated, and a smoothed one would not match it.
    Measured: the arm's three configs and Pendulum-v1 (teacher seeds 0, 3, 7) then fit the
    reference ``mode: off`` gives, bit for bit (smoothed, the figure-eight failed half its
    runs and Pendulum-v1 passed 2 of 10 learning episodes); the pendulum with
    ``plant.sensor.velocity: difference`` (seeds 50-54, held out) swings up in its first
    episode 5/5 instead of 4/5 and passes 0.980 of 200 random starts instead of 0.997.

    Parameters
    ----------
    z : ndarray, shape (T, r)
        Unwrapped position (and velocity, r = 2) samples every ``Ts`` s, T >= 3.
    Ts : float
        Sampling period, s.

    Returns
    -------
    (ChainFit, smoothed)
        ``smoothed`` has shape (T, r) (``z`` itself, copied, when no noise was found).
    """
    z = np.ascontiguousarray(z, dtype=float)
    T, r = z.shape
    sigma, s_a, _, theta = _ml(z, Ts, _slack(z, Ts))
    shown = _shown(sigma, z)
    if not any(shown):
        return ChainFit((0.0,) * r, s_a, True), z.copy()
    exact_position = not _on_a_lattice(z[:, 0]) and _rough(z[:, 0]) <= _ROUGH_NONE
    if r == 2 and T >= 3 and exact_position and _differenced(z, Ts):
        return ChainFit((0.0,) * r, s_a, True, differenced=True), z.copy()
    tight = np.zeros(T)
    sigma, s_a, lam, _ = _ml(z, Ts, tight, theta)
    _, xs = _run(z, Ts, sigma, s_a, lam, tight, True)
    return ChainFit(_shown(sigma, z), s_a, True), xs[:, :r].copy()


def smooth_chain(
    z: np.ndarray, Ts: float, noise_std: Sequence[float], accel_std: float
) -> np.ndarray:
    """The RTS-smoothed measurements of one chain for given settings, shape (T, r) like
    ``z`` (the acceleration reweighted as in ``auto``; positions and velocities tied).

    Parameters
    ----------
    z : ndarray, shape (T, r)
        Unwrapped position (and velocity) samples.
    Ts : float
        Sampling period, s.
    noise_std : sequence of r floats
        Measurement noise std (0 = exact).
    accel_std : float
        Acceleration std per period, position unit/s^2 (> 0).
    """
    z = np.ascontiguousarray(z, dtype=float)
    T, r = z.shape
    if T < 3 or not np.any(np.asarray(noise_std) > 0):
        return z.copy()
    floors = [_noise_floor(z[:, j]) for j in range(r)]
    sigma = np.maximum(np.asarray(noise_std, dtype=float), floors)
    lam, tight = np.ones(T), np.zeros(T)
    for _ in range(_ROUNDS):
        _, xs = _run(z, Ts, sigma, accel_std, lam, tight, True)
        lam = _reweight(xs, Ts, accel_std)
    _, xs = _run(z, Ts, sigma, accel_std, lam, tight, True)
    return xs[:, :r].copy()


# -- demonstrations ------------------------------------------------------------------------


@dataclass
class DemoConditioning:
    """What conditioning did to one demonstration.

    Attributes
    ----------
    noise_std : ndarray, shape (d,)
        Noise std per state dimension (estimated or given), state units.
    accel_std : ndarray, shape (d,)
        Acceleration std of the chain each dimension belongs to, position unit/s^2.
    change_rms : ndarray, shape (d,)
        RMS of (conditioned - raw) per dimension (angles wrapped), state units.
    rest_dropped : int
        Samples left out because the demonstration rested there (see :func:`rest_mask`).
    differenced : tuple of int
        The velocity dimensions found to be a finite difference of their exact position
        (left as recorded; :class:`ChainFit`).
    """

    noise_std: np.ndarray
    accel_std: np.ndarray
    change_rms: np.ndarray
    rest_dropped: int = 0
    differenced: tuple[int, ...] = ()


@dataclass
class ConditioningReport:
    """What :func:`condition_demos` did.

    Attributes
    ----------
    mode : {"off", "auto", "explicit"}
    chains : list of (position name, velocity name or None)
    demos : list of DemoConditioning
        One per demonstration (empty for ``off``).
    origin : list of int
        For each conditioned demonstration returned, the index of the demonstration it is
        (a piece of): a rest left out of a demonstration's middle splits it in two.
    whole : list of Demo
        The conditioned demonstrations before rests are left out, one per demonstration
        (empty for ``off``).
    """

    mode: str
    chains: list[tuple[str, str | None]] = field(default_factory=list)
    demos: list[DemoConditioning] = field(default_factory=list)
    origin: list[int] = field(default_factory=list)
    whole: list[Demo] = field(default_factory=list)

    def noise_table(self) -> np.ndarray | None:
        """Noise std per demo and state, shape (n_demos, d); None for ``off``."""
        return np.array([d.noise_std for d in self.demos]) if self.demos else None

    def as_dict(self, state_names: Sequence[str]) -> dict:
        """JSON-ready summary (per-demo noise and acceleration std keyed by state name)."""
        names = list(state_names)
        return {
            "mode": self.mode,
            "chains": [list(c) for c in self.chains],
            "demos": [
                {
                    "noise_std": dict(zip(names, d.noise_std.tolist(), strict=True)),
                    "accel_std": dict(zip(names, d.accel_std.tolist(), strict=True)),
                    "change_rms": dict(zip(names, d.change_rms.tolist(), strict=True)),
                    "rest_dropped": d.rest_dropped,
                    "differenced": [names[j] for j in d.differenced],
                }
                for d in self.demos
            ],
        }


def condition_states(
    state: np.ndarray,
    Ts: float,
    chains: Sequence[Chain],
    *,
    noise_std: Sequence[float] | None = None,
    accel_std: Mapping[int, float] | None = None,
) -> tuple[np.ndarray, DemoConditioning]:
    """Smooth one demonstration's states.

    Parameters
    ----------
    state : ndarray, shape (T, d)
        Measured states (periodic positions in [-pi, pi)).
    Ts : float
        Sampling period, s.
    chains : sequence of Chain
        Covering every state dimension once (see :func:`chains_of`).
    noise_std : sequence of d floats, optional
        Given noise std per dimension, with ``accel_std``: the explicit settings. None:
        both estimated by maximum likelihood.
    accel_std : mapping position index -> float, optional
        Given acceleration std per chain (keyed by the index of its position).

    Returns
    -------
    conditioned : ndarray, shape (T, d)
        Periodic positions wrapped into [-pi, pi).
    info : DemoConditioning
    """
    state = np.asarray(state, dtype=float)
    if state.ndim != 2:
        raise InputError(f"state: expected shape (T, d), got {state.shape}")
    T, d = state.shape
    out = state.copy()
    sig = np.zeros(d)
    acc = np.zeros(d)
    periodic = np.zeros(d, dtype=bool)
    differenced: list[int] = []
    for ch in chains:
        dims = list(ch.dims)
        periodic[ch.position] = ch.periodic
        z = state[:, dims].copy()
        if ch.periodic:
            z[:, 0] = np.unwrap(z[:, 0])
        if T < 3:  # too short to tell noise from motion: kept as it is
            fit = ChainFit((0.0,) * len(dims), 0.0, noise_std is None)
        elif noise_std is None:
            fit, zs = fit_chain(z, Ts)
        else:
            if accel_std is None or ch.position not in accel_std:
                raise InputError(f"accel_std: no value for the chain of state {ch.position}")
            fit = ChainFit(
                tuple(float(noise_std[j]) for j in dims), float(accel_std[ch.position]), False
            )
            zs = smooth_chain(z, Ts, fit.noise_std, fit.accel_std)
        if not any(fit.noise_std):  # exact: the samples bit for bit (no re-wrapping)
            zs = state[:, dims].copy()
        elif ch.periodic:
            zs[:, 0] = wrap_angle(zs[:, 0])
        out[:, dims] = zs
        sig[dims] = fit.noise_std
        acc[dims] = fit.accel_std
        if fit.differenced:
            differenced.append(dims[1])
    change = np.sqrt(np.mean(wrapped_diff(out, state, periodic) ** 2, axis=0))
    return out, DemoConditioning(sig, acc, change, differenced=tuple(differenced))


def condition_demos(demos: Sequence[Demo], config: Config) -> tuple[list[Demo], ConditioningReport]:
    """Condition demonstrations as the config's ``reference.preprocess`` says.

    Parameters
    ----------
    demos : sequence of Demo
    config : Config
        Its ``system`` (names, periodic flags, Ts) and ``reference.preprocess``.

    Returns
    -------
    (demos, report)
        New Demo objects (the originals for ``mode: off``) and what was done; a
        demonstration that rests in its middle comes back as two (``report.origin``).

    Raises
    ------
    ConfigError
        ``velocity_of`` does not fit the state layout, or an explicit setting is missing.
    """
    pre = config.reference.preprocess
    sys_ = config.system
    if pre.mode == "off":
        return list(demos), ConditioningReport("off", origin=list(range(len(demos))))
    names = list(sys_.state_names)
    where = f"{config.source}: reference.preprocess"
    try:
        chains = chains_of(names, sys_.periodic, _pairs(pre.velocity_of))
    except InputError as exc:
        raise ConfigError(f"{where}.{exc}") from None
    noise, accel = None, None
    if pre.mode == "explicit":
        noise, accel = _explicit(pre, chains, names, where)
    report = ConditioningReport(
        pre.mode,
        [(names[c.position], None if c.velocity is None else names[c.velocity]) for c in chains],
    )
    velocities = [c.velocity for c in chains if c.velocity is not None]
    out = []
    for i, demo in enumerate(demos):
        state, info = condition_states(
            demo.state, sys_.Ts, chains, noise_std=noise, accel_std=accel
        )
        keep = np.ones(len(state), dtype=bool)
        if pre.rest_keep is not None and np.any(info.noise_std > 0):
            keep = rest_mask(state, info.noise_std, velocities, keep=pre.rest_keep)
        info.rest_dropped = int(np.count_nonzero(~keep))
        report.demos.append(info)
        report.whole.append(
            Demo(t=demo.t, state=state, direction=demo.direction, source=demo.source)
        )
        idx = np.flatnonzero(keep)
        for piece in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
            if len(piece) >= 2:  # a piece needs one transition
                out.append(
                    Demo(
                        t=demo.t[piece],
                        state=state[piece],
                        direction=demo.direction,
                        source=demo.source,
                    )
                )
                report.origin.append(i)
    return out, report


#: A rest: at least this many samples in a row with every velocity within ``_REST_K``
#: noise std of 0.
_REST_RUN, _REST_K = 5, 2.0


def rest_mask(
    state: np.ndarray, noise_std: np.ndarray, velocities: Sequence[int], *, keep: int = 3
) -> np.ndarray:
    """Which samples of a conditioned demonstration to keep when it rests.

    Where a demonstration rests, its samples differ only by what is left of the noise
    after smoothing, and differently in each demonstration (each rest is estimated from its
    own samples). Fitted, those many samples near the rest state teach the reference model
    the residual as dynamics -- drifting on, no pull back -- and crowd the neighbourhoods
    of the states that did move there. A rest tells one thing, the rest state and its zero
    change, so only the first ``keep`` samples of each rest are kept: the arrival and the
    state at rest.

    Parameters
    ----------
    state : ndarray, shape (T, d)
        Conditioned states.
    noise_std : ndarray, shape (d,)
        Their estimated (or given) noise std.
    velocities : sequence of int
        The velocity dimensions (a demonstration without any never counts as resting).
    keep : int
        Samples kept at the start of each rest (>= 1).

    Returns
    -------
    ndarray of bool, shape (T,)
        False for the samples left out: those after the first ``keep`` of every run of at
        least ``_REST_RUN`` samples in which every velocity is within ``_REST_K`` times its
        noise std of 0.
    """
    T = len(state)
    mask = np.ones(T, dtype=bool)
    if not len(velocities):
        return mask
    still = np.all(
        np.abs(state[:, list(velocities)]) <= _REST_K * np.asarray(noise_std)[list(velocities)],
        axis=1,
    )
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start >= _REST_RUN:
            mask[start + keep : stop] = False
    return mask


def _explicit(pre, chains, names, where) -> tuple[tuple[float, ...], dict[int, float]]:
    if pre.noise_std is None:
        raise ConfigError(f"{where}.noise_std: required for mode: explicit (one per state)")
    if len(pre.noise_std) != len(names):
        raise ConfigError(
            f"{where}.noise_std: expected {len(names)} values (one per state), "
            f"got {len(pre.noise_std)}"
        )
    given = dict(pre.accel_std or ())
    for name in given:
        if name not in names:
            raise ConfigError(f"{where}.accel_std: {name!r} is not a state ({', '.join(names)})")
    accel = {}
    for ch in chains:
        name = names[ch.position]
        if name not in given:
            raise ConfigError(
                f"{where}.accel_std: required for mode: explicit, one per position "
                f"(missing {name!r})"
            )
        accel[ch.position] = float(given[name])
    return tuple(pre.noise_std), accel


def _pairs(velocity_of) -> dict | None:
    return None if velocity_of is None else dict(velocity_of)


# -- starts the reference model would hold still ---------------------------------------------


def still_starts(
    model, demos: Sequence[Demo], weights: Sequence[float], periodic: np.ndarray, *,
    rel_tol: float = 0.01, starts: Sequence[int] | None = None, horizon: int = 20,
) -> list[tuple[int, float]]:  # fmt: skip
    """Demonstrations whose start state the reference model would (almost) hold still.

    From a state where ``R(s) ~ 0`` the desired next state is the state itself, so the
    inverse model asks for no motion and imitation never leaves it. The field at each
    demo's start is compared, in the reference metric (weighted L1), with the demos' own
    typical step: the mean weighted L1 norm of their state changes (the mean, not the
    median: demonstrations often rest half the time, which puts the median near 0). A start
    whose field is ~0 but gets going -- a start at rest that the demonstrations accelerate
    from, e.g. a car at the bottom of its valley -- is not one: the field is followed for
    ``horizon`` steps (``s <- s + R(s)``), and the start counts only if all those steps
    together stay below ``rel_tol`` times ``horizon`` typical steps.

    Parameters
    ----------
    model : LLR
        The reference model (state -> wrapped state change).
    demos : sequence of Demo
        The demonstrations it was fitted on (as stored, i.e. conditioned).
    weights : sequence of d floats
        The reference metric weights.
    periodic : ndarray of bool, shape (d,)
    rel_tol : float
        "~0": below this fraction of the typical step.
    starts : sequence of int, optional
        The demos whose start counts (default all; pieces of a split demo are no starts).

    Returns
    -------
    list of (demo index, ratio)
        The demos whose start field is ~0, with |R(s_0)| / typical step.
    """
    w = np.asarray(weights, dtype=float)
    steps = np.concatenate(
        [np.abs(wrapped_diff(d.state[1:], d.state[:-1], periodic)) @ w for d in demos]
    )
    typical = float(np.mean(steps)) if steps.size else 0.0
    which = list(range(len(demos))) if starts is None else list(starts)
    if not typical > 0:
        return [(i, 0.0) for i in which]
    field_ = np.abs(np.atleast_2d(model.predict(np.array([demos[i].state[0] for i in which]))))
    ratio = field_ @ w / typical
    still = []
    for i, r in zip(which, ratio, strict=True):
        if not r < rel_tol:
            continue
        s = np.array(demos[i].state[0], dtype=float)
        moved = 0.0
        for _ in range(horizon):
            ds = model.predict(s)
            moved += float(np.abs(ds) @ w)
            s = np.where(periodic, wrap_angle(s + ds), s + ds)
        if moved < rel_tol * typical * horizon:
            still.append((i, float(r)))
    return still
