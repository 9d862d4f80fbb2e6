"""Simulated pendulum of Section V-A: an off-centre weight on a disk driven by a DC motor.

The model is the paper's,

    alpha_ddot = (m g l sin(alpha) - b alpha_dot - K^2/R alpha_dot + K/R u) / J,

with alpha = 0 pointing up, integrated with fixed-step RK4 (``substeps`` steps per sampling
period, the input held constant over the period, as a zero-order hold does).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from mbi_cli.core.angles import wrap_angle
from mbi_cli.errors import InputError, PlantError
from mbi_cli.plants.rig import (
    Backlash,
    InputStage,
    RigConfig,
    dry_friction,
    jitter_factor,
    per_item,
)

__all__ = [
    "InitialStateSpec",
    "Pendulum",
    "PendulumParams",
    "pendulum_rhs",
]

_PI = math.pi
#: Below this speed (rad/s) a joint under dry friction counts as at rest (held by the static
#: torque); above it the Coulomb torque is smoothed over it, so that RK4 stays accurate.
_W_SLIP = 0.05
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class PendulumParams:
    """Physical parameters of the pendulum (the paper's values by default).

    Attributes
    ----------
    J : float
        Moment of inertia about the axis, kg m^2.
    m : float
        Mass of the off-centre weight, kg.
    g : float
        Gravitational acceleration, m/s^2.
    l : float
        Distance from the axis to the weight's centre of mass, m.
    b : float
        Viscous friction coefficient, N m s/rad (the paper writes kg/s).
    K : float
        Motor torque constant, N m/A.
    R : float
        Motor armature resistance, ohm.
    """

    J: float = 1.91e-4
    m: float = 0.055
    g: float = 9.81
    l: float = 0.042  # noqa: E741 (the paper's symbol)
    b: float = 3e-6
    K: float = 0.0536
    R: float = 9.5

    def __post_init__(self) -> None:
        for name in ("J", "m", "g", "l", "K", "R"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"PendulumParams.{name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.b) and self.b >= 0):
            raise InputError(f"PendulumParams.b must be >= 0, got {self.b!r}")

    @property
    def mgl(self) -> float:
        """Peak gravitational torque m g l, N m."""
        return self.m * self.g * self.l

    @property
    def damping(self) -> float:
        """Total viscous damping b + K^2/R (friction plus back-EMF), N m s/rad."""
        return self.b + self.K * self.K / self.R

    @property
    def gain(self) -> float:
        """Torque per volt K/R, N m/V."""
        return self.K / self.R

    def energy(self, alpha: np.ndarray | float, alpha_dot: np.ndarray | float) -> Any:
        """Mechanical energy J alpha_dot^2 / 2 + m g l cos(alpha), J; m g l at upright rest."""
        return 0.5 * self.J * np.square(alpha_dot) + self.mgl * np.cos(alpha)


def pendulum_rhs(state: np.ndarray, u: float | np.ndarray, params: PendulumParams) -> np.ndarray:
    """Time derivative of the state, for reference integrators and vectorised use.

    Parameters
    ----------
    state : ndarray, shape (2,) or (2, n)
        ``[alpha (rad), alpha_dot (rad/s)]``, optionally for ``n`` states at once.
    u : float or ndarray, shape () or (n,)
        Motor voltage, V (not clipped here).
    params : PendulumParams

    Returns
    -------
    ndarray, same shape as ``state``
        ``[alpha_dot, alpha_ddot]`` in rad/s and rad/s^2.
    """
    alpha, alpha_dot = state[0], state[1]
    acc = (
        params.mgl * np.sin(alpha) - params.damping * alpha_dot + params.gain * np.asarray(u)
    ) / params.J
    return np.stack([np.asarray(alpha_dot, dtype=float), acc])


@dataclass(frozen=True)
class InitialStateSpec:
    """A simple distribution of true initial states.

    Attributes
    ----------
    kind : {"hanging", "uniform"}
        ``"hanging"``: at rest hanging down, alpha = -pi (= pi on the circle), alpha_dot = 0.
        ``"uniform"``: alpha and alpha_dot uniform in the boxes below.
    alpha : (float, float)
        Range of alpha for ``"uniform"``, rad (wrapped into [-pi, pi) after sampling).
    alpha_dot : (float, float)
        Range of alpha_dot for ``"uniform"``, rad/s.
    """

    kind: Literal["hanging", "uniform"] = "hanging"
    alpha: tuple[float, float] = (-_PI, _PI)
    alpha_dot: tuple[float, float] = (-10.0, 10.0)

    def __post_init__(self) -> None:
        if self.kind not in ("hanging", "uniform"):
            raise InputError(
                f"initial-state kind must be 'hanging' or 'uniform', got {self.kind!r}"
            )
        for name in ("alpha", "alpha_dot"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise InputError(
                    f"initial-state range {name} must satisfy low <= high, got {lo, hi}"
                )

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """Draw one true state, shape (2,), ``[alpha (rad), alpha_dot (rad/s)]``."""
        if self.kind == "hanging":
            return np.array([-_PI, 0.0])
        alpha = rng.uniform(self.alpha[0], self.alpha[1])
        alpha_dot = rng.uniform(self.alpha_dot[0], self.alpha_dot[1])
        return np.array([wrap_angle(float(alpha)), alpha_dot])


InitialState = InitialStateSpec | Callable[[np.random.Generator], np.ndarray] | str


class Pendulum:
    """The pendulum swing-up plant, simulated with fixed-step RK4.

    State ``[alpha, alpha_dot]``: angle in rad, in [-pi, pi) with 0 pointing up (periodic),
    and angular velocity in rad/s. Input ``u``: motor voltage in V, clipped to
    [u_low, u_high] = [-3, 3] by default (``info["saturated"]`` says when). Sampling period
    ``Ts`` in s (0.03 by default).

    ``step`` returns the *measured* state: the true state passed through the optional
    sensor model, as a rig with an angle encoder has it (each stage off by default, so that
    with the defaults measured = true state; the true state stays available as
    ``true_state``):

    1. the angle quantised to the centre of the nearest of ``encoder_counts`` counts per
       revolution, plus Gaussian noise of std ``noise_std[0]``;
    2. the velocity: the true one (``velocity="true"``, a tachometer), or the wrapped
       backward difference of the measured angles over one period (``"difference"``,
       optionally through a first-order low-pass of time constant ``velocity_filter_s``);
       plus Gaussian noise of std ``noise_std[1]``;
    3. ``delay_steps`` samples of delay: ``step`` returns the measurement taken that many
       periods earlier (``reset`` fills the delay line with the initial measurement).

    At ``reset`` the differenced velocity uses a virtual previous reading of the angle one
    period earlier along the initial velocity, so that it starts near the true velocity
    rather than at 0.

    Parameters
    ----------
    params : PendulumParams, optional
        Physical parameters; the paper's by default.
    Ts : float
        Sampling period, s.
    substeps : int
        RK4 steps per sampling period (5 gives ~1e-6 rad error over 5 s).
    u_low, u_high : float
        Input limits, V.
    noise_std : sequence of 2 floats or None
        Standard deviation of the additive measurement noise, ``(rad, rad/s)``; None = off.
    encoder_counts : int or None
        Encoder resolution in counts per revolution; None = no quantisation.
    velocity : {"true", "difference"}
        How alpha_dot is measured (see above).
    velocity_filter_s : float
        Time constant of the low-pass on the differenced velocity, s; 0 = unfiltered.
    delay_steps : int
        Measurement delay in sampling periods (>= 0).
    initial : InitialStateSpec, callable or str
        Distribution of the true initial state used when ``reset`` gets no ``state``:
        an :class:`InitialStateSpec`, ``"hanging"`` or ``"uniform"`` (the default boxes
        alpha in [-pi, pi), alpha_dot in [-10, 10]), or a callable ``rng -> state (2,)``.
    rig : RigConfig, optional
        Rig effects (:mod:`mbi_cli.plants.rig`, resolved): dry friction at the axis, the
        driver's dead zone and quantisation, period jitter, play before the encoder. None:
        none.
    """

    state_names: tuple[str, ...] = ("alpha", "alpha_dot")
    units: tuple[str, ...] = ("rad", "rad/s")
    input_names: tuple[str, ...] = ("u",)
    input_units: tuple[str, ...] = ("V",)
    n_state: int = 2
    n_input: int = 1

    def __init__(
        self,
        params: PendulumParams | None = None,
        *,
        Ts: float = 0.03,
        substeps: int = 5,
        u_low: float = -3.0,
        u_high: float = 3.0,
        noise_std: Sequence[float] | None = None,
        encoder_counts: int | None = None,
        velocity: str = "true",
        velocity_filter_s: float = 0.0,
        delay_steps: int = 0,
        initial: InitialState = "hanging",
        rig: RigConfig | None = None,
    ) -> None:
        self.params = params if params is not None else PendulumParams()
        if not (math.isfinite(Ts) and Ts > 0):
            raise InputError(f"Ts must be a positive number of seconds, got {Ts!r}")
        if int(substeps) != substeps or substeps < 1:
            raise InputError(f"substeps must be a positive integer, got {substeps!r}")
        if not (math.isfinite(u_low) and math.isfinite(u_high) and u_low < u_high):
            raise InputError(f"input limits must satisfy u_low < u_high, got {u_low}, {u_high}")
        self.Ts = float(Ts)
        self.substeps = int(substeps)
        self.u_low = np.array([float(u_low)])
        self.u_high = np.array([float(u_high)])
        self.periodic = np.array([True, False])

        if noise_std is not None:
            std = np.asarray(noise_std, dtype=float)
            if std.shape != (2,) or not np.all(np.isfinite(std)) or np.any(std < 0):
                raise InputError(f"noise_std must be 2 non-negative numbers, got {noise_std!r}")
            noise_std = None if not np.any(std > 0) else (float(std[0]), float(std[1]))
        self.noise_std: tuple[float, float] | None = noise_std
        if encoder_counts is not None and (
            int(encoder_counts) != encoder_counts or encoder_counts < 1
        ):
            raise InputError(
                f"encoder_counts must be a positive integer or None, got {encoder_counts!r}"
            )
        self.encoder_counts = None if encoder_counts is None else int(encoder_counts)
        if velocity not in ("true", "difference"):
            raise InputError(f"velocity must be 'true' or 'difference', got {velocity!r}")
        if not (math.isfinite(velocity_filter_s) and velocity_filter_s >= 0):
            raise InputError(f"velocity_filter_s must be >= 0 s, got {velocity_filter_s!r}")
        if int(delay_steps) != delay_steps or delay_steps < 0:
            raise InputError(f"delay_steps must be an integer >= 0, got {delay_steps!r}")
        self.velocity = velocity
        self.velocity_filter_s = float(velocity_filter_s)
        self.delay_steps = int(delay_steps)

        if isinstance(initial, str):
            initial = InitialStateSpec(kind=initial)  # type: ignore[arg-type]
        if not (isinstance(initial, InitialStateSpec) or callable(initial)):
            raise InputError(
                f"initial must be an InitialStateSpec, a callable or a kind, got {initial!r}"
            )
        self.initial = initial

        # Constants of the right-hand side, cached as Python floats: step() runs
        # substeps x 4 evaluations in plain Python, where attribute and numpy access
        # would dominate the cost.
        p = self.params
        self._c_grav = p.mgl / p.J
        self._c_damp = p.damping / p.J
        self._c_gain = p.gain / p.J
        self._h = self.Ts / self.substeps
        self._ul = float(u_low)
        self._uh = float(u_high)
        self._q = None if self.encoder_counts is None else _TWO_PI / self.encoder_counts
        self._diff = velocity == "difference"
        # exact discretisation of the first-order low-pass: v_f += (1 - e^(-Ts/tau)) (v - v_f)
        self._lp = 1.0 if velocity_filter_s == 0 else 1.0 - math.exp(-Ts / velocity_filter_s)
        self._prev_am = math.nan  # last measured angle (differencing)
        self._vf = math.nan  # filtered differenced velocity
        self._line: list[np.ndarray] = []  # delay line, oldest first

        self.rig = RigConfig() if rig is None else rig
        self._input = InputStage(self.rig, self.u_low, self.u_high)
        fc = per_item(self.rig.coulomb_friction, 1, "plant.rig.coulomb_friction")
        fs = per_item(self.rig.static_friction, 1, "plant.rig.static_friction")
        self._fc = 0.0 if fc is None else float(fc[0])
        self._fs = self._fc if fs is None else float(fs[0])  # none given: static = Coulomb
        if self._fs < self._fc:
            raise InputError(
                f"rig: static friction {self._fs} N m is below the Coulomb friction {self._fc}"
            )
        self._dry = self._fc > 0 or self._fs > 0
        self._jitter = self.rig.jitter_std or 0.0
        self._jrng = np.random.default_rng()
        play = per_item(self.rig.backlash_rad, 1, "plant.rig.backlash_rad")
        self._play = None if play is None else Backlash(play, np.array([True]))

        self._rng = np.random.default_rng()
        self._noise = np.empty((0, 2))
        self._noise_i = 0
        self._a = math.nan
        self._w = math.nan
        self._ready = False

    # -- Gymnasium-like interface ---------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, state: np.ndarray | Sequence[float] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode.

        Parameters
        ----------
        seed : int, optional
            Reseeds the plant's generator (initial state and sensor noise). None keeps it.
        state : array_like, shape (2,), optional
            True initial state ``[alpha (rad), alpha_dot (rad/s)]``; alpha is wrapped.
            Drawn from ``initial`` when omitted.

        Returns
        -------
        state : ndarray, shape (2,)
            The measured initial state.
        info : dict
            ``true_state`` (shape (2,)) and ``saturated`` (False).
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._jrng = np.random.default_rng([seed, 1])  # its own stream: noise unchanged
            self._noise = np.empty((0, 2))
            self._noise_i = 0
        if state is None:
            state = (
                self.initial.sample(self._rng)
                if isinstance(self.initial, InitialStateSpec)
                else self.initial(self._rng)
            )
        s = np.asarray(state, dtype=float)
        if s.shape != (2,) or not np.all(np.isfinite(s)):
            raise InputError(
                f"initial state must be 2 finite numbers [alpha, alpha_dot], got {state!r}"
            )
        self._a = float(wrap_angle(float(s[0])))
        self._w = float(s[1])
        self._ready = True
        if self._play is not None:
            self._play.reset(np.array([self._a]))
        if self._diff:
            self._prev_am = self._angle_reading(self._a - self._w * self.Ts)
            self._vf = math.nan
        z = self._measure_now()
        self._line = [z] * self.delay_steps
        return z.copy(), {"true_state": self.true_state, "saturated": False}

    def step(self, u: np.ndarray | float) -> tuple[np.ndarray, dict[str, Any]]:
        """Hold the voltage ``u`` for one period ``Ts`` and return the measured state.

        Parameters
        ----------
        u : float or array_like of size 1
            Motor voltage, V; clipped to [u_low, u_high].

        Returns
        -------
        state : ndarray, shape (2,)
            Measured ``[alpha (rad), alpha_dot (rad/s)]`` at the end of the period.
        info : dict
            ``saturated`` (bool, the input was clipped) and ``u`` (float, the voltage
            actually applied, V).
        """
        if not self._ready:
            raise PlantError("Pendulum.step() called before reset(); call reset() first")
        if type(u) is float:
            uf = u
        else:
            arr = np.asarray(u, dtype=float)
            if arr.size != 1:
                raise InputError(f"u must be a single voltage (shape (1,)), got shape {arr.shape}")
            uf = float(arr.reshape(-1)[0])
        if uf != uf:  # NaN: clipping would hide a bug upstream
            raise InputError("u is NaN; the controller produced no valid voltage")
        saturated = False
        if uf > self._uh:
            uf, saturated = self._uh, True
        elif uf < self._ul:
            uf, saturated = self._ul, True

        if self._input.active:
            uf = float(self._input(np.array([uf]))[0])
        a, w = self._a, self._w
        h = self._h
        if self._jitter:
            h *= jitter_factor(self._jrng, self._jitter)
        if self._dry:
            a, w = self._rk4_dry(a, w, uf, h)
            return self._finish_step(a, w, saturated, uf)
        hh = 0.5 * h
        h6 = h / 6.0
        cg, cd = self._c_grav, self._c_damp
        cu = self._c_gain * uf
        sin = math.sin
        for _ in range(self.substeps):
            k1w = cg * sin(a) - cd * w + cu
            w2 = w + hh * k1w
            k2w = cg * sin(a + hh * w) - cd * w2 + cu
            w3 = w + hh * k2w
            k3w = cg * sin(a + hh * w2) - cd * w3 + cu
            w4 = w + h * k3w
            k4w = cg * sin(a + h * w3) - cd * w4 + cu
            a += h6 * (w + 2.0 * w2 + 2.0 * w3 + w4)
            w += h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
        return self._finish_step(a, w, saturated, uf)

    def _finish_step(self, a: float, w: float, saturated: bool, uf: float):
        if not -_PI <= a < _PI:
            a = (a + _PI) % _TWO_PI - _PI
            if a >= _PI:  # rounding can land on +pi; the state space is [-pi, pi)
                a = -_PI
        self._a, self._w = a, w
        return self._measure(), {"saturated": saturated, "u": uf}

    def _rk4_dry(self, a: float, w: float, uf: float, h: float) -> tuple[float, float]:
        """The substeps with dry friction at the axis (``plant.rig``), same RK4."""
        J = self.params.J
        cg, cd, cu = self._c_grav, self._c_damp, self._c_gain * uf
        fc, fs = self._fc / J, self._fs / J  # per unit inertia, as the other terms
        slip = _W_SLIP

        def acc(a_: float, w_: float) -> float:
            drive = cg * math.sin(a_) - cd * w_ + cu
            return drive + dry_friction(w_, drive, fc, fs, slip)

        hh, h6 = 0.5 * h, h / 6.0
        for _ in range(self.substeps):
            k1w = acc(a, w)
            w2 = w + hh * k1w
            k2w = acc(a + hh * w, w2)
            w3 = w + hh * k2w
            k3w = acc(a + hh * w2, w3)
            w4 = w + h * k3w
            k4w = acc(a + h * w3, w4)
            a += h6 * (w + 2.0 * w2 + 2.0 * w3 + w4)
            w += h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
        return a, w

    # -- state access ---------------------------------------------------------------------

    @property
    def true_state(self) -> np.ndarray:
        """The true state ``[alpha (rad), alpha_dot (rad/s)]``, shape (2,) (a copy)."""
        return np.array([self._a, self._w])

    def _measure(self) -> np.ndarray:
        """The state ``step`` returns: this period's measurement, delayed if configured."""
        z = self._measure_now()
        if not self.delay_steps:
            return z
        self._line.append(z)
        return self._line.pop(0)

    def _angle_reading(self, a: float) -> float:
        """The encoder's reading of the true angle ``a`` (nearest count's centre), rad."""
        if self._q is None:
            return a
        return round(a / self._q) * self._q

    def _measure_now(self) -> np.ndarray:
        true = self._a if self._play is None else float(self._play(np.array([self._a]))[0])
        a = self._angle_reading(true)
        w = self._w
        if self.noise_std is not None:
            if self._noise_i >= len(self._noise):
                # Draw noise in blocks: one generator call per 1024 steps keeps step() cheap,
                # and the stream depends only on the seed.
                self._noise = self._rng.standard_normal((1024, 2))
                self._noise_i = 0
            n = self._noise[self._noise_i]
            self._noise_i += 1
            a += self.noise_std[0] * n[0]
            w_noise = self.noise_std[1] * n[1]
        else:
            w_noise = 0.0
        if not -_PI <= a < _PI:  # quantisation or noise pushed it over the wrap point
            a = (a + _PI) % _TWO_PI - _PI
            if a >= _PI:
                a = -_PI
        if self._diff:
            d = a - self._prev_am
            if not -_PI <= d < _PI:  # the reading crossed the +-pi seam
                d = (d + _PI) % _TWO_PI - _PI
            self._prev_am = a
            v = d / self.Ts
            self._vf = v if self._vf != self._vf else self._vf + self._lp * (v - self._vf)
            w = self._vf
        return np.array([a, w + w_noise])
