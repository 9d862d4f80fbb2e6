"""ROS 1/2 bags in, through the optional package ``rosbags``: see
:mod:`mbi_cli.io.importers`, "ROS bags"; the ``importer.ros`` mapping is checked by
:mod:`mbi_cli.config.ros_mapping`."""

from __future__ import annotations

import dataclasses
import math
import os
import zlib
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mbi_cli.config.ros_mapping import check_ros_mapping, parse_field_path
from mbi_cli.errors import ConfigError, DataFormatError
from mbi_cli.io.demos import DemoSet
from mbi_cli.io.importers import common
from mbi_cli.io.importers.common import (
    RawDemo,
    finish,
    interp_state,
)
from mbi_cli.storage.untrusted import check_regular_file

if TYPE_CHECKING:
    from mbi_cli.config import Config


_PI = math.pi


@dataclass(frozen=True)
class _RosTopic:
    topic: str
    states: tuple[str, ...]
    paths: tuple[str, ...]
    steps: tuple[tuple[tuple[str, Any], ...], ...]


def _ros_spec(config: Config) -> tuple[list[_RosTopic], str, float, str]:
    """The config's ROS mapping, checked against ``system.state_names``."""
    ros = config.importer.ros
    names = config.system.state_names
    if ros is None:
        raise ConfigError(
            f"{config.source}: importer.ros: not set; to import a ROS bag, map each state to a "
            "topic and message field, e.g. importer: {ros: {topics: [{topic: /joint_states, "
            f"fields: {{{names[0]}: 'position[0]', ...}}}}]}} (see docs/formats.md)"
        )
    ros = check_ros_mapping(ros)  # a Config built in code may hold an unchecked dict
    topics, mapped = [], []
    for i, item in enumerate(ros["topics"]):
        for state in item["fields"]:
            if state not in names:
                raise ConfigError(
                    f"{config.source}: importer.ros.topics: item {i}: fields: {state!r} is not "
                    f"a state name (system.state_names: {', '.join(names)})"
                )
            mapped.append(state)
        states = tuple(item["fields"])
        paths = tuple(item["fields"][s] for s in states)
        steps = tuple(parse_field_path(p) for p in paths)
        topics.append(_RosTopic(item["topic"], states, paths, steps))
    missing = [n for n in names if n not in mapped]
    if missing:
        raise ConfigError(
            f"{config.source}: importer.ros.topics: no field for state "
            f"{', '.join(map(repr, missing))}; expected every name of system.state_names mapped"
        )
    gap = ros.get("gap_s")
    return (
        topics,
        ros.get("stamp", "auto"),
        10 * config.system.Ts if gap is None else gap,
        ros.get("typestore", "latest"),
    )


def _resolve(msg: Any, steps: tuple[tuple[str, Any], ...]) -> float:
    """The number a field path leads to in a message (a rosbags dataclass)."""
    obj, parent = msg, None
    for kind, val in steps:
        if kind == "attr":
            if not dataclasses.is_dataclass(obj) or val not in {
                f.name for f in dataclasses.fields(obj)
            }:
                have = (
                    ", ".join(f.name for f in dataclasses.fields(obj))
                    if dataclasses.is_dataclass(obj)
                    else f"a {type(obj).__name__}"
                )
                raise _FieldError(f"no field {val!r} (there: {have})")
            parent, obj = obj, getattr(obj, val)
        else:
            if not isinstance(obj, list | tuple | np.ndarray) or getattr(obj, "ndim", 1) != 1:
                raise _FieldError(f"[{val}] indexes a {type(obj).__name__}, not a sequence")
            if kind == "name":
                names = getattr(parent, "name", None)
                if not isinstance(names, list | tuple) or val not in names:
                    raise _FieldError(f"no name {val!r} in the message's field 'name' ({names!r})")
                val = list(names).index(val)
            if not -len(obj) <= val < len(obj):
                raise _FieldError(f"index {val} out of range (the sequence has {len(obj)} items)")
            obj = obj[val]
    if isinstance(obj, bool | int | float | np.integer | np.floating | np.bool_):
        return float(obj)
    raise _FieldError(f"leads to a {type(obj).__name__}, expected a number")


class _FieldError(Exception):
    pass


def _stamp_ns(msg: Any) -> int | None:
    """The header stamp of a message in ns, or None without one (or an unset, zero one)."""
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    sec, nsec = getattr(stamp, "sec", None), getattr(stamp, "nanosec", None)
    if not isinstance(sec, int | np.integer) or not isinstance(nsec, int | np.integer):
        return None
    ns = int(sec) * 1_000_000_000 + int(nsec)
    return ns if ns > 0 else None


def _bag_errors() -> tuple[type[BaseException], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    # rosbags raises its own errors, and builtins (struct, asserts) on a damaged file
    return (AnyReaderError, Reader1Error, Reader2Error, SerdeError, TypesysError, OSError,
            ValueError, KeyError, IndexError, TypeError, AssertionError, EOFError,
            OverflowError, MemoryError, UnicodeDecodeError, zlib.error)  # fmt: skip


def read_ros(path: str | os.PathLike, config: Config, notes: list[str] | None) -> DemoSet:
    """The demonstrations of a ROS 1/2 bag (see :mod:`mbi_cli.io.importers`)."""
    path = Path(path)
    topics, stamp_mode, gap_s, store_name = _ros_spec(config)
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise DataFormatError(
            f"{path}: reading ROS bags needs the optional package rosbags: "
            "pip install 'mbi-cli[ros]'"
        ) from None
    if path.is_dir():
        check_regular_file(path / "metadata.yaml")  # a ROS 2 bag folder
    else:
        check_regular_file(path)
        if path.suffix.lower() not in (".bag", ".db3", ".mcap"):
            raise DataFormatError(
                f"{path}: a ROS bag is a .bag file (ROS 1), or a folder or .db3/.mcap file (ROS 2)"
            )
    try:
        store = get_typestore(Stores(store_name))
    except ValueError:
        raise ConfigError(
            f"{config.source}: importer.ros.typestore: unknown store {store_name!r}; expected "
            f"one of {', '.join(s.value for s in Stores)}"
        ) from None
    errors = _bag_errors()
    try:
        with AnyReader([path], default_typestore=store) as reader:
            series = _ros_messages(path, reader, topics, stamp_mode, notes)
    except (DataFormatError, ConfigError):
        raise
    except errors as exc:
        msg = str(exc).strip().splitlines()[0][:300] if str(exc).strip() else type(exc).__name__
        raise DataFormatError(f"{path}: not a readable ROS bag ({msg})") from None
    return _ros_resample(path, config, topics, series, gap_s, notes)


def _ros_messages(path, reader, topics, stamp_mode, notes) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per topic: message times (ns, sorted, distinct) and the mapped values (m, k)."""
    available = reader.topics
    for spec in topics:
        if spec.topic not in available:
            have = ", ".join(sorted(available)[:20]) or "none"
            raise DataFormatError(f"{path}: no topic {spec.topic!r} in the bag (it has: {have})")
    count = sum(available[s.topic].msgcount for s in topics)
    if count > common.MAX_IMPORT_ROWS:
        raise DataFormatError(
            f"{path}: {count:_} messages on the mapped topics, more than the "
            f"{common.MAX_IMPORT_ROWS:_} mbi imports from one bag"
        )
    by_topic = {s.topic: k for k, s in enumerate(topics)}
    log_ns = [array("q") for _ in topics]
    hdr_ns: list[array | None] = [array("q") for _ in topics]
    values = [array("d") for _ in topics]
    seen = [0] * len(topics)
    conns = [c for c in reader.connections if c.topic in by_topic]
    for conn, t_log, raw in reader.messages(connections=conns):
        k = by_topic[conn.topic]
        spec = topics[k]
        seen[k] += 1
        if sum(seen) > common.MAX_IMPORT_ROWS:
            raise DataFormatError(f"{path}: more than {common.MAX_IMPORT_ROWS:_} messages; refused")
        msg = reader.deserialize(raw, conn.msgtype)
        log_ns[k].append(int(t_log))
        if hdr_ns[k] is not None:
            ns = _stamp_ns(msg)
            if ns is None:
                if stamp_mode == "header":
                    raise DataFormatError(
                        f"{path}: topic {spec.topic!r} ({conn.msgtype}), message {seen[k] - 1}: "
                        "no header stamp (or a zero one); set importer.ros.stamp: log to use "
                        "the bag's log times"
                    )
                hdr_ns[k] = None  # auto: the log time for this whole topic
            else:
                hdr_ns[k].append(ns)
        for state, path_text, steps in zip(spec.states, spec.paths, spec.steps, strict=True):
            try:
                v = _resolve(msg, steps)
            except _FieldError as exc:
                raise DataFormatError(
                    f"{path}: topic {spec.topic!r} ({conn.msgtype}), message {seen[k] - 1}: "
                    f"field {path_text!r} (state {state!r}): {exc}"
                ) from None
            if not math.isfinite(v):
                raise DataFormatError(
                    f"{path}: topic {spec.topic!r}, message {seen[k] - 1}: field "
                    f"{path_text!r} (state {state!r}) is {v}; expected finite numbers"
                )
            values[k].append(v)
    series = []
    for k, spec in enumerate(topics):
        if stamp_mode == "log" or hdr_ns[k] is None:
            times = np.frombuffer(log_ns[k], dtype=np.int64)
            if stamp_mode == "auto" and notes is not None and seen[k]:
                notes.append(
                    f"{path}: topic {spec.topic!r}: no (or unset) header stamps; used log times"
                )
        else:
            times = np.frombuffer(hdr_ns[k], dtype=np.int64)
        vals = np.frombuffer(values[k], dtype=float).reshape(-1, len(spec.states))
        order = np.argsort(times, kind="stable")
        times, vals = times[order], vals[order]
        keep = np.concatenate([[True], np.diff(times) > 0]) if times.size else times.astype(bool)
        if not keep.all() and notes is not None:
            notes.append(
                f"{path}: topic {spec.topic!r}: {int((~keep).sum())} message(s) with the time "
                "stamp of an earlier one ignored"
            )
        times, vals = times[keep], vals[keep]
        if times.size < 2:
            raise DataFormatError(
                f"{path}: topic {spec.topic!r} has {times.size} message(s) with distinct times; "
                "expected at least 2"
            )
        series.append((times, vals))
    return series


def _covered(times: np.ndarray, gap_ns: float) -> list[tuple[int, int]]:
    """The intervals (ns) a topic covers without a pause longer than ``gap_ns``."""
    cuts = np.flatnonzero(np.diff(times) > gap_ns)
    starts = np.concatenate([[0], cuts + 1])
    ends = np.concatenate([cuts, [times.size - 1]])
    return [(int(times[a]), int(times[b])) for a, b in zip(starts, ends, strict=True) if b > a]


def _intersect(a: list[tuple[int, int]], b: list[tuple[int, int]]) -> list[tuple[int, int]]:
    out, i, j = [], 0, 0
    while i < len(a) and j < len(b):
        lo, hi = max(a[i][0], b[j][0]), min(a[i][1], b[j][1])
        if lo < hi:
            out.append((lo, hi))
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return out


def _ros_resample(path, config, topics, series, gap_s, notes) -> DemoSet:
    s = config.system
    Ts, names, periodic = s.Ts, s.state_names, s.periodic_mask
    spans = _covered(*series[0][:1], gap_s * 1e9)
    for times, _ in series[1:]:
        spans = _intersect(spans, _covered(times, gap_s * 1e9))
    lengths = [int(math.floor((b - a) / 1e9 / Ts + 1e-9)) + 1 for a, b in spans]
    short = sum(1 for n in lengths if n < 2)
    spans = [sp for sp, n in zip(spans, lengths, strict=True) if n >= 2]
    lengths = [n for n in lengths if n >= 2]
    if not spans:
        raise DataFormatError(
            f"{path}: the mapped topics never cover {Ts:g} s together without a pause longer "
            f"than gap_s = {gap_s:g} s; no demonstration to import"
        )
    if sum(lengths) > common.MAX_IMPORT_ROWS:
        raise DataFormatError(
            f"{path}: resampled at Ts = {Ts:g} s it makes {sum(lengths):_} samples, more than "
            f"the {common.MAX_IMPORT_ROWS:_} mbi imports from one file"
        )
    col_of = {}
    for k, spec in enumerate(topics):
        times, vals = series[k]
        for c, state in enumerate(spec.states):
            col_of[names.index(state)] = (times, vals[:, c])
    raws = []
    for (a, _), n in zip(spans, lengths, strict=True):
        t = Ts * np.arange(n)
        state = np.empty((n, len(names)))
        for j in range(len(names)):
            times, col = col_of[j]
            state[:, j] = interp_state(t, (times - a) / 1e9, col, periodic[j])
        raws.append(
            RawDemo(
                t=t,
                state=state,
                direction="",
                source=f"import:{path.name}",
                where=lambda i: f"sample {i}",
            )  # fmt: skip
        )
    if notes is not None:
        topic_list = ", ".join(spec.topic for spec in topics)
        split = f", split at pauses longer than gap_s = {gap_s:g} s" if len(spans) > 1 else ""
        dropped = f"; {short} stretch(es) shorter than Ts dropped" if short else ""
        notes.append(
            f"{path}: {len(raws)} demonstration(s) from {topic_list}, resampled to "
            f"Ts = {Ts:g} s{split}{dropped}"
        )
    return finish(raws, config, path, notes)


# -- public API -------------------------------------------------------------------------------
