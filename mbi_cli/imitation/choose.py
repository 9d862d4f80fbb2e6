"""Settings chosen from the demonstrations: ``reference.ridge: auto``.

Why not the held-out one-step error: on the arm's tilted loop (one demonstration, three
loops; each third left out in turn, the samples within 5 steps of it dropped) it is
smallest at ridge 1e-12 (0.194 of the state changes' std, 0.220 at 1e-2), and 1e-12
passes the loop's own criterion on the last episode of 4 of 5 seeds against 5 of 5 at
1e-3 .. 1e-2; the pendulum's leave-one-demo-out error is flat (0.285 +- 0.002 from 1e-12 to
0.1) although 0.1 fails every episode. What goes wrong in closed loop is the field *off* the
demonstrated path, which one-step errors on demonstrated states do not see: 15 neighbours
along one path spread across it only through its curvature, and an unregularised local fit
there extrapolates wildly.

The criterion, therefore: **perturbed rollouts**. From ``STARTS`` states of the
demonstrations (each a state of the first third of a demonstration, offset in every
dimension by up to ``AMPLITUDE`` times that dimension's median step, uniformly; a fixed
seed), the reference model alone is rolled out (``s <- wrap(s + R(s))``) as long as the rest
of that demonstration. A rollout's *coverage* is the share of the rest of its
demonstration that it passes within two mean steps of (the reference's weighted L1
metric); the score of a ridge is the mean coverage. The rule has two parts:

1. a diagnosis: when the unregularised field (the smallest candidate) scores
   ``NEEDED_BELOW`` or more, its rollouts stay on the demonstrated paths and it is kept,
   the others not tried (a ridge shrinks the local slopes, i.e. the feedback the
   demonstrations show: the pendulum's swing-up fails in closed loop at 0.03 and more, 16
   of 30 episodes at 0.03, none at 0.1, although its rollouts look as good);
2. otherwise the smallest candidate on the plateau: within ``PLATEAU`` of the best score.

Measured (the starts' seed 0): tilted loop 1e-12 scores 0.42, 3e-2 1.00 (chosen);
figure-eight 0.12 and 1.00 at 0.1 (chosen); the pendulum's ten swing-ups 0.87-0.99 at
1e-12 over teacher seeds 0-19 (1e-12 kept on all); Pendulum-v1 0.95, Reacher-v5 1.00 (kept).

(assumed: the numbers were set looking at these scores -- the shipped arm paths, five more
arm paths and pendulum teacher seeds 0-19; the closed-loop verdicts they are reported with
come from other seeds. ``AMPLITUDE`` 3: at 2 the loop's rollouts pass at 1e-4 already, at 5
none pass. ``NEEDED_BELOW`` 0.75: the arm's unregularised fields score 0.12-0.48, the
pendulum's 0.87-0.99. The candidates stop at 0.1, the largest ridge the arm was seen to
work with in closed loop.)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mbi_cli.config import Config
from mbi_cli.core.angles import wrap_angle
from mbi_cli.core.demo import Demo
from mbi_cli.llr import LLR

#: The ridges ``reference.ridge: auto`` chooses among, smallest first.
RIDGE_CANDIDATES = (1e-12, 1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1)
STARTS = 48  #: perturbed starts per candidate
AMPLITUDE = 3.0  #: the largest offset of a start per dimension, in median steps of it
NEEDED_BELOW = 0.75  #: a ridge is needed when the smallest candidate scores below this
PLATEAU = 0.005  #: then the smallest candidate within this of the best score
COVER_STEPS = 2.0  #: a demonstrated state is covered within this many mean steps
SEED = 0  #: seed of the starts (the choice is a function of the demonstrations)

#: The criterion in words, for tables and files.
CRITERION = (
    f"perturbed rollouts: {STARTS} starts in the demonstrations' first thirds, offset up to "
    f"{AMPLITUDE:g} median steps per state; score = mean share of the rest of the "
    f"demonstration passed within {COVER_STEPS:g} mean steps; {RIDGE_CANDIDATES[0]:g} kept "
    f"when it scores {NEEDED_BELOW:g} or more, else the smallest ridge within {PLATEAU:g} of "
    "the best"
)


@dataclass
class RidgeChoice:
    """What ``reference.ridge: auto`` chose and why.

    Attributes
    ----------
    value : float
        The chosen ridge.
    candidates : tuple of float
        The ridges tried, smallest first (only the smallest when it was kept).
    score : list of float
        Mean coverage of each candidate's perturbed rollouts, in [0, 1].
    spread : list of float
        Standard error of each mean (over the starts).
    criterion : str
        :data:`CRITERION`.
    """

    value: float
    candidates: tuple[float, ...]
    score: list[float]
    spread: list[float]
    criterion: str = field(default=CRITERION)

    def as_dict(self) -> dict:
        """JSON-ready: what the reference file keeps (its memory's ``chosen`` attribute)."""
        return {
            "ridge": {
                "value": self.value,
                "candidates": list(self.candidates),
                "score": [round(s, 6) for s in self.score],
                "spread": [round(s, 6) for s in self.spread],
                "criterion": self.criterion,
            }
        }


def with_ridge(config: Config, ridge: float) -> Config:
    """The config with ``reference.ridge`` set to a number (e.g. the one ``auto`` chose)."""
    return dataclasses.replace(
        config, reference=dataclasses.replace(config.reference, ridge=float(ridge))
    )


def settle_reference(demos: Sequence[Demo], config: Config) -> tuple[Config, dict]:
    """The config with ``reference.weights`` and ``reference.ridge`` chosen where they are
    ``auto`` (the weights first: the ridge's rollouts are judged in their metric), and what
    was chosen with its evidence (``{setting: {...}}``, a model's ``chosen``).

    Parameters
    ----------
    demos : the demonstrations the reference model is fitted to (conditioned)
    config : Config
    """
    chosen: dict = {}
    if config.reference.weights == "auto":
        weights = choose_weights(demos, config)
        chosen.update(weights.as_dict())
        config = dataclasses.replace(
            config, reference=dataclasses.replace(config.reference, weights=weights.value)
        )
    if config.reference.ridge == "auto":
        ridge = choose_ridge(demos, config)
        chosen.update(ridge.as_dict())
        config = with_ridge(config, ridge.value)
    return config, chosen


def with_models(config: Config, reference: LLR | None = None, inverse: LLR | None = None):
    """The config with each setting left at ``auto`` replaced by the value the given models
    run with (``reference.ridge``, ``reference.weights``, ``inverse.weights``): what a run
    log stores and what the loop reads. A number in the config stays as it is."""
    ref, inv = config.reference, config.inverse
    if reference is not None:
        if ref.ridge == "auto":
            ref = dataclasses.replace(ref, ridge=float(reference.ridge))
        if ref.weights == "auto":
            ref = dataclasses.replace(ref, weights=tuple(float(w) for w in reference.weights))
    if inverse is not None and inv.weights == "auto":
        inv = dataclasses.replace(inv, weights=tuple(float(w) for w in inverse.weights))
    return dataclasses.replace(config, reference=ref, inverse=inv)


def _wrap(x: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    x[:, periodic] = wrap_angle(x[:, periodic])
    return x


def choose_ridge(demos: Sequence[Demo], config: Config) -> RidgeChoice:
    """Choose ``reference.ridge`` from perturbed rollouts (module docstring).

    Parameters
    ----------
    demos : the demonstrations the reference model is fitted to (conditioned), ``state``
        (T_i + 1, d) each
    config : its ``reference`` settings other than the ridge are used as they are

    Returns
    -------
    RidgeChoice
    """
    from mbi_cli.imitation.models import demo_transitions, new_reference

    periodic = config.system.periodic_mask
    w = np.asarray(config.reference.weights, dtype=float)
    X, dS, _ = demo_transitions(demos, periodic)
    step_dim = np.median(np.abs(dS), axis=0)
    tol = COVER_STEPS * float(np.mean(np.abs(dS) @ w))
    rng = np.random.default_rng(SEED)
    states = [np.asarray(d.state, dtype=float) for d in demos if len(d.state) > 1]
    starts, rests = [], []
    for j in range(STARTS):
        s = states[j % len(states)]
        i = int(rng.integers(0, max(1, (len(s) - 1) // 3)))
        starts.append(s[i] + AMPLITUDE * step_dim * rng.uniform(-1.0, 1.0, s.shape[1]))
        rests.append(s[i:])
    x0 = _wrap(np.array(starts), periodic)
    horizon = max(len(r) for r in rests) - 1

    def coverage(ridge: float) -> np.ndarray:
        """(STARTS,) share of its rest each rollout at ``ridge`` passes near."""
        model = new_reference(with_ridge(config, ridge)).add(X, dS)
        x, path = x0.copy(), [x0]
        for _ in range(horizon):
            x = _wrap(x + model.predict(x), periodic)
            path.append(x)
        traj = np.stack(path, axis=1)  # (STARTS, horizon + 1, d)
        cover = np.empty(STARTS)
        for j, rest in enumerate(rests):
            mine = traj[j, : len(rest)]
            ok = np.all(np.isfinite(mine), axis=1)
            cover[j] = _covered(rest, mine[ok], w, periodic, tol) if ok.any() else 0.0
        return cover

    covers = [coverage(RIDGE_CANDIDATES[0])]
    if covers[0].mean() < NEEDED_BELOW:  # the unregularised field leaves the paths
        covers += [coverage(r) for r in RIDGE_CANDIDATES[1:]]
    tried = RIDGE_CANDIDATES[: len(covers)]
    score = [float(c.mean()) for c in covers]
    spread = [float(c.std() / np.sqrt(STARTS)) for c in covers]
    best = max(score)
    value = (
        tried[0]
        if len(tried) == 1
        else next(r for r, s in zip(tried, score, strict=True) if s >= best - PLATEAU)
    )
    return RidgeChoice(float(value), tried, score, spread)


def _covered(rest: np.ndarray, mine: np.ndarray, w: np.ndarray, periodic: np.ndarray,
             tol: float) -> float:  # fmt: skip
    """Share of the states ``rest`` (R, d) within ``tol`` of some state of ``mine`` (M, d),
    in the weighted L1 metric with periodic dimensions wrapped."""
    from scipy.spatial.distance import cdist  # C loops: no (R, M, d) temporaries

    flat = ~periodic
    dist = np.zeros((len(rest), len(mine)))
    if flat.any():
        dist += cdist(rest[:, flat] * w[flat], mine[:, flat] * w[flat], "cityblock")
    for j in np.flatnonzero(periodic):
        a = np.abs(rest[:, j, None] - mine[None, :, j]) % (2 * np.pi)
        dist += w[j] * np.minimum(a, 2 * np.pi - a)
    return float(np.mean(dist.min(axis=1) <= tol))


# -- metric weights ------------------------------------------------------------------------

#: How ``weights: auto`` is chosen, in words.
WEIGHTS_CRITERION = (
    "1 / spread of each dimension in the demonstrations (1-99 percentile range; an angle: the "
    "arc it covers), the largest weight 1"
)


@dataclass
class WeightsChoice:
    """What ``weights: auto`` chose: one weight per metric dimension and its spread.

    Attributes
    ----------
    value : tuple of float
        The weights (the largest 1).
    spread : list of float
        Each dimension's spread in the data, in its unit.
    names : list of str
        The dimensions.
    """

    value: tuple[float, ...]
    spread: list[float]
    names: list[str]
    criterion: str = field(default=WEIGHTS_CRITERION)

    def as_dict(self) -> dict:
        """JSON-ready, as the model's ``chosen`` keeps it."""
        return {
            "weights": {
                "value": list(self.value),
                "spread": [round(s, 6) for s in self.spread],
                "names": list(self.names),
                "criterion": self.criterion,
            }
        }


def spread(x: np.ndarray, periodic: bool = False) -> float:
    """How far one dimension's values spread: the 1-99 percentile range, or for an angle the
    arc of the circle they cover (2 pi less the largest gap between them).

    Parameters
    ----------
    x : (n,) values
    periodic : whether they are angles
    """
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return 0.0
    if periodic:
        a = np.sort(np.mod(x, 2 * np.pi))
        gaps = np.diff(np.append(a, a[0] + 2 * np.pi))
        return float(2 * np.pi - gaps.max())
    lo, hi = np.percentile(x, [1.0, 99.0])
    return float(hi - lo)


def _inverse_spreads(spreads: Sequence[float]) -> tuple[float, ...]:
    """Weights 1 / spread, the largest 1; a dimension that does not vary gets 1 (it adds
    nothing to any distance)."""
    s = np.asarray(spreads, dtype=float)
    ok = s > 1e-12 * max(1.0, float(s.max(initial=0.0)))
    w = np.ones_like(s)
    if ok.any():
        w[ok] = (1.0 / s[ok]) / np.max(1.0 / s[ok])
    return tuple(float(v) for v in w)


def choose_weights(demos: Sequence[Demo], config: Config) -> WeightsChoice:
    """``reference.weights: auto``: 1 / each state's spread over the demonstrations."""
    states = np.concatenate([np.asarray(d.state, dtype=float) for d in demos])
    periodic = config.system.periodic_mask
    spreads = [spread(states[:, j], bool(periodic[j])) for j in range(states.shape[1])]
    return WeightsChoice(_inverse_spreads(spreads), spreads, list(config.system.state_names))


def choose_inverse_weights(reference: LLR, config: Config) -> WeightsChoice:
    """``inverse.weights: auto``: 1 / the spread of each state and of each state change over
    the reference model's samples (the demonstrated transitions), the largest 1.

    The inverse model's inputs are [s_t, wrap(s_t+1 - s_t)]; the demonstrations show how far
    both spread before the first input is tried.
    """
    periodic = config.system.periodic_mask
    X, Y = reference.inputs, reference.outputs
    spreads = [spread(X[:, j], bool(periodic[j])) for j in range(X.shape[1])]
    spreads += [spread(Y[:, j]) for j in range(Y.shape[1])]
    names = list(config.system.state_names) + [f"d_{n}" for n in config.system.state_names]
    return WeightsChoice(_inverse_spreads(spreads), spreads, names)
