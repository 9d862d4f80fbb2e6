"""``inverse.state_filter``: the models asked at, and taught with, filtered states.

A sensor's noise reaches the controller twice: the reference and the inverse model are asked
at a noisy state, and the inverse model learns noisy state changes. On the pendulum with
(0.02 rad, 0.5 rad/s) of noise in demonstrations and plant, 200 random starts succeed 0.82
of the time (seeds 40-44), against 0.99-1.00 for the same noisy demonstrations on a clean
plant: the plant's noise is what costs.

The filter: per state, the measurement ``y_t`` corrects the state predicted from the last
filtered one through the input that moved it, ``pred = s_hat_{t-1} + F(s_hat_{t-1}, u)``,
``s_hat_t = pred + g * (y_t - pred)``, with a one-step linear forward model F learned online
from the raw measurements (:class:`~mbi_cli.imitation.delay.LinearForward`; where the sensor's
noise is known, its errors-in-variables bias is taken out). A gain of 1 is the measurement as
it is.

``auto`` (the default) decides from the data:

- *whether*: only where the reference file says its demonstrations were noisy
  (``fit-reference`` keeps the conditioning's noise estimate as ``chosen["sensor_noise"]``;
  the demonstrations come through the same sensor). No noise anywhere: no filter, the paper's
  step bit for bit.
- *which states*: the velocities of the position/velocity chains whose noise was found; a
  position keeps gain 1 (on the pendulum, filtering the angle as well -- a full extended
  Kalman filter, angle gain ~0.38 -- lost: 0.926 vs 0.956 over 200 random starts, seeds
  40-42, the lag of the angle costs the balance more than its noise).
- *how much*: every ``EVERY`` transitions (every ``WINDOW // 2`` once ``WINDOW`` have been
  seen), the gain of each filtered state among
  :data:`CANDIDATES` that gives the smallest one-step prediction error (innovation variance)
  of that state over the last ``WINDOW`` transitions, replayed with the current forward
  model. The steady-state Kalman gain is the one-step predictor of least innovation
  variance; this choice needs no noise level (the demonstrations' estimate of a velocity's
  noise was ~20 % low on the pendulum, enough to spoil a gain computed from it).

Measured while choosing this (pendulum, noise (0.02, 0.5), seeds 40-44, 10 learning episodes
then 200 random starts): off 0.821; fixed [1, 0.3] 0.960, [1, 0.2] 0.957, [1, 0.5] 0.955,
[1, 0.1] 0.944; choosing every 100 transitions without the errors-in-variables correction
0.936 (gains 0.5-0.7), with it 0.961, every 40: 0.968 (first episode 4/5).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from mbi_cli.config import Config
from mbi_cli.core.angles import wrap_periodic
from mbi_cli.imitation.delay import LinearForward
from mbi_cli.llr import LLR

__all__ = [
    "CANDIDATES",
    "CRITERION",
    "EVERY",
    "WINDOW",
    "StateFilter",
    "sensor_noise_entry",
    "state_filter_for",
]

#: The gains ``auto`` chooses among (1 = the measurement as it is).
CANDIDATES = (1.0, 0.7, 0.5, 0.3, 0.2, 0.1)
#: Transitions a choice replays (the latest).
WINDOW = 500
#: Transitions between two choices while the window fills (the first once this many have
#: been seen); then every ``WINDOW // 2``.
EVERY = 40

#: How ``state_filter: auto`` chooses, in words (kept with the inverse file's choice).
CRITERION = (
    "the least one-step prediction error (innovation variance) per noisy velocity over the "
    f"last {WINDOW} transitions, chosen every {EVERY} (after {WINDOW}: every {WINDOW // 2}); "
    "positions as measured"
)


def sensor_noise_entry(
    noise_std: np.ndarray | None, names: Sequence[str], differenced: Sequence[int] = ()
) -> dict:
    """The reference file's record of the demonstrations' noise: ``{"sensor_noise": {...}}``
    (``{}`` when none was found), for ``state_filter: auto``.

    Parameters
    ----------
    noise_std : (n_demos, d) per-demo noise std (a conditioning report's ``noise_table``), or
        None (conditioning off)
    names : the d state names
    differenced : the velocity states that are a finite difference of their measured
        position (:func:`mbi_cli.imitation.preprocess.differenced_velocities`)
    """
    if noise_std is None or not np.any(np.asarray(noise_std) > 0):
        return {}
    med = np.median(np.asarray(noise_std, dtype=float), axis=0)
    return {
        "sensor_noise": {
            "value": [round(float(v), 9) for v in med],
            "names": list(names),
            "differenced": [names[i] for i in differenced],
            "criterion": "the demonstrations' noise estimate (conditioning), median over demos",
        }
    }


class StateFilter:
    """The filter of one run (see the module docstring).

    Parameters
    ----------
    n, m : state and input dimensions
    periodic : (n,) bool
    forget : the forward model's fading per transition
    gains : (n,) fixed gains, or None to choose them (``auto``)
    free : the states whose gain ``auto`` chooses (the others keep 1)
    noise_std : (n,) the sensor's noise std where known (errors-in-variables correction)
    start : (n,) gains to begin with under ``auto`` (e.g. a continued inverse file's)
    """

    def __init__(
        self,
        n: int,
        m: int,
        periodic: np.ndarray,
        forget: float,
        gains: Sequence[float] | None = None,
        free: Sequence[int] = (),
        noise_std: Sequence[float] | None = None,
        start: Sequence[float] | None = None,
    ):
        self.periodic = np.asarray(periodic, dtype=bool)
        var = None if noise_std is None else np.asarray(noise_std, dtype=float) ** 2
        self.forward = LinearForward(n, m, self.periodic, forget, noise_var=var)
        self.choosing = gains is None
        self.free = tuple(int(i) for i in free)
        g = gains if gains is not None else start
        #: the gains in use; None while ``auto`` has not chosen yet (measurements as they are)
        self.gains: np.ndarray | None = None if g is None else np.asarray(g, dtype=float)
        self._hat: np.ndarray | None = None
        self._seen = 0
        # the latest transitions, raw: (y_t, its cause u, y_t+1)
        self._window: deque[tuple[np.ndarray, np.ndarray, np.ndarray]] = deque(maxlen=WINDOW)
        #: the last choice's evidence: per free state the candidates' innovation variance
        self.scores: dict[int, list[float]] = {}
        self.choices = 0
        #: False: the forward model and the gains stay as they are (a frozen evaluation)
        self.learning = True

    def freeze_from(self, inverse: LLR) -> None:
        """Stop learning, with the forward model fitted to an inverse memory's transitions
        (``[s, wrap(s' - s)] -> u``, oldest first): a frozen evaluation filters with what
        the run learned, and learns nothing."""
        n = len(self.periodic)
        X, U = inverse.inputs, inverse.outputs
        for i in np.argsort(inverse.ids):
            self.forward.learn(X[i, :n], U[i], X[i, n:])
        self.learning = False

    def start_episode(self) -> None:
        """A new episode: no filtered state to continue from."""
        self._hat = None

    def step(self, y, prev_y, cause, needed: int, passive: bool = False):
        """``(s_hat, previous s_hat)`` for the measurement ``y``; ``cause`` the input that
        moved ``prev_y`` to ``y`` (None: unknown, e.g. the first steps under a delay), and
        ``needed`` the transitions the forward model needs before it predicts. ``passive``:
        learn, but neither choose nor filter (``(y, prev_y)`` come back as they are)."""
        if cause is not None and self.learning:
            y0 = np.array(prev_y, dtype=float)
            self.forward.learn(y0, cause, wrap_periodic(y - y0, self.periodic))
            if self.choosing:
                self._window.append((y0, np.array(cause, dtype=float), np.array(y, dtype=float)))
                self._seen += 1
                # often while the window fills, then twice a window (each costs a replay)
                every = EVERY if self._seen <= WINDOW else WINDOW // 2
                if self._seen % every == 0 and len(self.forward) >= needed and not passive:
                    self.choose()
        if passive:
            self._hat = None
            return np.array(y, dtype=float), prev_y
        prev_hat = self._hat if prev_y is not None else None
        if self.gains is None or prev_hat is None or cause is None or len(self.forward) < needed:
            hat = np.array(y, dtype=float)
        else:
            pred = wrap_periodic(prev_hat + self.forward.predict(prev_hat, cause), self.periodic)
            hat = wrap_periodic(
                pred + self.gains * wrap_periodic(y - pred, self.periodic), self.periodic
            )
        self._hat = hat
        return hat, prev_hat

    def innovations(self, gains: np.ndarray) -> np.ndarray:
        """Mean squared one-step prediction error per state, shape (r, n), of the filter run
        with each row of ``gains`` (r, n) over the window's transitions (a transition that
        does not continue the previous one, e.g. an episode's first, restarts at its
        measurement)."""
        G = np.atleast_2d(np.asarray(gains, dtype=float))
        if not self._window:
            return np.zeros(G.shape)
        Y0, U, Y1 = (np.array(a) for a in zip(*self._window, strict=True))
        per, f = self.periodic, self.forward
        ang, lin = f.ang, f.lin
        # the forward model's rows split by its regressors' layout
        coef = f.coefficients()
        sin_rows, cos_rows = coef[f.sin_cols], coef[f.sin_cols + 1]
        lin_rows = coef[f.lin_cols]
        drive = coef[0] + U @ coef[f.u_start :]  # intercept and inputs, (W, n)
        restart = np.ones(len(Y0), dtype=bool)
        restart[1:] = np.any(Y0[1:] != Y1[:-1], axis=1)
        total = np.zeros(G.shape)
        hats = None
        with np.errstate(over="ignore", invalid="ignore"):  # a gain whose run diverges
            for t in range(len(Y0)):
                if restart[t]:
                    hats = np.repeat(Y0[t][None, :], len(G), axis=0)
                a = hats[:, ang]
                pred = hats + drive[t] + np.sin(a) @ sin_rows + np.cos(a) @ cos_rows
                pred += hats[:, lin] @ lin_rows
                pred = wrap_periodic(pred, per)
                nu = wrap_periodic(Y1[t] - pred, per)
                total += nu * nu
                hats = wrap_periodic(pred + G * nu, per)
        total[~np.isfinite(total)] = np.inf  # never chosen
        return total / len(Y0)

    def choose(self) -> None:
        """Choose each free state's gain in turn (the others at their current gains)."""
        g = np.ones(len(self.periodic)) if self.gains is None else self.gains.copy()
        for i in self.free:
            G = np.repeat(g[None, :], len(CANDIDATES), axis=0)
            G[:, i] = CANDIDATES
            v = self.innovations(G)[:, i]
            g[i] = CANDIDATES[int(np.argmin(v))]
            self.scores[i] = [float(x) for x in v]
        self.gains = g
        self.choices += 1

    def as_dict(self, names: Sequence[str]) -> dict:
        """What ``auto`` chose, as an inverse file's ``chosen`` keeps it (``{}`` before any
        choice)."""
        if not self.choosing or self.gains is None:
            return {}
        return {
            "state_filter": {
                "value": [float(g) for g in self.gains],
                "names": list(names),
                "filtered": [names[i] for i in self.free],
                "candidates": list(CANDIDATES),
                "innovation": {names[i]: [round(v, 9) for v in s] for i, s in self.scores.items()},
                "criterion": CRITERION,
            }
        }


def state_filter_for(
    config: Config, reference: LLR, inverse: LLR | None = None
) -> StateFilter | None:
    """The run's filter as ``inverse.state_filter`` says (None: off).

    Parameters
    ----------
    config : Config
    reference : the reference model (its ``chosen["sensor_noise"]``: the demonstrations'
        noise, which ``auto`` needs)
    inverse : the inverse model, when it carries an earlier run's chosen gains (``auto``
        begins with them)
    """
    setting = config.inverse.state_filter
    if setting is None:
        return None
    sys_ = config.system
    n, m = sys_.n_state, sys_.n_input
    forget = 1.0 - 1.0 / config.inverse.n_max
    noise = _entry_value(reference, "sensor_noise", n)
    if setting != "auto":
        return StateFilter(n, m, sys_.periodic_mask, forget, gains=setting, noise_std=noise)
    if noise is None or not any(v > 0 for v in noise):
        return None  # clean demonstrations: the paper's step
    from mbi_cli.imitation.preprocess import chains_of

    vo = config.reference.preprocess.velocity_of
    chains = chains_of(sys_.state_names, sys_.periodic, None if vo is None else dict(vo))
    # a differenced velocity's noise is its position's (an encoder's counts, differenced):
    # filtered, the pendulum with a 1024-count encoder lost (200 random starts 0.984 vs 0.991
    # on seeds 40-44, 0.976 vs 0.983 on 60-64)
    info = reference.chosen.get("sensor_noise")
    differenced = info.get("differenced") if isinstance(info, dict) else None
    skip = set(differenced) if isinstance(differenced, list) else set()
    names = sys_.state_names
    free = [
        c.velocity
        for c in chains
        if c.velocity is not None and noise[c.velocity] > 0 and names[c.velocity] not in skip
    ]
    if not free:  # noisy positions only: kept as measured
        return None
    start = None if inverse is None else _entry_value(inverse, "state_filter", n)
    return StateFilter(n, m, sys_.periodic_mask, forget, free=free, noise_std=noise, start=start)


def _entry_value(model: LLR, key: str, n: int) -> list[float] | None:
    """A model's ``chosen[key]["value"]`` when it is n finite numbers >= 0 (else None)."""
    info = model.chosen.get(key)
    value = info.get("value") if isinstance(info, dict) else None
    if not isinstance(value, list) or len(value) != n:
        return None
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        return None
    return out if all(np.isfinite(v) and v >= 0 for v in out) else None
