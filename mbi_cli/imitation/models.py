"""Building the two models of model-based imitation from data and a config.

- The reference model R maps a state ``s_t`` to the demonstrated *state change*
  ``wrap(s_{t+1} - s_t)`` (angles wrapped), so the desired next state is
  ``s_hat_{t+1} = wrap(s_t + R(s_t))``. Predicting the change rather than the raw next state
  keeps the outputs continuous across the +/-pi seam of periodic dimensions.
- The inverse model P^-1 maps ``[s_t, wrap(s_{t+1} - s_t)]`` to the input ``u_t`` that
  produced the transition.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mbi_cli.config import Config
from mbi_cli.core.angles import wrapped_diff
from mbi_cli.core.demo import Demo
from mbi_cli.errors import DataFormatError, InputError
from mbi_cli.llr import LLR


def demo_transitions(
    demos: Sequence[Demo], periodic: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All transitions of the demonstrations as reference samples.

    Returns
    -------
    X : (N, d) states ``s_t``
    dS : (N, d) wrapped state changes ``s_{t+1} - s_t``
    demo_index : (N,) int, which demonstration each sample comes from
    """
    Xs, dSs, idx = [], [], []
    for i, demo in enumerate(demos):
        s = np.asarray(demo.state, dtype=float)
        Xs.append(s[:-1])
        dSs.append(wrapped_diff(s[1:], s[:-1], periodic))
        idx.append(np.full(len(s) - 1, i))
    return np.concatenate(Xs), np.concatenate(dSs), np.concatenate(idx)


def new_reference(
    config: Config, ridge: float | None = None, weights: Sequence[float] | None = None
) -> LLR:
    """An empty reference model with the config's settings.

    ``ridge`` / ``weights``: the values to use where ``reference.ridge`` / ``weights`` is
    ``auto`` (those chosen, e.g. a reference file's); a number in the config wins over them.

    Raises
    ------
    InputError
        A setting is ``auto`` and no value for it is given.
    """
    sys_, ref = config.system, config.reference
    ridge = _given(config, "reference.ridge", ref.ridge, ridge)
    weights = _given(config, "reference.weights", ref.weights, weights)
    return LLR(
        n_inputs=sys_.n_state,
        n_outputs=sys_.n_state,
        k=ref.k,
        weights=weights,
        periodic=sys_.periodic_mask,
        guard=ref.guard,
        ridge=ridge,
        rcond=ref.rcond,
        input_names=sys_.state_names,
        output_names=[f"d_{n}" for n in sys_.state_names],
    )


def _given(config: Config, key: str, setting, value):
    """A setting's value: the config's number, else (``auto``) the one given."""
    if setting != "auto":
        return setting
    if value is None:
        raise InputError(
            f"{config.source}: {key} is auto: it is chosen from the data (fit_reference, or "
            "a new inverse model from its reference) and kept in the model's file; pass the "
            "chosen value"
        )
    return value


def fit_reference(demos: Sequence[Demo], config: Config, *, condition: bool = True) -> LLR:
    """The reference model R: every demonstrated transition stored as a sample.

    The demonstrations are first conditioned as ``reference.preprocess`` says (see
    :mod:`mbi_cli.imitation.preprocess`); ``condition=False`` stores them as given (they
    were conditioned already). ``reference.weights: auto`` and ``reference.ridge: auto``
    are chosen here, the weights first (:mod:`mbi_cli.imitation.choose`); the model's
    ``chosen`` says what and why, and its file keeps it, with the demonstrations' noise
    estimate where conditioning found noise (:func:`keep_noise`).
    """
    from mbi_cli.imitation import choose

    raw, noise = demos, None
    if condition:
        from mbi_cli.imitation.preprocess import condition_demos

        demos, report = condition_demos(demos, config)
        noise = report.noise_table()
    config, chosen = choose.settle_reference(demos, config)
    X, dS, _ = demo_transitions(demos, config.system.periodic_mask)
    model = new_reference(config).add(X, dS)
    model.chosen = chosen
    if noise is not None:
        keep_noise(model, noise, raw, config)
    return model


def keep_noise(
    model: LLR, noise_std: np.ndarray | None, demos: Sequence[Demo], config: Config
) -> None:
    """Keep the demonstrations' noise estimate in the reference model (``chosen
    ["sensor_noise"]``, nothing when none was found): ``inverse.state_filter: auto`` reads it.

    Parameters
    ----------
    model : the reference model
    noise_std : (n_demos, d) the conditioning's per-demo noise std, or None (off)
    demos : the demonstrations as recorded (which velocities are differences of positions)
    config : Config
    """
    if noise_std is None or not np.any(np.asarray(noise_std) > 0):
        return
    from mbi_cli.imitation.preprocess import differenced_velocities
    from mbi_cli.imitation.state_filter import sensor_noise_entry

    diff = differenced_velocities(demos, config)
    model.chosen.update(sensor_noise_entry(noise_std, config.system.state_names, diff))


def leave_one_demo_out(
    demos: Sequence[Demo],
    config: Config,
    groups: Sequence[int] | None = None,
    targets: Sequence[Demo] | None = None,
) -> dict:
    """One-step prediction error of R on each demonstration, R built from the others
    (the demonstrations as given: condition them first to measure the conditioned model;
    a reference setting at ``auto`` is chosen once, on all of them).

    ``groups`` (one int per demo, 0..n-1) says which demonstration each is a piece of
    (conditioning splits one where it rests); pieces of one are left out together.
    ``targets`` (one per group): the transitions predicted for each left-out group, when
    they are not its pieces (e.g. the whole conditioned demonstration, rests included, so
    that the error is over as many transitions as without conditioning).

    Returns
    -------
    dict
        ``per_demo``: list of per-dimension RMSE lists (None for a lone demo), ``rmse``: the
        per-dimension RMSE over all held-out transitions, keyed by state name.
    """
    names = config.system.state_names
    periodic = config.system.periodic_mask
    if "auto" in (config.reference.ridge, config.reference.weights):
        from mbi_cli.imitation.choose import settle_reference

        config, _ = settle_reference(demos, config)  # the folds use what auto chose for all
    X, dS, idx = demo_transitions(demos, periodic)
    if groups is not None:
        idx = np.asarray(groups)[idx]
    per_demo, errs = [], []
    for i in range(int(idx.max()) + 1 if len(idx) else 0):
        train = idx != i
        if not np.any(train) or np.all(train):  # a lone demo, or one with nothing left
            per_demo.append(None)
            continue
        model = new_reference(config).add(X[train], dS[train])
        if targets is None:
            e = model.predict(X[~train]) - dS[~train]
        else:
            Xt, dSt, _ = demo_transitions([targets[i]], periodic)
            e = model.predict(Xt) - dSt
        errs.append(e)
        per_demo.append(np.sqrt(np.mean(e**2, axis=0)).tolist())
    if not errs:
        return {"per_demo": per_demo, "rmse": None}
    allerr = np.concatenate(errs)
    rmse = np.sqrt(np.mean(allerr**2, axis=0))
    return {"per_demo": per_demo, "rmse": dict(zip(names, rmse.tolist(), strict=True))}


def online_settings(config: Config) -> dict:
    """The ``inverse`` section's settings of an online-learned LLR (k, memory, learning,
    numerics), shared by the inverse model and the forward model of a delayed sensor."""
    inv = config.inverse
    return {
        "k": inv.k, "n_max": inv.n_max, "gamma": inv.gamma, "adjust": inv.adjust,
        "guard": inv.guard, "ridge": inv.ridge, "rcond": inv.rcond, "replace": inv.replace,
    }  # fmt: skip


def new_inverse(
    config: Config, reference: LLR | None = None, *, weights: Sequence[float] | None = None
) -> LLR:
    """An empty inverse model P^-1 with the config's settings.

    ``inverse.weights: auto``: ``weights`` when given (a file's), else chosen from
    ``reference``'s samples (:func:`mbi_cli.imitation.choose.choose_inverse_weights`; the
    model's ``chosen`` keeps why); a number in the config wins over both.

    Raises
    ------
    InputError
        ``inverse.weights`` is ``auto`` and neither ``weights`` nor ``reference`` is given.
    """
    sys_ = config.system
    names = list(sys_.state_names) + [f"d_{n}" for n in sys_.state_names]
    chosen = {}
    if config.inverse.weights == "auto" and weights is None and reference is not None:
        from mbi_cli.imitation.choose import choose_inverse_weights

        choice = choose_inverse_weights(reference, config)
        weights, chosen = choice.value, choice.as_dict()
    model = LLR(
        n_inputs=2 * sys_.n_state,
        n_outputs=sys_.n_input,
        weights=_given(config, "inverse.weights", config.inverse.weights, weights),
        periodic=np.concatenate([sys_.periodic_mask, np.zeros(sys_.n_state, dtype=bool)]),
        input_names=names,
        output_names=sys_.input_names,
        **online_settings(config),
    )
    model.chosen = chosen
    return model


#: Settings of a model that its file keeps and a config sets too.
_SETTINGS = ("k", "weights", "guard", "ridge", "rcond", "gamma", "adjust", "n_max", "replace")


def settings_changed(stored: LLR, used: LLR, path: str, section: str) -> list[str]:
    """Sentences naming each setting a model file was written with that the config given now
    changes (``section``: ``reference`` or ``inverse``); the config's value is the one used.

    Before, ``fit-reference --set reference.ridge=0.1`` followed by a plain ``imitate`` ran
    the reference at the config's 1e-12 without a word.
    """
    a, b = stored.hyperparameters(), used.hyperparameters()
    out = []
    for key in _SETTINGS:
        x, y = a[key], b[key]
        same = np.allclose(x, y, rtol=1e-12, atol=0) if key == "weights" else x == y
        if not same:
            out.append(
                f"{path}: {section}.{key}: the file was written with {x}, the config says {y}: "
                f"the config's value is used (set {section}.{key} to the file's to keep it, "
                "or refit)"
            )
    return out


def check_reference(model: LLR, config: Config, path: str) -> None:
    """Raise DataFormatError when a loaded reference model does not fit the config."""
    n = config.system.n_state
    if model.n_inputs != n or model.n_outputs != n:
        raise DataFormatError(
            f"{path}: reference model maps {model.n_inputs} -> {model.n_outputs} dimensions, "
            f"but the config's state has {n} ({', '.join(config.system.state_names)})"
        )
    if not np.array_equal(model.periodic, config.system.periodic_mask):
        raise DataFormatError(
            f"{path}: reference model's periodic dimensions {model.periodic.tolist()} differ "
            f"from the config's system.periodic {list(config.system.periodic)}"
        )


def check_inverse(model: LLR, config: Config, path: str) -> None:
    """Raise DataFormatError when a loaded inverse model does not fit the config."""
    n, m = config.system.n_state, config.system.n_input
    if model.n_inputs != 2 * n or model.n_outputs != m:
        raise DataFormatError(
            f"{path}: inverse model maps {model.n_inputs} -> {model.n_outputs} dimensions, "
            f"expected {2 * n} -> {m} for the config's system"
        )
    if model.n_max is None:
        raise DataFormatError(f"{path}: inverse model has no memory bound (n_max)")


def check_demos_fit_config(state_names: Sequence[str], Ts: float, config: Config, path: str):
    """Raise DataFormatError when demonstrations do not match the config's system."""
    want = tuple(config.system.state_names)
    if tuple(state_names) != want:
        raise DataFormatError(
            f"{path}: demonstrations have states {list(state_names)}, config expects {list(want)}"
        )
    if abs(Ts - config.system.Ts) > 1e-9 * max(1.0, Ts):
        raise DataFormatError(
            f"{path}: demonstrations were recorded at Ts={Ts:g} s, config has "
            f"system.Ts={config.system.Ts:g} s"
        )


def degenerate_demos(demos: Sequence[Demo], periodic: np.ndarray) -> str | None:
    """Why the demonstrations cannot teach a reference model, or None when they can.

    Degenerate: every transition is ~0 (nothing moves: the reference field would be 0
    everywhere), or there are several demonstrations and all are the same path (the reference
    memory holds one path many times and the leave-one-demo-out error, each left-out demo
    predicted by its copies, is ~0 whatever the model is worth). "~0" and "the same" mean
    within 1e-9 of the largest absolute state value (1 at least).

    Parameters
    ----------
    demos : the demonstrations, ``state`` (T_i + 1, d) each
    periodic : (d,) bool

    Returns
    -------
    str or None
        A sentence (no file name: the caller says where the demonstrations come from).
    """
    states = [np.asarray(d.state, dtype=float) for d in demos]
    states = [s for s in states if s.ndim == 2 and len(s)]
    if not states:
        return None
    scale = max(1.0, max(float(np.max(np.abs(s))) for s in states))
    tol = 1e-9 * scale
    steps = [np.abs(wrapped_diff(s[1:], s[:-1], periodic)) for s in states if len(s) > 1]
    largest = max((float(st.max()) for st in steps if st.size), default=0.0)
    if largest <= tol:
        return (
            f"every transition of the {len(states)} demonstration(s) is ~0 (largest state "
            f"change per step {largest:.2g}): nothing moves, so there is nothing to imitate"
        )
    first = states[0]
    if len(states) > 1 and all(s.shape == first.shape for s in states):
        spread = max(float(np.max(np.abs(wrapped_diff(s, first, periodic)))) for s in states)
        if spread <= tol:
            return (
                f"all {len(states)} demonstrations are the same path (largest difference "
                f"{spread:.2g}): they start in the same state and the teacher is "
                "deterministic, so the reference model learns one path and its "
                "leave-one-demo-out error (~0) says nothing; start them in different states "
                "(e.g. teacher.start.spread) or record one"
            )
    return None
