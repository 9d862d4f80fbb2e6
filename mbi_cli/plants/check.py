"""``check_plant``: does an object follow the Plant protocol the way mbi relies on it?

As Gymnasium's ``check_env`` for environments: for a plugin author (and the test suite, over
every registered plant) before a run, not inside one. It checks what the imitation loop and
the files take for granted, and raises one :class:`~mbi_cli.errors.PlantError` that lists
every problem found:

- the attributes :class:`~mbi_cli.core.plant.Plant` declares, their types and shapes, and
  (given a config) that they agree with its ``system`` section (sizes, state names, periodic
  flags, ``Ts``, input limits);
- ``reset`` and ``step`` return ``(state, info)`` with a finite float state of shape
  ``(n_state,)`` (periodic dimensions in [-pi, pi)) and a dict; a state once returned is
  not changed afterwards (the loop keeps it to learn from);
- seeding: the same seed and the same inputs give the same states, bit for bit;
- the input limits: an input beyond them is clipped and flagged ``info["saturated"]``, one
  within them is not flagged;
- the flags the loop reads (``saturated``, ``done``, ``terminated``, ``truncated``,
  ``not_learned``, ``deadline_miss``) are booleans, ``terminated``/``truncated`` come with
  ``done``, a plant that terminates says so in its PlantSpec, and the extra per-step
  values (``contact_force``, ``rtt_s``, ...) are numbers or None.

It steps the plant: use it on simulators, never on a rig.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from mbi_cli.core.plant import Plant
from mbi_cli.errors import PlantError

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = ["FLAGS", "check_plant"]

#: Boolean flags of ``step``'s info that the imitation loop reads.
FLAGS = ("saturated", "done", "terminated", "truncated", "not_learned", "deadline_miss")
#: Per-step values of ``step``'s info the loop logs (a number, or None for "not measured").
_VALUES = ("contact_force", "state_age_s", "rtt_s", "lost", "corrupt")
_ATTRIBUTES = tuple(Plant.__annotations__)  # the ten the protocol declares


def check_plant(plant: Any, config: Config | None = None, *, seed: int = 0, steps: int = 8) -> None:
    """Raise PlantError listing every way ``plant`` departs from the Plant protocol.

    Parameters
    ----------
    plant : object
        The plant to check (a simulator: it is reset and stepped).
    config : Config, optional
        The config it was made from: its ``system`` section must describe the plant (and
        ``plant.type``'s PlantSpec must say ``terminates`` if ``step`` ever terminates).
    seed : int
        Seed of the resets and of the random inputs stepped.
    steps : int
        Steps per episode tried (fewer when the plant ends its episode first).

    Raises
    ------
    PlantError
        ``"<class>: does not follow the Plant protocol (mbi_cli.core.plant.Plant):
        <problem>; <problem>; ..."``, each kind of problem named once.
    """
    problems = _attributes(plant)
    if not problems:
        if config is not None:
            problems += _against_config(plant, config)
        problems += _behaviour(plant, config, seed, steps)
    if problems:
        raise PlantError(
            f"{type(plant).__name__}: does not follow the Plant protocol "
            f"(mbi_cli.core.plant.Plant): {'; '.join(_once(problems))}"
        )


# -- attributes --------------------------------------------------------------------------------


def _attributes(plant: Any) -> list[str]:
    missing = [name for name in _ATTRIBUTES if not hasattr(plant, name)]
    out = []
    if missing:
        has = [name for name in _ATTRIBUTES if name not in missing]
        out.append(
            f"missing attributes {', '.join(missing)} (it has {len(has)} of the "
            f"{len(_ATTRIBUTES)} the protocol declares: {', '.join(has) or 'none'})"
        )
    out += [
        f"{m}(...) is not a method"
        for m in ("reset", "step")
        if not callable(getattr(plant, m, None))
    ]
    if out:
        return out  # the rest needs them
    n, m = plant.n_state, plant.n_input
    for name, value in (("n_state", n), ("n_input", m)):
        if not _is_int(value) or value < 1:
            out.append(f"{name} is {value!r}, expected an integer >= 1")
    if out:
        return out
    for name, size in (("state_names", n), ("units", n), ("input_names", m), ("input_units", m)):
        value = getattr(plant, name)
        if not _strings(value, size):
            out.append(f"{name} is {_shown(value)}, expected {size} strings (a tuple)")
    periodic = np.asarray(plant.periodic)
    if periodic.dtype != bool or periodic.shape != (n,):
        out.append(f"periodic is {_shown(plant.periodic)}, expected {n} booleans (an array)")
    ts = plant.Ts
    if not (
        isinstance(ts, numbers.Real) and not isinstance(ts, bool) and math.isfinite(ts) and ts > 0
    ):
        out.append(f"Ts is {ts!r}, expected a number of seconds > 0")
    for name in ("u_low", "u_high"):
        value = np.asarray(getattr(plant, name))
        if (
            value.shape != (m,)
            or not np.issubdtype(value.dtype, np.number)
            or not np.all(np.isfinite(value))
        ):
            out.append(
                f"{name} is {_shown(getattr(plant, name))}, expected {m} finite numbers (an array)"
            )
    if not out and not np.all(np.asarray(plant.u_low) < np.asarray(plant.u_high)):
        out.append(f"u_low {_shown(plant.u_low)} is not below u_high {_shown(plant.u_high)}")
    return out


def _against_config(plant: Any, config: Config) -> list[str]:
    s = config.system
    out = []
    if (plant.n_state, plant.n_input) != (s.n_state, s.n_input):
        return [
            f"{plant.n_state} states and {plant.n_input} inputs, but the config's system has "
            f"{s.n_state} and {s.n_input}"
        ]
    # the states are addressed by the config's names (success bands, metrics): a plant that
    # names them otherwise has them in another order, or is another plant; units and input
    # names are labels only, and the run log takes the config's
    if tuple(plant.state_names) != tuple(s.state_names):
        out.append(
            f"state_names {_shown(plant.state_names)} differ from system.state_names "
            f"{_shown(s.state_names)}"
        )
    if not np.array_equal(np.asarray(plant.periodic, bool), s.periodic_mask):
        out.append(
            f"periodic {_shown(plant.periodic)} differs from system.periodic {list(s.periodic)}"
        )
    if not math.isclose(float(plant.Ts), s.Ts, rel_tol=1e-12):
        out.append(f"Ts is {plant.Ts!r} s, but system.Ts is {s.Ts!r} s")
    for name in ("u_low", "u_high"):
        if not np.array_equal(
            np.asarray(getattr(plant, name), float), np.asarray(getattr(s, name), float)
        ):
            out.append(
                f"{name} {_shown(getattr(plant, name))} differs from "
                f"system.{name} {list(getattr(s, name))}"
            )
    return out


# -- behaviour ---------------------------------------------------------------------------------


def _behaviour(plant: Any, config: Config | None, seed: int, steps: int) -> list[str]:
    out: list[str] = []
    lo, hi = np.asarray(plant.u_low, float), np.asarray(plant.u_high, float)
    rng = np.random.default_rng(seed)
    inputs = [(lo + hi) / 2] + [rng.uniform(lo, hi) for _ in range(steps - 1)]
    terminates = _terminates(config)
    try:
        first = _episode(plant, seed, inputs, out, terminates)
        if out:
            return out
        again = _episode(plant, seed, inputs, out, terminates)
        if out:
            return out
        for i, (a, b) in enumerate(zip(first, again, strict=False)):
            if not np.array_equal(a, b):
                what = "reset" if i == 0 else f"step {i}"
                out.append(
                    f"the same seed ({seed}) and inputs gave different states at {what} "
                    f"({_shown(a)} then {_shown(b)}): reset(seed=) must reseed every random source"
                )
                break
        if len(first) != len(again):
            out.append(
                f"the same seed and inputs ended the episode after {len(first) - 1} and "
                f"{len(again) - 1} steps"
            )
        start = first[0]
        state, _ = _reset(plant, out, "reset(state=...)", state=start.copy())
        if state is not None and not out:
            for name, u in (("above u_high", hi + (hi - lo)), ("below u_low", lo - (hi - lo))):
                _, info = _step(plant, u, out, f"step(u {name})", terminates)
                if info is not None and not info.get("saturated", False):
                    out.append(
                        f"step(u {name}) did not set info['saturated'] (inputs outside the "
                        "limits are clipped and flagged)"
                    )
                if info is not None and info.get("done", False):
                    _reset(plant, out, "reset(state=...)", state=start.copy())
    except Exception as exc:  # a crash (a PlantError too) is a finding: name it
        out.append(f"raised {type(exc).__name__}: {exc}")
    return out


def _episode(
    plant: Any, seed: int, inputs: Sequence[np.ndarray], out: list[str], terminates: bool | None
) -> list[np.ndarray]:
    """States of one seeded episode (copies), checking each return; stops at ``done``."""
    state, _ = _reset(plant, out, f"reset(seed={seed})", seed=seed)
    if state is None:
        return []
    states, returned = [state.copy()], [state]
    for i, u in enumerate(inputs, 1):
        state, info = _step(plant, u, out, f"step {i}", terminates)
        if state is None:
            break
        if info.get("saturated", False):
            out.append(
                f"step {i}: info['saturated'] is set for an input within the limits ({_shown(u)})"
            )
        states.append(state.copy())
        returned.append(state)
        if info.get("done", False):
            break
    for i, (kept, copy) in enumerate(zip(returned, states, strict=True)):
        if not np.array_equal(kept, copy, equal_nan=True):
            what = "reset" if i == 0 else f"step {i}"
            out.append(
                f"the state {what} returned was changed by a later call: return a new "
                "array (or a copy)"
            )
            break
    return states


def _reset(
    plant: Any, out: list[str], call: str, **kwargs: Any
) -> tuple[np.ndarray | None, dict | None]:
    return _checked(plant.reset(**kwargs), plant, out, call, None)


def _step(
    plant: Any, u: np.ndarray, out: list[str], call: str, terminates: bool | None
) -> tuple[np.ndarray | None, dict | None]:
    return _checked(plant.step(np.array(u, dtype=float)), plant, out, call, terminates)


def _checked(
    result: Any, plant: Any, out: list[str], call: str, terminates: bool | None
) -> tuple[np.ndarray | None, dict | None]:
    if not (isinstance(result, tuple) and len(result) == 2):
        out.append(f"{call} returned {_shown(result)}, expected a tuple (state, info)")
        return None, None
    state, info = result
    n = plant.n_state
    if (
        not isinstance(state, np.ndarray)
        or state.shape != (n,)
        or not np.issubdtype(state.dtype, np.floating)
    ):
        desc = (
            f"an array of shape {state.shape} and dtype {state.dtype}"
            if isinstance(state, np.ndarray)
            else _shown(state)
        )
        out.append(f"{call} returned the state {desc}, expected a float array of shape ({n},)")
        return None, None
    if not np.all(np.isfinite(state)):
        out.append(f"{call} returned a state that is not finite: {_shown(state)}")
        return None, None
    periodic = np.asarray(plant.periodic, bool)
    angles = state[periodic]
    if np.any((angles < -math.pi) | (angles >= math.pi)):
        out.append(
            f"{call}: periodic state dimensions outside [-pi, pi): {_shown(state)} (wrap them)"
        )
    if not isinstance(info, dict):
        out.append(f"{call} returned the info {_shown(info)}, expected a dict")
        return None, None
    _flags(info, out, call, terminates)
    return state, info


def _flags(info: dict, out: list[str], call: str, terminates: bool | None) -> None:
    for key in FLAGS:
        if key in info and not isinstance(info[key], bool | np.bool_):
            out.append(f"{call}: info[{key!r}] is {info[key]!r}, expected True or False")
    for key in _VALUES:
        value = info.get(key)
        if value is not None and not (
            isinstance(value, numbers.Real) and not isinstance(value, bool)
        ):
            out.append(f"{call}: info[{key!r}] is {value!r}, expected a number or None")
    for key in ("terminated", "truncated"):
        if info.get(key, False) and not info.get("done", False):
            out.append(
                f"{call}: info[{key!r}] without info['done'] (the loop ends an episode on done)"
            )
    if terminates is False and info.get("terminated", False):
        out.append(
            f"{call}: info['terminated'] is set, but the plant's PlantSpec does not say "
            "terminates=True"
        )


# -- helpers -----------------------------------------------------------------------------------


_CALL = re.compile(r"^(reset\([^)]*\)|step \d+|step\(u [a-z_ ]+\))")


def _once(problems: list[str]) -> list[str]:
    """Each kind of problem once (at its first call), with how many more calls had it."""
    kinds: dict[str, list[str]] = {}
    for p in problems:
        kind = re.sub(r"\[[^\]]*\]|\(\d[^)]*\)", "", _CALL.sub("", p))
        kinds.setdefault(kind, []).append(p)
    return [
        same[0]
        + (f" (and {len(same) - 1} more call{'s' * (len(same) > 2)})" if len(same) > 1 else "")
        for same in kinds.values()
    ]


def _terminates(config: Config | None) -> bool | None:
    if config is None:
        return None
    try:
        return bool(config.plant_spec.terminates)
    except Exception:  # a plant made without a registered spec: nothing to compare with
        return None


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _strings(value: Any, size: int) -> bool:
    return (
        isinstance(value, Sequence)
        and not isinstance(value, str)
        and len(value) == size
        and all(isinstance(v, str) for v in value)
    )


def _shown(value: Any) -> str:
    if isinstance(value, np.ndarray):
        text = np.array2string(value, precision=4, threshold=10)
    else:
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
