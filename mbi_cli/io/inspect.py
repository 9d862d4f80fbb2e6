"""What an mbi file holds, for ``mbi inspect``: kind, version, sizes and the config.

:func:`describe` reads only attributes and dataset shapes (no sample data but the last
memory size of a run), so it is fast on large files and works on any kind in
:data:`mbi_cli.storage.hdf5.FORMAT_VERSIONS`. The file is opened like every input
(:func:`mbi_cli.storage.hdf5.open_mbi`): a FIFO or device is refused unopened, and a file with
external links or storage, virtual datasets or looping links is refused from its metadata.
:func:`format_description` turns its result into plain text lines.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from mbi_cli.errors import DataFormatError
from mbi_cli.storage.hdf5 import FORMAT_VERSIONS, open_mbi
from mbi_cli.storage.untrusted import h5_message, read_array

__all__ = ["describe", "format_description"]

_MEMORY_KINDS = ("llr", "reference", "inverse")
#: Root attributes shown under their own keys (not repeated in ``attrs``).
_COMMON = {"mbi_format", "mbi_version", "created", "config", "config_sha256"}


def _plain(value: Any) -> Any:
    """An attribute value as a JSON type (str lists, numbers, bools)."""
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        v = float(value)
        return v if np.isfinite(v) else None
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    return value


def _attr(obj: h5py.Group, name: str, default: Any = None) -> Any:
    return _plain(obj.attrs[name]) if name in obj.attrs else default


def _shape(obj: h5py.Group, name: str) -> tuple[int, ...] | None:
    item = obj.get(name)
    return tuple(int(s) for s in item.shape) if isinstance(item, h5py.Dataset) else None


def _sorted_children(group: h5py.Group, prefix: str) -> list[str]:
    def key(name: str) -> tuple[int, str]:
        tail = name[len(prefix) :]
        return (int(tail), name) if name.startswith(prefix) and tail.isdigit() else (1 << 62, name)

    return sorted((n for n in group if isinstance(group[n], h5py.Group)), key=key)


def _describe_demos(f: h5py.File) -> dict:
    out: dict[str, Any] = {
        "Ts": _attr(f, "Ts"),
        "state_names": _attr(f, "state_names", []),
        "units": _attr(f, "units", []),
        "periodic": _attr(f, "periodic", []),
    }
    root = f.get("demos")
    samples, directions, sources = [], {}, {}
    if isinstance(root, h5py.Group):
        for name in _sorted_children(root, "demo_"):
            g = root[name]
            shape = _shape(g, "state")
            samples.append(shape[0] if shape else 0)
            direction = str(_attr(g, "direction", "?"))
            source = str(_attr(g, "source", "?"))
            directions[direction] = directions.get(direction, 0) + 1
            sources[source] = sources.get(source, 0) + 1
    out.update(
        n_demos=len(samples),
        samples_per_demo=samples,
        n_samples=int(sum(samples)),
        n_transitions=int(sum(max(n - 1, 0) for n in samples)),
        directions=directions,
        sources=sources,
    )
    return out


def _describe_memory(f: h5py.File) -> dict:
    g = f.get("memory")
    if not isinstance(g, h5py.Group):
        return {"memory": None}
    inputs = _shape(g, "inputs") or (0, 0)
    outputs = _shape(g, "outputs") or (0, 0)
    n_max = _attr(g, "n_max")
    return {
        "n_samples": inputs[0],
        "n_inputs": inputs[1] if len(inputs) > 1 else 0,
        "n_outputs": outputs[1] if len(outputs) > 1 else 0,
        "k": _attr(g, "k"),
        "n_max": None if n_max is None or n_max < 0 else n_max,
        "gamma": _attr(g, "gamma"),
        "weights": _attr(g, "weights"),
        "periodic": _attr(g, "periodic"),
        "adjust": _attr(g, "adjust"),
        "guard": _attr(g, "guard"),
        "ridge": _attr(g, "ridge"),
        "rcond": _attr(g, "rcond"),
        "replace": _attr(g, "replace"),
        "input_names": _attr(g, "input_names", []),
        "output_names": _attr(g, "output_names", []),
        "meta": _json_attr(g, "meta"),
        "chosen": _json_attr(g, "chosen"),
    }


def _json_attr(g: h5py.Group, name: str) -> dict:
    """A JSON-object attribute, shown (not trusted): {} when absent, the text when broken."""
    text = _attr(g, name, "{}")
    try:
        value = json.loads(text)
    except (TypeError, ValueError):
        value = None
    return value if isinstance(value, dict) else {"unreadable": str(text)[:200]}


def chosen_lines(chosen: dict, section: str = "reference") -> list[str]:
    """A model's settings chosen from the data (``auto``), with the evidence, as text lines.

    Parameters
    ----------
    chosen : ``{setting: {"value": v, "candidates": [...], "score": [...], "spread": [...],
        "criterion": "..."}}`` (:attr:`mbi_cli.llr.LLR.chosen`; a file's is shown as it is)
    section : the config section the settings belong to, for the names shown
    """
    lines = []
    for name, info in chosen.items():
        if not isinstance(info, dict):
            lines.append(f"{section}.{name}: auto -> {info!r}")
            continue
        if name == "sensor_noise":  # an estimate kept for inverse.state_filter, not a setting
            lines.append(f"sensor noise in the demonstrations: {_named(info)}")
            if info.get("criterion"):
                lines.append(f"  from {info['criterion']} (read by inverse.state_filter: auto)")
            continue
        lines.append(f"{section}.{name}: auto -> {fmt_value(info.get('value'))}")
        if info.get("criterion"):
            lines.append(f"  chosen by {info['criterion']}")
        innovation = info.get("innovation")
        if isinstance(innovation, dict):  # the state filter's gains, per filtered state
            cands = info.get("candidates") or []
            for state, scores in innovation.items():
                cells = zip(cands, scores, strict=False) if isinstance(scores, list) else ()
                text = ", ".join(f"{fmt_value(c)}: {fmt_value(v)}" for c, v in cells)
                lines.append(f"  {state}: one-step prediction error (mean square) {text}")
            continue
        names, spreads = info.get("names") or [], info.get("spread") or []
        if names and len(names) == len(spreads) and not info.get("candidates"):
            pairs = zip(names, spreads, strict=True)
            lines.append("  spread: " + ", ".join(f"{n} {fmt_value(v)}" for n, v in pairs))
        rows = zip(info.get("candidates") or [], info.get("score") or [],
                   info.get("spread") or [], strict=False)  # fmt: skip
        for cand, score, spread in rows:
            mark = "  <- chosen" if cand == info.get("value") else ""
            try:
                lines.append(f"  {cand:8.0e}  score {score:.3f} +- {spread:.3f}{mark}")
            except (TypeError, ValueError):  # a damaged file's entry, shown as it is
                lines.append(f"  {cand!r}  score {score!r} +- {spread!r}{mark}")
    return lines


def _named(info: dict) -> str:
    """``name value, ...`` of an entry with ``value`` and ``names`` lists (else the value)."""
    value, names = info.get("value"), info.get("names")
    if isinstance(value, list) and isinstance(names, list) and len(value) == len(names):
        return ", ".join(f"{n} {fmt_value(v)}" for n, v in zip(names, value, strict=True))
    return fmt_value(value)


def _describe_run(f: h5py.File, path: Path) -> dict:
    meta_text = _attr(f, "meta", "{}")
    try:
        meta = json.loads(meta_text)
    except (TypeError, json.JSONDecodeError, RecursionError):
        meta = None
    if not isinstance(meta, dict):  # shown, not trusted: this is a look inside the file
        meta = {"unreadable": str(meta_text)[:200]}
    root = f.get("episodes")
    steps, interrupted, memory = [], [], None
    if isinstance(root, h5py.Group):
        for name in _sorted_children(root, "ep_"):
            g = root[name]
            shape = _shape(g, "t")
            steps.append(shape[0] if shape else 0)
            interrupted.append(bool(_attr(g, "interrupted", False)))
            ms = g.get("memory_size")
            if isinstance(ms, h5py.Dataset) and ms.shape and ms.shape[0] > 0:
                # read like any dataset: shape and type first, a checksum mismatch is "damaged"
                sizes = read_array(g, "memory_size", f"{path}: {name}", (None,), np.int64)
                memory = int(sizes[-1])
    return {
        "Ts": _attr(f, "Ts"),
        "state_names": _attr(f, "state_names", []),
        "units": _attr(f, "units", []),
        "periodic": _attr(f, "periodic", []),
        "input_names": _attr(f, "input_names", []),
        "input_units": _attr(f, "input_units", []),
        "n_episodes": len(steps),
        "steps_per_episode": steps,
        "n_steps": int(sum(steps)),
        "interrupted": bool(meta.get("interrupted", False)) or any(interrupted),
        "interrupted_episodes": [i for i, x in enumerate(interrupted) if x],
        "final_memory_size": memory,
        "meta": meta,
    }


def _annotations(f: h5py.File) -> dict[str, str]:
    """Unit and description of the datasets of the first episode / demo / memory group."""
    for parent, prefix in (("episodes", "ep_"), ("demos", "demo_"), (None, "memory")):
        g = f.get(parent) if parent else f
        if not isinstance(g, h5py.Group):
            continue
        names = _sorted_children(g, prefix)
        if not names or not isinstance(g.get(names[0]), h5py.Group):
            continue
        out = {}
        first = g[names[0]]
        for key in first:
            ds = first.get(key)
            if isinstance(ds, h5py.Dataset) and "description" in ds.attrs:
                unit = _attr(ds, "unit", "")
                out[f"{names[0]}/{key}"] = str(_attr(ds, "description")) + (
                    f" [{unit}]" if unit else ""
                )
        return out
    return {}


def describe(path: str | os.PathLike) -> dict:
    """Describe any mbi file without loading its sample data.

    Parameters
    ----------
    path : an mbi HDF5 file of any kind

    Returns
    -------
    dict (JSON-serialisable)
        Always: ``path``, ``kind``, ``version``, ``mbi_version``, ``created``, ``config``
        (YAML text, "" when none), ``groups`` (top-level names), ``attrs`` (other root
        attributes). Then by kind:

        - demos: ``n_demos``, ``samples_per_demo``, ``n_samples``, ``n_transitions``,
          ``Ts``, ``state_names``, ``units``, ``periodic``, ``directions`` (label -> count),
          ``sources``;
        - llr / reference / inverse: ``n_samples``, ``n_inputs``, ``n_outputs``, ``k``,
          ``n_max`` (None = unbounded), ``gamma``, ``weights``, ``periodic``, ``adjust``,
          ``guard``, ``ridge``, ``rcond``, ``replace``, ``input_names``, ``output_names``,
          ``meta``, ``chosen`` (the settings ``auto`` chose, with their evidence);
        - run: ``n_episodes``, ``steps_per_episode``, ``n_steps``, ``interrupted``,
          ``interrupted_episodes``, ``final_memory_size``, ``Ts``, ``state_names``,
          ``units``, ``periodic``, ``input_names``, ``input_units``, ``meta``.

    Raises
    ------
    DataFormatError
        Missing file, not HDF5 or truncated, not an mbi file, an unknown kind or a newer
        version than this mbi reads.
    """
    path = Path(path)
    with open_mbi(path, tuple(FORMAT_VERSIONS)) as f:
        fmt = _attr(f, "mbi_format")
        kind, _, version = str(fmt).partition("/")
        out: dict[str, Any] = {
            "path": str(path),
            "kind": kind,
            "version": int(version),
            "mbi_version": _attr(f, "mbi_version"),
            "created": _attr(f, "created"),
            "groups": sorted(f.keys()),
        }
        try:
            if kind == "demos":
                out.update(_describe_demos(f))
            elif kind in _MEMORY_KINDS:
                out.update(_describe_memory(f))
            elif kind == "run":
                out.update(_describe_run(f, path))
        except (OSError, KeyError, TypeError, ValueError, AttributeError) as exc:
            raise DataFormatError(
                f"{path}: cannot describe this '{kind}' file: {h5_message(exc)}"
            ) from None
        shown = set(out) | _COMMON
        out["attrs"] = {k: _plain(v) for k, v in f.attrs.items() if k not in shown}
        notes = _annotations(f)
        if notes:
            out["datasets"] = notes
        out["config"] = str(_attr(f, "config", "") or "")
    return out


def fmt_value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list) and len(value) > 12:
        head = ", ".join(fmt_value(v) for v in value[:6])
        return f"[{head}, ... ({len(value)} values)]"
    if isinstance(value, list):
        return "[" + ", ".join(fmt_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    return str(value)


def _printable(text: str) -> str:
    """``text`` with bytes that were not UTF-8 (read back as lone surrogates) as \\xNN
    escapes: every stream can print it."""
    try:
        return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:  # surrogates surrogateescape did not make
        return text.encode("utf-8", "backslashreplace").decode("utf-8")


def format_description(info: dict, show_config: bool = True, columns: int | None = None) -> str:
    """Plain-text rendering of :func:`describe`'s result: ``key: value`` lines, then the config.

    ``columns``: wrap the lines to that width (hanging indents; the config's YAML laid out
    again, the same data).
    """
    import textwrap

    def wrap(text: str, more: str) -> list[str]:
        if columns is None or len(text) <= columns:
            return [text]
        return textwrap.wrap(text, columns, subsequent_indent=more, break_on_hyphens=False)

    lines = wrap(f"{info['path']}: {info['kind']} file, format version {info['version']}", "  ")
    skip = {"path", "kind", "version", "config"}
    width = max((len(k) for k in info if k not in skip), default=0)
    for key, value in info.items():
        if key in skip or (key in ("attrs", "chosen") and not value):
            continue
        if key == "chosen":  # the settings auto chose, a table of their evidence each
            lines.append(f"  {key}:")
            for line in chosen_lines(value, "reference" if info["kind"] == "reference"
                                     else "inverse"):  # fmt: skip
                lines += wrap(f"    {line}", "        ")
            continue
        if key == "datasets":  # one line each: what it holds and its unit
            lines.append(f"  {key}:")
            for name, text in value.items():
                lines += wrap(f"    {name}: {text}", "        ")
            continue
        lines += wrap(f"  {key:<{width}}  {fmt_value(value)}", " " * (width + 4))
    if show_config:
        config = info.get("config") or ""
        if config.strip():
            shown = _printable(config)
            note = "" if shown == config else " (not valid UTF-8: bytes shown as \\xNN)"
            if columns is not None:
                from mbi_cli.config import reflow_yaml

                shown = reflow_yaml(shown, columns - 4)
            lines.append(f"  config:{note}")
            lines.extend("    " + line for line in shown.rstrip().splitlines())
        else:
            lines.append("  config: (none stored)")
    return _printable("\n".join(lines))  # attribute values, paths and names too
