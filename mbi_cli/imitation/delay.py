"""Measurement delay: estimating it, learning with the input that caused each transition, and
acting on a prediction of the current state.

A rig whose reading arrives after the command is sent measures, at step t, the state of step
t - d. Algorithm 3 as the paper states it then learns each measured transition
``y_{t-1} -> y_t`` (really ``s_{t-1-d} -> s_{t-d}``) with ``u_{t-1}``, an input that has not
acted yet, and asks the inverse model for the input that moves the state it *measured*, d steps
old. Both are wrong by d periods; one period already costs the pendulum its swing-up. Here:

- each transition is learned with ``u_{t-1-d}``, the input that caused it (none is learned in
  the first d steps of an episode, whose cause came before it);
- a *forward model* F from ``[s, u]`` to the wrapped state change (``inverse.forward``:
  ``linear``, one affine map over every transition, or ``llr``) is learned online from the
  same transitions, and the controller rolls the measurement forward through the d
  inputs sent since (``s_hat = y_t``, then ``s_hat += F(s_hat, u_j)``): the reference and the
  inverse model are asked at ``s_hat``, the current state;
- the delay is estimated from the bootstrap steps, whose random inputs are independent of the
  state: for each candidate lag j the one-step map ``dy_t ~ [1, y_t, u_{t-j}]`` is fitted by
  least squares, and the lag that explains the state changes best is the delay
  (:func:`estimate_delay`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mbi_cli.config import Config
from mbi_cli.errors import InputError
from mbi_cli.imitation.models import online_settings
from mbi_cli.llr import LLR

__all__ = [
    "DelayEstimate",
    "LLRForward",
    "LinearForward",
    "estimate_delay",
    "forward_model",
    "min_transitions",
    "roll_forward",
]

_TWO_PI = 2.0 * np.pi

#: A lag of inputs counts as acting on the measured states when dropping it from the fit
#: loses this little probability under the F-test (``estimate_delay``).
SIGNIFICANCE = 1e-3


@dataclass(frozen=True)
class DelayEstimate:
    """What :func:`estimate_delay` found.

    Attributes
    ----------
    delay : int
        The lag, periods, whose input best explains the measured state changes.
    unexplained : tuple of float, one per candidate lag 0 .. max
        Fraction of the state changes' variance the fit with that lag leaves unexplained
        (mean over the state dimensions; 0 = exact, 1 = nothing explained).
    transitions : int
        Transitions the fits used.
    p_value : float or None
        Probability (F-test) that the inputs from the acting lag on explain nothing: small =
        the estimate has evidence (``conclusive``). None when there were too few transitions
        for the test.
    """

    delay: int
    unexplained: tuple[float, ...]
    transitions: int
    p_value: float | None = None

    @property
    def conclusive(self) -> bool:
        """Whether the acting lag's inputs are significant (``p_value < SIGNIFICANCE``)."""
        return self.p_value is not None and self.p_value < SIGNIFICANCE

    def describe(self) -> str:
        """One sentence for the user."""
        lags = ", ".join(f"{j}: {f:.3f}" for j, f in enumerate(self.unexplained))
        weak = (
            ""
            if self.conclusive
            else "; weak evidence: the inputs explained no significant part of the changes"
        )
        return (
            f"measurement delay estimated from {self.transitions} bootstrap transitions: "
            f"{self.delay} sample(s) (unexplained variance by lag {lags}{weak})"
        )

    def as_dict(self) -> dict:
        return {
            "delay": self.delay,
            "unexplained": list(self.unexplained),
            "transitions": self.transitions,
            "p_value": self.p_value,
        }


def _features(y: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    """States as regressors: an angle as (sin, cos), so the fit does not jump at the seam."""
    cols = [np.ones((len(y), 1))]
    for i in range(y.shape[1]):
        if periodic[i]:
            cols += [np.sin(y[:, i : i + 1]), np.cos(y[:, i : i + 1])]
        else:
            cols.append(y[:, i : i + 1])
    return np.hstack(cols)


def min_transitions(periodic: Sequence[bool] | np.ndarray, n_input: int) -> int:
    """The fewest transitions :func:`estimate_delay` accepts for a plant: its regressors
    ``[1, state (angles as sin, cos), input]`` plus 2."""
    per = np.asarray(periodic, dtype=bool)
    return 1 + len(per) + int(per.sum()) + int(n_input) + 2


def estimate_delay(
    prev_states: np.ndarray,
    states: np.ndarray,
    inputs: np.ndarray,
    periodic: Sequence[bool] | np.ndarray,
) -> DelayEstimate:
    """The measurement delay that best explains transitions under random inputs.

    Parameters
    ----------
    prev_states : (N, n) measured states ``y_t``
    states : (N, n) measured next states ``y_{t+1}``
    inputs : (N, D + 1, m) inputs sent before each transition: ``inputs[i, j]`` is
        ``u_{t-j}``, the input sent j steps before the step of ``y_t -> y_{t+1}``
    periodic : (n,) bool, angles (differences wrapped)

    Returns
    -------
    DelayEstimate
        The delay d: the fit ``wrap(y_{t+1} - y_t) ~ [1, y_t, u_t, ..., u_{t-D}]`` (least
        squares, each state's changes scaled to unit variance) loses nothing significant
        (F-test on the summed residuals with one state's degrees of freedom, p >=
        ``SIGNIFICANCE``) without ``u_t .. u_{t-d+1}``, but would without ``u_{t-d}``
        too, or ``u_{t-d}`` is the lag that explains most alone (``unexplained``: each lag's
        fit alone).

    Raises
    ------
    InputError
        When there are too few transitions for the fits (at least the number of regressors
        plus 2), or the shapes disagree.
    """
    y0 = np.asarray(prev_states, dtype=float)
    y1 = np.asarray(states, dtype=float)
    U = np.asarray(inputs, dtype=float)
    per = np.asarray(periodic, dtype=bool)
    if y0.ndim != 2 or y1.shape != y0.shape or U.ndim != 3 or U.shape[0] != y0.shape[0]:
        raise InputError(
            f"estimate_delay: expected (N, n) states twice and (N, D+1, m) inputs, got "
            f"{y0.shape}, {y1.shape}, {U.shape}"
        )
    if per.shape != (y0.shape[1],):
        raise InputError(f"periodic: expected {y0.shape[1]} flags, got {per.shape}")
    dy = y1 - y0
    dy = np.where(per, (dy + np.pi) % _TWO_PI - np.pi, dy)
    F = _features(y0, per)
    need = min_transitions(per, U.shape[2])
    if len(y0) < need:
        raise InputError(
            f"estimate_delay: {len(y0)} transitions, need at least {need} for {need - 2} regressors"
        )
    sst = ((dy - dy.mean(axis=0)) ** 2).sum(axis=0)
    moving = sst > 1e-12 * max(1.0, float(sst.max()))  # a state that never changes tells nothing
    if not moving.any():
        raise InputError("estimate_delay: the measured states never change")
    Z = dy[:, moving] / np.sqrt(sst[moving])  # each state's changes count alike

    def ssr(A: np.ndarray) -> np.ndarray:
        """Residual sum of squares of each state's changes, (n_moving,)."""
        coef, *_ = np.linalg.lstsq(A, Z, rcond=None)
        return ((Z - A @ coef) ** 2).sum(axis=0)

    n_lags, m = U.shape[1], U.shape[2]
    unexplained = [float(ssr(np.hstack([F, U[:, j, :]])).mean()) for j in range(n_lags)]
    # the delay: the most leading lags that can be dropped from the fit with every lag
    # without a significant loss (an F-test on the states' residuals summed, its degrees of
    # freedom those of one state: the states' residuals are correlated, and counting each
    # state's as evidence of its own overstates it). A late sensor's newest inputs explain
    # nothing, whereas a differenced velocity answers the newest input a little and the one
    # before a lot (one lag alone picks the latter)
    full = np.hstack([F, U.reshape(len(U), -1)])
    dof = len(Z) - full.shape[1]
    delay, best, p_value = 0, int(np.argmin(unexplained)), None
    if dof > 0:
        # the F distribution's survival function (scipy.stats.f.sf is this function); here,
        # not at the top: scipy.stats alone cost a run ~0.4 s of CPU to import
        from scipy.special import fdtrc

        s_full = max(float(ssr(full).sum()), 1e-12)

        def p_dropping(j: int) -> float:
            """p of the loss when the lags 0 .. j - 1 are dropped from the full fit."""
            rest = U[:, j:, :].reshape(len(U), -1)
            s_r = float(ssr(np.hstack([F, rest]) if rest.shape[1] else F).sum())
            q = j * m
            return float(fdtrc(q, dof, ((s_r - s_full) / q) / (s_full / dof)))

        for j in range(1, n_lags):
            # lag j - 1 acts: its loss is significant, or it explains most alone (with few
            # transitions the test is weak: 12 under noise gave p = 0.003 for a clear lag)
            if p_dropping(j) < SIGNIFICANCE or best == j - 1:
                break
            delay = j
        # the evidence: dropping the acting lag as well loses significantly
        p_value = p_dropping(delay + 1)
    else:
        delay = best
    return DelayEstimate(delay, tuple(unexplained), len(y0), p_value)


class LinearForward:
    """The forward model ``wrap(s' - s) ~ [1, s, u]``, one affine map fitted by least squares
    over every transition learned, angles entering as (sin, cos) (the pendulum's dynamics are
    exactly affine in these). Recursive: each transition updates the normal equations, older
    ones fading by ``forget`` per transition (``1 - 1/n_max``: about the inverse memory's
    span), so a plant that changes is followed.

    Chosen over a local (LLR) forward model on the pendulum's first episode at a delay of 2
    samples (held-out seeds 5-14): 10/10 swing-ups vs 7/10; both pass the arm's loop.
    """

    def __init__(
        self,
        n_state: int,
        n_input: int,
        periodic: np.ndarray,
        forget: float = 1.0,
        noise_var: np.ndarray | None = None,
    ):
        self.periodic = np.asarray(periodic, dtype=bool)
        self.n = int(n_state)
        p = 1 + self.n + int(self.periodic.sum()) + int(n_input)
        self._AtA = 1e-9 * np.eye(p)  # a whisker of ridge: solvable from the first sample
        self._AtY = np.zeros((p, self.n))
        self._count = 0
        self._weight = 0.0  # the faded count of transitions, sum of forget^age
        self._coef: np.ndarray | None = None
        self.forget = float(forget)
        # the regressors' layout (:func:`_features`, then the inputs): row 0 the intercept,
        # an angle's sin and cos side by side, the inputs from u_start on
        cols = 1 + np.cumsum([0] + [2 if p else 1 for p in self.periodic])[:-1]
        self.ang, self.lin = np.flatnonzero(self.periodic), np.flatnonzero(~self.periodic)
        self.sin_cols, self.lin_cols = cols[self.ang], cols[self.lin]
        self.u_start = 1 + self.n + int(self.periodic.sum())
        # errors in variables: measured regressors carry the sensor's noise, which biases a
        # least-squares slope towards 0 (by var / (var + noise)); a known noise variance of a
        # state that enters linearly is taken out of the normal equations
        self._noisy: list[tuple[int, int, float]] = []  # (state, column, variance)
        if noise_var is not None:
            col = 1
            for i in range(self.n):
                if self.periodic[i]:
                    col += 2  # (sin, cos) of an angle: its noise is left in (second order)
                    continue
                if noise_var[i] > 0:
                    self._noisy.append((i, col, float(noise_var[i])))
                col += 1

    def __len__(self) -> int:
        return self._count

    def _row(self, s: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The regressors of one transition, as :func:`_features` lays them out, and ``u``."""
        s = np.asarray(s, dtype=float)
        row = np.empty(len(self._AtA))
        row[0] = 1.0
        ang = s[self.ang]
        row[self.sin_cols], row[self.sin_cols + 1] = np.sin(ang), np.cos(ang)
        row[self.lin_cols] = s[self.lin]
        row[self.u_start :] = u
        return row

    def learn(self, s: np.ndarray, u: np.ndarray, ds: np.ndarray) -> None:
        """One transition: state ``s`` (n,), input ``u`` (m,), wrapped change ``ds`` (n,)."""
        a = self._row(s, u)
        self._AtA *= self.forget
        self._AtY *= self.forget
        self._AtA += np.outer(a, a)
        self._AtY += np.outer(a, ds)
        self._count += 1
        self._weight = self._weight * self.forget + 1.0
        self._coef = None

    def _solve(self) -> np.ndarray:
        if self._coef is None:
            AtA, AtY = self._AtA, self._AtY
            if self._noisy:
                AtA, AtY = AtA.copy(), AtY.copy()
                for i, c, var in self._noisy:
                    # E[y y] = E[s s] + var; the change y' - y holds -noise of y: E[y dy] is
                    # var lower. Kept only while the signal outweighs the noise (else the
                    # corrected equations are no longer positive definite)
                    if AtA[c, c] - self._weight * var > 0.1 * AtA[c, c]:
                        AtA[c, c] -= self._weight * var
                        AtY[c, i] += self._weight * var
            self._coef = np.linalg.solve(AtA, AtY)
        return self._coef

    def coefficients(self) -> np.ndarray:
        """The fitted map, (p, n): rows for [1, each state (an angle: sin, cos), inputs]."""
        return self._solve()

    def predict(self, s: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The wrapped state change (n,) from ``s`` under ``u``."""
        return self._row(s, u) @ self._solve()


class LLRForward:
    """The forward model as an LLR from ``[s, u]`` to the wrapped state change.

    Its metric weights the states as ``inverse.weights`` does and each input so that its
    range spans a tenth of the mean weighted state span over the demonstrations: the
    neighbours are chosen by the state, the input enters the local fit (linear in it).
    The pendulum's first episode at a delay of 2 (seeds 0-4) chose the tenth: 3/5 swing-ups
    at 1, 4/5 at 0.3, 5/5 at 0.1, 0.03 and 0.001.
    """

    def __init__(self, config: Config, reference: LLR):
        sys_, inv = config.system, config.inverse
        n = sys_.n_state
        w_s = np.ones(n) if inv.weights is None else np.asarray(inv.weights[:n], dtype=float)
        X = reference.inputs
        span = np.where(sys_.periodic_mask, _TWO_PI, np.ptp(X, axis=0) if len(X) else 1.0)
        span = np.where(span > 0, span, 1.0)
        u_range = np.asarray(sys_.u_high, dtype=float) - np.asarray(sys_.u_low, dtype=float)
        w_u = 0.1 * float(np.mean(w_s * span)) / np.where(u_range > 0, u_range, 1.0)
        self.model = LLR(
            n_inputs=n + sys_.n_input,
            n_outputs=n,
            weights=np.concatenate([w_s, w_u]),
            periodic=np.concatenate([sys_.periodic_mask, np.zeros(sys_.n_input, dtype=bool)]),
            input_names=list(sys_.state_names) + list(sys_.input_names),
            output_names=[f"d_{s}" for s in sys_.state_names],
            **online_settings(config),
        )
        self._q = np.empty(n + sys_.n_input)
        self._n = n

    def __len__(self) -> int:
        return len(self.model)

    def learn(self, s: np.ndarray, u: np.ndarray, ds: np.ndarray) -> None:
        """One transition: state ``s`` (n,), input ``u`` (m,), wrapped change ``ds`` (n,)."""
        self.model.learn(np.concatenate([s, u]), ds)

    def predict(self, s: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The wrapped state change (n,) from ``s`` under ``u``."""
        self._q[: self._n], self._q[self._n :] = s, u
        return self.model.predict(self._q)


Forward = LinearForward | LLRForward


def forward_model(config: Config, reference: LLR) -> Forward:
    """An empty forward model of the kind ``inverse.forward`` names."""
    if config.inverse.forward == "llr":
        return LLRForward(config, reference)
    sys_ = config.system
    return LinearForward(
        sys_.n_state, sys_.n_input, sys_.periodic_mask, 1.0 - 1.0 / config.inverse.n_max
    )


def roll_forward(
    forward: Forward, y: np.ndarray, inputs: Sequence[np.ndarray], periodic: np.ndarray
) -> np.ndarray:
    """The current state predicted from the measurement ``y`` (n,) and the inputs sent since
    (oldest first): ``s += F(s, u)`` per input, angles wrapped. With an empty forward
    model, or no inputs, ``y`` itself."""
    s = np.array(y, dtype=float)
    if len(forward) == 0:
        return s
    for u in inputs:
        s = s + forward.predict(s, u)
        s = np.where(periodic, (s + np.pi) % _TWO_PI - np.pi, s)
    return s
